"""Synchronisation FMU: decentralised speed adaptation, eqs. (19)-(21) of Xiang et al. (2012), over a network.

One instance serves a fleet of N vehicles; N is fixed in the model
description, so each N is its own FMU (``auvsync build --vehicles N`` builds
``AuvsyncSync<N>.fmu``).  Inputs per vehicle i: the base-curve arc length
xi_i of its virtual target and its rate, the path ratio ds_i/dxi_i and its
rate (all four from the vehicle's controller), the formation offset o_i with
its rate (inputs, so that any tool can drive formation changes) and the
vehicle's position x_i, y_i (the acoustic range between vehicles).
Outputs: the desired speed u_d_i along vehicle i's own path and its
derivative, the normalised coordinate s_hat_i = xi_i / rho_i, and the
network's counters: broadcasts sent by i (tx_i), packets i received (rx_i)
and lost towards i (lost_i), and the age of i's oldest neighbour
information (age_i).

Parameters, all O(N) in number:

* per vehicle: normalisation length rho_i, normalised speed band
  [u_min_i, u_max_i] with a common midpoint (eq. (20)), broadcast phase phase_i;
* the graph as an edge list of capacity 4 N: link_k_i, link_k_j (1-based
  vehicle numbers, 0 = unused entry), weight link_k_w and the window
  [link_k_t_on, link_k_t_off) in which the link is usable, repeated every
  topology_period when that is > 0 (a switching topology or link outages);
  a ring by default;
* the network of :mod:`auvsync_core.network` (mac, packet, propagation,
  loss, estimator, event trigger); mac = 0 ("ideal") is the paper's exact,
  continuous exchange;
* event_log: a file to which every packet event is appended as CSV
  (empty: none).

With mac = 0 the outputs are a direct function of the inputs; otherwise
vehicle i's command is computed from its own inputs and the packets it has
received (the FMU's state: packets in flight, what each vehicle knows, the
random generators), which do_step advances.
"""

from __future__ import annotations

import math
from operator import attrgetter

from pythonfmu import Fmi2Slave

from auvsync_core import SEED_MAX
from auvsync_core.consensus import SpeedBand, check_bands, speed_from_coupling
from auvsync_core.network import (
    EPS,
    ESTIMATORS,
    EVENT_LOG_HEADER,
    LOSS_MODELS,
    MACS,
    NEVER,
    Link,
    Loss,
    Network,
    NetworkConfig,
    Trigger,
    event_log_lines,
)
from auvsync_fmu_support.declare import POSITIVE, Var, enumerated, register
from auvsync_fmu_support.diagnose import ModelError, explain
from auvsync_fmu_support.metadata import ZERO_ORDER_HOLD, AuvsyncMetadata, described

N_VEHICLES = 4  # replaced by the build for each fleet size

#: the bounds of a probability
_PROBABILITY = dict(quantity="Probability", min=0.0, max=1.0)

INPUT_KINDS = (
    ("xi", "m", "base-curve arc length of vehicle {i}'s virtual target"),
    ("xi_dot", "m/s", "rate of xi_{i}"),
    ("ratio", "1", "ds/dxi of vehicle {i}'s path at its virtual target", 1.0, "Ratio"),
    ("ratio_dot", "1/s", "rate of ratio_{i}"),
    ("offset", "1", "formation offset of vehicle {i} in normalised coordinate units (xi / rho)", 0.0, "NormalisedCoordinate"),
    ("offset_dot", "1/s", "rate of offset_{i}"),
    ("x", "m", "x position of vehicle {i} in the inertial frame (acoustic range)"),
    ("y", "m", "y position of vehicle {i} in the inertial frame (acoustic range)"),
)

