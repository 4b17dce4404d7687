"""Horizontal-plane model of an underactuated AUV: eqs. (1) and (3) of
Xiang, Liu, Lapierre, Jouvencel, "Synchronized path following control of
multiple homogenous underactuated AUVs", J. Syst. Sci. Complex. 25 (2012).

Frames and signs (stated once, here)
------------------------------------
* Inertial frame {I}: x, y in metres, yaw psi in radians measured from the
  x axis towards the y axis (counter-clockwise positive when y points left
  of x).  Body frame {B}: surge u along the vehicle's axis, sway v to its
  left, yaw rate r = psi'.
* Kinematics (eq. (1) written in body velocities):
  x' = u cos psi - v sin psi,  y' = u sin psi + v cos psi,  psi' = r.
* Dynamics (eq. (3) with the garbled line read as m_ur = m - Y_ur; see
  ``shared/SCIENCE.md``).  Hydrodynamic coefficients carry their own sign and
  appear with a plus sign on the right-hand side, as in Prestero (2001):

      m_u u' = F     + X_u|u| u|u| + X_vv v^2
      m_v v' = -m_ur u r + Y_uv u v + Y_v|v| v|v|
      m_r r' = Gamma + N_uv u v + N_v|v| v|v| + N_ur u r + N_r|r| r|r|

  with m_u = m - X_udot, m_v = m - Y_vdot, m_r = I_z - N_rdot, m_ur = m - Y_ur.
  The paper's damping terms are therefore d_u = -(X_u|u| u|u| + X_vv v^2),
  d_v = -(Y_uv u v + Y_v|v| v|v|), d_r = -(N_uv u v + ... + N_r|r| r|r|), and
  eq. (3) reads F = m_u u' + d_u, 0 = m_v v' + m_ur u r + d_v,
  Gamma = m_r r' + d_r.

Inputs are the surge force F [N] and the yaw torque Gamma [N m]; there is no
sway actuator.  This module imports nothing outside the standard library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from .ops import SCALAR

#: the frames and signs above in one sentence, for the FMUs' model descriptions (all three FMUs state these)
FRAMES = (
    "Frames: inertial x, y [m] in the horizontal plane, yaw psi [rad] from the x axis towards the y axis "
    "(counter-clockwise when y points left of x); body frame: surge u along the vehicle's axis, "
    "sway v to its left, yaw rate r = psi'."
)


@dataclass(frozen=True)
class VehicleParameters:
    """Rigid-body and hydrodynamic coefficients of one vehicle (SI units)."""

    name: str
    #: mass [kg]
    m: float
    #: moment of inertia about the vertical axis [kg m^2]
    I_z: float
    #: surge added mass derivative X_udot [kg]
    X_udot: float
    #: sway added mass derivative Y_vdot [kg]
    Y_vdot: float
    #: yaw added inertia derivative N_rdot [kg m^2]
    N_rdot: float
    #: quadratic surge drag X_u|u| [kg/m]
    X_uabsu: float
    #: sway-speed-squared surge term X_vv [kg/m]
    X_vv: float
    #: sway force from body lift / fin lift, Y_uv [kg/m]
    Y_uv: float
    #: quadratic cross-flow sway drag Y_v|v| [kg/m]
    Y_vabsv: float
    #: combined added-mass cross term and fin lift in sway, Y_ur [kg/rad]
    Y_ur: float
    #: Munk moment and fin lift in yaw, N_uv [kg]
    N_uv: float
    #: quadratic cross-flow yaw moment N_v|v| [kg]
    N_vabsv: float
    #: yaw damping proportional to speed N_ur [kg m/rad]
    N_ur: float
    #: quadratic yaw damping N_r|r| [kg m^2/rad^2]
    N_rabsr: float
    #: vehicle length l [m] (used by the guidance look-ahead, eq. (5))
    length: float

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "name":
                continue
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ValueError(f"vehicle parameter {f.name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"vehicle parameter {f.name} must be finite, got {value!r}")
        for positive in ("m", "I_z", "length"):
            if getattr(self, positive) <= 0.0:
                raise ValueError(f"vehicle parameter {positive} must be > 0, got {getattr(self, positive)!r}")
        for mass_name, mass in (("m_u", self.m_u), ("m_v", self.m_v), ("m_r", self.m_r)):
            if mass <= 0.0:
                raise ValueError(f"vehicle parameters give {mass_name} = {mass!r} <= 0 (check m/I_z and the added mass)")
        if not self.m_ur < self.m_v:
            # The torque law solves r' from r_d', whose sideslip term carries
            # m_ur u^2 / (m_v v_t^2) r'; it is solvable for every state only if
            # m_ur < m_v ("stern dominant" vehicle, Section 2.2.3 of the paper).
            raise ValueError(
                f"vehicle parameters give m_ur = m - Y_ur = {self.m_ur!r} >= m_v = m - Y_vdot = {self.m_v!r}: "
                "a bow-dominant vehicle is not supported by the torque law"
            )

    @property
    def m_u(self) -> float:
        """Surge mass m - X_udot [kg]."""
        return self.m - self.X_udot

    @property
    def m_v(self) -> float:
        """Sway mass m - Y_vdot [kg]."""
        return self.m - self.Y_vdot

    @property
    def m_r(self) -> float:
        """Yaw inertia I_z - N_rdot [kg m^2]."""
        return self.I_z - self.N_rdot

    @property
    def m_ur(self) -> float:
        """Sway coupling mass m - Y_ur [kg]."""
        return self.m - self.Y_ur

    def coefficients(self) -> dict[str, float]:
        """Every numeric coefficient by name (the FMU parameter set)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "name"}


