"""Pre-flight: what a scenario asks that its vehicles or its network cannot give, found before a run.

``auvsync check`` prints these findings, ``run`` prints them at its start and
``summary.json`` carries them as ``preflight`` (and the warnings among them
in ``warnings``).  Each :class:`Finding` has a ``kind``, a ``severity``
(``warning``: the run is expected to go wrong; ``info``: a figure worth
knowing), the vehicles or links, the numbers, a message naming what and
where, and a remedy.  Cheap by design: the paths are sampled, nothing is
simulated beyond a one-dimensional speed envelope.

The mission as planned
    Every check reads the paths "flown as planned": in the synchronised
    formation, where every vehicle's normalised coordinate is the common
    c(t) = c_0 + u_hat_0 t plus its formation offset o_i(t) (c_0: the mean
    of the vehicles' initial xi / rho - o; u_hat_0: the bands' common
    midpoint), so vehicle i's virtual target is at base-curve arc length
    xi_i = rho_i (c + o_i) and moves along its own path at
    U_i = rho_i ratio_i (u_hat_0 + o_i').  Eq. (21) commands speeds inside
    u_hat_0 +- (u_max - u_min) / 4 (atan stays within +-pi/2), so the
    fastest command is U_i^top = rho_i ratio_i (u_hat_0 + (u_max - u_min)/4).
    A vehicle without synchronisation moves along its path at u_d.
    Samples are about 0.25 m of path apart (``SAMPLE_SPACING``), fewer for
    long missions and large fleets (``MAX_SAMPLES``, ``PAIR_SAMPLES``).

Checks (see :mod:`.preflight_network` for the network, :mod:`.preflight_mission` for the sampling)
    ``actuators``    a note on vehicles with ideal actuators (nothing to check
                     against), with what the REMUS100 preset would find;
    ``top_speed``    commanded speeds against u_top = sqrt(F_max / -X_u|u|)
                     (:mod:`auvsync_core.steady_state`);
    ``turn``         each sample's curvature (offsets included) against the
                     steady turn the vehicle holds with |Gamma| <= Gamma_max at
                     the commanded speed (the formula:
                     :mod:`auvsync_core.steady_state`);
    ``speed_change`` the along-path drift of a vehicle whose commanded speed
                     changes faster than thrust and drag allow (F in
                     [F_min, F_max]: with F_min = 0 only drag brakes);
    ``guidance``     k0 |c_c| < 1 (eq. (5): sat() saturates beyond, and the
                     look-ahead no longer shortens with the curvature);
    ``separation``   paths of two vehicles that come closer than
                     ``[sync] safety_distance`` (else the longer hull) in the
                     planned formation.
    ``unchecked``    a check that could not evaluate the scenario (a warning:
                     nothing was verified there).

Still water: a current's share of the speed through the water is not
included in the speed checks.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from auvsync_core.ops import array_ops
from auvsync_core.steady_state import coast_down_time, max_turn_curvature, max_turn_speed, steady_turn, top_speed
from auvsync_core.vehicle_model import NO_LIMITS, REMUS100_LIMITS

from .preflight_finding import SEVERITIES, Finding, report_lines, warnings
from .preflight_mission import MAX_SAMPLES, PAIR_SAMPLES, SAMPLE_SPACING, Mission, plan
from .preflight_network import network_findings
from .spec import vehicle_limits, vehicle_params

# (max_turn_speed and max_turn_curvature are memoised where they are defined; top_speed is one square root)

__all__ = ["MAX_SAMPLES", "PAIR_SAMPLES", "SAMPLE_SPACING", "SEVERITIES", "Finding", "Mission", "analyse", "plan", "report_lines", "warnings"]

# --- the vehicles ------------------------------------------------------------------


def _speed_remedy(mission: Mission, i: int, spec, cap: float, what: str, ratio: float | None = None) -> str:
    """How to keep vehicle i's commanded speed at or below ``cap`` [m/s] where its path ratio is ``ratio`` (default: its largest)."""
    if mission.bands is None:
        return f"lower u_d to at most {cap:.3g} m/s ({what})"
    mid, _ = mission.bands[i]
    scale = spec.rho * (float(np.max(mission.ratio[:, i])) if ratio is None else ratio)
    cap_hat = cap / scale
    if cap_hat > mid:  # the command mid + (u_max - u_min)/4 <= cap_hat
        u_max = mid + 2.0 * (cap_hat - mid)
        return (f"narrow {spec.name}'s speed band to at most [{2 * mid - u_max:.4g}, {u_max:.4g}] 1/s "
                f"(the law then commands at most {cap:.3g} m/s, {what})")
    return (f"lower the fleet's common band midpoint u_hat_0 = {mid:.4g} below {cap_hat:.4g} 1/s "
            f"(= {cap:.3g} m/s / (rho {spec.rho:g} m x path ratio {scale / spec.rho:.3g}), {what})")


