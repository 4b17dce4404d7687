"""The plant against what it does not compute itself (issue 20).

Every expected value here comes from a closed form, a steady state solved in
this file, or an implementation of the paper's eqs. (1)-(3) written in this
file (not imported), with the coefficients of the model's own parameter set.
Each check fails when the sign of any one damping term of eq. (3) is flipped
in ``auvsync_core.vehicle_model`` (tried one at a time in a scratch copy).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auvsync_core.vehicle_model import (
    NO_LIMITS,
    REMUS100_PRESTERO2001,
    ActuatorLimits,
    accelerations,
    applied_forces,
    integrate_held_inputs,
    integrate_linear_inputs,
    integrate_plant,
    lag_response,
    relative_state_derivative,
    state_derivative,
)

P = REMUS100_PRESTERO2001
#: a coefficient set with every damping term non-zero (REMUS has no X_vv): a flip of any term shows
PX = replace(P, name="test: X_vv = -5", X_vv=-5.0)

# Prestero (2001) as SCIENCE.md tabulates it, typed here a second time for the independent implementation
TABLE = dict(m=30.51, I_z=3.45, X_udot=-0.93, Y_vdot=-35.5, N_rdot=-4.88, X_uu=-1.62, Y_uv=-28.6, Y_vv=-1310.0,
             Y_ur=5.22, N_uv=-24.0, N_vv=-3.18, N_ur=-2.00, N_rr=-94.0)


def test_the_parameter_set_is_the_table_of_the_source():
    got = dict(m=P.m, I_z=P.I_z, X_udot=P.X_udot, Y_vdot=P.Y_vdot, N_rdot=P.N_rdot, X_uu=P.X_uabsu, Y_uv=P.Y_uv, Y_vv=P.Y_vabsv,
               Y_ur=P.Y_ur, N_uv=P.N_uv, N_vv=P.N_vabsv, N_ur=P.N_ur, N_rr=P.N_rabsr)
    assert got == TABLE and P.X_vv == 0.0 and P.length == 1.33
    # the lumped masses of eq. (3), from the table
    assert (P.m_u, P.m_v, P.m_r, P.m_ur) == pytest.approx((30.51 + 0.93, 30.51 + 35.5, 3.45 + 4.88, 30.51 - 5.22), rel=1e-15)


# --- surge alone: closed forms -------------------------------------------------------------------------------
#
# With v = r = 0 and Gamma = 0 the sway and yaw equations stay at rest (every term has a factor v or r), and
# m_u u' = F + X_u|u| u|u|.  For u > 0 and F >= 0, with k = -X_u|u| / m_u:
#   F = 0:  u' = -k u^2             ->  u(t) = u0 / (1 + k u0 t),   s(t) = ln(1 + k u0 t) / k
#   F > 0:  u' = k (U^2 - u^2), U = sqrt(F / -X_u|u|)  ->  u(t) = U tanh(k U t + atanh(u0 / U)),
#           s(t) = (ln cosh(k U t + c) - ln cosh c) / k,  c = atanh(u0 / U)
# and the vehicle moves along its heading: (x, y) = s (cos psi, sin psi).

def _surge_run(F, u0, psi, T, h=0.05, sub=0.01, params=P):
    z = (1.0, -2.0, psi, u0, 0.0, 0.0, 0.0, 0.0)
    out = [z]
    for k in range(int(round(T / h))):
        z = integrate_plant(z, k * h, F, 0.0, 0.0, 0.0, params, h, sub)
        out.append(z)
    return np.array(out), h * np.arange(len(out))


def test_top_speed_is_sqrt_of_thrust_over_drag():
    k = -P.X_uabsu / P.m_u
    for F in (2.0, 8.6):
        U = math.sqrt(F / -P.X_uabsu)
        assert accelerations(U, 0.0, 0.0, F, 0.0, P) == (pytest.approx(0.0, abs=1e-14), 0.0, 0.0)
        # from rest-ish the speed reaches U: 8 time constants 1/(k U) later it is within 4 tanh(8)-ish of it
        zs, _ = _surge_run(F, 0.05, 0.0, 8.0 / (k * U), h=0.5, sub=0.05)
        assert zs[-1, 3] == pytest.approx(U, rel=1e-5)
        assert zs[-1, 3] < U  # approached from below: never above the top speed
    # the vendor's top speed of about 2.3 m/s at the REMUS F_max of 8.6 N (vehicle_model.REMUS100_LIMITS)
    assert math.sqrt(8.6 / -P.X_uabsu) == pytest.approx(2.304, abs=1e-3)


@pytest.mark.parametrize("u0, psi", [(2.0, 0.0), (1.2, 2.5)])
def test_surge_decay_without_thrust_is_the_exact_solution(u0, psi):
    k = -P.X_uabsu / P.m_u
    zs, t = _surge_run(0.0, u0, psi, 20.0)
    u_exact = u0 / (1.0 + k * u0 * t)
    s_exact = np.log1p(k * u0 * t) / k
    # RK4 at 0.01 s on this smooth decay: error ~1e-12; the bound leaves room for rounding only
    assert np.max(np.abs(zs[:, 3] - u_exact)) < 1e-10
    assert np.max(np.abs(zs[:, 0] - (1.0 + s_exact * math.cos(psi)))) < 1e-9
    assert np.max(np.abs(zs[:, 1] - (-2.0 + s_exact * math.sin(psi)))) < 1e-9
    assert np.all(zs[:, 4] == 0.0) and np.all(zs[:, 5] == 0.0) and np.all(zs[:, 2] == psi)
    # the speed after 20 s: about halved for u0 = 2 (k u0 t = 2.0)
    assert zs[-1, 3] == pytest.approx(u0 / (1.0 + 20.0 * k * u0), rel=1e-12)


def test_speed_up_under_thrust_is_the_exact_solution():
    k = -P.X_uabsu / P.m_u
    F, u0 = 5.0, 0.3
    U = math.sqrt(F / -P.X_uabsu)
    c = math.atanh(u0 / U)
    zs, t = _surge_run(F, u0, 0.0, 15.0)
    u_exact = U * np.tanh(k * U * t + c)
    s_exact = (np.log(np.cosh(k * U * t + c)) - math.log(math.cosh(c))) / k
    assert np.max(np.abs(zs[:, 3] - u_exact)) < 1e-10
    assert np.max(np.abs(zs[:, 0] - 1.0 - s_exact)) < 1e-9
    # the held-input integrator (the controller's model) gives the same
    z = integrate_held_inputs((0.0, 0.0, 0.0, u0, 0.0, 0.0), F, 0.0, P, 15.0, 0.01)
    assert z[3] == pytest.approx(u_exact[-1], abs=1e-10) and z[0] == pytest.approx(s_exact[-1], abs=1e-9)


def test_kinetic_energy_lost_in_a_glide_is_the_drag_work():
    """F = 0: (1/2) m_u (u0^2 - u^2) equals the work of the drag, int -X_u|u| u^3 dt (its closed form here)."""
    k = -P.X_uabsu / P.m_u
    u0, T = 2.0, 20.0
    zs, _ = _surge_run(0.0, u0, 0.0, T)
    lost = 0.5 * P.m_u * (u0 ** 2 - zs[-1, 3] ** 2)
    # int_0^T -X u0^3 / (1 + k u0 t)^3 dt = -X u0^2 / (2 k) (1 - 1 / (1 + k u0 T)^2)
    work = -P.X_uabsu * u0 ** 2 / (2.0 * k) * (1.0 - 1.0 / (1.0 + k * u0 * T) ** 2)
    assert lost == pytest.approx(work, rel=1e-10)
    assert lost == pytest.approx(0.5 * P.m_u * u0 ** 2 * (1 - 1 / (1 + k * u0 * T) ** 2), rel=1e-10)


# --- the steady turn -----------------------------------------------------------------------------------------
#
# A steady turn under a constant torque Gamma at constant surge speed u: u' = v' = r' = 0.
#   sway:  0 = -m_ur u r + Y_uv u v + Y_v|v| v|v|        ->  r(v) = (Y_uv u v + Y_v|v| v|v|) / (m_ur u)
#   yaw:   0 = Gamma + N_uv u v + N_v|v| v|v| + N_ur u r(v) + N_r|r| r(v)|r(v)|   (one equation in v: bisection)
#   surge: F = -(X_u|u| u|u| + X_vv v^2)   (the thrust that holds u)
# The vehicle then runs on a circle of radius R = sqrt(u^2 + v^2) / |r| at the yaw rate r.

def _bisect(f, a, b, tol=1e-15):
    fa = f(a)
    assert fa * f(b) < 0.0, "no sign change: the bracket holds no root"
    for _ in range(200):
        m = 0.5 * (a + b)
        fm = f(m)
        if (fm < 0.0) == (fa < 0.0):
            a, fa = m, fm
        else:
            b = m
        if b - a < tol:
            break
    return 0.5 * (a + b)


def steady_turn(u, Gamma, p):
    """(v, r, F) of the steady turn, solved from the equations above (written here, not the model's code)."""
    def r_of(v):
        return (p.Y_uv * u * v + p.Y_vabsv * v * abs(v)) / (p.m_ur * u)

    def yaw(v):
        r = r_of(v)
        return Gamma + p.N_uv * u * v + p.N_vabsv * v * abs(v) + p.N_ur * u * r + p.N_rabsr * r * abs(r)

    # a positive torque turns left (r > 0) and the vehicle slips to the right (v < 0): the root lies in v < 0
    v = _bisect(yaw, -1.0, 0.0) if Gamma > 0 else _bisect(yaw, 0.0, 1.0)
    r = r_of(v)
    F = -(p.X_uabsu * u * abs(u) + p.X_vv * v * v)
    return v, r, F


@pytest.mark.parametrize("params", [P, PX], ids=["REMUS", "X_vv"])
@pytest.mark.parametrize("u, Gamma", [(1.5, 0.5), (1.0, -0.2)])
def test_steady_turn_radius_and_yaw_rate(params, u, Gamma):
    v, r, F = steady_turn(u, Gamma, params)
    assert (r > 0) == (Gamma > 0) and (v < 0) == (Gamma > 0)
    V = math.hypot(u, v)
    R = V / abs(r)
    # the solved state is an equilibrium of the model's dynamics
    assert accelerations(u, v, r, F, Gamma, params) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    # and flying it for 30 s keeps (u, v, r) and traces the circle of radius R about the centre on the turn's side
    psi0 = 0.4
    z = (0.0, 0.0, psi0, u, v, r, 0.0, 0.0)
    h, n = 0.1, 300
    beta = math.atan2(v, u)
    side = 1.0 if r > 0 else -1.0
    cx, cy = -side * R * math.sin(psi0 + beta), side * R * math.cos(psi0 + beta)
    for k in range(n):
        z = integrate_plant(z, k * h, F, 0.0, Gamma, 0.0, params, h, 0.01)
        assert math.hypot(z[0] - cx, z[1] - cy) == pytest.approx(R, abs=1e-7)
    assert z[3:6] == pytest.approx((u, v, r), abs=1e-9)
    assert z[2] == pytest.approx(psi0 + r * n * h, abs=1e-8)


def test_steady_turn_numbers_of_remus():
    """The REMUS turn at 1.5 m/s under 0.5 N m, as solved above: a tight, slow turn with a small sideslip."""
    v, r, F = steady_turn(1.5, 0.5, P)
    # independent values: a Newton iteration on the two steady equations with a finite-difference Jacobian.
    # (Started near v = 0 it finds another root, v > 0 and r < 0: a turn against the torque, held by the
    # Munk moment N_uv u v; the turn the vehicle reaches from straight running is the one below.)
    x = np.array([-0.03, 0.1])
    def g(x):
        vv, rr = x
        return np.array([-P.m_ur * 1.5 * rr + P.Y_uv * 1.5 * vv + P.Y_vabsv * vv * abs(vv),
                         0.5 + P.N_uv * 1.5 * vv + P.N_vabsv * vv * abs(vv) + P.N_ur * 1.5 * rr + P.N_rabsr * rr * abs(rr)])
    for _ in range(60):
        J = np.column_stack([(g(x + d) - g(x - d)) / 2e-7 for d in (np.array([1e-7, 0.0]), np.array([0.0, 1e-7]))])
        x = x - np.linalg.solve(J, g(x))
    assert (v, r) == pytest.approx(tuple(x), abs=1e-12)
    assert F == pytest.approx(1.62 * 1.5 ** 2, rel=1e-15)
    R = math.hypot(1.5, v) / r
    assert 0 < r < 0.2 and -0.05 < v < 0 and 5.0 < R < 30.0


def test_steady_turn_is_reached_from_straight_running():
    """Started straight (v = r = 0) under the turn's F and Gamma, the plant settles on the solved steady turn."""
    u, Gamma = 1.5, 0.5
    v, r, F = steady_turn(u, Gamma, P)
    z = (0.0, 0.0, 0.0, u, 0.0, 0.0, 0.0, 0.0)
    for k in range(600):
        z = integrate_plant(z, 0.1 * k, F, 0.0, Gamma, 0.0, P, 0.1, 0.01)
    assert z[3:6] == pytest.approx((u, v, r), abs=1e-6)


# --- an independent implementation of eqs. (1)-(3) -------------------------------------------------------------
#
# Written from the paper's form: eq. (1) with the total speed v_t and the course psi_W = psi + beta,
# eq. (3) with the damping terms d_u, d_v, d_r of the paper, coefficients from TABLE above.

def paper_rhs(t, z, F_of, G_of, c=TABLE):
    x, y, psi, u, v, r = z
    m_u, m_v, m_r, m_ur = c["m"] - c["X_udot"], c["m"] - c["Y_vdot"], c["I_z"] - c["N_rdot"], c["m"] - c["Y_ur"]
    v_t = math.sqrt(u * u + v * v)
    psi_W = psi + math.atan2(v, u)
    d_u = -c["X_uu"] * u * abs(u)
    d_v = -c["Y_uv"] * u * v - c["Y_vv"] * v * abs(v)
    d_r = -c["N_uv"] * u * v - c["N_vv"] * v * abs(v) - c["N_ur"] * u * r - c["N_rr"] * r * abs(r)
    # eq. (3): F = m_u u' + d_u,  0 = m_v v' + m_ur u r + d_v,  Gamma = m_r r' + d_r
    return [v_t * math.cos(psi_W), v_t * math.sin(psi_W), r,
            (F_of(t) - d_u) / m_u, -(m_ur * u * r + d_v) / m_v, (G_of(t) - d_r) / m_r]


def test_a_manoeuvre_matches_an_independent_implementation_of_the_paper():
    """A varying thrust and a torque that reverses: the plant against the paper's equations under DOP853.

    Inputs ramp linearly within each 0.5 s communication step (integrate_plant's first-order hold); the
    reference sees the same piecewise-linear functions.  Bound: DOP853 at rtol = atol = 1e-12 is good to
    about 1e-10 here; the plant's RK4 at 0.005 s sub-steps to about 1e-10 (its error falls 16x per halving,
    checked below).  1e-8 is 50x both and 1000x below what a wrong term gives (>1e-3).
    """
    h, T = 0.5, 12.0
    knots = np.arange(0.0, T + h / 2, h)
    F_k = 6.0 + 3.0 * np.sin(0.4 * knots)
    G_k = 0.8 * np.cos(0.6 * knots)

    def F_of(t):
        return float(np.interp(t, knots, F_k))

    def G_of(t):
        return float(np.interp(t, knots, G_k))

    z0 = (2.0, -1.0, 0.7, 0.8, 0.05, -0.1)

    def plant(sub):
        z = z0 + (0.0, 0.0)
        for k in range(len(knots) - 1):
            F_dot, G_dot = (F_k[k + 1] - F_k[k]) / h, (G_k[k + 1] - G_k[k]) / h
            z = integrate_plant(z, knots[k], F_k[k], F_dot, G_k[k], G_dot, P, h, sub)
        return np.array(z[:6])

    ref = solve_ivp(paper_rhs, (0.0, T), z0, method="DOP853", rtol=1e-12, atol=1e-12, args=(F_of, G_of),
                    t_eval=[T], max_step=h / 4).y[:, -1]
    fine, coarse = plant(0.005), plant(0.01)
    assert np.max(np.abs(coarse - fine)) < 2e-9  # RK4's own error at 0.005 s is ~1/15 of this difference
    assert np.max(np.abs(fine - ref)) < 1e-8
    # the manoeuvre did turn and slip: a wrong sign of any term moves it by far more than the bound
    assert abs(ref[4]) > 1e-3 and abs(ref[5]) > 1e-2 and np.hypot(ref[0] - 2.0, ref[1] + 1.0) > 10.0
    # the same through the held-input integrator with the inputs held at their step means
    z = z0
    for k in range(len(knots) - 1):
        z = integrate_linear_inputs(z, F_k[k], (F_k[k + 1] - F_k[k]) / h, G_k[k], (G_k[k + 1] - G_k[k]) / h, P, h, 0.005)
    assert np.max(np.abs(np.array(z) - ref)) < 1e-8


def test_power_balance_along_a_free_trajectory():
    """d/dt (m_u u^2 + m_v v^2 + m_r r^2) / 2 = u F + r Gamma + (the power of the hydrodynamic and coupling terms).

    The power is written here from eq. (3) term by term; its integral along the plant's own trajectory
    (Simpson's rule on 0.005 s samples: its error, falling 16x per halving, is 6e-8 here) equals the change
    of the kinetic energy.
    """
    p = PX
    F, Gamma = 4.0, 0.3

    def power(u, v, r):
        return (u * F + r * Gamma + p.X_uabsu * u * u * abs(u) + p.X_vv * u * v * v
                - p.m_ur * u * r * v + p.Y_uv * u * v * v + p.Y_vabsv * v * v * abs(v)
                + p.N_uv * u * v * r + p.N_vabsv * v * abs(v) * r + p.N_ur * u * r * r + p.N_rabsr * r * r * abs(r))

    def energy(u, v, r):
        return 0.5 * (p.m_u * u * u + p.m_v * v * v + p.m_r * r * r)

    z = (0.0, 0.0, 0.0, 1.0, 0.1, 0.3, 0.0, 0.0)
    h = 0.005
    samples = [power(*z[3:6])]
    e0 = energy(*z[3:6])
    for k in range(2000):
        z = integrate_plant(z, k * h, F, 0.0, Gamma, 0.0, p, h, h)
        samples.append(power(*z[3:6]))
    w = np.ones(len(samples))
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    work = h / 3.0 * float(np.dot(w, samples))
    assert energy(*z[3:6]) - e0 == pytest.approx(work, abs=3e-7)
    assert abs(energy(*z[3:6]) - e0) > 1.0  # the energy did change: the check has something to balance


# --- what the actuators and the current change ---------------------------------------------------------------

def test_thrust_lag_is_the_first_order_solution():
    """tau_F F_a' = sat(F) - F_a: from F_a = 0 under a command above F_max, F_a = F_max (1 - exp(-t / tau_F))."""
    lim = ActuatorLimits(F_min=0.0, F_max=6.0, Gamma_max=1.0, tau_F=0.8, tau_Gamma=0.2, name="t")
    z = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(40):
        z = integrate_plant(z, 0.05 * k, 10.0, 0.0, -3.0, 0.0, P, 0.05, 0.005, limits=lim)
    t = 2.0
    assert z[6] == pytest.approx(6.0 * (1.0 - math.exp(-t / 0.8)), abs=1e-9)
    assert z[7] == pytest.approx(-1.0 * (1.0 - math.exp(-t / 0.2)), abs=1e-9)
    # the lag's exact solution starts at the rate (sat(F) - F_a) / tau and ends, held, at sat(F) (1 - e^(-s/tau))
    assert (lag_response(2.0, 6.0, 0.0, 0.8, 1e-7) - 2.0) / 1e-7 == pytest.approx((6.0 - 2.0) / 0.8, rel=1e-6)
    assert (lag_response(0.5, -1.0, 0.0, 0.2, 1e-7) - 0.5) / 1e-7 == pytest.approx((-1.0 - 0.5) / 0.2, rel=1e-6)
    assert lag_response(0.0, 6.0, 0.0, 0.8, 2.0) == pytest.approx(6.0 * (1.0 - math.exp(-2.0 / 0.8)), rel=1e-15)
    # a ramp c0 + c1 s: x(s) = c0 + c1 s - tau c1 + (x0 - c0 + tau c1) e^(-s/tau)
    assert lag_response(1.0, 2.0, 3.0, 0.5, 0.7) == pytest.approx(2.0 + 2.1 - 1.5 + (1.0 - 2.0 + 1.5) * math.exp(-1.4), rel=1e-14)
    # without a lag the saturated command acts at once
    nolag = ActuatorLimits(F_min=-1.0, F_max=6.0, Gamma_max=1.0, name="n")
    assert applied_forces(99.0, 99.0, 10.0, -3.0, nolag) == (6.0, -1.0)
    assert applied_forces(99.0, 99.0, -4.0, 0.25, nolag) == (-1.0, 0.25)
    assert applied_forces(1.5, 2.5, 10.0, -3.0, lim) == (1.5, 2.5)
    assert applied_forces(1.5, 2.5, 10.0, -3.0, NO_LIMITS) == (10.0, -3.0)
    z = integrate_plant((0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0), 0.0, 5.0, 0.0, 5.0, 0.0, P, 0.1, 0.01, limits=nolag)
    assert z[6:] == (1.0, 1.0)  # a channel without a lag leaves its lag state alone


def test_a_uniform_current_carries_the_vehicle_and_leaves_the_relative_motion():
    Vc = (0.3, -0.2)
    still = (0.0, 0.0, 0.5, 1.2, 0.1, 0.05, 0.0, 0.0)
    a = integrate_plant(still, 0.0, 5.0, 0.0, 0.2, 0.0, P, 10.0, 0.01)
    b = integrate_plant(still, 0.0, 5.0, 0.0, 0.2, 0.0, P, 10.0, 0.01, current=lambda t, x, y: Vc)
    assert b[2:] == pytest.approx(a[2:], abs=1e-12)
    assert (b[0] - a[0], b[1] - a[1]) == pytest.approx((10.0 * Vc[0], 10.0 * Vc[1]), abs=1e-9)
    d = relative_state_derivative(still[:6], 5.0, 0.2, P, *Vc)
    e = state_derivative(still[:6], 5.0, 0.2, P)
    assert d[0] - e[0] == pytest.approx(Vc[0], abs=1e-15) and d[1] - e[1] == pytest.approx(Vc[1], abs=1e-15)
    assert d[2:] == e[2:]
