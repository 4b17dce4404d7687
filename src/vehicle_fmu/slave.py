"""Vehicle plant FMU: the underactuated AUV of eqs. (1) and (3).

Inputs are the surge force F and the yaw torque Gamma, held over each
communication step, or ramped with the optional rate inputs F_dot and
Gamma_dot (a first-order hold: F(t) = F + F_dot (t - t_k)); the state (x, y, psi, u, v, r) is integrated across the
step with classical RK4, in ceil(h / max_substep) equal sub-steps.  The model
and its sign conventions are in :mod:`auvsync_core.vehicle_model`.

Current.  The water moves with the current of the parameters
``current_model`` (0 still water, 1 constant, 2 bounded Gauss-Markov speed;
:mod:`auvsync_core.current`) plus the inputs ``current_x``, ``current_y``
[m/s, inertial frame], which any tool can drive (held over each step).  The
plant integrates its velocity through the water (outputs ``u_r``, ``v_r``);
``u``, ``v`` are over ground, as a bottom-locked DVL measures them.  The
initial speeds ``u0``, ``v0`` are through the water.  ``Vc_x``, ``Vc_y``
report the current at the vehicle.

Actuators.  With ``actuator_limits = 1`` the commands F, Gamma are saturated
to [F_min, F_max] and [-Gamma_max, Gamma_max] and pass first-order lags
tau_F, tau_Gamma (0: none); ``F_applied``, ``Gamma_applied`` are what acts on
the hull.  The lag states start at the saturated zero command and are part
of the FMU state.
"""

from __future__ import annotations

import math

from pythonfmu import Fmi2Slave

from auvsync_core import SEED_MAX
from auvsync_core.current import MODELS, CurrentField, CurrentModel, body_components
from auvsync_core.vehicle_model import NO_LIMITS, ActuatorLimits, applied_forces, integrate_linear_inputs, integrate_plant
from auvsync_fmu_support.coefficients import COEFFICIENTS, parameters_of
from auvsync_fmu_support.declare import POSITIVE, Var, enumerated, register
from auvsync_fmu_support.diagnose import ModelError, explain
from auvsync_fmu_support.metadata import AuvsyncMetadata, described

STATE = ("x", "y", "psi", "u_r", "v_r", "r")  # the integrated state (velocities through the water)