def _actuator_note(scenario, mission: Mission) -> list:
    """A note on vehicles with ideal actuators: what is not checked, and what the REMUS100 preset would say."""
    ideal = [spec.name for spec in scenario.vehicles if not math.isfinite(top_speed(vehicle_params(scenario, spec), vehicle_limits(scenario, spec)))
             and not math.isfinite(vehicle_limits(scenario, spec).Gamma_max)]
    out = []
    if ideal:
        U, c = float(np.max(mission.U_top)), float(np.max(np.abs(mission.c_c)))
        turns = f"radius {1 / c:.3g} m" if c > 0 else "straight"
        remus = ""
        if scenario.limits is NO_LIMITS and all(vehicle_params(scenario, v).name.startswith("REMUS100") for v in scenario.vehicles):
            limited = replace(scenario, limits=REMUS100_LIMITS)
            found = sorted({f"{f.kind} {f.vehicles[0]}" for check in (_speed_findings, _turn_findings, _speed_change_findings)
                            for f in check(limited, mission)
                            if f.severity == "warning"})
            remus = (f"; REMUS100 limits would warn: {', '.join(found)}" if found else "; REMUS100 limits would pass")
        who = ", ".join(ideal) if len(ideal) <= 3 else f"{len(ideal)} vehicles"
        out.append(Finding(
            "actuators", "info",
            f"{who}: ideal actuators, speeds ({U:.3g} m/s) and turns ({turns}) unchecked{remus}",
            "", tuple(ideal)))
    return out


def _speed_findings(scenario, mission: Mission) -> list:
    out = []
    for i, spec in enumerate(scenario.vehicles):
        p, lim = vehicle_params(scenario, spec), vehicle_limits(scenario, spec)
        u_top = top_speed(p, lim)
        if not math.isfinite(u_top):
            continue
        U, U_top = float(np.max(mission.U[:, i])), float(np.max(mission.U_top[:, i]))
        F_need = -p.X_uabsu * U * U
        numbers = {"top_speed_m_s": u_top, "F_max_N": lim.F_max, "X_uabsu_kg_m": p.X_uabsu, "speed_m_s": U, "speed_command_max_m_s": U_top}
        source = f"top speed {u_top:.3g} m/s (F_max {lim.F_max:g} N against X_u|u| = {p.X_uabsu:g} kg/m)"
        if U > u_top * (1 + 1e-9):
            what = "its synchronised speed" if scenario.fleet else "u_d"
            out.append(Finding(
                "top_speed", "warning",
                f"{spec.name}: {what} along its path is {U:.3g} m/s, above its {source}: "
                + ("it cannot keep its place" if scenario.fleet else "it cannot reach it"),
                _speed_remedy(mission, i, spec, u_top, "its top speed") + f", or raise F_max to at least {F_need:.3g} N",
                (spec.name,), numbers=numbers))
        elif U_top > u_top * (1 + 1e-9):
            out.append(Finding(
                "top_speed", "warning",
                f"{spec.name}: the speed band commands up to {U_top:.3g} m/s along its path while it catches up "
                f"(synchronised {U:.3g} m/s), above its {source}: it cannot catch up as the law assumes",
                _speed_remedy(mission, i, spec, u_top, "its top speed"), (spec.name,), numbers=numbers))
    return out


