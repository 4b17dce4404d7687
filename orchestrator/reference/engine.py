"""Reference simulator: the whole closed loop as one ODE in continuous time.

Vehicles, controllers (virtual targets in continuous time, no sampling) and,
for a fleet, the speed consensus are integrated together with
``scipy.integrate.solve_ivp`` (DOP853, tight tolerances).  It calls the same
pure math as the FMUs (:mod:`auvsync_core`), vectorised over vehicles with
numpy, so the co-simulation can be checked against it.

State vector: [x, y, psi, u_r, v_r, r, lambda, s, xi], each a block of N
values (u_r, v_r through the water: u, v over ground in still water), then,
when the actuators have lags, [F_a, Gamma_a], and when the controllers
estimate the current, [p_hat_x, p_hat_y, V_hat_x, V_hat_y].  The current,
the actuator limits and the estimator are the same pure functions the FMUs
call (:mod:`auvsync_core.current`, :mod:`auvsync_core.vehicle_model`,
:func:`auvsync_core.control.current_estimator_rates`); the estimator runs
in continuous time from the vehicle's initial position.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import fields

import numpy as np
from scipy.integrate import solve_ivp

from auvsync_core.consensus import laplacian_apply, speed_command, speed_from_coupling
from auvsync_core.control import control_law, current_estimator_rates, virtual_target_speed
from auvsync_core.current import CurrentField, body_components
from auvsync_core.network import NEVER, Network
from auvsync_core.ops import array_ops
from auvsync_core.paths import Offset, PathPoint
from auvsync_core.vehicle_model import VehicleParameters, relative_state_derivative, state_derivative

from ..results.store import Results
from ..scenario import formation_offsets, vehicle_limits, vehicle_params

OPS = array_ops()
#: largest integration step [s] when a path's curvature jumps (waypoints, lawnmower)
PIECEWISE_MAX_STEP = 0.5
VEHICLE_OUTPUTS = ("x", "y", "psi", "u", "v", "r", "v_t", "beta")
SEA_OUTPUTS = ("u_r", "v_r", "Vc_x", "Vc_y", "F_applied", "Gamma_applied")
CONTROLLER_OUTPUTS = (
    "F", "Gamma", "lam", "s", "s_dot", "xi", "xi_dot", "path_ratio", "path_ratio_dot", "s_e", "y_e", "psi_e", "delta", "r_d",
)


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


def _curvature_jumps(path) -> bool:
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


class ClosedLoop:
    """Right-hand side of the fleet's closed loop."""

    def __init__(self, scenario, progress=None, stop_time=None):
        self.scenario = scenario
        self.n = len(scenario.vehicles)
        self.paths = PathBatch([v.path for v in scenario.vehicles])
        own = [vehicle_params(scenario, v) for v in scenario.vehicles]
        self.params = scenario.vehicle if all(p is scenario.vehicle for p in own) else _stacked_parameters(own)
        lims = [vehicle_limits(scenario, v) for v in scenario.vehicles]
        self.limited = any(lim.name != "none" for lim in lims)
        if self.limited:
            self.F_min, self.F_max, self.G_max, self.tau_F, self.tau_G = (
                np.array([getattr(lim, k) for lim in lims], dtype=float)
                for k in ("F_min", "F_max", "Gamma_max", "tau_F", "tau_Gamma")
            )
        self.lags = self.limited and bool(np.any(self.tau_F > 0.0) or np.any(self.tau_G > 0.0))
        c = scenario.current
        self.current = None if c is None or c.still else CurrentField(c)
        self.compensation = scenario.current_compensation
        self.estimate = self.compensation == "estimate"
        self.blocks = 9 + (2 if self.lags else 0) + (4 if self.estimate else 0)
        self.gains = scenario.gains
        self.total = scenario.speed_reference == "total"
        self.u_d_const = np.array([v.u_d for v in scenario.vehicles])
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
            F0, G0 = self.saturate(np.zeros(self.n), np.zeros(self.n))
            cols += [F0, G0]
        if self.estimate:
            cols += [[x.x0 for x in v], [x.y0 for x in v], [0.0] * self.n, [0.0] * self.n]
        return np.concatenate([np.array(c, dtype=float) for c in cols])

    def saturate(self, F, G):
        return np.clip(F, self.F_min, self.F_max), np.clip(G, -self.G_max, self.G_max)

    def current_at(self, t, x, y):
        """(V_cx, V_cy) at every vehicle (shape like x); t a scalar or an array broadcastable to x."""
        t = np.asarray(t, dtype=float)
        if t.ndim == 0:
            return self.current.velocity(float(t), x, y)
        tt = np.broadcast_to(t, np.shape(x))
        Vx, Vy = np.empty(np.shape(x)), np.empty(np.shape(x))
        for idx in np.ndindex(tt.shape):
            Vx[idx], Vy[idx] = self.current.velocity(float(tt[idx]), float(x[idx]), float(y[idx]))
        return Vx, Vy

    def applied(self, F, G, F_a, G_a):
        F_s, G_s = self.saturate(F, G)
        if not self.lags:
            return F_s, G_s
        return np.where(self.tau_F > 0.0, F_a, F_s), np.where(self.tau_G > 0.0, G_a, G_s)

    def speeds(self, t, x, y, psi, u, v, point, xi):
        """Desired speed, its derivative and s_hat for every vehicle (shape like the states)."""
        if not self.scenario.fleet:
            u_d = np.broadcast_to(self.u_d_const, np.shape(x))
            return u_d, np.zeros(np.shape(x)), None
        # xi' and the path ratio do not depend on u_d: evaluate them first, then the command.
        s_dot = virtual_target_speed(x, y, psi, u, v, point, self.gains, OPS)
        xi_dot = s_dot / point.ratio
        ratio_dot = point.ratio_rate * xi_dot
        n = self.n
        t = np.asarray(t, dtype=float)
        if t.ndim == 0:
            o = self.offsets(float(t))
            off, off_dot = o[:n], o[n:]
        else:
            rows = np.array([self.offsets(float(tt)) for tt in t.ravel()])
            off = [rows[:, i] for i in range(n)]
            off_dot = [rows[:, n + i] for i in range(n)]

        def cols(a):
            return [a[..., i] for i in range(n)]

        if self.network is None:
            u_d, u_d_dot, s_hat = speed_command(
                cols(xi), cols(xi_dot), cols(point.ratio), cols(ratio_dot), off, off_dot,
                self.rho, self.bands, lambda e: laplacian_apply(self.neighbours, e), atan=np.arctan,
            )
        else:
            tt = t if t.ndim == 0 else t.ravel()
            Le, Le_dot = self.network.coupling(tt, cols(xi), cols(xi_dot), off, off_dot, t_graph=self.t_graph)
            u_d, u_d_dot = speed_from_coupling(Le, Le_dot, cols(point.ratio), cols(ratio_dot), self.rho, self.bands, atan=np.arctan)
            s_hat = [xi[..., i] / self.rho[i] for i in range(n)]
        return np.stack(u_d, axis=-1), np.stack(u_d_dot, axis=-1), np.stack(s_hat, axis=-1)

    def outputs(self, t, z):
        blocks = np.split(z, self.blocks, axis=-1)
        x, y, psi, u_r, v_r, r, lam, s, xi = blocks[:9]
        if self.current is None:
            u, v = u_r, v_r
            Vc = None
        else:
            Vc = self.current_at(t, x, y)
            u_c, v_c = body_components(Vc[0], Vc[1], psi, OPS)
            u, v = u_r + u_c, v_r + v_c
        point = self.paths.at(lam)
        u_d, u_d_dot, s_hat = self.speeds(t, x, y, psi, u, v, point, xi)
        if self.compensation == "feedforward":
            known = (0.0, 0.0) if Vc is None else Vc
        elif self.estimate:
            known = tuple(blocks[-2:])
        else:
            known = None
        out = control_law(x, y, psi, u, v, r, point, u_d, u_d_dot, 0.0, self.params, self.gains, OPS, self.total,
                          current=known)
        sea = {"u_r": u_r, "v_r": v_r, "Vc": Vc, "known": known, "blocks": blocks}
        self.sea = sea
        return out, (x, y, psi, u, v, r, lam, s, xi), (u_d, u_d_dot, s_hat)

    def __call__(self, t, z):
        self.evaluations += 1
        if self.progress is not None and t - self._last_report >= 0.01 * self.stop_time:
            self._last_report = t
            self.progress(t, self.stop_time)
        out, (x, y, psi, u, v, r, lam, s, xi), _ = self.outputs(t, z)
        if self.current is None and not self.limited and not self.estimate:
            dx, dy, dpsi, du, dv, dr = state_derivative((x, y, psi, u, v, r), out.F, out.Gamma, self.params, OPS)
            return np.concatenate([dx, dy, dpsi, du, dv, dr, out.lam_dot, out.s_dot, out.xi_dot])
        sea = self.sea
        blocks = sea["blocks"]
        F, G = out.F, out.Gamma
        extra = []
        if self.limited:
            F_a, G_a = (blocks[9], blocks[10]) if self.lags else (None, None)
            F, G = self.applied(out.F, out.Gamma, F_a, G_a)
            if self.lags:
                F_s, G_s = self.saturate(out.F, out.Gamma)
                extra += [np.where(self.tau_F > 0.0, (F_s - F_a) / np.where(self.tau_F > 0.0, self.tau_F, 1.0), 0.0),
                          np.where(self.tau_G > 0.0, (G_s - G_a) / np.where(self.tau_G > 0.0, self.tau_G, 1.0), 0.0)]
        Vx, Vy = (0.0, 0.0) if sea["Vc"] is None else sea["Vc"]
        d = relative_state_derivative((x, y, psi, sea["u_r"], sea["v_r"], r), F, G, self.params, Vx, Vy, OPS)
        if self.estimate:
            p_hat_x, p_hat_y, V_hat_x, V_hat_y = blocks[-4:]
            k_p, k_c = self.scenario.estimator_gains
            extra += list(current_estimator_rates(x, y, psi, sea["u_r"], sea["v_r"], p_hat_x, p_hat_y, V_hat_x, V_hat_y,
                                                  k_p, k_c, OPS))
        return np.concatenate(list(d) + [out.lam_dot, out.s_dot, out.xi_dot] + extra)

    def sea_outputs(self, out):
        """The vehicle's u_r, v_r, Vc_x, Vc_y, F_applied, Gamma_applied after :meth:`outputs`."""
        sea = self.sea
        shape = np.shape(sea["u_r"])
        Vx, Vy = (np.zeros(shape), np.zeros(shape)) if sea["Vc"] is None else sea["Vc"]
        if self.limited:
            F_a, G_a = (sea["blocks"][9], sea["blocks"][10]) if self.lags else (None, None)
            F, G = self.applied(out.F, out.Gamma, F_a, G_a)
        else:
            F, G = out.F, out.Gamma
        known = sea["known"]
        Kx, Ky = (np.zeros(shape), np.zeros(shape)) if known is None else np.broadcast_arrays(known[0], known[1], sea["u_r"])[:2]
        return {"u_r": sea["u_r"], "v_r": sea["v_r"], "Vc_x": Vx, "Vc_y": Vy, "F_applied": F, "Gamma_applied": G,
                "Vc_hat_x": Kx, "Vc_hat_y": Ky}