VARIABLES = COEFFICIENTS + (
    Var("x0", "parameter", "m", "initial x position in the inertial frame", 0.0),
    Var("y0", "parameter", "m", "initial y position in the inertial frame", 0.0),
    Var("psi0", "parameter", "rad", "initial yaw angle (from the x axis, counter-clockwise)", 0.0),
    Var("u0", "parameter", "m/s", "initial surge speed through the water", 1.0),
    Var("v0", "parameter", "m/s", "initial sway speed through the water", 0.0),
    Var("r0", "parameter", "rad/s", "initial yaw rate", 0.0),
    Var("max_substep", "parameter", "s", "largest RK4 sub-step inside one communication step", 0.01, min=POSITIVE),
    Var("F", "input", "N", "surge force from the thrusters (held over the step)", 0.0),
    Var("Gamma", "input", "N.m", "yaw torque from the thrusters (held over the step)", 0.0),
    Var("F_dot", "input", "N/s", "rate of F over the step: F(t) = F + F_dot (t - t_k); 0 holds F", 0.0),
    Var("Gamma_dot", "input", "N.m/s", "rate of Gamma over the step; 0 holds Gamma", 0.0),
    Var("x", "output", "m", "x position in the inertial frame"),
    Var("y", "output", "m", "y position in the inertial frame"),
    Var("psi", "output", "rad", "yaw angle psi (not wrapped)"),
    Var("u", "output", "m/s", "surge speed u over ground in the body frame", depends_on=("current_x", "current_y")),
    Var("v", "output", "m/s", "sway speed v over ground in the body frame (to the left)", depends_on=("current_x", "current_y")),
    Var("r", "output", "rad/s", "yaw rate r"),
    Var("v_t", "output", "m/s", "total speed over ground sqrt(u^2 + v^2)", min=0.0, depends_on=("current_x", "current_y")),
    Var("beta", "output", "rad", "sideslip angle atan2(v, u) (course over ground minus yaw)", depends_on=("current_x", "current_y")),
) + (
    Var("current_model", "parameter", "1", "current model: 0 still water, 1 constant, 2 bounded Gauss-Markov speed", 0,
        kind="Integer", items=enumerated("none", "constant", "gauss_markov"), type_name="CurrentModel"),
    Var("current_speed", "parameter", "m/s", "current: (mean) speed V_0", 0.0),
    Var("current_direction", "parameter", "rad", "current: direction it flows towards, from the x axis", 0.0),
    Var("current_mu", "parameter", "1/s", "Gauss-Markov: V' + mu V = w", 0.02, min=0.0),
    Var("current_sigma", "parameter", "m/s1.5", "Gauss-Markov: noise intensity sigma of dV = -mu V dt + sigma dW", 0.0, min=0.0),
    Var("current_speed_min", "parameter", "m/s", "Gauss-Markov: least speed", 0.0, min=0.0),
    Var("current_speed_max", "parameter", "m/s", "Gauss-Markov: largest speed", 1.0, min=0.0),
    Var("current_seed", "parameter", "1", "Gauss-Markov: seed of the noise", 0, kind="Integer", quantity="Seed", min=0, max=SEED_MAX),
    Var("current_dt", "parameter", "s", "Gauss-Markov: grid interval (linear between grid points)", 1.0, min=POSITIVE),
    Var("current_shear", "parameter", "1/s", "linear shear: speed gradient along current_shear_direction", 0.0),
    Var("current_shear_direction", "parameter", "rad", "linear shear: direction of the speed gradient", 0.0),
    Var("actuator_limits", "parameter", "1", "0: ideal actuators; 1: saturation and lags below", 0, kind="Integer",
        items=enumerated("ideal", "limited"), type_name="ActuatorLimits"),
    Var("F_min", "parameter", "N", "least surge force", -1.0e6),
    Var("F_max", "parameter", "N", "largest surge force", 1.0e6),
    Var("Gamma_max", "parameter", "N.m", "largest yaw torque magnitude", 1.0e6, min=0.0),
    Var("tau_F", "parameter", "s", "time constant of the thrust lag (0: none)", 0.0, min=0.0),
    Var("tau_Gamma", "parameter", "s", "time constant of the torque lag (0: none)", 0.0, min=0.0),
    Var("current_x", "input", "m/s", "current added to the model's, x component (inertial frame)", 0.0),
    Var("current_y", "input", "m/s", "current added to the model's, y component (inertial frame)", 0.0),
    Var("u_r", "output", "m/s", "surge speed through the water u - u_c"),
    Var("v_r", "output", "m/s", "sway speed through the water v - v_c"),
    Var("Vc_x", "output", "m/s", "current at the vehicle, x component (model + inputs)", depends_on=("current_x",)),
    Var("Vc_y", "output", "m/s", "current at the vehicle, y component (model + inputs)", depends_on=("current_y",)),
    Var("F_applied", "output", "N", "surge force acting on the hull (after saturation and lag)", depends_on=("F",)),
    Var("Gamma_applied", "output", "N.m", "yaw torque acting on the hull (after saturation and lag)", depends_on=("Gamma",)),
)

CURRENT_MODELS = ("none",) + MODELS