def _turn_torques(scenario, mission: Mission, total: bool, ops) -> dict:
    """|Gamma| of the steady turns at the samples: vehicle index -> (at its synchronised speed, at its fastest commanded).

    For the vehicles with a torque limit on a path that turns; one ``steady_turn`` per vehicle model, over each
    distinct (|kappa|, U) of all of them (arcs, lines and a fleet's identical vehicles repeat them).
    """
    groups = {}
    for i, spec in enumerate(scenario.vehicles):
        if math.isfinite(vehicle_limits(scenario, spec).Gamma_max) and np.any(mission.c_c[:, i]):
            groups.setdefault(vehicle_params(scenario, spec), []).append(i)
    out = {}
    for p, columns in groups.items():
        U = np.stack([mission.U[:, columns], mission.U_top[:, columns]])  # (2, samples, vehicles)
        kappa = np.broadcast_to(np.abs(mission.c_c[:, columns]), U.shape)
        unique, index = np.unique((kappa + 1j * U).ravel(), return_inverse=True)
        need = np.abs(steady_turn(p, unique.real, unique.imag, total, ops).Gamma)[index.ravel()].reshape(U.shape)
        out.update({i: (need[0, :, col], need[1, :, col]) for col, i in enumerate(columns)})
    return out


def _turn_findings(scenario, mission: Mission) -> list:
    ops = array_ops()
    total = scenario.speed_reference == "total"
    out = []
    torques = _turn_torques(scenario, mission, total, ops)  # (no entry: no torque limit, or a straight path)
    for i, spec in enumerate(scenario.vehicles):
        if i not in torques:
            continue
        p, lim = vehicle_params(scenario, spec), vehicle_limits(scenario, spec)
        kappa = mission.c_c[:, i]
        first = "synchronised" if scenario.fleet else "commanded (u_d)"
        for label, U, need in ((first, mission.U[:, i], torques[i][0]), ("fastest commanded", mission.U_top[:, i], torques[i][1])):
            need = np.where(U <= top_speed(p, lim), need, 0.0)  # above the top speed: the top_speed finding says it
            k = int(np.argmax(need))
            if need[k] <= lim.Gamma_max:
                continue
            kap, speed = abs(float(kappa[k])), float(U[k])
            U_hold = max_turn_speed(p, lim, kap, total)
            k_hold = max_turn_curvature(p, lim, speed, total)
            R_hold = 1.0 / k_hold if k_hold > 0 else math.inf
            where = (f"near lambda = {mission.lam[k, i]:.4g} ((x, y) = ({mission.x[k, i]:.1f}, {mission.y[k, i]:.1f}) m, "
                     f"t = {mission.t[k]:.0f} s as planned)")
            cap = f"the {1 / kap:.3g} m turn holds up to {U_hold:.3g} m/s"
            remedy = _speed_remedy(mission, i, spec, U_hold, cap, float(mission.ratio[k, i]))
            remedy += f", or widen the turn to a radius of at least {R_hold:.3g} m, or raise Gamma_max to at least {need[k]:.3g} N m"
            out.append(Finding(
                "turn", "warning",
                f"{spec.name}: its path turns at radius {1 / kap:.3g} m (curvature {kap:.3g} 1/m, offset included) {where}; "
                f"a steady turn there at its {label} speed {speed:.3g} m/s needs |Gamma| = {need[k]:.3g} N m, above "
                f"Gamma_max = {lim.Gamma_max:g} N m: it cannot hold the turn",
                remedy, (spec.name,),
                numbers={"curvature_1_m": kap, "radius_m": 1 / kap, "speed_m_s": speed, "Gamma_needed_N_m": float(need[k]),
                         "Gamma_max_N_m": lim.Gamma_max, "speed_held_m_s": U_hold, "radius_held_m": R_hold,
                         "lambda": float(mission.lam[k, i]), "t_planned_s": float(mission.t[k])}))
            break  # the synchronised speed failing says it all
    return out


def speed_envelope(p, lim, t, U):
    """The surge speed of a vehicle that follows the commanded speed U(t) as closely as F in [F_min, F_max] allows.

    u' is bounded by (F + X_u|u| u|u|) / m_u for F = F_min and F_max (straight
    runs, no lag); the speed moves towards U(t) at that bound and sticks to it
    once reached.  Returns u at the times t.
    """
    U_, dt = U.tolist(), np.diff(t).tolist()  # a sequential recurrence: plain floats are fastest
    u = [U_[0]]
    a_min, a_max, c = lim.F_min / p.m_u, lim.F_max / p.m_u, p.X_uabsu / p.m_u
    for k, h in enumerate(dt):
        uk = u[-1]
        drag = c * uk * abs(uk)
        u.append(min(max(U_[k + 1], uk + h * (a_min + drag)), uk + h * (a_max + drag)))
    return np.array(u)


