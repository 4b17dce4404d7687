"""The acoustic network of a fleet: who knows which coordinate, and since when.

The paper (Xiang et al. 2012, eq. (21)) lets every vehicle use every
neighbour's path coordinate exactly and continuously.  Real fleets talk
through acoustic modems, one vehicle at a time, with packets that take
seconds and get lost.  This module models that exchange so the consensus law
can run on what each vehicle *knows*: its own coordinate exactly, each
neighbour's from the last packet received from that neighbour.

Medium access (``mac``)
    ``ideal``: no packets; every vehicle uses its neighbours' current values
    (the paper's assumption, and exactly the law without this module).
    ``periodic``: vehicle i starts a broadcast at ``phase_i + m period``
    (default phases staggered, ``(i - 1) period / N``).
    ``tdma``: a cycle of N slots of ``slot`` seconds in vehicle order;
    vehicle i starts its broadcast at the start of its slot, ``guard`` seconds
    of every slot are left for propagation (Goby3's default slot is 10 s; a
    field setup of IST's DSOR lab uses 5 s with 1 s of slack).

Packet
    ``payload_bytes`` at ``bit_rate`` bit/s take ``T_tx = 8 payload / rate``
    to send (WHOI Micro-Modem rate 0: 32 B at 80 bit/s, about 3.2 s).  A packet
    carries the sender, its time stamp, xi and xi_dot, optionally quantised
    to ``bits`` bits over symmetric ranges ``+-xi_range`` [m] and
    ``+-xi_dot_range`` [m/s].  Formation offsets are not sent: the formation
    schedule is part of the mission plan every vehicle holds.

Propagation
    A packet sent at t from vehicle j arrives at vehicle i at
    ``t + T_tx + d_ij / sound_speed + extra_delay``, with d_ij the distance
    between the two at t (``extra_delay``: modem processing or relaying,
    0 by default).  Half-duplex: a vehicle cannot receive while it sends,
    and two receptions that overlap at one receiver collide; both are lost.

Loss (per directed link, from a seeded generator of its own)
    ``none``; ``bernoulli`` (probability ``p``); ``gilbert_elliott`` (a
    two-state chain stepped once per packet: good -> bad with ``p_gb``,
    bad -> good with ``p_bg``, loss ``loss_good`` / ``loss_bad`` in each
    state, as in DESERT's ``mclink``); ``range`` (loss rising steeply with
    distance, ``p_at_range_max (d / range_max)^4`` up to ``range_max`` and 1
    beyond: a smooth stand-in for the SNR-threshold cliff of ns-3 UAN).

Estimator
    ``hold``: the neighbour's last received xi; ``predict``:
    ``xi + xi_dot (t - stamp)``, the standard compensation of the age.

Event trigger (optional ``c0``, ``c1``, ``alpha``)
    At each of its broadcast opportunities a vehicle sends only when its
    neighbours' estimate of it (from its last sent packet, by the same
    estimator) is off by more than ``c0 + c1 exp(-alpha t)`` in normalised
    units (xi / rho); after the IST/DSOR event-triggered cooperative path
    following (e.g. Jain, Aguiar, de Sousa).

Topology
    Links ``(i, j, weight, t_on, t_off)``: a link is usable during
    ``[t_on, t_off)``, repeated with ``topology_period`` when that is > 0.
    A schedule of graphs (switching topology) and link outages are both
    written this way.

Time
    The owner (the sync FMU, or the reference simulator) calls
    :meth:`Network.deliver` and then :meth:`Network.transmit` at its
    communication points: a broadcast due between two points starts at the
    next one, and a packet arriving between two points takes effect at the
    next one.  Keep the communication step well below the slot.

Standard library only: it runs inside the sync FMU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from . import SEED_MAX
from .consensus import Graph
from .splitmix import splitmix as _splitmix
from .splitmix import splitmix64 as _splitmix64

MACS = ("ideal", "periodic", "tdma")
LOSS_MODELS = ("none", "bernoulli", "gilbert_elliott", "range")
ESTIMATORS = ("hold", "predict")
#: a time that never comes [s] (FMI start values must be finite)
NEVER = 1e30
#: communication points closer than this to an event time count as at it [s]
EPS = 1e-9
_MASK = (1 << 64) - 1


class NetworkError(ValueError):
    """A network setting is unusable; the message starts with the setting's name."""


