"""Reference simulator: the whole closed loop as one ODE in continuous time.

Vehicles, controllers (virtual targets in continuous time, no sampling) and,
for a fleet, the speed consensus are integrated together with
``scipy.integrate.solve_ivp`` (DOP853, tight tolerances).  It calls the same
pure math as the FMUs (:mod:`auvsync_core`), so the co-simulation can be
checked against it: vehicle by vehicle on floats where the integrator asks
(fleets of up to :data:`~auvsync_orchestrator.reference.loop.FLOATS_UP_TO`),
vectorised over the vehicles with numpy for larger fleets and for the
samples (:mod:`auvsync_orchestrator.reference.loop`).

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

import numpy as np
from scipy.integrate import solve_ivp

from auvsync_core.control import virtual_target_speed

from ..results.store import Results
from .loop import OPS, ClosedLoop, curvature_jumps

#: largest integration step [s] when a path's curvature jumps (waypoints, lawnmower)
PIECEWISE_MAX_STEP = 0.5
VEHICLE_OUTPUTS = ("x", "y", "psi", "u", "v", "r", "v_t", "beta")
SEA_OUTPUTS = ("u_r", "v_r", "Vc_x", "Vc_y", "F_applied", "Gamma_applied")
CONTROLLER_OUTPUTS = (
    "F", "Gamma", "lam", "s", "s_dot", "xi", "xi_dot", "path_ratio", "path_ratio_dot", "s_e", "y_e", "psi_e", "delta", "r_d",
)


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
    max_step = PIECEWISE_MAX_STEP if any(curvature_jumps(v.path) for v in scenario.vehicles) else np.inf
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