def _episode_drift(t, du):
    """The integral of du over each stretch where du != 0 (restarting at 0 where the speed is on its command) [m]."""
    d, tt = du.tolist(), t.tolist()
    out = [0.0]
    for k in range(1, len(tt)):
        out.append(0.0 if d[k] == 0.0 else out[-1] + 0.5 * (d[k] + d[k - 1]) * (tt[k] - tt[k - 1]))
    return np.array(out)


def _speed_change_findings(scenario, mission: Mission) -> list:
    out = []
    for i, spec in enumerate(scenario.vehicles):
        p, lim = vehicle_params(scenario, spec), vehicle_limits(scenario, spec)
        if not (math.isfinite(lim.F_min) or math.isfinite(lim.F_max)):
            continue
        U = mission.U[:, i]
        if float(np.max(U)) > top_speed(p, lim):
            continue  # the top_speed finding says it
        if float(np.ptp(U)) == 0.0:
            continue  # a constant command: the speed stays on it
        u = speed_envelope(p, lim, mission.t, U)
        drift = _episode_drift(mission.t, u - U)
        k = int(np.argmax(np.abs(drift)))
        if abs(drift[k]) <= p.length:
            continue
        start = k
        while start > 0 and drift[start - 1] != 0.0:
            start -= 1
        j = start + int(np.argmax(np.abs(u - U)[start:k + 1]))  # the largest speed error of that episode
        ahead = "ahead of" if drift[k] > 0 else "behind"
        brake = "drag alone brakes it" if lim.F_min >= 0.0 else f"F_min = {lim.F_min:g} N"
        if lim.F_min == 0.0 and u[j] > U[j]:
            brake += f": {coast_down_time(p, float(u[j]), float(U[j])):.3g} s to slow from {u[j]:.3g} to {U[j]:.3g} m/s"
        out.append(Finding(
            "speed_change", "warning",
            f"{spec.name}: its commanded speed changes faster than F in [{lim.F_min:g}, {lim.F_max:g}] N allows ({brake}); "
            f"at t = {mission.t[j]:.0f} s as planned it is commanded {U[j]:.3g} m/s but can only be at {u[j]:.3g} m/s, "
            f"and it drifts up to {abs(drift[k]):.3g} m {ahead} its place in the formation before it is back on its "
            f"command (t = {mission.t[k]:.0f} s; more than its hull length {p.length:g} m)",
            "make the speed changes gentler (wider turns for vehicles on inner offsets, smaller offsets, a narrower band), "
            "or allow reverse thrust (a negative F_min)", (spec.name,),
            numbers={"drift_m": float(abs(drift[k])), "t_planned_s": float(mission.t[k]), "speed_commanded_m_s": float(U[j]),
                     "speed_reachable_m_s": float(u[j]), "F_min_N": lim.F_min, "F_max_N": lim.F_max}))
    return out


def _guidance_findings(scenario, mission: Mission) -> list:
    k0 = scenario.gains.k0
    out = []
    for i, spec in enumerate(scenario.vehicles):
        c = np.abs(mission.c_c[:, i])
        k = int(np.argmax(c))
        if k0 * c[k] < 1.0:
            continue
        out.append(Finding(
            "guidance", "warning",
            f"{spec.name}: k0 |c_c| = {k0:g} m x {c[k]:.3g} 1/m = {k0 * c[k]:.3g} >= 1 near lambda = {mission.lam[k, i]:.4g} "
            f"(radius {1 / c[k]:.3g} m): sat() of eq. (5) saturates and the look-ahead Delta stops shortening with the curvature",
            f"lower [gains] k0 below 1 / max|c_c| = {1 / c[k]:.3g} m, or widen the turn", (spec.name,),
            numbers={"k0_m": k0, "curvature_1_m": float(c[k]), "k0_curvature": float(k0 * c[k]), "lambda": float(mission.lam[k, i])}))
    return out


#: pairs of vehicles given a separation finding each; the others are counted in one more finding
SEPARATION_PAIRS_SHOWN = 10