#: the network's scalar parameters: (name, kind, unit, start, description, extra Var fields)
NETWORK_PARAMETERS = (
    ("mac", "Integer", "1", 0, "medium access: " + ", ".join(f"{k} = {m}" for k, m in enumerate(MACS)),
     dict(items=enumerated(*MACS), type_name="Mac")),
    ("period", "Real", "s", 5.0, "period of periodic broadcasts", dict(min=POSITIVE)),
    ("slot", "Real", "s", 5.0, "TDMA slot length (a cycle is N slots, in vehicle order)", dict(min=POSITIVE)),
    ("guard", "Real", "s", 1.0, "TDMA guard time left at the end of every slot", dict(min=0.0)),
    ("payload_bytes", "Integer", "byte", 32, "packet length", dict(min=1, max=SEED_MAX)),
    ("bit_rate", "Real", "bit/s", 80.0, "modem bit rate", dict(min=POSITIVE)),
    ("bits", "Integer", "bit", 0, "quantisation of xi and xi_dot in packets (0: none)", dict(min=0, max=52)),
    ("xi_range", "Real", "m", 65536.0, "quantisation range of xi: +-xi_range", dict(min=POSITIVE)),
    ("xi_dot_range", "Real", "m/s", 8.0, "quantisation range of xi_dot: +-xi_dot_range", dict(min=POSITIVE)),
    ("sound_speed", "Real", "m/s", 1500.0, "speed of sound", dict(min=POSITIVE)),
    ("extra_delay", "Real", "s", 0.0, "latency added to every packet (processing, relaying)", dict(min=0.0)),
    ("loss_model", "Integer", "1", 0, "packet loss: " + ", ".join(f"{k} = {m}" for k, m in enumerate(LOSS_MODELS)),
     dict(items=enumerated(*LOSS_MODELS), type_name="LossModel")),
    ("loss_p", "Real", "1", 0.0, "Bernoulli loss probability", _PROBABILITY),
    ("loss_p_gb", "Real", "1", 0.0, "Gilbert-Elliott: probability good -> bad per packet", _PROBABILITY),
    ("loss_p_bg", "Real", "1", 1.0, "Gilbert-Elliott: probability bad -> good per packet", _PROBABILITY),
    ("loss_good", "Real", "1", 0.0, "Gilbert-Elliott: loss probability in the good state", _PROBABILITY),
    ("loss_bad", "Real", "1", 1.0, "Gilbert-Elliott: loss probability in the bad state", _PROBABILITY),
    ("loss_range_max", "Real", "m", 2000.0, "range model: range beyond which every packet is lost", dict(min=POSITIVE)),
    ("loss_p_at_range_max", "Real", "1", 1.0, "range model: loss probability at loss_range_max", _PROBABILITY),
    ("seed", "Integer", "1", 0, "seed of the links' loss generators", dict(quantity="Seed", min=0, max=SEED_MAX)),
    ("estimator", "Integer", "1", 1, "neighbour estimate: " + ", ".join(f"{k} = {m}" for k, m in enumerate(ESTIMATORS)),
     dict(items=enumerated(*ESTIMATORS), type_name="Estimator")),
    ("trigger", "Integer", "1", 0, "0: periodic broadcasting; 1: event-triggered (send only when the neighbours' estimate is off)",
     dict(items=enumerated("periodic", "event_triggered"), type_name="Trigger")),
    ("trigger_c0", "Real", "1", 0.0, "trigger threshold c0 + c1 exp(-alpha t), in normalised units",
     dict(quantity="NormalisedCoordinate", min=0.0)),
    ("trigger_c1", "Real", "1", 0.0, "trigger threshold: c1", dict(quantity="NormalisedCoordinate", min=0.0)),
    ("trigger_alpha", "Real", "1/s", 0.0, "trigger threshold: alpha", dict(min=0.0)),
    ("topology_period", "Real", "s", 0.0, "the link windows repeat with this period (0: never)", dict(min=0.0)),
)

OUTPUT_COUNTERS = (
    ("tx", "broadcasts sent by vehicle {i}"),
    ("rx", "packets vehicle {i} received"),
    ("lost", "packets lost on their way to vehicle {i}"),
)


def link_capacity(n: int) -> int:
    """Entries of the edge list of the FMU for n vehicles (a complete graph up to n = 9)."""
    return 4 * n


def default_links(n: int) -> list:
    """The ring the FMU starts with: (i, j) pairs, 1-based."""
    return [(1, 2)] if n == 2 else [(i, i % n + 1) for i in range(1, n + 1)]


