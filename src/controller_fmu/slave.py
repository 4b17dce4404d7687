"""Path-following controller FMU: eqs. (4)-(18) of Xiang et al. (2012).

A sampled-data controller.  Its outputs are computed from the inputs set at
a communication point (the vehicle's state there, the desired speed and its
derivative) and from the virtual target's parameter lambda at that point;
they are held over the following step (direct feedthrough, evaluated when an
output is first read after new inputs, or at the start of ``doStep``).
Outputs of the virtual target alone (lam, s, xi, path_ratio) have no
feedthrough and are updated at the end of every step.

Command hold.  A zero-order hold of F and Gamma makes the co-simulation
first order in h, with a large constant in the fast turns at the start of a
run.  With ``command_hold = 1`` (default) the controller also outputs the
slopes of F and Gamma between the last two samples, F_dot = (F_k - F_k-1)/h,
and a vehicle FMU that takes them ramps its inputs over the step (a
predictive first-order hold); connect F_dot and Gamma_dot to get it, or
leave them unconnected for a zero-order hold.
``doStep`` then advances the virtual target (lambda, s and xi) with the
rates of that sample and of the previous one (two-step Adams-Bashforth;
explicit Euler on the first step).

Current compensation (``current_compensation``): 0 none (the paper's law,
still water assumed); 1 feedforward of a known current, the inputs
``current_x``, ``current_y`` [m/s, inertial] (connect the vehicle's
``Vc_x``, ``Vc_y``, or any tool's current); 2 estimate: the current is
estimated from the position (x, y) and the velocity through the water
(inputs ``u_r``, ``v_r``, e.g. a DVL water track) by the observer of
:func:`auvsync_core.control.current_estimator_rates` (gains
``estimator_k_p``, ``estimator_k_c``), whose states are integrated with the
virtual target and are part of the FMU state.  The observer starts at the
first sampled position with a zero current.  ``Vc_hat_x``, ``Vc_hat_y``
output the current the law compensates.

The law, its sign conventions and how r_d' is obtained are documented in
:mod:`auvsync_core.control`; the path parameters in
:mod:`auvsync_controller_fmu.path_parameters`.
"""

from __future__ import annotations

import math
from operator import attrgetter

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from auvsync_controller_fmu.path_parameters import N_POLY, path_from_parameters
from auvsync_core import SEED_MAX
from auvsync_core.control import Gains, control_law, current_estimator_rates, frame, guidance
from auvsync_fmu_support.coefficients import COEFFICIENTS, parameters_of
from auvsync_fmu_support.declare import POSITIVE, Var, enumerated, register
from auvsync_fmu_support.diagnose import ModelError, explain
from auvsync_fmu_support.metadata import AuvsyncMetadata, described

_G = Gains()


GAINS = (
    Var("k0", "parameter", "m", "curvature gain of the look-ahead distance, eq. (5)", _G.k0, min=POSITIVE),
    Var("k1", "parameter", "1/s", "virtual-target gain, eq. (7)", _G.k1, min=POSITIVE),
    Var("k2", "parameter", "1/s", "heading-error gain, eq. (7)", _G.k2, min=POSITIVE),
    Var("k3", "parameter", "1/s", "yaw-rate error gain, eq. (13)", _G.k3, min=POSITIVE),
    Var("k4", "parameter", "1/s", "surge-speed gain, eq. (18)", _G.k4, min=POSITIVE),
)