@dataclass(frozen=True)
class Loss:
    model: str = "none"
    p: float = 0.0
    p_gb: float = 0.0
    p_bg: float = 1.0
    loss_good: float = 0.0
    loss_bad: float = 1.0
    range_max: float = 2000.0
    p_at_range_max: float = 1.0

    def check(self) -> None:
        if self.model not in LOSS_MODELS:
            raise NetworkError(f"loss.model: must be one of {list(LOSS_MODELS)}, got {self.model!r}")
        for name in ("p", "p_gb", "p_bg", "loss_good", "loss_bad", "p_at_range_max"):
            v = getattr(self, name)
            if not (0.0 <= v <= 1.0):
                raise NetworkError(f"loss.{name}: a probability must lie in [0, 1], got {v!r}")
        if not (self.range_max > 0.0 and math.isfinite(self.range_max)):
            raise NetworkError(f"loss.range_max: must be a finite distance > 0 m, got {self.range_max!r}")


@dataclass(frozen=True)
class Trigger:
    c0: float = 0.0
    c1: float = 0.0
    alpha: float = 0.0

    def threshold(self, t: float) -> float:
        return self.c0 + self.c1 * math.exp(-self.alpha * t)

    def check(self) -> None:
        for name in ("c0", "c1", "alpha"):
            v = getattr(self, name)
            if not (v >= 0.0 and math.isfinite(v)):
                raise NetworkError(f"trigger.{name}: must be finite and >= 0, got {v!r}")
        if self.c0 + self.c1 <= 0.0:
            raise NetworkError("trigger: c0 + c1 must be > 0 (a zero threshold sends at every opportunity; leave the trigger out instead)")


@dataclass(frozen=True)
class Link:
    """Undirected link between vehicles i and j (0-based), usable during [t_on, t_off)."""

    i: int
    j: int
    w: float = 1.0
    t_on: float = 0.0
    t_off: float = NEVER


