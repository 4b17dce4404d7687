"""The fleet's closed loop as the right-hand side of one ODE (see :mod:`auvsync_orchestrator.reference.engine`).

One code for two kinds of evaluation (:class:`Vehicles`): the whole fleet on
numpy arrays (an element per vehicle, or a (T, N) grid of samples: what the
samples are computed from once the integration is done), or each vehicle on
Python floats in the arithmetic of the FMUs (:data:`auvsync_core.ops.SCALAR`),
which is what the integrator calls for any fleet up to :data:`FLOATS_UP_TO`
vehicles: on a few elements numpy's cost per call is most of the work (a
vehicle's control law takes about 20 microseconds on floats and 340 on arrays
of one element).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import partial

import numpy as np

from auvsync_core.consensus import laplacian_apply, speed_command, speed_from_coupling
from auvsync_core.control import control_law, current_estimator_rates, virtual_target_speed
from auvsync_core.current import CurrentField, body_components
from auvsync_core.network import NEVER, Network
from auvsync_core.ops import SCALAR, array_ops
from auvsync_core.paths import Offset, PathPoint
from auvsync_core.vehicle_model import VehicleParameters, relative_state_derivative, state_derivative

from ..scenario import formation_offsets, vehicle_limits, vehicle_params

OPS = array_ops()
#: the largest fleet whose right-hand side is evaluated vehicle by vehicle on floats (measured crossover with
#: the arrays: about 30 vehicles, benchmarks/reference_speed.py)
FLOATS_UP_TO = 24


def _signature(path):
    if isinstance(path, Offset):
        return ("offset",) + _signature(path.base)
    if path.kind == "polynomial":
        return (path.kind, len(path.a), len(path.b))
    return (path.kind,)


def _batchable(path) -> bool:
    """False for paths whose geometry lives in per-path tables (see :mod:`auvsync_core.survey_paths`)."""
    while isinstance(path, Offset):
        path = path.base
    return getattr(path, "batchable", True)


def curvature_jumps(path) -> bool:
    while isinstance(path, Offset):
        path = path.base
    return getattr(path, "curvature_jumps", False)


def _stacked(paths):
    """One path object whose fields are arrays over the given paths of one kind."""
    first = paths[0]
    obj = object.__new__(type(first))
    for f in fields(first):
        values = [getattr(p, f.name) for p in paths]
        if f.name == "base":
            stacked = _stacked(values)
        elif isinstance(values[0], tuple):
            stacked = tuple(np.array(column, dtype=float) for column in zip(*values))
        else:
            stacked = np.array(values, dtype=float)
        object.__setattr__(obj, f.name, stacked)
    return obj


class PathBatch:
    """Geometry of N vehicles' paths at N path parameters, as arrays."""

    def __init__(self, paths):
        groups = {}
        alone = {}
        for i, p in enumerate(paths):
            if _batchable(p):
                groups.setdefault(_signature(p), []).append(i)
            else:  # piecewise survey paths: each evaluates its own tables on an array of lambda
                alone[i] = p
        self.n = len(paths)
        self.groups = [(np.array(idx), _stacked([paths[i] for i in idx])) for idx in groups.values()]
        self.groups += [(np.array([i]), p) for i, p in alone.items()]

    def at(self, lam) -> PathPoint:
        """``lam`` has shape (..., N); every field of the result has the same shape."""
        if len(self.groups) == 1:
            return self.groups[0][1].at(lam, OPS)
        out = [np.empty(np.shape(lam)) for _ in PathPoint._fields]
        for idx, batched in self.groups:
            point = batched.at(lam[..., idx], OPS)
            for arr, value in zip(out, point):
                arr[..., idx] = value
        return PathPoint(*out)


def _stacked_parameters(params):
    """One parameter object whose coefficients are arrays over the vehicles (a heterogeneous fleet)."""
    obj = object.__new__(VehicleParameters)
    for f in fields(VehicleParameters):
        values = [getattr(p, f.name) for p in params]
        object.__setattr__(obj, f.name, "fleet" if f.name == "name" else np.array(values, dtype=float))
    return obj


@dataclass(frozen=True)
class Vehicles:
    """The vehicles one evaluation covers and the arithmetic it is done in: the fleet on arrays, or one vehicle on floats."""

    ops: object
    at: object  #: lambda -> PathPoint
    params: VehicleParameters
    #: the actuator limits (arrays over the fleet, or one vehicle's floats; None without limits)
    F_min: object = None
    F_max: object = None
    G_max: object = None
    tau_F: object = None
    tau_G: object = None