def _stacked_parameters(params):
    """One parameter object whose coefficients are arrays over the vehicles (a heterogeneous fleet)."""
    obj = object.__new__(VehicleParameters)
    for f in fields(VehicleParameters):
        values = [getattr(p, f.name) for p in params]
        object.__setattr__(obj, f.name, "fleet" if f.name == "name" else np.array(values, dtype=float))
    return obj


class _Interrupted:
    """A terminal event of solve_ivp that fires at the end of the integrator step in which a stop signal arrived.

    Continuous in t once the signal is seen (t - t_seen), so that solve_ivp's root finding brackets it.
    """

    terminal = True
    direction = 1.0

    def __init__(self, stop):
        self.stop = stop
        self.t_seen = None

    def __call__(self, t, z):
        if self.stop.signum is None:
            return -1.0
        if self.t_seen is None:
            self.t_seen = t
        return t - self.t_seen


def simulate(scenario, stop_time, step_size, rtol=1e-10, atol=1e-10, progress=None, stop=None) -> Results:
    """Integrate the closed loop and sample it on the co-simulation's time grid.

    ``stop``: an :class:`auvsync_orchestrator.common.interrupts.StopRequest`; when it records a
    signal the integration ends and :class:`~auvsync_orchestrator.common.errors.RunInterrupted`
    carries the samples up to then.
    """
    wall0 = _time.perf_counter()
    loop = ClosedLoop(scenario, progress, stop_time)
    n_steps = int(round(stop_time / step_size))
    times = step_size * np.arange(n_steps + 1)
    counters = None
    interrupted = False
    # A piecewise survey path has curvature jumps; steps sized on its smooth legs
    # would leap over them and overflow in the rejected trial stages, so cap them.
    max_step = PIECEWISE_MAX_STEP if any(_curvature_jumps(v.path) for v in scenario.vehicles) else np.inf
    if loop.network is None:
        stop_events = None if stop is None else [_Interrupted(stop)]
        sol = solve_ivp(loop, (0.0, times[-1]), loop.initial_state(), method="DOP853", t_eval=times, rtol=rtol, atol=atol,
                        max_step=max_step, events=stop_events)
        interrupted = sol.status == 1 and stop is not None and stop.signum is not None
        if sol.status != 0 and not interrupted:
            raise RuntimeError(f"reference integration failed at t = {sol.t[-1] if sol.t.size else 0.0:g} s: {sol.message}")
        if interrupted:
            times = times[:sol.t.size]
            n_steps = times.size - 1
        Z = sol.y.T  # (T, blocks N)
        out, (x, y, psi, u, v, r, lam, s, xi), (u_d, u_d_dot, s_hat) = loop.outputs(times[:, None], Z)
    else:
        Z, (u_d, u_d_dot, s_hat), counters, events, rows = _simulate_networked(loop, times, step_size, rtol, atol, max_step, stop)
        if rows < len(times):  # a stop signal between two network events
            interrupted = True
            times, Z, u_d, u_d_dot, s_hat = times[:rows], Z[:rows], u_d[:rows], u_d_dot[:rows], s_hat[:rows]
            counters = {k: v[:rows] for k, v in counters.items()}
            n_steps = rows - 1
        out, (x, y, psi, u, v, r, lam, s, xi), _ = loop.outputs(times[:, None], Z)
    vehicle = {"x": x, "y": y, "psi": psi, "u": u, "v": v, "r": r, "v_t": out.v_t, "beta": out.beta}
    ctrl = {name: getattr(out, name) for name in CONTROLLER_OUTPUTS if hasattr(out, name)}
    sea = loop.sea_outputs(out)
    vehicle.update({k: sea[k] for k in SEA_OUTPUTS})
    ctrl.update(Vc_hat_x=sea["Vc_hat_x"], Vc_hat_y=sea["Vc_hat_y"])
    ctrl.update(lam=lam, s=s, xi=xi, path_ratio=out.ratio, path_ratio_dot=out.ratio_dot)
    names, columns = [], []
    for i, spec in enumerate(scenario.vehicles):
        for name in VEHICLE_OUTPUTS + SEA_OUTPUTS:
            names.append(f"{spec.name}.{name}")
            columns.append(vehicle[name][:, i])
        for name in CONTROLLER_OUTPUTS + ("Vc_hat_x", "Vc_hat_y"):
            names.append(f"{spec.name}_ctrl.{name}")
            columns.append(ctrl[name][:, i])
    if scenario.fleet:
        n = len(scenario.vehicles)
        if counters is None:
            counters = {k: np.zeros((len(times), n)) for k in NETWORK_OUTPUTS}
        for label, arr in (("u_d", u_d), ("u_d_dot", u_d_dot), ("s_hat", s_hat), *counters.items()):
            for i in range(n):
                names.append(f"sync.{label}_{i + 1}")
                columns.append(arr[:, i])
    values = np.column_stack(columns)
    res = Results(names, times, values, _time.perf_counter() - wall0, 0.0, n_steps)
    res.rhs_evaluations = loop.evaluations
    if loop.network is not None:
        res.network_events = events
    if interrupted:
        from ..common.errors import RunInterrupted

        raise RunInterrupted(stop.signum, res if times.size else None, float(times[-1]) if times.size else None)
    return res