def variables(n: int):
    """The variable declarations of the FMU for a fleet of n vehicles.

    Every per-vehicle and per-link quantity is declared element by element
    (``rho_1`` ... ``rho_N``: the FMI 2 FMU's scalars) and names the FMI 3
    array it is an element of (``rho``, ``link_i``, ...), so that the FMI 3
    FMU declares O(1) variables whatever N.
    """
    out = []
    texts = {
        "rho": "normalisation length of vehicle {i}: s_hat_{i} = xi_{i} / rho_{i}",
        "u_min": "lower bound of vehicle {i}'s normalised speed (m/s when rho = 1 m)",
        "u_max": "upper bound of vehicle {i}'s normalised speed, > u_min_{i} (m/s when rho = 1 m)",
        "phase": "phase of vehicle {i}'s periodic broadcasts (< 0: staggered, (i - 1) period / N)",
        "link_i": "edge list entry {k}: first vehicle (1..N; 0: entry unused)",
        "link_j": "edge list entry {k}: second vehicle (1..N)",
        "link_w": "edge list entry {k}: weight a_ij > 0",
        "link_t_on": "edge list entry {k}: usable from this time on",
        "link_t_off": f"edge list entry {{k}}: usable until this time ({NEVER:g}: always)",
        "u_d": "desired speed of vehicle {i} along its own path, eq. (21)",
        "u_d_dot": "time derivative of u_d_{i}",
        "s_hat": "normalised coordinate xi_{i} / rho_{i}",
        "age": "age of vehicle {i}'s oldest neighbour information (0 on an ideal network)",
        **dict(OUTPUT_COUNTERS),
        **{kind[0]: kind[2] for kind in INPUT_KINDS},
    }

    def element(name, causality, unit, start=0.0, array=None, i=None, k=None, **extra):
        """Element i (or k) of the FMI 3 array ``array`` (its FMI 2 name ``name``), its description from ``texts``."""
        text = texts[array]
        return Var(name, causality, unit, text.format(i=i, k=k), start, array=(array, text.format(i="i", k="k")), **extra)

    for i in range(1, n + 1):
        out += [
            element(f"rho_{i}", "parameter", "m", 1.0, "rho", i, min=POSITIVE),
            element(f"u_min_{i}", "parameter", "1/s", 0.5, "u_min", i, min=POSITIVE),
            element(f"u_max_{i}", "parameter", "1/s", 1.5, "u_max", i),  # (its bound is u_min_i, a relation)
            element(f"phase_{i}", "parameter", "s", -1.0, "phase", i),
        ]
    ring = default_links(n)
    for k in range(1, link_capacity(n) + 1):
        i, j = ring[k - 1] if k <= len(ring) else (0, 0)
        out += [
            element(f"link_{k}_i", "parameter", "1", i, "link_i", k=k, kind="Integer", quantity="VehicleNumber", min=0, max=n),
            element(f"link_{k}_j", "parameter", "1", j, "link_j", k=k, kind="Integer", quantity="VehicleNumber", min=0, max=n),
            element(f"link_{k}_w", "parameter", "1", 1.0, "link_w", k=k, quantity="Weight", min=POSITIVE),
            element(f"link_{k}_t_on", "parameter", "s", 0.0, "link_t_on", k=k),
            element(f"link_{k}_t_off", "parameter", "s", NEVER, "link_t_off", k=k),
        ]
    for name, kind, unit, start, text, extra in NETWORK_PARAMETERS:
        out.append(Var(name, "parameter", unit, text, start, kind=kind, **extra))
    out.append(Var("event_log", "parameter", "1", "file to which packet events are appended as CSV (empty: none)", "", kind="String"))
    for kind in INPUT_KINDS:
        name, unit = kind[:2]
        start, quantity = kind[3:] if len(kind) > 3 else (0.0, "")
        for i in range(1, n + 1):
            out.append(element(f"{name}_{i}", "input", unit, start, name, i, quantity=quantity))
    for i in range(1, n + 1):
        out += [
            # depends_on=None: on an ideal network u_d_i depends on every neighbour's inputs, and the
            # graph is a parameter, so no narrower set can be declared (FMI 2: no attribute = all inputs)
            element(f"u_d_{i}", "output", "m/s", 0.0, "u_d", i, min=0.0, depends_on=None),
            element(f"u_d_dot_{i}", "output", "m/s2", 0.0, "u_d_dot", i, depends_on=None),
            element(f"s_hat_{i}", "output", "1", 0.0, "s_hat", i, quantity="NormalisedCoordinate", depends_on=(f"xi_{i}",)),
        ]
        # counters: Integer, discrete (FMI 3: Int64), from 0
        out += [element(f"{name}_{i}", "output", "1", 0, name, i, kind="Integer", quantity="Count", fmi3_type="Int64", min=0)
                for name, _ in OUTPUT_COUNTERS]
        out.append(element(f"age_{i}", "output", "s", 0.0, "age", i))
    return tuple(out)


