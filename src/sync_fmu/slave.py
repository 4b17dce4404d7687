"""Synchronisation FMU: decentralised speed adaptation, eqs. (19)-(21) of Xiang et al. (2012).

One instance serves a fleet of N vehicles; N is fixed in the model
description, so each N is its own FMU (``auvsync build --vehicles N`` builds
``AuvsyncSync<N>.fmu``).  Inputs per vehicle i: the base-curve arc length
xi_i of its virtual target and its rate, the path ratio ds_i/dxi_i and its
rate (all four from the vehicle's controller) and the formation offset o_i
with its rate (inputs, so that any tool can drive formation changes).
Outputs: the desired speed u_d_i along vehicle i's own path and its
derivative, and the normalised coordinate s_hat_i = xi_i / rho_i.

Parameters: the graph as symmetric adjacency weights a_i_j (i < j, 0 for no
link), per-vehicle normalisation lengths rho_i and normalised speed bands
[u_min_i, u_max_i] with a common midpoint (eq. (20)).  The graph must be
connected.  Outputs are a direct function of the inputs (no state), computed
on demand when read after new inputs.  The law is in
:mod:`auvsync_core.consensus`.
"""

from __future__ import annotations

import math

from pythonfmu import Fmi2Slave

from auvsync_core.consensus import Graph, SpeedBand, check_bands, laplacian_apply, speed_command
from fmu_support.declare import Var, register
from fmu_support.diagnose import ModelError, explain
from fmu_support.metadata import AuvsyncMetadata

N_VEHICLES = 4  # replaced by the build for each fleet size

INPUT_KINDS = (
    ("xi", "m", "base-curve arc length of vehicle {i}'s virtual target"),
    ("xi_dot", "m/s", "rate of xi_{i}"),
    ("ratio", "1", "ds/dxi of vehicle {i}'s path at its virtual target", 1.0),
    ("ratio_dot", "1/s", "rate of ratio_{i}"),
    ("offset", "1", "formation offset of vehicle {i} in normalised coordinate units (xi / rho)"),
    ("offset_dot", "1/s", "rate of offset_{i}"),
)


def variables(n: int):
    """The variable declarations of the FMU for a fleet of n vehicles."""
    out = []
    for i in range(1, n + 1):
        out += [
            Var(f"rho_{i}", "parameter", "m", f"normalisation length of vehicle {i}: s_hat_{i} = xi_{i} / rho_{i}", 1.0, min=0.0),
            Var(f"u_min_{i}", "parameter", "1/s", f"lower bound of vehicle {i}'s normalised speed (m/s when rho = 1 m)", 0.5, min=0.0),
            Var(f"u_max_{i}", "parameter", "1/s", f"upper bound of vehicle {i}'s normalised speed (m/s when rho = 1 m)", 1.5, min=0.0),
        ]
    for i in range(1, n + 1):
        for j in range(i + 1, n + 1):
            ring = j == i + 1 or (i == 1 and j == n and n > 2)
            out.append(Var(f"a_{i}_{j}", "parameter", "1", f"adjacency weight of the link between vehicles {i} and {j} (0: none)", 1.0 if ring else 0.0, min=0.0))
    inputs = []
    for kind in INPUT_KINDS:
        name, unit, text = kind[:3]
        start = kind[3] if len(kind) > 3 else 0.0
        for i in range(1, n + 1):
            inputs.append(f"{name}_{i}")
            out.append(Var(f"{name}_{i}", "input", unit, text.format(i=i), start))
    every = tuple(inputs)
    for i in range(1, n + 1):
        u_d_deps = tuple(f"xi_{j}" for j in range(1, n + 1)) + tuple(f"offset_{j}" for j in range(1, n + 1)) + (f"ratio_{i}",)
        out += [
            Var(f"u_d_{i}", "output", "m/s", f"desired speed of vehicle {i} along its own path, eq. (21)", min=0.0, depends_on=u_d_deps),
            Var(f"u_d_dot_{i}", "output", "m/s2", f"time derivative of u_d_{i}", depends_on=every),
            Var(f"s_hat_{i}", "output", "1", f"normalised coordinate xi_{i} / rho_{i}", depends_on=(f"xi_{i}",)),
        ]
    return tuple(out)