PATH = (
    Var("path_type", "parameter", "1", "path geometry: 0 line, 1 circle, 2 polynomial, 3 waypoints, 4 spline, 5 lissajous", 0,
        kind="Integer", items=enumerated("line", "circle", "polynomial", "waypoints", "spline", "lissajous"), type_name="PathType"),
    Var("path_offset", "parameter", "m", "lateral offset of the path, positive to the left of its direction", 0.0),
    Var("line_x0", "parameter", "m", "line: x of the point at lambda = 0", 0.0),
    Var("line_y0", "parameter", "m", "line: y of the point at lambda = 0", 0.0),
    Var("line_chi", "parameter", "rad", "line: direction angle from the x axis", 0.0),
    Var("circle_x_c", "parameter", "m", "circle: x of the centre", 0.0),
    Var("circle_y_c", "parameter", "m", "circle: y of the centre", 0.0),
    Var("circle_R", "parameter", "m", "circle: radius", 10.0, min=POSITIVE),
    Var("circle_direction", "parameter", "1", "circle: +1 counter-clockwise, -1 clockwise", 1, kind="Integer",
        items=((-1, "clockwise", ""), (1, "counter_clockwise", "")), type_name="CircleDirection"),
    Var("circle_theta0", "parameter", "rad", "circle: polar angle about the centre of the point at lambda = 0", 0.0),
) + tuple(
    Var(f"poly_{axis}{i}", "parameter", "m", f"polynomial: coefficient {axis}_{i} of lambda^{i - 1} in {'x' if axis == 'a' else 'y'}(lambda)", 0.0)
    for axis in ("a", "b")
    for i in range(1, N_POLY + 1)
) + (
    Var("path_points", "parameter", "1", "waypoints and spline: the points as text 'x0 y0; x1 y1; ...' [m]", "0 0; 100 0", kind="String"),
    Var("path_turn_radius", "parameter", "m", "waypoints: radius of the arcs joining the legs", 5.0, min=POSITIVE),
    Var("liss_x_c", "parameter", "m", "lissajous: x of the centre", 0.0),
    Var("liss_y_c", "parameter", "m", "lissajous: y of the centre", 0.0),
    Var("liss_A", "parameter", "m", "lissajous: amplitude in x, x = x_c + A sin(a lambda + phase)", 40.0, min=POSITIVE),
    Var("liss_B", "parameter", "m", "lissajous: amplitude in y, y = y_c + B sin(b lambda)", 20.0, min=POSITIVE),
    Var("liss_a", "parameter", "1", "lissajous: integer frequency a of x", 1, kind="Integer", quantity="Multiplier", min=1, max=SEED_MAX),
    Var("liss_b", "parameter", "1", "lissajous: integer frequency b of y (a = 1, b = 2: figure eight)", 2, kind="Integer", quantity="Multiplier",
        min=1, max=SEED_MAX),
    Var("liss_phase", "parameter", "rad", "lissajous: phase of x", 0.0),
)

STATE_INPUTS = ("x", "y", "psi", "u", "v", "r")
SPEED_INPUTS = ("u_d", "u_d_dot")
CURRENT_INPUTS = ("current_x", "current_y")
ALL_INPUTS = STATE_INPUTS + SPEED_INPUTS + CURRENT_INPUTS
COMPENSATIONS = ("none", "feedforward", "estimate")