_LIMITS = ("F_min", "F_max", "Gamma_max", "tau_F", "tau_Gamma")


class ClosedLoop:
    """Right-hand side of the fleet's closed loop."""

    def __init__(self, scenario, progress=None, stop_time=None):
        self.scenario = scenario
        self.n = len(scenario.vehicles)
        self.paths = PathBatch([v.path for v in scenario.vehicles])
        own = [vehicle_params(scenario, v) for v in scenario.vehicles]
        params = scenario.vehicle if all(p is scenario.vehicle for p in own) else _stacked_parameters(own)
        lims = [vehicle_limits(scenario, v) for v in scenario.vehicles]
        self.limited = any(lim.name != "none" for lim in lims)
        limits = [[getattr(lim, k) for lim in lims] for k in _LIMITS] if self.limited else [[None] * self.n] * len(_LIMITS)
        self.fleet = Vehicles(OPS, self.paths.at, params,
                              *(np.array(column, dtype=float) if self.limited else None for column in limits))
        self.each = [Vehicles(SCALAR, partial(v.path.at, ops=SCALAR), own[i], *(column[i] for column in limits))
                     for i, v in enumerate(scenario.vehicles)]
        self.lags = self.limited and bool(np.any(self.fleet.tau_F > 0.0) or np.any(self.fleet.tau_G > 0.0))
        c = scenario.current
        self.current = None if c is None or c.still else CurrentField(c)
        self.compensation = scenario.current_compensation
        self.estimate = self.compensation == "estimate"
        self.plain = self.current is None and not self.limited and not self.estimate
        self.blocks = 9 + (2 if self.lags else 0) + (4 if self.estimate else 0)
        self.gains = scenario.gains
        self.total = scenario.speed_reference == "total"
        self.u_d_const = [v.u_d for v in scenario.vehicles]
        self.evaluations = 0
        self.progress = progress
        self.stop_time = stop_time
        self._last_report = -1.0
        self.network = None
        if scenario.fleet:
            sync = scenario.sync
            self.neighbours = sync.graph.neighbours()
            self.bands = sync.bands
            self.rho = [v.rho for v in scenario.vehicles]
            self.offsets = formation_offsets(scenario)
            net = scenario.network
            if net is not None and not (net.mac == "ideal" and all(lk.t_on == 0.0 and lk.t_off >= NEVER for lk in net.links)):
                # packets, or a graph that switches: the law runs on what each vehicle knows (see simulate)
                self.network = Network(net, self.n, self.rho, 0.0)
                self.t_graph = 0.0

    def initial_state(self):
        v = self.scenario.vehicles
        cols = [[getattr(x, name) for x in v] for name in ("x0", "y0", "psi0", "u0", "v0", "r0", "lambda0")]
        cols += [[0.0] * self.n, [x.xi0 for x in v]]
        if self.lags:
            F0, G0 = self.saturate(self.fleet, np.zeros(self.n), np.zeros(self.n))
            cols += [F0, G0]
        if self.estimate:
            cols += [[x.x0 for x in v], [x.y0 for x in v], [0.0] * self.n, [0.0] * self.n]
        return np.concatenate([np.array(c, dtype=float) for c in cols])

    @staticmethod
    def saturate(w: Vehicles, F, G):
        return w.ops.clip(F, w.F_min, w.F_max), w.ops.clip(G, -w.G_max, w.G_max)

    def current_at(self, t, x, y):
        """(V_cx, V_cy) at every vehicle (shape like x); t a scalar or an array broadcastable to x."""
        if np.ndim(t) == 0:
            return self.current.velocity(float(t), x, y)
        tt = np.broadcast_to(t, np.shape(x))
        Vx, Vy = np.empty(np.shape(x)), np.empty(np.shape(x))
        for idx in np.ndindex(tt.shape):
            Vx[idx], Vy[idx] = self.current.velocity(float(tt[idx]), float(x[idx]), float(y[idx]))
        return Vx, Vy

    def applied(self, w: Vehicles, F, G, F_a, G_a):
        F_s, G_s = self.saturate(w, F, G)
        if not self.lags:
            return F_s, G_s
        return w.ops.where(w.tau_F > 0.0, F_a, F_s), w.ops.where(w.tau_G > 0.0, G_a, G_s)

    def _over_ground(self, w: Vehicles, t, x, y, psi, u_r, v_r):
        """(u, v, V_c): the velocity over ground and the current (None in still water) at the vehicles of ``w``."""
        if self.current is None:
            return u_r, v_r, None
        Vc = self.current_at(t, x, y)
        u_c, v_c = body_components(Vc[0], Vc[1], psi, w.ops)
        return u_r + u_c, v_r + v_c, Vc

    def _command(self, t, xi, xi_dot, ratio, ratio_dot, atan):
        """(u_d, u_d_dot, s_hat), lists over the vehicles, from lists of their virtual targets' base-curve coordinates."""
        n = self.n
        if np.ndim(t) == 0:
            o = self.offsets(float(t))
            off, off_dot = o[:n], o[n:]
        else:
            rows = np.array([self.offsets(float(tt)) for tt in np.ravel(t)])
            off = [rows[:, i] for i in range(n)]
            off_dot = [rows[:, n + i] for i in range(n)]
        if self.network is None:
            return speed_command(xi, xi_dot, ratio, ratio_dot, off, off_dot, self.rho, self.bands,
                                 lambda e: laplacian_apply(self.neighbours, e), atan=atan)
        tt = t if np.ndim(t) == 0 else np.ravel(t)
        Le, Le_dot = self.network.coupling(tt, xi, xi_dot, off, off_dot, t_graph=self.t_graph)
        u_d, u_d_dot = speed_from_coupling(Le, Le_dot, ratio, ratio_dot, self.rho, self.bands, atan=atan)
        return u_d, u_d_dot, [xi[i] / self.rho[i] for i in range(n)]

    def speeds(self, t, x, y, psi, u, v, point, xi):
        """Desired speed, its derivative and s_hat for every vehicle (arrays, shape like the states)."""
        if not self.scenario.fleet:
            u_d = np.broadcast_to(np.array(self.u_d_const), np.shape(x))
            return u_d, np.zeros(np.shape(x)), None
        # xi' and the path ratio do not depend on u_d: evaluate them first, then the command.
        s_dot = virtual_target_speed(x, y, psi, u, v, point, self.gains, OPS)
        xi_dot = s_dot / point.ratio
        ratio_dot = point.ratio_rate * xi_dot

        def cols(a):
            return [a[..., i] for i in range(self.n)]

        out = self._command(t, cols(xi), cols(xi_dot), cols(point.ratio), cols(ratio_dot), np.arctan)
        return tuple(np.stack(a, axis=-1) for a in out)

    def _known(self, Vc, blocks):
        """The current the laws compensate: None, the true one (fed forward) or the estimate (the state's last blocks)."""
        if self.compensation == "feedforward":
            return (0.0, 0.0) if Vc is None else Vc
        return tuple(blocks[-2:]) if self.estimate else None

    def _law(self, w: Vehicles, blocks, u, v, point, u_d, u_d_dot, known):
        x, y, psi, _, _, r = blocks[:6]
        return control_law(x, y, psi, u, v, r, point, u_d, u_d_dot, 0.0, w.params, self.gains, w.ops, self.total, current=known)

    def outputs(self, t, z):
        """The law's outputs, the states and the speed commands of the fleet at ``t`` (arrays; z of shape (..., blocks N))."""
        blocks = np.split(z, self.blocks, axis=-1)
        x, y, psi, u_r, v_r, r, lam, s, xi = blocks[:9]
        u, v, Vc = self._over_ground(self.fleet, t, x, y, psi, u_r, v_r)
        point = self.paths.at(lam)
        u_d, u_d_dot, s_hat = self.speeds(t, x, y, psi, u, v, point, xi)
        known = self._known(Vc, blocks)
        out = self._law(self.fleet, blocks, u, v, point, u_d, u_d_dot, known)
        self.sea = {"u_r": u_r, "v_r": v_r, "Vc": Vc, "known": known, "blocks": blocks}
        return out, (x, y, psi, u, v, r, lam, s, xi), (u_d, u_d_dot, s_hat)

    def _rates(self, w: Vehicles, blocks, u, v, Vc, out) -> list:
        """The state's derivative, block by block, for the vehicles of ``w`` given the law's output ``out``."""
        x, y, psi, u_r, v_r, r = blocks[:6]
        law = [out.lam_dot, out.s_dot, out.xi_dot]
        if self.plain:
            return list(state_derivative((x, y, psi, u, v, r), out.F, out.Gamma, w.params, w.ops)) + law
        ops = w.ops
        F, G = out.F, out.Gamma
        extra = []
        if self.limited:
            F_a, G_a = (blocks[9], blocks[10]) if self.lags else (None, None)
            F, G = self.applied(w, out.F, out.Gamma, F_a, G_a)
            if self.lags:
                F_s, G_s = self.saturate(w, out.F, out.Gamma)
                extra += [ops.where(w.tau_F > 0.0, (F_s - F_a) / ops.where(w.tau_F > 0.0, w.tau_F, 1.0), 0.0),
                          ops.where(w.tau_G > 0.0, (G_s - G_a) / ops.where(w.tau_G > 0.0, w.tau_G, 1.0), 0.0)]
        Vx, Vy = (0.0, 0.0) if Vc is None else Vc
        d = relative_state_derivative((x, y, psi, u_r, v_r, r), F, G, w.params, Vx, Vy, ops)
        if self.estimate:
            p_hat_x, p_hat_y, V_hat_x, V_hat_y = blocks[-4:]
            k_p, k_c = self.scenario.estimator_gains
            extra += list(current_estimator_rates(x, y, psi, u_r, v_r, p_hat_x, p_hat_y, V_hat_x, V_hat_y, k_p, k_c, ops))
        return list(d) + law + extra

    def __call__(self, t, z):
        self.evaluations += 1
        if self.progress is not None and t - self._last_report >= 0.01 * self.stop_time:
            self._last_report = t
            self.progress(t, self.stop_time)
        if self.n <= FLOATS_UP_TO:
            return self._each(t, z)
        out, (x, y, psi, u, v, *_), _ = self.outputs(t, z)
        return np.concatenate(self._rates(self.fleet, self.sea["blocks"], u, v, self.sea["Vc"], out))

    def _each(self, t, z):
        """The right-hand side vehicle by vehicle, on floats: the same functions as :meth:`outputs` and :meth:`_rates`."""
        n, t = self.n, float(t)
        values = z.tolist()
        each = [values[i::n] for i in range(n)]  # vehicle i: its value of every block
        moving = [self._over_ground(w, t, *b[:5]) for w, b in zip(self.each, each)]
        points = [w.at(b[6]) for w, b in zip(self.each, each)]
        if self.scenario.fleet:
            xi_dot = [virtual_target_speed(*b[:3], u, v, p, self.gains, SCALAR) / p.ratio
                      for b, (u, v, _), p in zip(each, moving, points)]
            ratio = [p.ratio for p in points]
            ratio_dot = [p.ratio_rate * xd for p, xd in zip(points, xi_dot)]
            u_d, u_d_dot, _ = self._command(t, [b[8] for b in each], xi_dot, ratio, ratio_dot, math.atan)
        else:
            u_d, u_d_dot = self.u_d_const, [0.0] * n
        rows = []
        for i, (w, b, (u, v, Vc), p) in enumerate(zip(self.each, each, moving, points)):
            out = self._law(w, b, u, v, p, u_d[i], u_d_dot[i], self._known(Vc, b))
            rows.append(self._rates(w, b, u, v, Vc, out))
        return np.array(rows, dtype=float).T.ravel()

    def sea_outputs(self, out):
        """The vehicle's u_r, v_r, Vc_x, Vc_y, F_applied, Gamma_applied after :meth:`outputs`."""
        sea = self.sea
        shape = np.shape(sea["u_r"])
        Vx, Vy = (np.zeros(shape), np.zeros(shape)) if sea["Vc"] is None else sea["Vc"]
        if self.limited:
            F_a, G_a = (sea["blocks"][9], sea["blocks"][10]) if self.lags else (None, None)
            F, G = self.applied(self.fleet, out.F, out.Gamma, F_a, G_a)
        else:
            F, G = out.F, out.Gamma
        known = sea["known"]
        Kx, Ky = (np.zeros(shape), np.zeros(shape)) if known is None else np.broadcast_arrays(known[0], known[1], sea["u_r"])[:2]
        return {"u_r": sea["u_r"], "v_r": sea["v_r"], "Vc_x": Vx, "Vc_y": Vy, "F_applied": F, "Gamma_applied": G,
                "Vc_hat_x": Kx, "Vc_hat_y": Ky}