def _close_pairs(scenario, mission: Mission) -> tuple:
    """The pairs whose planned paths come closer than their limit, in fleet order.

    Returns (the first SEPARATION_PAIRS_SHOWN as (i, j, limit, distances over the mission), how many more,
    and the closest of those more as (i, j, distance), or None).
    """
    vs = scenario.vehicles
    safety = scenario.sync.safety_distance if scenario.sync is not None else None
    lengths = np.array([vehicle_params(scenario, v).length for v in vs])
    shown, more, closest_more = [], 0, None
    for i in range(len(vs) - 1):
        dx, dy = mission.x[:, i + 1:] - mission.x[:, i:i + 1], mission.y[:, i + 1:] - mission.y[:, i:i + 1]
        D2 = dx * dx + dy * dy  # squared: the comparisons need no square root (a crowd of 1,000 has 500,000 pairs)
        limits = np.full(len(vs) - i - 1, safety) if safety is not None else np.maximum(lengths[i], lengths[i + 1:])
        closest2 = D2.min(axis=0)
        cols = np.flatnonzero(closest2 < limits * limits)
        take = cols[:max(0, SEPARATION_PAIRS_SHOWN - len(shown))]
        shown += [(i, i + 1 + int(c), float(limits[c]), np.hypot(dx[:, c], dy[:, c])) for c in take]
        rest = cols[len(take):]
        if rest.size:
            more += int(rest.size)
            c = int(rest[np.argmin(closest2[rest])])
            if closest_more is None or closest2[c] < closest_more[2] ** 2:
                closest_more = (i, i + 1 + c, float(np.sqrt(closest2[c])))
    return shown, more, closest_more


def _separation_findings(scenario, mission: Mission) -> list:
    vs = scenario.vehicles
    safety = scenario.sync.safety_distance if scenario.sync is not None else None
    shown, more, closest_more = _close_pairs(scenario, mission)
    out = []
    for i, j, limit, d in shown:
        k = int(np.argmin(d))
        what = f"the safety distance {limit:g} m" if safety is not None else f"a hull length ({limit:g} m; no [sync] safety_distance)"
        out.append(Finding(
            "separation", "warning",
            f"{vs[i].name} and {vs[j].name}: their paths, flown in the planned formation, come within {d[k]:.3g} m, closer than "
            f"{what}, at t = {mission.t[k]:.0f} s as planned (near ({mission.x[k, i]:.1f}, {mission.y[k, i]:.1f}) m), "
            f"for {float(np.mean(d < limit)) * 100:.0f} % of the mission",
            "move the paths apart (offsets, formation offsets, start points) or lower [sync] safety_distance",
            (vs[i].name, vs[j].name), links=((vs[i].name, vs[j].name),),
            numbers={"distance_min_m": float(d[k]), "limit_m": limit, "t_planned_s": float(mission.t[k])}))
    if more:
        i, j, closest = closest_more
        out.append(Finding(
            "separation", "warning",
            f"{more} more pairs of vehicles come closer than their limit on the planned paths (the closest of them: "
            f"{vs[i].name} and {vs[j].name}, {closest:.3g} m); only the first {SEPARATION_PAIRS_SHOWN} pairs are listed",
            "move the paths apart (offsets, formation offsets, start points) or lower [sync] safety_distance",
            (vs[i].name, vs[j].name), numbers={"pairs": more, "distance_min_m": closest}))
    return out


def analyse(scenario, stop_time: float | None = None) -> list:
    """Every finding of the pre-flight analysis of ``scenario`` (a list of :class:`Finding`, warnings first)."""

    findings = []
    with np.errstate(all="ignore"):  # a scenario at the edge of what paths allow gives non-finite samples: reported, not raised
        try:
            mission = plan(scenario, stop_time)
        except _FAILURES as err:
            return [_unchecked("the mission", err)]
        for check in (network_findings, _actuator_note, _speed_findings, _turn_findings, _speed_change_findings, _guidance_findings, _separation_findings):
            try:
                findings += check(scenario, mission)
            except _FAILURES as err:
                findings.append(_unchecked(check.__name__.strip("_").replace("_findings", ""), err))
    return sorted(findings, key=lambda f: SEVERITIES.index(f.severity))


#: what a check may raise on a scenario it cannot analyse (the scenario itself is valid: that was checked)
_FAILURES = (ValueError, ArithmeticError, IndexError, np.linalg.LinAlgError)


def _unchecked(what: str, err: Exception) -> Finding:
    return Finding("unchecked", "warning", f"the pre-flight could not analyse {what}: {type(err).__name__}: {err}",
                   "check the scenario by hand (and report the case: the analysis should handle it)")
