"""Individual path-following controller: eqs. (2), (4)-(18) of Xiang et al. (2012).

Given the vehicle state (x, y, psi, u, v, r), the virtual target's path
parameter lambda and the desired surge speed u_d with its derivatives, the
law returns the surge force F, the yaw torque Gamma and the virtual target's
speed s' along the path.

Serret-Frenet errors (s_e, y_e, psi_e) follow the frames of
:mod:`auvsync_core.paths`; psi_e = psi_W - psi_F is wrapped to [-pi, pi] with
psi_W = psi + beta and beta = atan2(v, u) the sideslip angle.

* Guidance, eqs. (4)-(5): delta = atan(-y_e / Delta),
  Delta = 2 l - l sat(k0 |c_c|), sat clipping to [0, 1].
* Virtual target, eq. (10): s' = k1 s_e + v_t cos psi_e.
* Kinematic yaw-rate reference, eq. (11):
  r_d = delta' - y_e v_t S(psi_e, delta) - k2 (psi_e - delta) - beta' + c_c s',
  with S(a, b) = (sin a - sin b) / (a - b) evaluated in the stable form
  cos((a + b)/2) sinc((a - b)/2), which is finite (=cos a) at a = b.
* Torque, eqs. (13)/(15): Gamma = m_r (r_d' - k3 (r - r_d) - (psi_e - delta)) + d_r.
* Surge force, eq. (18): F = m_u (u_d' - k4 (u - u_d)) + d_u.

How the derivatives are obtained (the paper leaves this open)
-------------------------------------------------------------
Everything is differentiated analytically along the closed loop, with the
model of :mod:`auvsync_core.vehicle_model` (the paper's eqs. (16)-(17)):

* u' = u_d' - k4 (u - u_d) (what the force law (18) imposes on the model),
  v' from the sway equation, beta' = (u v' - v u') / v_t^2;
* y_e', s_e' from eq. (2); c_c' = g_c s'; Delta' and delta' by the chain rule;
* r_d' is the time derivative of every term of r_d, which needs s'', y_e'',
  Delta'' (through h_c = d g_c / ds), beta'' (eq. (16)) and u'', v''
  (eq. (17), u'' = u_d'' - k4 (u' - u_d')).

v'' contains -m_ur u r' / m_v, so r_d' is affine in the yaw acceleration:
r_d' = A + B r' with B = m_ur u^2 / (m_v v_t^2).  The backstepping law asks
for r' = r_d' - k3 (r - r_d) - (psi_e - delta); solving the two together
gives r' = (A - k3 (r - r_d) - (psi_e - delta)) / (1 - B), and 1 - B > 0 for
every stern-dominant vehicle (m_ur < m_v, checked on the parameters).  With
the exact model, V_2 of eq. (12) then obeys eq. (14) exactly.

sat() and |c_c| are not differentiable at their corners; their derivatives
are taken one-sided (zero outside (0, 1), sign(c_c) for |c_c|), so r_d jumps
where the curvature of a path changes sign while y_e != 0.

The desired speed's second derivative u_d'' is an argument; a controller
that is only given u_d and u_d' passes 0.

Speed reference.  Eq. (18) drives the surge speed u to u_d.  Vehicles that
turn at different rates (Case 1's concentric circles) then move along their
paths at slightly different multiples of u_d (v_t = sqrt(u^2 + v^2) > u),
and the consensus of Section 3 settles with a residual L S != 0.  With
``track_total_speed`` the law instead tracks the surge reference
u_ref = sqrt(u_d^2 - v^2), so that v_t -> u_d: the paper's remark for
heterogeneous vehicles (Section 3.2) applied to paths of different
curvature.  u_ref is floored at u_d / 2; its derivatives enter r_d' exactly
(then B = m_ur u (u + v^2 / u_ref) / (m_v v_t^2)).

Current
-------
The errors (s_e, y_e, psi_e) and eq. (10) are kinematic: with u, v the
velocity over ground (body frame) and psi + beta the course over ground,
they hold in a current unchanged.  What a current breaks is the model the
law differentiates along: the damping acts on the water-relative velocity
nu_r = nu - nu_c (:mod:`auvsync_core.vehicle_model`).  Given a current
(V_cx, V_cy) (``current=``), the law evaluates d_u, d_v, d_r at nu_r and
adds the rates of the body-frame current, u_c' = r v_c and v_c' = -r u_c
(exact for a constant current), to u', v' and v''; the surge force then
asks u_r' = u' - r v_c.  With the current known exactly, eq. (14) holds again;
v'' gains -u_c r', so B = u (m_ur u_r / m_v + u_c) / v_t^2 in surge mode,
which stays below 1 while u_r > 0 (a vehicle that makes way through the
water).  Without ``current`` the law is the paper's, and a current leaves a
steady cross-track error.  :func:`current_estimator_rates` gives an
estimate of the current to use instead of a known one.

Actuator limits
---------------
The saturation and lags of F and Gamma are in the plant
(:class:`auvsync_core.vehicle_model.ActuatorLimits`), where the actuators
are.  The law is a static state feedback with no integrator acting on its
commands, so nothing winds up; the current estimator integrates measured
positions and water-relative velocities, not commands.  In saturation eq. (14)
no longer holds; the virtual target's k1 s_e term slows the target for a
vehicle that falls behind, and the law resumes its Lyapunov decrease once the
commands are inside the limits again.  A desired speed above the top speed
sqrt(F_max / -X_u|u|) cannot be reached by any law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

from .current import body_components
from .ops import SCALAR
from .paths import PathPoint, frenet_errors, wrap_angle
from .vehicle_model import VehicleParameters

_SMALL_ANGLE = 1e-4


@dataclass(frozen=True)
class Gains:
    """Controller gains (all > 0)."""

    #: curvature gain of the look-ahead distance, eq. (5) [m]
    k0: float = 2.0
    #: virtual-target gain, eq. (7) [1/s]
    k1: float = 1.0
    #: heading-error gain, eq. (7) [1/s]
    k2: float = 1.0
    #: yaw-rate error gain, eq. (13) [1/s]
    k3: float = 2.0
    #: surge-speed gain, eq. (18) [1/s]
    k4: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"gain {f.name} must be a finite number, got {value!r}")
            if value <= 0.0:
                raise ValueError(f"gain {f.name} must be > 0, got {value!r}")


class ControlOutput(NamedTuple):
    """Everything the law computes at one instant."""

    F: float  #: surge force [N]
    Gamma: float  #: yaw torque [N m]
    s_dot: float  #: virtual target speed along the path s' [m/s]
    lam_dot: float  #: rate of the path parameter lambda' = s' / sigma [1/s]
    xi_dot: float  #: rate of the base-curve arc length xi' = s' / ratio [m/s]
    ratio: float  #: ds/dxi at the virtual target [1]
    ratio_dot: float  #: its time derivative [1/s]
    s_ddot: float  #: virtual target acceleration s'' [m/s^2]
    s_e: float  #: along-track error [m]
    y_e: float  #: cross-track error [m]
    psi_e: float  #: heading error psi_W - psi_F [rad]
    delta: float  #: guidance angle, eq. (4) [rad]
    Delta: float  #: look-ahead distance, eq. (5) [m]
    r_d: float  #: yaw-rate reference, eq. (11) [rad/s]
    r_d_dot: float  #: its time derivative [rad/s^2]
    beta: float  #: sideslip angle [rad]
    v_t: float  #: total speed [m/s]


def _sinc_and_derivative(h, ops):
    """sin(h)/h and its derivative (h cos h - sin h)/h^2, series near 0."""
    small = ops.fabs(h) < _SMALL_ANGLE
    h_safe = ops.where(small, 1.0, h)
    h2 = h * h
    sinc = ops.where(small, 1.0 - h2 / 6.0, ops.sin(h_safe) / h_safe)
    dsinc = ops.where(small, -h / 3.0 + h * h2 / 30.0, (h_safe * ops.cos(h_safe) - ops.sin(h_safe)) / (h_safe * h_safe))
    return sinc, dsinc


def _frenet(x, y, psi, beta, point: PathPoint, ops):
    """(s_e, y_e, psi_e, cos psi_e, sin psi_e) of the vehicle in the frame at ``point``."""
    s_e, y_e = frenet_errors(x, y, point, ops)
    psi_e = wrap_angle(psi + beta - point.psi_F, ops)
    return s_e, y_e, psi_e, ops.cos(psi_e), ops.sin(psi_e)


def virtual_target_speed(x, y, psi, u, v, point: PathPoint, gains: Gains, ops=SCALAR):
    """s' of eq. (10) alone: what the synchronisation needs before u_d is known."""
    s_e, _, _, cos_e, _ = _frenet(x, y, psi, ops.atan2(v, u), point, ops)
    return gains.k1 * s_e + ops.sqrt(u * u + v * v) * cos_e