VARIABLES = variables(N_VEHICLES)


class AuvsyncSync(AuvsyncMetadata, Fmi2Slave):
    """Decentralised speed adaptation on a communication graph (Xiang et al. 2012, Section 3)."""

    description = described("Laplacian consensus on normalised path coordinates for a fleet of AUVs, over an acoustic network",
                             ZERO_ORDER_HOLD)
    lazy_outputs = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._dirty = True
        self._stale = True
        self._network = None
        self._bands = None
        self._t = 0.0
        self._t0 = 0.0
        self._delivered_at = None
        self._log_path = ""
        register(self, VARIABLES)
        n = N_VEHICLES
        # one getter per input kind and the output names per kind, built once (no name formatted per step)
        self._input_of = {kind[0]: attrgetter(*[f"{kind[0]}_{i}" for i in range(1, n + 1)]) for kind in INPUT_KINDS}
        self._output_names = {name: [f"{name}_{i}" for i in range(1, n + 1)]
                              for name in ("u_d", "u_d_dot", "s_hat", "age") + tuple(c[0] for c in OUTPUT_COUNTERS)}

    # --- parameters -> network -------------------------------------------------
    def _config(self) -> NetworkConfig:
        n = N_VEHICLES
        g = self.__getattribute__
        links = []
        for k in range(1, link_capacity(n) + 1):
            i, j = int(g(f"link_{k}_i")), int(g(f"link_{k}_j"))
            if i == 0 and j == 0:
                continue
            if not (1 <= i <= n and 1 <= j <= n) or i == j:
                raise ValueError(f"link_{k}_i, link_{k}_j = {i}, {j}: an edge joins two different vehicles of 1..{n}")
            links.append(Link(min(i, j) - 1, max(i, j) - 1, float(g(f"link_{k}_w")), float(g(f"link_{k}_t_on")), float(g(f"link_{k}_t_off"))))
        links.sort(key=lambda lk: (lk.i, lk.j, lk.t_on))
        phases = [float(g(f"phase_{i}")) for i in range(1, n + 1)]

        def choice(name, options):
            k = int(g(name))
            if not 0 <= k < len(options):
                raise ValueError(f"{name} = {k}: must be one of " + ", ".join(f"{v} ({o})" for v, o in enumerate(options)))
            return options[k]

        trigger = None
        if int(g("trigger")):
            trigger = Trigger(float(g("trigger_c0")), float(g("trigger_c1")), float(g("trigger_alpha")))
        return NetworkConfig(
            mac=choice("mac", MACS),
            period=float(g("period")),
            phases=None if all(p < 0.0 for p in phases) else tuple(phases),
            slot=float(g("slot")),
            guard=float(g("guard")),
            payload_bytes=int(g("payload_bytes")),
            bit_rate=float(g("bit_rate")),
            bits=int(g("bits")),
            xi_range=float(g("xi_range")),
            xi_dot_range=float(g("xi_dot_range")),
            sound_speed=float(g("sound_speed")),
            extra_delay=float(g("extra_delay")),
            loss=Loss(choice("loss_model", LOSS_MODELS), float(g("loss_p")), float(g("loss_p_gb")), float(g("loss_p_bg")),
                      float(g("loss_good")), float(g("loss_bad")), float(g("loss_range_max")), float(g("loss_p_at_range_max"))),
            seed=int(g("seed")),
            estimator=choice("estimator", ESTIMATORS),
            trigger=trigger,
            links=tuple(links),
            topology_period=float(g("topology_period")),
        )

    def _configure(self):
        self._stale = False
        n = N_VEHICLES
        self._bands = [SpeedBand(float(getattr(self, f"u_min_{i}")), float(getattr(self, f"u_max_{i}"))) for i in range(1, n + 1)]
        check_bands(self._bands)
        self._rho = [float(getattr(self, f"rho_{i}")) for i in range(1, n + 1)]
        for i, rho in enumerate(self._rho):
            if not rho > 0.0:
                raise ValueError(f"rho_{i + 1} = {rho!r}: normalisation lengths must be > 0")
        state = None if self._network is None else self._network.get_state()
        self._network = Network(self._config(), n, self._rho, self._t0)
        if state is not None and self._delivered_at is not None:  # parameters reset mid-run (state restore): keep what evolved
            self._network.set_state(state)
        self._log_path = str(self.event_log)

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):  # (FMI 3: the start time only)
        self._t0 = self._t = float(start_time)

    def enter_initialization_mode(self):
        self._configure()
        self._dirty = True

    def exit_initialization_mode(self):
        self._network = None
        self._configure()
        if self._log_path:
            with open(self._log_path, "w") as f:
                f.write(EVENT_LOG_HEADER)
        self._dirty = True

    # --- stepping ------------------------------------------------------------------
    def _inputs(self, name):
        """The input ``name`` of every vehicle, as a tuple."""
        return self._input_of[name](self)

    def _refresh(self):
        if self._stale and self._network is not None:  # parameters set during initialisation mode
            self._configure()
        if self._network is None:  # not initialised yet
            return
        net = self._network
        t = self._t
        if self._delivered_at != t:
            net.deliver(t)
            self._delivered_at = t
        xi, xi_dot = self._inputs("xi"), self._inputs("xi_dot")
        try:
            Le, Le_dot = net.coupling(t, xi, xi_dot, self._inputs("offset"), self._inputs("offset_dot"))
            u_d, u_d_dot = speed_from_coupling(Le, Le_dot, self._inputs("ratio"), self._inputs("ratio_dot"), self._rho, self._bands)
            finite = math.isfinite(sum(u_d) + sum(u_d_dot))
        except (ArithmeticError, ValueError) as err:
            raise ModelError(self._explain("the consensus speed command", err)) from None
        if not finite:
            raise ModelError(self._explain(f"the consensus speed command (non-finite result: u_d = {u_d}, u_d_dot = {u_d_dot})"))
        names, d = self._output_names, self.__dict__
        d.update(zip(names["u_d"], u_d))
        d.update(zip(names["u_d_dot"], u_d_dot))
        d.update(zip(names["s_hat"], [a / b for a, b in zip(xi, self._rho)]))
        if not net.ideal:  # (on an ideal network they keep their start values: no packet, age 0)
            d.update(zip(names["tx"], map(int, net.tx)))
            d.update(zip(names["rx"], map(int, net.rx)))
            d.update(zip(names["lost"], map(int, net.lost)))
            d.update(zip(names["age"], net.age(t)))
        self._dirty = False

    def do_step(self, current_time, step_size):
        self._t = float(current_time)
        # delivered at this point already (the master's times and ours may differ in the last bit: the
        # network's event times carry a tolerance EPS far above that), and no input set since: no refresh
        if self._dirty or self._delivered_at is None or abs(self._delivered_at - self._t) > 0.01 * EPS:
            self._refresh()
        net = self._network
        if not net.ideal:  # (an ideal network sends nothing and logs no event)
            net.transmit(self._t, self._inputs("xi"), self._inputs("xi_dot"), self._inputs("x"), self._inputs("y"))
            self._write_events()
        self._t = float(current_time) + float(step_size)
        self._dirty = True
        return True

    def _write_events(self):
        events = self._network.drain()
        if events and self._log_path:
            with open(self._log_path, "a") as f:
                f.writelines(event_log_lines(events))

    def _explain(self, what, cause=None):
        """Which input made the speed command fail (every input of every vehicle)."""
        quantities = [(f"{kind[0]}_{i}", getattr(self, f"{kind[0]}_{i}")) for kind in INPUT_KINDS for i in range(1, N_VEHICLES + 1)]
        return explain(self.instance_name, what, self._t, quantities, cause)

    def terminate(self):
        if self._network is not None:
            self._write_events()

    # --- FMU state -----------------------------------------------------------------
    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        state["_dirty"] = self._dirty
        state["_t"] = self._t
        state["_t0"] = self._t0
        state["_delivered_at"] = self._delivered_at
        state["_network"] = None if self._network is None else self._network.get_state()
        return state

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state)
        self._t = float(state["_t"])
        self._t0 = float(state["_t0"])
        self._network = None
        self._configure()
        if state["_network"] is not None:
            self._network.set_state(state["_network"])
        self._delivered_at = state["_delivered_at"]
        self._dirty = True
