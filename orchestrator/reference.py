"""Reference simulator: the whole closed loop as one ODE in continuous time.

Vehicles, controllers (virtual targets in continuous time, no sampling) and,
for a fleet, the speed consensus are integrated together with
``scipy.integrate.solve_ivp`` (DOP853, tight tolerances).  It calls the same
pure math as the FMUs (:mod:`auvsync_core`), vectorised over vehicles with
numpy, so the co-simulation can be checked against it.

State vector: [x, y, psi, u, v, r, lambda, s, xi], each a block of N values.
"""

from __future__ import annotations

import time as _time
from dataclasses import fields

import numpy as np
from scipy.integrate import solve_ivp

from auvsync_core.consensus import laplacian_apply, speed_command
from auvsync_core.control import control_law, virtual_target_speed
from auvsync_core.ops import array_ops
from auvsync_core.paths import Offset, PathPoint
from auvsync_core.vehicle_model import state_derivative

from .master import Results
from .scenario import formation_offsets

OPS = array_ops()
VEHICLE_OUTPUTS = ("x", "y", "psi", "u", "v", "r", "v_t", "beta")
CONTROLLER_OUTPUTS = (
    "F", "Gamma", "lam", "s", "s_dot", "xi", "xi_dot", "path_ratio", "path_ratio_dot", "s_e", "y_e", "psi_e", "delta", "r_d",
)


def _signature(path):
    if isinstance(path, Offset):
        return ("offset",) + _signature(path.base)
    if hasattr(path, "a"):
        return (path.kind, len(path.a), len(path.b))
    return (path.kind,)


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
        for i, p in enumerate(paths):
            groups.setdefault(_signature(p), []).append(i)
        self.n = len(paths)
        self.groups = [(np.array(idx), _stacked([paths[i] for i in idx])) for idx in groups.values()]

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
        self.params = scenario.vehicle
        self.gains = scenario.gains
        self.total = scenario.speed_reference == "total"
        self.u_d_const = np.array([v.u_d for v in scenario.vehicles])
        self.evaluations = 0
        self.progress = progress
        self.stop_time = stop_time
        self._last_report = -1.0
        if scenario.fleet:
            sync = scenario.sync
            self.neighbours = sync.graph.neighbours()
            self.bands = sync.bands
            self.rho = [v.rho for v in scenario.vehicles]
            self.offsets = formation_offsets(scenario)

    def initial_state(self):
        v = self.scenario.vehicles
        cols = [[getattr(x, name) for x in v] for name in ("x0", "y0", "psi0", "u0", "v0", "r0", "lambda0")]
        cols += [[0.0] * self.n, [x.xi0 for x in v]]
        return np.concatenate([np.array(c, dtype=float) for c in cols])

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

        u_d, u_d_dot, s_hat = speed_command(
            cols(xi), cols(xi_dot), cols(point.ratio), cols(ratio_dot), off, off_dot,
            self.rho, self.bands, lambda e: laplacian_apply(self.neighbours, e), atan=np.arctan,
        )
        return np.stack(u_d, axis=-1), np.stack(u_d_dot, axis=-1), np.stack(s_hat, axis=-1)

    def outputs(self, t, z):
        x, y, psi, u, v, r, lam, s, xi = np.split(z, 9, axis=-1)
        point = self.paths.at(lam)
        u_d, u_d_dot, s_hat = self.speeds(t, x, y, psi, u, v, point, xi)
        out = control_law(x, y, psi, u, v, r, point, u_d, u_d_dot, 0.0, self.params, self.gains, OPS, self.total)
        return out, (x, y, psi, u, v, r, lam, s, xi), (u_d, u_d_dot, s_hat)

    def __call__(self, t, z):
        self.evaluations += 1
        if self.progress is not None and t - self._last_report >= 0.01 * self.stop_time:
            self._last_report = t
            self.progress(t, self.stop_time)
        out, (x, y, psi, u, v, r, lam, s, xi), _ = self.outputs(t, z)
        dx, dy, dpsi, du, dv, dr = state_derivative((x, y, psi, u, v, r), out.F, out.Gamma, self.params, OPS)
        return np.concatenate([dx, dy, dpsi, du, dv, dr, out.lam_dot, out.s_dot, out.xi_dot])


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

    ``stop``: an :class:`orchestrator.interrupts.StopRequest`; when it records a
    signal the integration ends and :class:`~orchestrator.faults.RunInterrupted`
    carries the samples up to then.
    """
    wall0 = _time.perf_counter()
    loop = ClosedLoop(scenario, progress, stop_time)
    n_steps = int(round(stop_time / step_size))
    times = step_size * np.arange(n_steps + 1)
    events = None if stop is None else [_Interrupted(stop)]
    sol = solve_ivp(loop, (0.0, times[-1]), loop.initial_state(), method="DOP853", t_eval=times, rtol=rtol, atol=atol, events=events)
    interrupted = sol.status == 1 and stop is not None and stop.signum is not None
    if sol.status != 0 and not interrupted:
        raise RuntimeError(f"reference integration failed at t = {sol.t[-1] if sol.t.size else 0.0:g} s: {sol.message}")
    if interrupted:
        times = times[:sol.t.size]
        n_steps = times.size - 1
    Z = sol.y.T  # (T, 9N)
    out, (x, y, psi, u, v, r, lam, s, xi), (u_d, u_d_dot, s_hat) = loop.outputs(times[:, None], Z)
    vehicle = {"x": x, "y": y, "psi": psi, "u": u, "v": v, "r": r, "v_t": out.v_t, "beta": out.beta}
    ctrl = {name: getattr(out, name) for name in CONTROLLER_OUTPUTS if hasattr(out, name)}
    ctrl.update(lam=lam, s=s, xi=xi, path_ratio=out.ratio, path_ratio_dot=out.ratio_dot)
    names, columns = [], []
    for i, spec in enumerate(scenario.vehicles):
        for name in VEHICLE_OUTPUTS:
            names.append(f"{spec.name}.{name}")
            columns.append(vehicle[name][:, i])
        for name in CONTROLLER_OUTPUTS:
            names.append(f"{spec.name}_ctrl.{name}")
            columns.append(ctrl[name][:, i])
    if scenario.fleet:
        for label, arr in (("u_d", u_d), ("u_d_dot", u_d_dot), ("s_hat", s_hat)):
            for i in range(len(scenario.vehicles)):
                names.append(f"sync.{label}_{i + 1}")
                columns.append(arr[:, i])
    values = np.column_stack(columns)
    res = Results(names, times, values, _time.perf_counter() - wall0, 0.0, n_steps)
    res.rhs_evaluations = loop.evaluations
    if interrupted:
        from .faults import RunInterrupted

        raise RunInterrupted(stop.signum, res if times.size else None, float(times[-1]) if times.size else None)
    return res