class Guidance(NamedTuple):
    """The part of the law that does not depend on the desired speed."""

    s_e: float  #: along-track error [m]
    y_e: float  #: cross-track error [m]
    psi_e: float  #: heading error psi_W - psi_F [rad]
    delta: float  #: guidance angle, eq. (4) [rad]
    s_dot: float  #: virtual target speed along the path s', eq. (10) [m/s]
    xi_dot: float  #: rate of the base-curve arc length xi' = s' / ratio [m/s]
    ratio_dot: float  #: time derivative of ds/dxi at the virtual target [1/s]


def frame(x, y, psi, u, v, point: PathPoint, ops=SCALAR) -> tuple:
    """(v_t, beta, s_e, y_e, psi_e, cos psi_e, sin psi_e): the vehicle seen from the frame at ``point``.

    What :func:`guidance` and :func:`control_law` both start from; a caller
    that evaluated it for these arguments may hand it to both (``frame_``).
    """
    beta = ops.atan2(v, u)
    return (ops.sqrt(u * u + v * v), beta) + _frenet(x, y, psi, beta, point, ops)


def guidance(x, y, psi, u, v, point: PathPoint, p: VehicleParameters, gains: Gains, ops=SCALAR, frame_=None) -> Guidance:
    """Serret-Frenet errors, guidance angle (eqs. (4)-(5)) and virtual-target rates (eq. (10)).

    The same arithmetic, in the same order, as :func:`control_law`, so the
    values are equal to its fields bit for bit: what a synchronisation layer
    reads before the desired speed is known, without evaluating the whole law.
    ``frame_``: :func:`frame` of the same arguments, if already evaluated.
    """
    v_t, _, s_e, y_e, psi_e, cos_e, _ = frame(x, y, psi, u, v, point, ops) if frame_ is None else frame_
    s_dot = gains.k1 * s_e + v_t * cos_e
    l = p.length
    Delta = 2.0 * l - l * ops.clip(gains.k0 * ops.fabs(point.c_c), 0.0, 1.0)
    delta = ops.atan(-y_e / Delta)
    return Guidance(s_e, y_e, psi_e, delta, s_dot, s_dot / point.ratio, point.ratio_rate * s_dot / point.ratio)