#: REMUS 100, from T. Prestero, "Verification of a six-degree of freedom
#: simulation model for the REMUS autonomous underwater vehicle", MSc thesis,
#: MIT/WHOI, 2001 (Tables 4.x of the thesis, as collected in
#: ``shared/SCIENCE.md``), mapped onto the horizontal-plane structure above.
#: Public copies of the thesis table disagree on Y_v|v| (-131 vs -1310) and on
#: N_r|r| (-9.4 vs -94); the values here are the thesis's as most copies give
#: them.  X_vv is not in that table and is zero.
REMUS100_PRESTERO2001 = VehicleParameters(
    name="REMUS100_PRESTERO2001",
    m=30.51,  # kg, Prestero (2001)
    I_z=3.45,  # kg m^2, Prestero (2001)
    X_udot=-0.93,  # kg, Prestero (2001)
    Y_vdot=-35.5,  # kg, Prestero (2001)
    N_rdot=-4.88,  # kg m^2, Prestero (2001)
    X_uabsu=-1.62,  # kg/m, Prestero (2001)
    X_vv=0.0,  # kg/m, not modelled in the source table
    Y_uv=-28.6,  # kg/m, Prestero (2001)
    Y_vabsv=-1310.0,  # kg/m, Prestero (2001); some copies give -131
    Y_ur=5.22,  # kg/rad, Prestero (2001)
    N_uv=-24.0,  # kg, Prestero (2001)
    N_vabsv=-3.18,  # kg, Prestero (2001)
    N_ur=-2.00,  # kg m/rad, Prestero (2001)
    N_rabsr=-94.0,  # kg m^2/rad^2, Prestero (2001); some copies give -9.4
    length=1.33,  # m, Prestero (2001)
)

#: Parameter sets selectable by name (scenarios may also give every field).
PARAMETER_SETS: dict[str, VehicleParameters] = {REMUS100_PRESTERO2001.name: REMUS100_PRESTERO2001}


def surge_damping(u: float, v: float, p: VehicleParameters) -> float:
    """d_u of eq. (3) [N]: F = m_u u' + d_u."""
    return -(p.X_uabsu * u * abs(u) + p.X_vv * v * v)


def sway_damping(u: float, v: float, p: VehicleParameters) -> float:
    """d_v of eq. (3) [N]: 0 = m_v v' + m_ur u r + d_v."""
    return -(p.Y_uv * u * v + p.Y_vabsv * v * abs(v))


def yaw_damping(u: float, v: float, r: float, p: VehicleParameters) -> float:
    """d_r of eq. (3) [N m]: Gamma = m_r r' + d_r."""
    return -(p.N_uv * u * v + p.N_vabsv * v * abs(v) + p.N_ur * u * r + p.N_rabsr * r * abs(r))


def accelerations(u: float, v: float, r: float, F: float, Gamma: float, p: VehicleParameters):
    """(u', v', r') of eq. (3) for surge force F [N] and yaw torque Gamma [N m]."""
    u_dot = (F - surge_damping(u, v, p)) / p.m_u
    v_dot = -(p.m_ur * u * r + sway_damping(u, v, p)) / p.m_v
    r_dot = (Gamma - yaw_damping(u, v, r, p)) / p.m_r
    return u_dot, v_dot, r_dot


