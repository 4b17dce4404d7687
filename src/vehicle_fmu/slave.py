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

from auvsync_core.vehicle_model import integrate_linear_inputs
from fmu_support.coefficients import COEFFICIENTS, parameters_of
from fmu_support.declare import Var, register
from fmu_support.diagnose import ModelError, explain
from fmu_support.metadata import AuvsyncMetadata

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


class AuvsyncVehicle(AuvsyncMetadata, Fmi2Slave):
    """Underactuated AUV in the horizontal plane (Xiang et al. 2012, eqs. (1), (3))."""

    description = "Underactuated AUV plant, horizontal plane, REMUS 100 coefficients by default"

    lazy_outputs = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._dirty = False
        self._stale = True
        self._in_init = False
        register(self, VARIABLES)
        self._params = None

    def enter_initialization_mode(self):
        self._in_init = True
        self._start_state()

    def exit_initialization_mode(self):
        self._in_init = False
        self._start_state()

    def _refresh(self):
        # outputs are the state; only parameters set during initialisation mode change them
        if self._stale and self._in_init:
            self._start_state()
        self._dirty = False

    def _start_state(self):
        self._stale = False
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
        start = (self.x, self.y, self.psi, self.u, self.v, self.r)
        try:
            state = integrate_linear_inputs(
                start, self.F, self.F_dot, self.Gamma, self.Gamma_dot, self._params, step_size, self.max_substep
            )
            finite = math.isfinite(state[0] + state[1] + state[2] + state[3] + state[4] + state[5])
        except (ArithmeticError, ValueError) as err:
            raise ModelError(self._explain("integrating the state", current_time, step_size, start, err)) from None
        if not finite:
            raise ModelError(self._explain("integrating the state (it became non-finite)", current_time, step_size, state))
        self.x, self.y, self.psi, self.u, self.v, self.r = state
        self._update_derived()
        return True

    def _explain(self, what, t, h, state, cause=None):
        """Which quantity made a step fail: the state (at the start, or as computed) and the inputs."""
        quantities = list(zip(STATE, state)) + [("F", self.F), ("Gamma", self.Gamma), ("F_dot", self.F_dot), ("Gamma_dot", self.Gamma_dot)]
        return explain(self.instance_name, f"{what} over [{t:g}, {t + h:g}] s", t, quantities, cause)

    def _set_fmu_state(self, state):
        # Every state is a registered variable; the parameter object is
        # rebuilt from the restored coefficients.
        super()._set_fmu_state(state)
        self._params = self._parameters()

    def _parameters(self):
        return parameters_of(self)