def control_law(
    x,
    y,
    psi,
    u,
    v,
    r,
    point: PathPoint,
    u_d,
    u_d_dot,
    u_d_ddot,
    p: VehicleParameters,
    gains: Gains,
    ops=SCALAR,
    track_total_speed: bool = False,
    current=None,
    frame_=None,
) -> ControlOutput:
    """Forces and virtual-target motion for one vehicle (see the module docstring).

    ``point`` is the path geometry at the virtual target's parameter.
    Arguments are floats, or numpy arrays with ``ops=array_ops()``.
    With ``track_total_speed`` the desired speed is a total speed v_t (see
    the module docstring); otherwise it is the surge speed u of eq. (18).
    ``current``: None (the paper's still water), or the current (V_cx, V_cy)
    [m/s, inertial] the law compensates (see "Current" in the module docstring).
    ``frame_``: :func:`frame` of the same x, y, psi, u, v and point, if
    already evaluated (by :func:`guidance`): it is not evaluated again.
    """
    k0, k1, k2, k3, k4 = gains.k0, gains.k1, gains.k2, gains.k3, gains.k4
    m_u, m_v, m_r, m_ur = p.m_u, p.m_v, p.m_r, p.m_ur
    l = p.length
    c_c, g_c, h_c = point.c_c, point.g_c, point.h_c

    # --- vehicle speeds and accelerations from the model -----------------
    v_t2 = u * u + v * v
    if frame_ is None:
        frame_ = frame(x, y, psi, u, v, point, ops)
    v_t, beta, s_e, y_e, psi_e, cos_e, sin_e = frame_
    if current is None:
        u_c = v_c = 0.0
        u_r, v_r = u, v
    else:
        u_c, v_c = body_components(current[0], current[1], psi, ops)
        u_r, v_r = u - u_c, v - v_c
    abs_u = ops.fabs(u_r)
    abs_v = ops.fabs(v_r)
    d_u = -(p.X_uabsu * u_r * abs_u + p.X_vv * v_r * v_r)
    d_v = -(p.Y_uv * u_r * v_r + p.Y_vabsv * v_r * abs_v)
    d_r = -(p.N_uv * u_r * v_r + p.N_vabsv * v_r * abs_v + p.N_ur * u_r * r + p.N_rabsr * r * ops.fabs(r))
    # over ground: v' = v_r' + v_c' with v_c' = -r u_c for a constant current
    v_r_dot = -(m_ur * u_r * r + d_v) / m_v
    v_dot = v_r_dot - r * u_c
    if track_total_speed:
        # surge reference that gives the total speed u_d with the current sway
        q = u_d * u_d - v * v
        u_ref = ops.sqrt(ops.where(q > 0.25 * u_d * u_d, q, 0.25 * u_d * u_d))
        u_ref_dot = (u_d * u_d_dot - v * v_dot) / u_ref
    else:
        u_ref = u_d
        u_ref_dot = u_d_dot
    u_dot = u_ref_dot - k4 * (u - u_ref)  # imposed by eq. (18)
    u_r_dot = u_dot - r * v_c  # u_c' = r v_c for a constant current
    F = m_u * u_r_dot + d_u
    beta_dot = (u * v_dot - v * u_dot) / v_t2
    v_t_dot = (u * u_dot + v * v_dot) / v_t

    # --- Serret-Frenet errors and the virtual target, eq. (10) ------------
    s_dot = k1 * s_e + v_t * cos_e

    # --- error rates, eq. (2) ---------------------------------------------
    psi_e_dot = r + beta_dot - c_c * s_dot
    s_e_dot = -s_dot * (1.0 - c_c * y_e) + v_t * cos_e
    y_e_dot = -c_c * s_dot * s_e + v_t * sin_e
    s_ddot = k1 * s_e_dot + v_t_dot * cos_e - v_t * sin_e * psi_e_dot
    c_dot = g_c * s_dot
    c_ddot = h_c * s_dot * s_dot + g_c * s_ddot

    # --- guidance, eqs. (4)-(5) -------------------------------------------
    z = k0 * ops.fabs(c_c)
    inside = (z > 0.0) * (z < 1.0)
    sat = ops.clip(z, 0.0, 1.0)
    Delta = 2.0 * l - l * sat
    sign_c = ops.sign(c_c)
    Delta_dot = ops.where(inside, -l * k0 * sign_c * c_dot, 0.0)
    Delta_ddot = ops.where(inside, -l * k0 * sign_c * c_ddot, 0.0)
    delta = ops.atan(-y_e / Delta)
    num = -y_e_dot * Delta + y_e * Delta_dot
    den = Delta * Delta + y_e * y_e
    delta_dot = num / den
    e_psi = psi_e - delta  # heading error to the guidance angle

    # --- S(psi_e, delta) = (sin psi_e - sin delta) / (psi_e - delta) ------
    mid = 0.5 * (psi_e + delta)
    half = 0.5 * e_psi
    sinc, dsinc = _sinc_and_derivative(half, ops)
    cos_mid = ops.cos(mid)
    S = cos_mid * sinc

    # --- yaw-rate reference, eq. (11) -------------------------------------
    r_d = delta_dot - y_e * v_t * S - k2 * e_psi - beta_dot + c_c * s_dot

    # --- its time derivative along the closed loop (r' = 0 part) ----------
    y_e_ddot = -(c_dot * s_dot * s_e + c_c * s_ddot * s_e + c_c * s_dot * s_e_dot) + v_t_dot * sin_e + v_t * cos_e * psi_e_dot
    num_dot = -y_e_ddot * Delta + y_e * Delta_ddot
    den_dot = 2.0 * (Delta * Delta_dot + y_e * y_e_dot)
    delta_ddot = (num_dot * den - num * den_dot) / (den * den)
    e_psi_dot = psi_e_dot - delta_dot
    mid_dot = 0.5 * (psi_e_dot + delta_dot)
    S_dot = -ops.sin(mid) * mid_dot * sinc + cos_mid * dsinc * 0.5 * e_psi_dot
    # v'' and u'' with r' = 0, and their sensitivities to r' (eq. (17)).
    d_v_dot = -(p.Y_uv * (u_r_dot * v_r + u_r * v_r_dot) + 2.0 * p.Y_vabsv * abs_v * v_r_dot)
    # v'' = v_r'' - r' u_c - r u_c', u_c' = r v_c
    v_ddot_0 = -(m_ur * u_r_dot * r + d_v_dot) / m_v - r * r * v_c
    dv_ddot_dr = -m_ur * u_r / m_v - u_c
    if track_total_speed:
        u_ref_ddot_0 = (u_d_dot * u_d_dot + u_d * u_d_ddot - v_dot * v_dot - v * v_ddot_0 - u_ref_dot * u_ref_dot) / u_ref
        du_ddot_dr = -v * dv_ddot_dr / u_ref
    else:
        u_ref_ddot_0 = u_d_ddot
        du_ddot_dr = 0.0
    u_ddot_0 = u_ref_ddot_0 - k4 * (u_dot - u_ref_dot)
    beta_ddot_0 = (u * v_ddot_0 - v * u_ddot_0) / v_t2 - 2.0 * v_t_dot / v_t * beta_dot
    A = (
        delta_ddot
        - (y_e_dot * v_t * S + y_e * v_t_dot * S + y_e * v_t * S_dot)
        - k2 * e_psi_dot
        - beta_ddot_0
        + c_dot * s_dot
        + c_c * s_ddot
    )
    B = -(u * dv_ddot_dr - v * du_ddot_dr) / v_t2

    # --- backstepping torque, eqs. (13)/(15) ------------------------------
    e_r = r - r_d
    r_dot = (A - k3 * e_r - e_psi) / (1.0 - B)
    r_d_dot = A + B * r_dot
    Gamma = m_r * r_dot + d_r

    return ControlOutput(
        F=F,
        Gamma=Gamma,
        s_dot=s_dot,
        lam_dot=s_dot / point.sigma,
        xi_dot=s_dot / point.ratio,
        ratio=point.ratio,
        ratio_dot=point.ratio_rate * s_dot / point.ratio,
        s_ddot=s_ddot,
        s_e=s_e,
        y_e=y_e,
        psi_e=psi_e,
        delta=delta,
        Delta=Delta,
        r_d=r_d,
        r_d_dot=r_d_dot,
        beta=beta,
        v_t=v_t,
    )