@dataclass(frozen=True)
class NetworkConfig:
    mac: str = "ideal"
    period: float = 5.0
    #: per-vehicle phases of periodic broadcasts [s]; None: staggered (i - 1) period / N
    phases: tuple | None = None
    slot: float = 5.0
    guard: float = 1.0
    payload_bytes: int = 32
    bit_rate: float = 80.0
    #: 0: no quantisation
    bits: int = 0
    xi_range: float = 65536.0
    xi_dot_range: float = 8.0
    sound_speed: float = 1500.0
    extra_delay: float = 0.0
    loss: Loss = field(default_factory=Loss)
    seed: int = 0
    estimator: str = "predict"
    trigger: Trigger | None = None
    #: the links with their windows; the topology repeats every topology_period (0: never)
    links: tuple = ()
    topology_period: float = 0.0

    @property
    def tx_duration(self) -> float:
        """Time to send one packet [s]."""
        return 8.0 * self.payload_bytes / self.bit_rate

    def check(self, n: int) -> None:
        """Raise :class:`NetworkError` naming the first unusable setting."""
        if self.mac not in MACS:
            raise NetworkError(f"mac: must be one of {list(MACS)}, got {self.mac!r}")
        if self.estimator not in ESTIMATORS:
            raise NetworkError(f"estimator: must be one of {list(ESTIMATORS)}, got {self.estimator!r}")
        positive = ("period", "slot", "bit_rate", "sound_speed", "xi_range", "xi_dot_range")
        for name in positive:
            v = getattr(self, name)
            if not (v > 0.0 and math.isfinite(v)):
                raise NetworkError(f"{name}: must be finite and > 0, got {v!r}")
        for name in ("guard", "extra_delay", "topology_period"):
            v = getattr(self, name)
            if not (v >= 0.0 and math.isfinite(v)):
                raise NetworkError(f"{name}: must be finite and >= 0, got {v!r}")
        if not (isinstance(self.payload_bytes, int) and 1 <= self.payload_bytes <= SEED_MAX):
            raise NetworkError(f"payload_bytes: must be an integer in 1..{SEED_MAX} (a 32-bit FMI Integer), got {self.payload_bytes!r}")
        if not (isinstance(self.bits, int) and 0 <= self.bits <= 52):
            raise NetworkError(f"bits: must be an integer in 0..52 (0: no quantisation), got {self.bits!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed <= SEED_MAX:
            raise NetworkError(f"seed: must be an integer in 0..{SEED_MAX} (the sync FMU holds it in a 32-bit FMI Integer), got {self.seed!r}")
        self.loss.check()
        if self.trigger is not None:
            self.trigger.check()
            if self.mac == "ideal":
                raise NetworkError("trigger: event-triggered broadcasting needs mac = \"periodic\" or \"tdma\" (the opportunities to send)")
        T = self.tx_duration
        if self.mac == "periodic" and T > self.period:
            raise NetworkError(f"period: {self.period:g} s is shorter than one packet ({self.payload_bytes} B at {self.bit_rate:g} bit/s take {T:g} s)")
        if self.mac == "tdma" and T + self.guard > self.slot:
            raise NetworkError(
                f"slot: {self.slot:g} s cannot hold one packet ({self.payload_bytes} B at {self.bit_rate:g} bit/s take {T:g} s) plus the guard of {self.guard:g} s"
            )
        if self.phases is not None:
            if len(self.phases) != n:
                raise NetworkError(f"phases: one phase per vehicle, got {len(self.phases)} for {n} vehicles")
            for k, ph in enumerate(self.phases):
                if not (0.0 <= ph < self.period):
                    raise NetworkError(f"phases[{k}]: must lie in [0, period = {self.period:g}) s, got {ph!r}")
        for k, link in enumerate(self.links):
            if not (0 <= link.i < n and 0 <= link.j < n) or link.i == link.j:
                raise NetworkError(f"links[{k}]: vehicles {link.i + 1} and {link.j + 1} must be two different vehicles of 1..{n}")
            if not (link.w > 0.0 and math.isfinite(link.w)):
                raise NetworkError(f"links[{k}]: weight must be finite and > 0, got {link.w!r}")
            if not (link.t_off > link.t_on):
                raise NetworkError(f"links[{k}]: t_off ({link.t_off!r}) must be after t_on ({link.t_on!r})")
        check_connectivity(n, self.links, self.topology_period)


def check_connectivity(n: int, links, topology_period: float) -> None:
    """What the consensus needs of a time-varying graph (Ghabcheloo et al., SIAM J. Control Optim. 2009).

    With a repeating topology (``topology_period`` > 0): the union of the
    graphs over one period must be connected (so the union over every
    window of that length is).  Without: the graph that holds from the last
    switch on, forever, must be connected.
    """
    if topology_period > 0.0:
        usable = [lk for lk in links if lk.t_on < topology_period]
        what = f"the union of the graphs over one topology period ({topology_period:g} s)"
    else:
        last = max([lk.t_on for lk in links] + [lk.t_off for lk in links if lk.t_off < NEVER] + [0.0])
        usable = [lk for lk in links if lk.t_on <= last < lk.t_off]
        what = f"the graph from the last switch (t = {last:g} s) on"
    parts = Graph(n, tuple((lk.i, lk.j, lk.w) for lk in usable)).components()
    if len(parts) > 1:
        raise NetworkError(f"topology: {what} is not connected; its components are {parts}")


def _link_seed(seed: int, sender: int, receiver: int) -> int:
    """The start state of a directed link's generator: the seed and both vehicles through SplitMix64's mixing."""
    z = (seed * 0x100000001B3 + 1) & _MASK
    for k in (sender, receiver):
        _, z = _splitmix64((z ^ (k * 0x9E3779B1)) & _MASK)
    return z


def _quantise(v: float, span: float, bits: int) -> float:
    if bits == 0:
        return v
    step = 2.0 * span / (1 << bits)
    return max(-span, min(span, round(v / step) * step))


class Network:
    """The state of the exchange between N vehicles; see the module docstring.

    ``rho``: normalisation lengths of the vehicles [m] (the trigger compares
    coordinates in normalised units).  ``t0``: start time [s].
    """

    def __init__(self, config: NetworkConfig, n: int, rho, t0: float = 0.0):
        config.check(n)
        self.config = config
        self.n = n
        self.rho = [float(r) for r in rho]
        self.t0 = float(t0)
        self.ideal = config.mac == "ideal"
        self._T = config.tx_duration
        self._switches = sorted({lk.t_on for lk in config.links} | {lk.t_off for lk in config.links if lk.t_off < NEVER})
        self._cache_key = None
        self._cache = None
        self.reset()

    # --- state ---------------------------------------------------------------
    def reset(self) -> None:
        n = self.n
        self.next_tx = [0] * n  # index m of each vehicle's next broadcast opportunity
        # each vehicle's latest transmission [start, end]; none yet: an interval before any time (finite: FMI state)
        self.busy = [[-NEVER, -NEVER] for _ in range(n)]
        self.sent = [None] * n  # [stamp, xi, xi_dot] of each vehicle's last packet
        self.known = [{} for _ in range(n)]  # receiver -> {sender: [stamp, xi, xi_dot]}
        self.flight = []  # [t_arrive, t_rx_start, sender, receiver, stamp, xi, xi_dot, status]
        self.tx = [0] * n
        self.rx = [0] * n
        self.lost = [0] * n
        self.rng = {}  # "sender>receiver" -> SplitMix64 state
        self.bad = {}  # "sender>receiver" -> 1 while the Gilbert-Elliott chain is in its bad state
        self.events = []  # (t, kind, sender, receiver, stamp) for the owner to drain

    def get_state(self) -> dict:
        """A JSON-safe deep copy of everything that evolves."""
        return {
            "next_tx": list(self.next_tx),
            "busy": [list(b) for b in self.busy],
            "sent": [None if s is None else list(s) for s in self.sent],
            "known": [[[j] + list(v) for j, v in sorted(k.items())] for k in self.known],
            "flight": [list(p) for p in self.flight],
            "tx": list(self.tx),
            "rx": list(self.rx),
            "lost": list(self.lost),
            "rng": dict(self.rng),
            "bad": dict(self.bad),
        }

    def set_state(self, state: dict) -> None:
        self.next_tx = [int(m) for m in state["next_tx"]]
        self.busy = [[float(a), float(b)] for a, b in state["busy"]]
        self.sent = [None if s is None else [float(x) for x in s] for s in state["sent"]]
        self.known = [{int(row[0]): [float(x) for x in row[1:]] for row in k} for k in state["known"]]
        self.flight = [[float(p[0]), float(p[1]), int(p[2]), int(p[3]), float(p[4]), float(p[5]), float(p[6]), str(p[7])] for p in state["flight"]]
        self.tx = [int(x) for x in state["tx"]]
        self.rx = [int(x) for x in state["rx"]]
        self.lost = [int(x) for x in state["lost"]]
        self.rng = {str(k): int(v) for k, v in state["rng"].items()}
        self.bad = {str(k): int(v) for k, v in state["bad"].items()}
        self.events = []

    # --- topology ------------------------------------------------------------
    def neighbours(self, t: float) -> list:
        """For each vehicle, the (neighbour, weight) pairs usable at t."""
        P = self.config.topology_period
        tau = math.fmod(t, P) if P > 0.0 else t
        if P > 0.0 and tau < 0.0:
            tau += P
        # the graph only changes at the switching times: cache by the interval
        key = sum(1 for s in self._switches if s <= tau + EPS)
        if key != self._cache_key:
            out = [[] for _ in range(self.n)]
            for lk in self.config.links:
                if lk.t_on <= tau + EPS < lk.t_off:
                    out[lk.i].append((lk.j, lk.w))
                    out[lk.j].append((lk.i, lk.w))
            self._cache_key, self._cache = key, out
        return self._cache

    # --- schedule ------------------------------------------------------------
    def opportunity(self, i: int, m: int) -> float:
        """Start time of vehicle i's m-th broadcast opportunity [s]."""
        c = self.config
        if c.mac == "periodic":
            phase = c.phases[i] if c.phases is not None else i * c.period / self.n
            return self.t0 + phase + m * c.period
        return self.t0 + (m * self.n + i) * c.slot

    def next_event(self, t: float) -> float:
        """The first time after t at which something happens (a broadcast, an arrival, a switch)."""
        if self.ideal:
            times = []
        else:
            times = [self.opportunity(i, self.next_tx[i]) for i in range(self.n)]
            times += [p[0] for p in self.flight]
        P = self.config.topology_period
        if self._switches:
            if P > 0.0:
                # the windows repeat on absolute time, as in neighbours(): cycles start at multiples of P
                tau = math.fmod(t, P)
                if tau < 0.0:
                    tau += P
                base = t - tau
                for cycle in (0.0, P):
                    times += [base + cycle + s for s in self._switches if base + cycle + s > t + EPS]
            else:
                times += [s for s in self._switches if s > t + EPS]
        later = [x for x in times if x > t + EPS]
        return min(later) if later else NEVER

    # --- the exchange ----------------------------------------------------------
    def deliver(self, t: float) -> None:
        """Packets that arrive by t take effect (or are counted lost)."""
        if not self.flight:
            return
        due = [p for p in self.flight if p[0] <= t + EPS]
        if not due:
            return
        self.flight = [p for p in self.flight if p[0] > t + EPS]
        due.sort(key=lambda p: (p[0], p[2], p[3]))
        for t_arr, _, sender, receiver, stamp, xi, xi_dot, status in due:
            if status == "ok":
                have = self.known[receiver].get(sender)
                if have is None or stamp > have[0]:
                    self.known[receiver][sender] = [stamp, xi, xi_dot]
                self.rx[receiver] += 1
                self.events.append((t_arr, "delivered", sender, receiver, stamp))
            else:
                self.lost[receiver] += 1
                self.events.append((t_arr, status, sender, receiver, stamp))

    def estimate(self, packet, t: float):
        """(xi, xi_dot) estimated from a packet [stamp, xi, xi_dot] at time t."""
        stamp, xi, xi_dot = packet
        if self.config.estimator == "predict":
            return xi + xi_dot * (t - stamp), xi_dot
        return xi, 0.0

    def transmit(self, t: float, xi, xi_dot, x, y) -> None:
        """Start the broadcasts due by t, carrying each sender's xi and xi_dot at t."""
        if self.ideal:
            return
        c = self.config
        nbrs = self.neighbours(t)
        for i in range(self.n):
            if self.opportunity(i, self.next_tx[i]) > t + EPS:
                continue
            while self.opportunity(i, self.next_tx[i]) <= t + EPS:  # a step longer than the period skips opportunities
                self.next_tx[i] += 1
            if c.trigger is not None and self.sent[i] is not None:
                predicted, _ = self.estimate(self.sent[i], t)
                if abs(predicted - xi[i]) / self.rho[i] <= c.trigger.threshold(t - self.t0):
                    continue
            self._send(i, t, xi[i], xi_dot[i], x, y, nbrs[i])

    def _send(self, i, t, xi_i, xi_dot_i, x, y, nbrs) -> None:
        c = self.config
        T = self._T
        packet = [t, _quantise(xi_i, c.xi_range, c.bits), _quantise(xi_dot_i, c.xi_dot_range, c.bits)]
        self.sent[i] = packet
        self.tx[i] += 1
        self.busy[i] = [t, t + T]
        self.events.append((t, "sent", i, -1, t))
        # half-duplex: what i was receiving meanwhile is lost
        for p in self.flight:
            if p[3] == i and p[7] == "ok" and p[1] < t + T and p[0] > t:
                p[7] = "lost_half_duplex"
        for j, _w in nbrs:
            d = math.hypot(x[i] - x[j], y[i] - y[j])
            t_arr = t + T + d / c.sound_speed + c.extra_delay
            t_start = t_arr - T
            status = "ok" if self._channel(i, j, d) else "lost_channel"
            b = self.busy[j]
            if status == "ok" and b[0] < t_arr and b[1] > t_start:
                status = "lost_half_duplex"
            for p in self.flight:
                if p[3] == j and p[1] < t_arr and p[0] > t_start:
                    if p[7] == "ok":
                        p[7] = "lost_collision"
                    if status == "ok":
                        status = "lost_collision"
            self.flight.append([t_arr, t_start, i, j] + packet + [status])

    def _channel(self, sender: int, receiver: int, d: float) -> bool:
        """True when the channel delivers this packet (one draw per packet and link)."""
        loss = self.config.loss
        if loss.model == "none":
            return True
        key = f"{sender}>{receiver}"
        state = self.rng.get(key)
        if state is None:
            state = _link_seed(self.config.seed, sender, receiver)
        if loss.model == "gilbert_elliott":
            state, u = _splitmix(state)
            bad = self.bad.get(key, 0)
            bad = (0 if u < loss.p_bg else 1) if bad else (1 if u < loss.p_gb else 0)
            self.bad[key] = bad
            p = loss.loss_bad if bad else loss.loss_good
        elif loss.model == "bernoulli":
            p = loss.p
        else:
            p = 1.0 if d > loss.range_max else loss.p_at_range_max * (d / loss.range_max) ** 4
        state, u = _splitmix(state)
        self.rng[key] = state
        return u >= p

    # --- what each vehicle knows ----------------------------------------------
    def coupling(self, t, xi, xi_dot, offsets, offsets_dot, t_graph=None):
        """(L e)_i and its rate as vehicle i computes them from what it knows, e = xi / rho - o.

        Ideal network: the exact values of every usable neighbour.  Otherwise
        neighbour j enters vehicle i's sum only once i has a packet from j.
        The values may be numpy arrays over times ``t`` (the reference
        simulator); the graph is then the one at the scalar ``t_graph``.
        """
        rho = self.rho
        nbrs = self.neighbours(t if t_graph is None else t_graph)
        e = [xi[k] / rho[k] - offsets[k] for k in range(self.n)]
        e_dot = [xi_dot[k] / rho[k] - offsets_dot[k] for k in range(self.n)]
        Le, Le_dot = [], []
        for i in range(self.n):
            s = s_dot = 0.0
            if self.ideal:
                for j, w in nbrs[i]:
                    s += w * (e[i] - e[j])
                    s_dot += w * (e_dot[i] - e_dot[j])
            else:
                known = self.known[i]
                for j, w in nbrs[i]:
                    packet = known.get(j)
                    if packet is None:
                        continue
                    xj, xj_dot = self.estimate(packet, t)
                    s += w * (e[i] - (xj / rho[j] - offsets[j]))
                    s_dot += w * (e_dot[i] - (xj_dot / rho[j] - offsets_dot[j]))
            Le.append(s)
            Le_dot.append(s_dot)
        return Le, Le_dot

    def age(self, t: float) -> list:
        """For each vehicle, the age of its oldest neighbour information at t [s] (0 on an ideal network)."""
        if self.ideal:
            return [0.0] * self.n
        nbrs = self.neighbours(t)
        out = []
        for i in range(self.n):
            ages = [t - self.known[i][j][0] if j in self.known[i] else t - self.t0 for j, _ in nbrs[i]]
            out.append(max(ages) if ages else 0.0)
        return out

    def drain(self) -> list:
        events, self.events = self.events, []
        return events


#: the packet event log (the sync FMU's ``event_log``, the reference's ``network_events.csv``)
EVENT_LOG_HEADER = "time,event,sender,receiver,stamp\n"


def event_log_lines(events):
    """CSV lines of events (t, kind, sender, receiver, stamp), vehicles 1-based (no receiver for a broadcast)."""
    return (f"{t!r},{kind},{s + 1},{r + 1 if r >= 0 else ''},{stamp!r}\n" for t, kind, s, r, stamp in events)


def links_from_edges(edges) -> tuple:
    """Always-usable links from (i, j) or (i, j, w) with 1-based vertex numbers."""
    out = []
    for e in edges:
        w = float(e[2]) if len(e) > 2 else 1.0
        out.append(Link(int(e[0]) - 1, int(e[1]) - 1, w))
    return tuple(out)
