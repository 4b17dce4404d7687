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