def lyapunov_V2(out: ControlOutput, r) -> float:
    """V_2 of eq. (12): (s_e^2 + y_e^2 + (psi_e - delta)^2 + (r - r_d)^2) / 2."""
    e_psi = out.psi_e - out.delta
    e_r = r - out.r_d
    return 0.5 * (out.s_e * out.s_e + out.y_e * out.y_e + e_psi * e_psi + e_r * e_r)


def lyapunov_V2_rate(out: ControlOutput, r, gains: Gains) -> float:
    """The right-hand side of eq. (14) [1/s times V_2's unit]: what dV_2/dt must equal."""
    e_psi = out.psi_e - out.delta
    e_r = r - out.r_d
    return -(
        gains.k1 * out.s_e * out.s_e
        + gains.k2 * e_psi * e_psi
        + out.v_t * out.y_e * out.y_e / math.sqrt(out.y_e * out.y_e + out.Delta * out.Delta)
        + gains.k3 * e_r * e_r
    )


def current_estimator_rates(x, y, psi, u_r, v_r, p_hat_x, p_hat_y, V_hat_x, V_hat_y, k_p, k_c, ops=SCALAR):
    """Rates of a constant-current estimator from position fixes and the water-relative velocity.

    The complementary observer used in IST/DSOR's sea-trial code (see
    ``shared/SCIENCE.md`` section 5; also Aguiar & Pascoal, "Dynamic
    positioning and way-point tracking of underactuated AUVs in the presence
    of ocean currents", Int. J. Control 80(7), 2007), here with the measured
    sway velocity through the water as well:

        p_hat' = R(psi) [u_r, v_r]^T + V_hat + k_p (p - p_hat),
        V_hat' = k_c (p - p_hat).

    For a constant current the error (p - p_hat, V - V_hat) obeys
    e'' + k_p e' + k_c e = 0: it converges for k_p, k_c > 0, critically
    damped at k_p = 2 sqrt(k_c).  Returns (p_hat_x', p_hat_y', V_hat_x', V_hat_y').
    """
    c = ops.cos(psi)
    s = ops.sin(psi)
    ex = x - p_hat_x
    ey = y - p_hat_y
    return (
        u_r * c - v_r * s + V_hat_x + k_p * ex,
        u_r * s + v_r * c + V_hat_y + k_p * ey,
        k_c * ex,
        k_c * ey,
    )
