"""Reference simulator: the whole closed loop as one ODE in continuous time.

Vehicles, controllers (virtual targets in continuous time, no sampling) and,
for a fleet, the speed consensus are integrated together with
``scipy.integrate.solve_ivp`` (DOP853, tight tolerances).  It calls the same
pure math as the FMUs (:mod:`auvsync_core`), vectorised over vehicles with
numpy, so the co-simulation can be checked against it.

State vector: [x, y, psi, u, v, r, lambda, s], each a block of N values.
"""

from __future__ import annotations

import time as _time
from dataclasses import fields

import numpy as np
from scipy.integrate import solve_ivp

from auvsync_core.control import control_law
from auvsync_core.ops import array_ops
from auvsync_core.paths import Offset, PathPoint
from auvsync_core.vehicle_model import state_derivative

from .master import Results

OPS = array_ops()
VEHICLE_OUTPUTS = ("x", "y", "psi", "u", "v", "r", "v_t", "beta")
CONTROLLER_OUTPUTS = ("F", "Gamma", "lam", "s", "s_dot", "s_e", "y_e", "psi_e", "delta", "r_d")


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

    def __init__(self, scenario, speed_command=None):
        self.scenario = scenario
        self.n = len(scenario.vehicles)
        self.paths = PathBatch([v.path for v in scenario.vehicles])
        self.params = scenario.vehicle
        self.gains = scenario.gains
        self.u_d_const = np.array([v.u_d for v in scenario.vehicles])
        #: callable(t, s, s_dot) -> (u_d, u_d_dot) arrays; None: constant u_d
        self.speed_command = speed_command
        self.evaluations = 0

    def initial_state(self):
        v = self.scenario.vehicles
        cols = [[getattr(x, name) for x in v] for name in ("x0", "y0", "psi0", "u0", "v0", "r0", "lambda0")]
        return np.concatenate([np.array(c, dtype=float) for c in cols] + [np.zeros(self.n)])

    def speeds(self, t, x, y, psi, u, v, r, lam, s):
        """Desired speed and its derivative for every vehicle (shape like the states)."""
        if self.speed_command is None:
            u_d = np.broadcast_to(self.u_d_const, np.shape(x))
            return u_d, np.zeros(np.shape(x))
        # s' does not depend on u_d: evaluate it first, then the command.
        first = control_law(x, y, psi, u, v, r, self.paths.at(lam), 1.0, 0.0, 0.0, self.params, self.gains, OPS)
        return self.speed_command(t, s, first.s_dot)

    def outputs(self, t, z):
        x, y, psi, u, v, r, lam, s = np.split(z, 8, axis=-1)
        u_d, u_d_dot = self.speeds(t, x, y, psi, u, v, r, lam, s)
        out = control_law(x, y, psi, u, v, r, self.paths.at(lam), u_d, u_d_dot, 0.0, self.params, self.gains, OPS)
        return out, (x, y, psi, u, v, r, lam, s), u_d

    def __call__(self, t, z):
        self.evaluations += 1
        out, (x, y, psi, u, v, r, lam, s), _ = self.outputs(t, z)
        dx, dy, dpsi, du, dv, dr = state_derivative((x, y, psi, u, v, r), out.F, out.Gamma, self.params, OPS)
        return np.concatenate([dx, dy, dpsi, du, dv, dr, out.lam_dot, out.s_dot])


def simulate(scenario, stop_time, step_size, speed_command=None, rtol=1e-10, atol=1e-10) -> Results:
    """Integrate the closed loop and sample it on the co-simulation's time grid."""
    wall0 = _time.perf_counter()
    loop = ClosedLoop(scenario, speed_command)
    n_steps = int(round(stop_time / step_size))
    times = step_size * np.arange(n_steps + 1)
    sol = solve_ivp(loop, (0.0, times[-1]), loop.initial_state(), method="DOP853", t_eval=times, rtol=rtol, atol=atol)
    if sol.status != 0:
        raise RuntimeError(f"reference integration failed at t = {sol.t[-1] if sol.t.size else 0.0:g} s: {sol.message}")
    Z = sol.y.T  # (T, 8N)
    out, (x, y, psi, u, v, r, lam, s), u_d = loop.outputs(times[:, None], Z)
    vehicle = {"x": x, "y": y, "psi": psi, "u": u, "v": v, "r": r, "v_t": out.v_t, "beta": out.beta}
    ctrl = {name: getattr(out, name) for name in CONTROLLER_OUTPUTS if hasattr(out, name)}
    ctrl["lam"] = lam
    ctrl["s"] = s
    names, columns = [], []
    for i, spec in enumerate(scenario.vehicles):
        for name in VEHICLE_OUTPUTS:
            names.append(f"{spec.name}.{name}")
            columns.append(vehicle[name][:, i])
        for name in CONTROLLER_OUTPUTS:
            names.append(f"{spec.name}_ctrl.{name}")
            columns.append(ctrl[name][:, i])
        names.append(f"{spec.name}_ctrl.u_d")
        columns.append(np.broadcast_to(u_d, x.shape)[:, i])
    values = np.column_stack(columns)
    res = Results(names, times, values, _time.perf_counter() - wall0, 0.0, n_steps)
    res.rhs_evaluations = loop.evaluations
    return res