def state_derivative(state, F: float, Gamma: float, p: VehicleParameters, ops=SCALAR):
    """Time derivative of the state (x, y, psi, u, v, r): eqs. (1) and (3).

    Works on floats, or on numpy arrays (one element per vehicle) with
    ``ops=array_ops()``.
    """
    _, _, psi, u, v, r = state
    c = ops.cos(psi)
    s = ops.sin(psi)
    u_dot, v_dot, r_dot = accelerations(u, v, r, F, Gamma, p)
    return (u * c - v * s, u * s + v * c, r, u_dot, v_dot, r_dot)


def integrate_held_inputs(state, F: float, Gamma: float, p: VehicleParameters, h: float, max_substep: float):
    """Advance the state over a communication step h with inputs held.

    The step is split into ceil(h / max_substep) equal RK4 sub-steps.
    """
    return integrate_linear_inputs(state, F, 0.0, Gamma, 0.0, p, h, max_substep)


def integrate_linear_inputs(state, F, F_dot, Gamma, Gamma_dot, p: VehicleParameters, h: float, max_substep: float):
    """Advance the state over a step h with inputs F + F_dot tau, Gamma + Gamma_dot tau (tau in [0, h]).

    ceil(h / max_substep) equal RK4 sub-steps, each evaluating the inputs at
    its stage times, so the integration stays fourth order in the sub-step.
    With F_dot = Gamma_dot = 0 this is a zero-order hold.
    """
    if h <= 0.0:
        return tuple(state)
    n = max(1, math.ceil(h / max_substep - 1e-9))
    dt = h / n
    half = 0.5 * dt
    h6 = dt / 6.0
    for i in range(n):
        tau = i * dt
        F0, G0 = F + F_dot * tau, Gamma + Gamma_dot * tau
        Fm, Gm = F0 + F_dot * half, G0 + Gamma_dot * half
        F1, G1 = F0 + F_dot * dt, G0 + Gamma_dot * dt
        k1 = state_derivative(state, F0, G0, p)
        k2 = state_derivative(tuple(x + half * k for x, k in zip(state, k1)), Fm, Gm, p)
        k3 = state_derivative(tuple(x + half * k for x, k in zip(state, k2)), Fm, Gm, p)
        k4 = state_derivative(tuple(x + dt * k for x, k in zip(state, k3)), F1, G1, p)
        state = tuple(x + h6 * (a + 2.0 * b + 2.0 * c + d) for x, a, b, c, d in zip(state, k1, k2, k3, k4))
    return state


# --- the sea and the actuators (issue 8) --------------------------------------
#
# Current.  With a current V_c (inertial, see :mod:`auvsync_core.current`) the
# hydrodynamic terms act on the velocity relative to the water,
# nu_r = nu - nu_c, and the kinematics on the velocity over ground, nu
# (Fossen, Handbook of Marine Craft Hydrodynamics and Motion Control, 2011,
# Sec. 10.3: for an irrotational current the rigid-body terms can be written
# in nu_r as well, so eq. (3) holds with (u, v) replaced by (u_r, v_r)).
# The plant integrates the water-relative state (x, y, psi, u_r, v_r, r):
#
#     x' = u_r cos psi - v_r sin psi + V_cx,  y' = u_r sin psi + v_r cos psi + V_cy,
#     (u_r', v_r', r') = accelerations(u_r, v_r, r, F, Gamma)  (eq. (3) in nu_r),
#
# and reports u = u_r + u_c, v = v_r + v_c.  A slowly varying current's own
# rate nu_c' is neglected in the dynamics (the usual model).  In still water
# every added term is an exact +0.0, so results are identical to eq. (3).
#
# Actuators.  The commanded force and torque are saturated, F in
# [F_min, F_max], |Gamma| <= Gamma_max, and pass first-order lags
# tau_F F_a' = sat(F) - F_a, tau_Gamma Gamma_a' = sat(Gamma) - Gamma_a
# (tau = 0: no lag, F_a = sat(F)).  A lag is linear: over one RK4 sub-step
# of length dt its input is taken linear between the saturated commands at
# the sub-step's ends, c(s) = c_0 + c_1 s, and the lag follows its exact
# solution (:func:`lag_response`), which the hull's RK4 stages sample at
# s = 0, dt/2, dt.  It is stable for every tau > 0, however short against dt
# (RK4 on the lag itself diverges once dt / tau > 2.79 and, clipped, pins
# the lag state at the far bound).  With the command held this is exact;
# with a ramp that crosses a bound inside a sub-step it is the lag of the
# chord.  The lag states are clipped to the limits after every sub-step (a
# no-op up to rounding: the lag of a bounded input stays in its bounds).