VARIABLES = COEFFICIENTS + GAINS + PATH + (
    Var("lambda0", "parameter", "1", "initial path parameter of the virtual target", 0.0, quantity="PathParameter"),
    Var("s0", "parameter", "m", "initial arc-length coordinate of the virtual target", 0.0),
    Var("xi0", "parameter", "m", "initial base-curve arc length xi of the virtual target (synchronisation coordinate)", 0.0),
    Var("command_hold", "parameter", "1", "1: F_dot, Gamma_dot carry the slope of the last two samples (first-order hold); 0: zero", 1,
        kind="Integer", items=enumerated("zero_order", "first_order"), type_name="CommandHold"),
    Var("speed_mode", "parameter", "1", "0: surge speed u tracks u_d (eq. (18)); 1: total speed v_t tracks u_d", 0, kind="Integer",
        items=enumerated("surge", "total"), type_name="SpeedMode"),
    Var("x", "input", "m", "vehicle x position"),
    Var("y", "input", "m", "vehicle y position"),
    Var("psi", "input", "rad", "vehicle yaw angle"),
    Var("u", "input", "m/s", "vehicle surge speed", 1.0),
    Var("v", "input", "m/s", "vehicle sway speed"),
    Var("r", "input", "rad/s", "vehicle yaw rate"),
    Var("u_d", "input", "m/s", "desired surge speed", 1.0),
    Var("u_d_dot", "input", "m/s2", "time derivative of the desired surge speed"),
    Var("current_compensation", "parameter", "1", "current compensation: 0 none, 1 feedforward of current_x/y, 2 estimate", 0,
        kind="Integer", items=enumerated(*COMPENSATIONS), type_name="CurrentCompensation"),
    Var("estimator_k_p", "parameter", "1/s", "current estimator: position gain k_p", 0.4, min=0.0),
    Var("estimator_k_c", "parameter", "1/s2", "current estimator: current gain k_c", 0.04, min=0.0),
    Var("current_x", "input", "m/s", "known current, x component (inertial frame), for feedforward"),
    Var("current_y", "input", "m/s", "known current, y component (inertial frame), for feedforward"),
    Var("u_r", "input", "m/s", "vehicle surge speed through the water (for the current estimator)", 1.0),
    Var("v_r", "input", "m/s", "vehicle sway speed through the water (for the current estimator)"),
    Var("Vc_hat_x", "output", "m/s", "current the law compensates, x component (0 without compensation)",
        depends_on=CURRENT_INPUTS),
    Var("Vc_hat_y", "output", "m/s", "current the law compensates, y component (0 without compensation)",
        depends_on=CURRENT_INPUTS),
    Var("F", "output", "N", "surge force command, eq. (18)", depends_on=("psi", "u", "v", "r", "u_d", "u_d_dot") + CURRENT_INPUTS),
    Var("Gamma", "output", "N.m", "yaw torque command, eq. (15)", depends_on=ALL_INPUTS),
    Var("F_dot", "output", "N/s", "slope of F from the previous sample, for a first-order hold",
        depends_on=("psi", "u", "v", "r", "u_d", "u_d_dot") + CURRENT_INPUTS),
    Var("Gamma_dot", "output", "N.m/s", "slope of Gamma from the previous sample, for a first-order hold", depends_on=ALL_INPUTS),
    Var("lam", "output", "1", "path parameter lambda of the virtual target at the sample", quantity="PathParameter", depends_on=()),
    Var("s", "output", "m", "arc-length coordinate of the virtual target at the sample", depends_on=()),
    Var("s_dot", "output", "m/s", "virtual target speed along the path, eq. (10)", depends_on=STATE_INPUTS),
    Var("xi", "output", "m", "arc length of the base curve at the virtual target (synchronisation coordinate)", depends_on=()),
    Var("xi_dot", "output", "m/s", "rate of xi", depends_on=STATE_INPUTS),
    Var("path_ratio", "output", "1", "ds/dxi at the virtual target (1 unless the path is a lateral offset)", quantity="Ratio", min=0.0, depends_on=()),
    Var("path_ratio_dot", "output", "1/s", "rate of path_ratio", depends_on=STATE_INPUTS),
    Var("s_e", "output", "m", "along-track error in the Serret-Frenet frame", depends_on=STATE_INPUTS),
    Var("y_e", "output", "m", "cross-track error (positive left of the path)", depends_on=STATE_INPUTS),
    Var("psi_e", "output", "rad", "heading error psi + beta - psi_F, wrapped to [-pi, pi]", min=-3.141592653589793, max=3.141592653589793,
        depends_on=STATE_INPUTS),
    Var("delta", "output", "rad", "guidance angle, eq. (4)", min=-1.5707963267948966, max=1.5707963267948966, depends_on=STATE_INPUTS),
    Var("r_d", "output", "rad/s", "yaw-rate reference, eq. (11)", depends_on=ALL_INPUTS),
)

_OUTPUT_FIELDS = ("F", "Gamma", "s_dot", "xi_dot", "s_e", "y_e", "psi_e", "delta", "r_d")
_output_fields = attrgetter(*_OUTPUT_FIELDS)

#: Outputs that do not depend on u_d: what the synchronisation reads before
#: it sends u_d back.  Read alone they cost only the guidance part of the law
#: (``_refresh_light``), so a fleet step evaluates the whole law once.
LIGHT_OUTPUTS = ("lam", "s", "xi", "path_ratio", "s_dot", "xi_dot", "path_ratio_dot", "s_e", "y_e", "psi_e", "delta")