class AuvsyncVehicle(AuvsyncMetadata, Fmi2Slave):
    """Underactuated AUV in the horizontal plane (Xiang et al. 2012, eqs. (1), (3))."""

    description = described("Underactuated AUV plant, horizontal plane, REMUS 100 coefficients by default")

    lazy_outputs = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._dirty = False
        self._stale = True
        self._in_init = False
        register(self, VARIABLES)
        self._params = None
        self._limits = NO_LIMITS
        self._field = None
        self._t = 0.0
        self._F_a = 0.0
        self._G_a = 0.0

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):  # (FMI 3: the start time only)
        self._t = float(start_time)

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
        if self._field is None and self.current_x == self.Vc_x and self.current_y == self.Vc_y:
            # no current model and the current inputs unchanged: only the commands may have moved
            self.F_applied, self.Gamma_applied = applied_forces(self._F_a, self._G_a, self.F, self.Gamma, self._limits)
        else:
            self._update_derived()  # u, v follow the current inputs
        self._dirty = False

    def _start_state(self):
        self._stale = False
        self._configure()
        if not self.max_substep > 0.0:
            raise ValueError(f"max_substep must be > 0, got {self.max_substep!r}")
        self.x, self.y, self.psi = self.x0, self.y0, self.psi0
        self.u_r, self.v_r, self.r = self.u0, self.v0, self.r0
        self._F_a, self._G_a = self._limits.saturate(0.0, 0.0)
        self._update_derived()

    def _configure(self):
        self._params = self._parameters()
        if self.actuator_limits == 1:
            self._limits = ActuatorLimits(F_min=self.F_min, F_max=self.F_max, Gamma_max=self.Gamma_max,
                                          tau_F=self.tau_F, tau_Gamma=self.tau_Gamma)
        else:
            self._limits = NO_LIMITS
        if self.current_model == 0:
            self._field = None
        else:
            self._field = CurrentField(CurrentModel(
                speed=self.current_speed, direction=self.current_direction, model=CURRENT_MODELS[self.current_model],
                mu=self.current_mu, sigma=self.current_sigma, speed_min=self.current_speed_min,
                speed_max=self.current_speed_max, seed=int(self.current_seed), dt=self.current_dt,
                shear=self.current_shear, shear_direction=self.current_shear_direction,
            ))

    def _current(self, t, x, y):
        """The current at (t, x, y): the model's plus the (held) inputs."""
        if self._field is None:
            return self.current_x, self.current_y
        V_cx, V_cy = self._field.velocity(t, x, y)
        return V_cx + self.current_x, V_cy + self.current_y

    def _update_derived(self):
        self.Vc_x, self.Vc_y = self._current(self._t, self.x, self.y)
        if self.Vc_x == 0.0 and self.Vc_y == 0.0:
            u, v = self.u_r, self.v_r  # still water: over ground is through the water
        else:
            u_c, v_c = body_components(self.Vc_x, self.Vc_y, self.psi)
            u, v = self.u_r + u_c, self.v_r + v_c
        self.u, self.v = u, v
        self.v_t = (u * u + v * v) ** 0.5
        self.beta = math.atan2(v, u)
        self.F_applied, self.Gamma_applied = applied_forces(self._F_a, self._G_a, self.F, self.Gamma, self._limits)

    def do_step(self, current_time, step_size):
        still = self._field is None and self.current_x == 0.0 and self.current_y == 0.0 and self._limits is NO_LIMITS
        start = (self.x, self.y, self.psi, self.u_r, self.v_r, self.r)
        try:
            if still:  # still water, ideal actuators: eq. (3) as it always was
                state = integrate_linear_inputs(
                    start, self.F, self.F_dot, self.Gamma, self.Gamma_dot, self._params, step_size, self.max_substep
                )
            else:
                state = integrate_plant(
                    start + (self._F_a, self._G_a), current_time, self.F, self.F_dot, self.Gamma, self.Gamma_dot, self._params,
                    step_size, self.max_substep, self._limits, self._current,
                )
            finite = math.isfinite(state[0] + state[1] + state[2] + state[3] + state[4] + state[5])
        except (ArithmeticError, ValueError) as err:
            raise ModelError(self._explain("integrating the state", current_time, step_size, start, err)) from None
        if not finite:
            # e.g. a sampled loop gone unstable (the paper's law in a strong current, h too large)
            raise ModelError(self._explain("integrating the state (it became non-finite)", current_time, step_size, state[:6]))
        self.x, self.y, self.psi, self.u_r, self.v_r, self.r = state[:6]
        if not still:
            self._F_a, self._G_a = state[6], state[7]
        self._t = current_time + step_size
        self._update_derived()
        self._dirty = False  # every output is now that of the new state and the inputs held
        return True

    def _explain(self, what, t, h, state, cause=None):
        """Which quantity made a step fail: the state (at the start, or as computed) and the inputs."""
        quantities = list(zip(STATE, state)) + [("F", self.F), ("Gamma", self.Gamma), ("F_dot", self.F_dot), ("Gamma_dot", self.Gamma_dot)]
        return explain(self.instance_name, f"{what} over [{t:g}, {t + h:g}] s", t, quantities, cause)

    _INTERNAL = ("_F_a", "_G_a", "_t")

    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        for name in self._INTERNAL:
            state[name] = getattr(self, name)
        state["_current_cache"] = None if self._field is None else self._field.state()
        return state

    def _set_fmu_state(self, state):
        # Every state is a registered variable or an internal listed above;
        # the parameter objects are rebuilt from the restored parameters.
        state = dict(state)
        cache = state.pop("_current_cache", None)
        super()._set_fmu_state(state)
        self._configure()
        if cache is not None and self._field is not None:
            self._field.set_state(cache)
        self._update_derived()

    def _parameters(self):
        return parameters_of(self)