#: the sync FMU's network outputs per vehicle, recorded by the reference too
NETWORK_OUTPUTS = ("tx", "rx", "lost", "age")


def _simulate_networked(loop, times, h, rtol, atol, max_step=np.inf, stop=None):
    """Integrate between network events; at each event time deliver, record, then transmit.

    Events fall on the communication grid as in the sync FMU: a broadcast due
    between two points starts at the next one, a packet arriving between two
    points takes effect at the next one.  Returns the states (T, blocks N), the
    sync outputs, the network counters, the event list and the number of rows
    computed (fewer than T when ``stop`` records a signal).
    """
    net = loop.network
    n, T = loop.n, len(times)
    Z = np.empty((T, loop.blocks * n))
    u_d, u_d_dot, s_hat = (np.empty((T, n)) for _ in range(3))
    counters = {k: np.empty((T, n)) for k in NETWORK_OUTPUTS}
    events = []

    def at_point(k, z):
        """Row k: packets due take effect, outputs are recorded, broadcasts due start."""
        t = float(times[k])
        net.deliver(t)
        loop.t_graph = t
        Z[k] = z
        _, (x, y, psi, u, v, r, lam, s, xi), (ud, udd, sh) = loop.outputs(t, z)
        u_d[k], u_d_dot[k], s_hat[k] = ud, udd, sh
        counters["tx"][k], counters["rx"][k], counters["lost"][k] = net.tx, net.rx, net.lost
        counters["age"][k] = net.age(t)
        if k == T - 1:  # the stop time: like the FMU, which takes no step from there
            events.extend(net.drain())
            return
        point = loop.paths.at(lam)
        xi_dot = virtual_target_speed(x, y, psi, u, v, point, loop.gains, OPS) / point.ratio
        net.transmit(t, list(xi), list(xi_dot), list(x), list(y))
        events.extend(net.drain())

    k = 0
    at_point(0, loop.initial_state())
    while k < T - 1:
        tau = net.next_event(float(times[k]))
        k_next = min(T - 1, max(k + 1, int(math.ceil(tau / h - 1e-6))))
        sol = solve_ivp(loop, (times[k], times[k_next]), Z[k], method="DOP853", t_eval=times[k + 1:k_next + 1], rtol=rtol, atol=atol,
                        max_step=max_step)
        if sol.status != 0:
            raise RuntimeError(f"reference integration failed at t = {sol.t[-1] if sol.t.size else times[k]:g} s: {sol.message}")
        inner = sol.y.T
        if k_next - k > 1:  # points inside the segment: knowledge unchanged
            rows = slice(k + 1, k_next)
            Z[rows] = inner[:-1]
            _, _, (ud, udd, sh) = loop.outputs(times[rows, None], inner[:-1])
            u_d[rows], u_d_dot[rows], s_hat[rows] = ud, udd, sh
            for key, value in (("tx", net.tx), ("rx", net.rx), ("lost", net.lost)):
                counters[key][rows] = value
            counters["age"][rows] = np.array([net.age(float(t)) for t in times[rows]])
        at_point(k_next, inner[-1])
        k = k_next
        if stop is not None and stop.signum is not None:
            break
    return Z, (u_d, u_d_dot, s_hat), counters, events, k + 1