class AuvsyncController(AuvsyncMetadata, Fmi2Slave):
    """Path-following controller with helmsman LOS guidance (Xiang et al. 2012, Section 2)."""

    description = described("Lyapunov/backstepping path-following controller for an underactuated AUV")
    lazy_outputs = True
    light_outputs = LIGHT_OUTPUTS

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._dirty = True
        self._stale = True
        self._in_init = False
        self._lam = 0.0
        self._s = 0.0
        self._xi = 0.0
        self._lam_dot = 0.0
        self._F_prev = 0.0
        self._Gamma_prev = 0.0
        self._rates_prev = (0.0,) * 7
        self._est = [0.0, 0.0, 0.0, 0.0]  # p_hat_x, p_hat_y, V_hat_x, V_hat_y
        self._est_rates = (0.0, 0.0, 0.0, 0.0)
        self._est_started = False
        self._h_prev = 0.0
        self._t = 0.0  # time of the current sample [s] (for messages)
        self._path = None
        self._frame = None
        self._params = None
        self._gains = None
        register(self, VARIABLES)

    def _configure(self):
        self._params = parameters_of(self)
        self._gains = Gains(**{v.name: getattr(self, v.name) for v in GAINS})
        self._path = path_from_parameters({v.name: getattr(self, v.name) for v in PATH})
        self._point_cache = (None, None)
        self._frame = None  # (x, y, psi, u, v, lambda, frame) of the last guidance, for the law to reuse

    def _target_point(self):
        """The path at the virtual target, evaluated once per value of lambda."""
        lam, point = self._point_cache
        if lam != self._lam or point is None:
            point = self._path.at(self._lam)
            self._point_cache = (self._lam, point)
        return point

    def enter_initialization_mode(self):
        self._in_init = True
        self._start()

    def exit_initialization_mode(self):
        # outputs are evaluated when first read (or at the first doStep)
        self._in_init = False
        self._start()

    def _start(self):
        self._stale = False
        self._configure()
        self._lam = float(self.lambda0)
        self._s = float(self.s0)
        self._xi = float(self.xi0)
        self._publish_state()
        self._h_prev = 0.0
        self._est = [0.0, 0.0, 0.0, 0.0]
        self._est_rates = (0.0, 0.0, 0.0, 0.0)
        self._est_started = False
        self._dirty = True

    def _compensated_current(self):
        """The current the law is given (None for the paper's law)."""
        mode = self.current_compensation
        if mode == 1:
            self.Vc_hat_x, self.Vc_hat_y = self.current_x, self.current_y
            return (self.current_x, self.current_y)
        if mode == 2:
            # the observer starts at the position of the first step (inputs may
            # not be set yet when an output is first read during initialisation)
            est = self._est if self._est_started else [self.x, self.y, 0.0, 0.0]
            self.Vc_hat_x, self.Vc_hat_y = est[2], est[3]
            self._est_rates = current_estimator_rates(
                self.x, self.y, self.psi, self.u_r, self.v_r, *est, self.estimator_k_p, self.estimator_k_c
            )
            return (est[2], est[3])
        self.Vc_hat_x = self.Vc_hat_y = 0.0
        return None

    def _refresh(self):
        if self._stale and self._in_init:  # parameters set during initialisation mode
            self._start()
        if self._path is None:  # not initialised yet: outputs keep their start values
            return
        if self.u * self.u + self.v * self.v <= 0.0:
            # The law needs v_t > 0 (beta is undefined at rest).  A master that
            # starts its connections at zero (fmpy.ssp does) shows a vehicle at
            # rest for one step: command nothing and say so, rather than fail.
            self._hold_still("the vehicle's total speed is zero; the law needs v_t > 0: commands set to zero")
            return
        total = self.speed_mode == 1 and self.u_d > 0.0  # a total speed of zero is no reference
        cached = self._frame  # the guidance of these inputs was evaluated (light outputs read first): not again
        same = cached is not None and cached[:6] == (self.x, self.y, self.psi, self.u, self.v, self._lam)
        try:
            out = control_law(
                self.x, self.y, self.psi, self.u, self.v, self.r,
                self._target_point(), self.u_d, self.u_d_dot, 0.0, self._params, self._gains,
                track_total_speed=total, current=self._compensated_current(), frame_=cached[6] if same else None,
            )
            finite = math.isfinite(out.F + out.Gamma + out.lam_dot)
        except (ArithmeticError, ValueError) as err:
            raise ModelError(self._explain("the control law", err)) from None
        if not finite:
            raise ModelError(self._explain(f"the control law (non-finite result: F = {out.F}, Gamma = {out.Gamma}, lambda_dot = {out.lam_dot})"))
        self.__dict__.update(zip(_OUTPUT_FIELDS, _output_fields(out)))
        # (lam, s, xi and path_ratio are those _start or the last step published: the law does not move them)
        self.path_ratio_dot = out.ratio_dot
        if self.command_hold == 1 and self._h_prev > 0.0:
            self.F_dot = (out.F - self._F_prev) / self._h_prev
            self.Gamma_dot = (out.Gamma - self._Gamma_prev) / self._h_prev
        else:
            self.F_dot = 0.0
            self.Gamma_dot = 0.0
        self._lam_dot = out.lam_dot
        self._dirty = False

    def _refresh_light(self):
        """The outputs of :data:`LIGHT_OUTPUTS` for the current state inputs; the commands stay stale."""
        if (self._stale and self._in_init) or self._path is None or self.u * self.u + self.v * self.v <= 0.0:
            self._refresh()  # (re)start, not initialised, or at rest: the full refresh handles it
            return
        point = self._target_point()
        fr = frame(self.x, self.y, self.psi, self.u, self.v, point)
        g = guidance(self.x, self.y, self.psi, self.u, self.v, point, self._params, self._gains, frame_=fr)
        self._frame = (self.x, self.y, self.psi, self.u, self.v, self._lam, fr)
        self.s_e, self.y_e, self.psi_e, self.delta, self.s_dot, self.xi_dot, self.path_ratio_dot = g
        # lam, s, xi and path_ratio were published at the end of the last step

    def _hold_still(self, why):
        self.log(f"{self.instance_name}: {why}", Fmi2Status.warning)
        for name in _OUTPUT_FIELDS:
            setattr(self, name, 0.0)
        self.F_dot = self.Gamma_dot = self.path_ratio_dot = 0.0
        self._lam_dot = 0.0
        self._est_rates = (0.0, 0.0, 0.0, 0.0)
        self._publish_state()
        self._dirty = False

    def do_step(self, current_time, step_size):
        if self._dirty:
            self._refresh()
        h, h_prev = step_size, self._h_prev
        rates = (self._lam_dot, self.s_dot, self.xi_dot)
        estimating = self.current_compensation == 2
        if estimating:
            rates += tuple(self._est_rates)
        if h_prev > 0.0:
            # two-step Adams-Bashforth for a variable step: second order in h
            a = 1.0 + 0.5 * h / h_prev
            b = -0.5 * h / h_prev
            q = self._rates_prev
        else:  # explicit Euler on the first step
            a, b, q = 1.0, 0.0, (0.0,) * len(rates)
        self._lam += h * (a * rates[0] + b * q[0])
        self._s += h * (a * rates[1] + b * q[1])
        self._xi += h * (a * rates[2] + b * q[2])
        if estimating:
            if not self._est_started:
                self._est = [self.x, self.y, 0.0, 0.0]
                self._est_started = True
            self._est = [e + h * (a * r + b * p) for e, r, p in zip(self._est, rates[3:], q[3:])]
        self._rates_prev = rates
        self._F_prev, self._Gamma_prev, self._h_prev = self.F, self.Gamma, h
        self._t = current_time + h
        self._publish_state()
        return True

    def _explain(self, what, cause=None):
        """Which input made the control law fail (the inputs of this sample and the virtual target)."""
        quantities = [(n, getattr(self, n)) for n in ALL_INPUTS] + [("lambda", self._lam), ("s", self._s)]
        return explain(self.instance_name, what, self._t, quantities, cause)

    def _publish_state(self):
        """Outputs that depend on the virtual target only are valid right after a step."""
        self.lam = self._lam
        self.s = self._s
        self.xi = self._xi
        self.path_ratio = self._target_point().ratio

    _INTERNAL = ("_lam", "_s", "_xi", "_lam_dot", "_F_prev", "_Gamma_prev", "_h_prev", "_rates_prev",
                 "_est", "_est_rates", "_est_started", "_dirty", "_t")

    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        for name in self._INTERNAL:
            state[name] = getattr(self, name)
        return state

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state)  # restores the internals last (they follow the variables)
        self._configure()
        self._publish_state()  # the outputs of the restored virtual target
