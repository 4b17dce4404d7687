"""Vehicle plant FMU: the underactuated AUV of eqs. (1) and (3).

Inputs are the surge force F and the yaw torque Gamma, held over each
communication step, or ramped with the optional rate inputs F_dot and
Gamma_dot (a first-order hold: F(t) = F + F_dot (t - t_k)); the state (x, y, psi, u, v, r) is integrated across the
step with classical RK4, in ceil(h / max_substep) equal sub-steps.  The model
and its sign conventions are in :mod:`auvsync_core.vehicle_model`.
"""

from __future__ import annotations

import math

from pythonfmu import Fmi2Slave

from auvsync_core.vehicle_model import REMUS100_PRESTERO2001, VehicleParameters, integrate_linear_inputs
from fmu_support.declare import Var, register

_P = REMUS100_PRESTERO2001

#: Model coefficients as FMU parameters (defaults: REMUS 100, Prestero 2001).
COEFFICIENTS = (
    Var("m", "parameter", "kg", "mass m (default REMUS 100, Prestero 2001)", _P.m, min=0.0),
    Var("I_z", "parameter", "kg.m2", "moment of inertia about the vertical axis I_z", _P.I_z, min=0.0),
    Var("X_udot", "parameter", "kg", "surge added mass derivative X_udot", _P.X_udot),
    Var("Y_vdot", "parameter", "kg", "sway added mass derivative Y_vdot", _P.Y_vdot),
    Var("N_rdot", "parameter", "kg.m2", "yaw added inertia derivative N_rdot", _P.N_rdot),
    Var("X_uabsu", "parameter", "kg/m", "quadratic surge drag X_u|u|", _P.X_uabsu),
    Var("X_vv", "parameter", "kg/m", "sway-speed-squared surge term X_vv", _P.X_vv),
    Var("Y_uv", "parameter", "kg/m", "sway force from body and fin lift Y_uv", _P.Y_uv),
    Var("Y_vabsv", "parameter", "kg/m", "quadratic cross-flow sway drag Y_v|v|", _P.Y_vabsv),
    Var("Y_ur", "parameter", "kg/rad", "added-mass cross term and fin lift in sway Y_ur", _P.Y_ur),
    Var("N_uv", "parameter", "kg", "Munk moment and fin lift in yaw N_uv", _P.N_uv),
    Var("N_vabsv", "parameter", "kg", "quadratic cross-flow yaw moment N_v|v|", _P.N_vabsv),
    Var("N_ur", "parameter", "kg.m/rad", "speed-proportional yaw damping N_ur", _P.N_ur),
    Var("N_rabsr", "parameter", "kg.m2/rad2", "quadratic yaw damping N_r|r|", _P.N_rabsr),
    Var("length", "parameter", "m", "vehicle length l", _P.length, min=0.0),
)

STATE = ("x", "y", "psi", "u", "v", "r")

VARIABLES = COEFFICIENTS + (
    Var("x0", "parameter", "m", "initial x position in the inertial frame", 0.0),
    Var("y0", "parameter", "m", "initial y position in the inertial frame", 0.0),
    Var("psi0", "parameter", "rad", "initial yaw angle (from the x axis, counter-clockwise)", 0.0),
    Var("u0", "parameter", "m/s", "initial surge speed", 1.0),
    Var("v0", "parameter", "m/s", "initial sway speed", 0.0),
    Var("r0", "parameter", "rad/s", "initial yaw rate", 0.0),
    Var("max_substep", "parameter", "s", "largest RK4 sub-step inside one communication step", 0.01, min=0.0),
    Var("F", "input", "N", "surge force from the thrusters (held over the step)", 0.0),
    Var("Gamma", "input", "N.m", "yaw torque from the thrusters (held over the step)", 0.0),
    Var("F_dot", "input", "N/s", "rate of F over the step: F(t) = F + F_dot (t - t_k); 0 holds F", 0.0),
    Var("Gamma_dot", "input", "N.m/s", "rate of Gamma over the step; 0 holds Gamma", 0.0),
    Var("x", "output", "m", "x position in the inertial frame"),
    Var("y", "output", "m", "y position in the inertial frame"),
    Var("psi", "output", "rad", "yaw angle psi (not wrapped)"),
    Var("u", "output", "m/s", "surge speed u in the body frame"),
    Var("v", "output", "m/s", "sway speed v in the body frame (to the left)"),
    Var("r", "output", "rad/s", "yaw rate r"),
    Var("v_t", "output", "m/s", "total speed sqrt(u^2 + v^2)", min=0.0),
    Var("beta", "output", "rad", "sideslip angle atan2(v, u)"),
)


class AuvsyncVehicle(Fmi2Slave):
    """Underactuated AUV in the horizontal plane (Xiang et al. 2012, eqs. (1), (3))."""

    author = "auvsync developers"
    description = "Underactuated AUV plant, horizontal plane, REMUS 100 coefficients by default"
    license = "MIT"
    copyright = "Copyright (c) 2026 auvsync developers"
    version = "0.1.0"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        register(self, VARIABLES)
        self._params = None

    def enter_initialization_mode(self):
        self._start_state()

    def exit_initialization_mode(self):
        self._start_state()

    def _start_state(self):
        self._params = self._parameters()
        if not self.max_substep > 0.0:
            raise ValueError(f"max_substep must be > 0, got {self.max_substep!r}")
        self.x, self.y, self.psi = self.x0, self.y0, self.psi0
        self.u, self.v, self.r = self.u0, self.v0, self.r0
        self._update_derived()

    def _update_derived(self):
        u, v = self.u, self.v
        self.v_t = (u * u + v * v) ** 0.5
        self.beta = math.atan2(v, u)

    def do_step(self, current_time, step_size):
        state = (self.x, self.y, self.psi, self.u, self.v, self.r)
        state = integrate_linear_inputs(
            state, self.F, self.F_dot, self.Gamma, self.Gamma_dot, self._params, step_size, self.max_substep
        )
        self.x, self.y, self.psi, self.u, self.v, self.r = state
        self._update_derived()
        return True

    def _set_fmu_state(self, state):
        # Every state is a registered variable; the parameter object is
        # rebuilt from the restored coefficients.
        super()._set_fmu_state(state)
        self._params = self._parameters()

    def _parameters(self):
        return VehicleParameters(name="fmu", **{v.name: getattr(self, v.name) for v in COEFFICIENTS})