VARIABLES = variables(N_VEHICLES)


class AuvsyncSync(AuvsyncMetadata, Fmi2Slave):
    """Decentralised speed adaptation on a communication graph (Xiang et al. 2012, Section 3)."""

    description = "Laplacian consensus on normalised path coordinates for a fleet of AUVs"
    lazy_outputs = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._dirty = True
        self._stale = True
        self._neighbours = None
        self._bands = None
        self._t = 0.0  # time of the current inputs [s] (for messages)
        register(self, VARIABLES)

    def _configure(self):
        self._stale = False
        n = N_VEHICLES
        weights = []
        for i in range(1, n + 1):
            for j in range(i + 1, n + 1):
                w = float(getattr(self, f"a_{i}_{j}"))
                if w < 0.0 or not math.isfinite(w):
                    raise ValueError(f"a_{i}_{j} = {w!r}: adjacency weights must be finite and >= 0")
                if w > 0.0:
                    weights.append((i, j, w))
        graph = Graph.from_edges(n, weights)
        graph.check_connected()
        self._neighbours = graph.neighbours()
        self._bands = [SpeedBand(float(getattr(self, f"u_min_{i}")), float(getattr(self, f"u_max_{i}"))) for i in range(1, n + 1)]
        check_bands(self._bands)
        self._rho = [float(getattr(self, f"rho_{i}")) for i in range(1, n + 1)]
        for i, rho in enumerate(self._rho):
            if not rho > 0.0:
                raise ValueError(f"rho_{i + 1} = {rho!r}: normalisation lengths must be > 0")

    def enter_initialization_mode(self):
        self._configure()
        self._dirty = True

    def exit_initialization_mode(self):
        self._configure()
        self._dirty = True

    def _inputs(self, name):
        return [getattr(self, f"{name}_{i}") for i in range(1, N_VEHICLES + 1)]

    def _refresh(self):
        if self._stale and self._neighbours is not None:  # parameters set during initialisation mode
            self._configure()
        if self._neighbours is None:  # not initialised yet
            return
        neighbours = self._neighbours
        try:
            u_d, u_d_dot, s_hat = speed_command(
                self._inputs("xi"), self._inputs("xi_dot"), self._inputs("ratio"), self._inputs("ratio_dot"),
                self._inputs("offset"), self._inputs("offset_dot"), self._rho, self._bands,
                lambda x: laplacian_apply(neighbours, x),
            )
            finite = math.isfinite(sum(u_d) + sum(u_d_dot))
        except (ArithmeticError, ValueError) as err:
            raise ModelError(self._explain("the consensus speed command", err)) from None
        if not finite:
            raise ModelError(self._explain(f"the consensus speed command (non-finite result: u_d = {u_d}, u_d_dot = {u_d_dot})"))
        for i in range(N_VEHICLES):
            setattr(self, f"u_d_{i + 1}", u_d[i])
            setattr(self, f"u_d_dot_{i + 1}", u_d_dot[i])
            setattr(self, f"s_hat_{i + 1}", s_hat[i])
        self._dirty = False

    def do_step(self, current_time, step_size):
        if self._dirty:
            self._refresh()
        self._t = current_time + step_size
        return True

    def _explain(self, what, cause=None):
        """Which input made the speed command fail (every input of every vehicle)."""
        quantities = [(f"{kind[0]}_{i}", getattr(self, f"{kind[0]}_{i}")) for kind in INPUT_KINDS for i in range(1, N_VEHICLES + 1)]
        return explain(self.instance_name, what, self._t, quantities, cause)

    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        state["_dirty"] = self._dirty
        return state

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state)
        self._configure()