@dataclass(frozen=True)
class ActuatorLimits:
    """Saturation and first-order lags of the surge force and the yaw torque."""

    #: least and largest surge force [N]
    F_min: float = -math.inf
    F_max: float = math.inf
    #: largest yaw torque magnitude [N m]
    Gamma_max: float = math.inf
    #: time constants of the thrust and torque lags [s] (0: no lag)
    tau_F: float = 0.0
    tau_Gamma: float = 0.0
    name: str = ""

    def __post_init__(self) -> None:
        for name in ("F_min", "F_max", "Gamma_max", "tau_F", "tau_Gamma"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
                raise ValueError(f"limit {name} must be a number, got {value!r}")
        if not self.F_min < self.F_max:
            raise ValueError(f"limits need F_min < F_max, got F_min = {self.F_min!r}, F_max = {self.F_max!r}")
        if not self.F_max > 0.0:
            raise ValueError(f"limit F_max must be > 0 (the vehicle must be able to move forward), got {self.F_max!r}")
        if not self.Gamma_max > 0.0:
            raise ValueError(f"limit Gamma_max must be > 0, got {self.Gamma_max!r}")
        for name in ("tau_F", "tau_Gamma"):
            if not 0.0 <= getattr(self, name) < math.inf:
                raise ValueError(f"limit {name} must be >= 0 and finite, got {getattr(self, name)!r}")

    def saturate(self, F, Gamma):
        """(sat(F), sat(Gamma))."""
        F = self.F_min if F < self.F_min else (self.F_max if F > self.F_max else F)
        G = -self.Gamma_max if Gamma < -self.Gamma_max else (self.Gamma_max if Gamma > self.Gamma_max else Gamma)
        return F, G


#: No saturation, no lag: the paper's actuators.
NO_LIMITS = ActuatorLimits(name="none")

#: REMUS 100.  Sources disagree by 2-7x (``shared/SCIENCE.md`` section 5);
#: these values are chosen to be consistent with the Prestero (2001)
#: coefficients the plant uses:
#: * F_max = 8.6 N: the net thrust that holds the vendor's top speed of about
#:   2.3 m/s against Prestero's drag X_u|u| = -1.62 kg/m (1.62 * 2.3^2).
#:   Fossen's REMUS 100 model gives a gross thrust of about 74 N at 1.5 m/s
#:   (116 N at bollard) against its own, larger resistance: not comparable.
#: * F_min = 0 N: the propeller is run forward only (CHOICE; Prestero's
#:   thrust law T = 6.279e-4 n|n| would allow reverse thrust).
#: * Gamma_max = 3.6 N m: Prestero's rudder coefficient N_uu_delta_r =
#:   -6.15 kg/rad at 1.5 m/s and 15 deg rudder.  Fossen's model gives 1.6 N m
#:   at 1.5 m/s (4.5 N m at 2.5 m/s).  A fin's moment grows with u^2; a fixed
#:   bound is the value at the cruise speed 1.5 m/s.
#: * tau_F = 1 s (propeller) and tau_Gamma = 0.1 s (rudder): Fossen's model.
REMUS100_LIMITS = ActuatorLimits(F_min=0.0, F_max=8.6, Gamma_max=3.6, tau_F=1.0, tau_Gamma=0.1, name="REMUS100")

#: Limit presets selectable by name.
LIMIT_PRESETS: dict[str, ActuatorLimits] = {"REMUS100": REMUS100_LIMITS}


def relative_state_derivative(state, F, Gamma, p: VehicleParameters, V_cx, V_cy, ops=SCALAR):
    """Derivative of the water-relative state (x, y, psi, u_r, v_r, r) in a current (V_cx, V_cy)."""
    _, _, psi, u_r, v_r, r = state
    c = ops.cos(psi)
    s = ops.sin(psi)
    u_dot, v_dot, r_dot = accelerations(u_r, v_r, r, F, Gamma, p)
    return (u_r * c - v_r * s + V_cx, u_r * s + v_r * c + V_cy, r, u_dot, v_dot, r_dot)


def lag_response(x0, c0, c1, tau_c, s):
    """x(s) of the lag tau_c x' = c0 + c1 s - x with x(0) = x0 (tau_c > 0), exactly:

        x(s) = x0 + (x0 - c0 + tau_c c1) (exp(-s / tau_c) - 1) + c1 s,

    with exp(.) - 1 as expm1, accurate for s << tau_c too.
    """
    return x0 + (x0 - c0 + tau_c * c1) * math.expm1(-s / tau_c) + c1 * s


def substep_forces(F_a, Gamma_a, S0, S1, S, s, dt, limits: ActuatorLimits):
    """What acts on the hull at time s of a sub-step of length dt.

    ``S0``, ``S1``, ``S``: the saturated commands (F, Gamma) at the sub-step's
    start, its end and at s; (F_a, Gamma_a): the lag states at its start.  A
    channel with a lag gives :func:`lag_response` to the chord from S0 to S1,
    one without gives the saturated command S.
    """
    if limits.tau_F > 0.0:
        F_app = lag_response(F_a, S0[0], (S1[0] - S0[0]) / dt, limits.tau_F, s)
    else:
        F_app = S[0]
    if limits.tau_Gamma > 0.0:
        G_app = lag_response(Gamma_a, S0[1], (S1[1] - S0[1]) / dt, limits.tau_Gamma, s)
    else:
        G_app = S[1]
    return F_app, G_app


def applied_forces(F_a, Gamma_a, F_cmd, Gamma_cmd, limits: ActuatorLimits):
    """What acts on the hull: the lag state, or the saturated command where there is no lag."""
    if limits is NO_LIMITS:  # (what the lines below give then: the commands themselves)
        return F_cmd, Gamma_cmd
    F_s, G_s = limits.saturate(F_cmd, Gamma_cmd)
    return (F_a if limits.tau_F > 0.0 else F_s), (Gamma_a if limits.tau_Gamma > 0.0 else G_s)


def integrate_plant(state, t0, F, F_dot, Gamma, Gamma_dot, p: VehicleParameters, h, max_substep,
                    limits: ActuatorLimits = NO_LIMITS, current=None):
    """Advance the plant (x, y, psi, u_r, v_r, r, F_a, Gamma_a) over [t0, t0 + h].

    Commands F + F_dot tau, Gamma + Gamma_dot tau (tau in [0, h]) as in
    :func:`integrate_linear_inputs`; ``current(t, x, y) -> (V_cx, V_cy)``
    (None: still water).  RK4 in ceil(h / max_substep) equal sub-steps, with
    the current and the forces evaluated at the stage times and positions;
    the lags follow their exact solution over each sub-step
    (:func:`substep_forces`).
    """
    if h <= 0.0:
        return tuple(state)
    n = max(1, math.ceil(h / max_substep - 1e-9))
    dt = h / n
    half = 0.5 * dt
    h6 = dt / 6.0

    lags = limits.tau_F > 0.0 or limits.tau_Gamma > 0.0

    def deriv(z, t, forces):
        V_cx, V_cy = (0.0, 0.0) if current is None else current(t, z[0], z[1])
        return relative_state_derivative(z, forces[0], forces[1], p, V_cx, V_cy)

    z = tuple(state[:6])
    F_a, G_a = state[6], state[7]
    for i in range(n):
        tau = i * dt
        t = t0 + tau
        # the commands at the stage times, computed as integrate_linear_inputs does
        F0, G0 = F + F_dot * tau, Gamma + Gamma_dot * tau
        Fm, Gm = F0 + F_dot * half, G0 + Gamma_dot * half
        F1, G1 = F0 + F_dot * dt, G0 + Gamma_dot * dt
        S0, Sm, S1 = limits.saturate(F0, G0), limits.saturate(Fm, Gm), limits.saturate(F1, G1)
        A0 = substep_forces(F_a, G_a, S0, S1, S0, 0.0, dt, limits)
        Am = substep_forces(F_a, G_a, S0, S1, Sm, half, dt, limits)
        A1 = substep_forces(F_a, G_a, S0, S1, S1, dt, dt, limits)
        k1 = deriv(z, t, A0)
        k2 = deriv(tuple(x + half * k for x, k in zip(z, k1)), t + half, Am)
        k3 = deriv(tuple(x + half * k for x, k in zip(z, k2)), t + half, Am)
        k4 = deriv(tuple(x + dt * k for x, k in zip(z, k3)), t + dt, A1)
        z = tuple(x + h6 * (a + 2.0 * b + 2.0 * c + d) for x, a, b, c, d in zip(z, k1, k2, k3, k4))
        if lags:
            F_a = A1[0] if limits.tau_F > 0.0 else F_a
            G_a = A1[1] if limits.tau_Gamma > 0.0 else G_a
            F_a = min(max(F_a, limits.F_min), limits.F_max)
            G_a = min(max(G_a, -limits.Gamma_max), limits.Gamma_max)
    return z + (F_a, G_a)
