"""The sea and the actuators in a wired system: FMU parameters and connections.

What :func:`auvsync_orchestrator.fmus.system.system` adds for the current and the actuators:

* the vehicle FMU's current and actuator-limit parameters
  (:mod:`auvsync_vehicle_fmu.slave`) from ``[environment.current]`` and
  ``[vehicle_model.limits]`` / ``[vehicles.model.limits]``;
* the controller FMU's ``current_compensation`` and estimator gains;
* the connections vehicle -> controller of the water-relative velocity
  (``u_r``, ``v_r``: what the current estimator needs) and of the current at
  the vehicle (``Vc_x``, ``Vc_y`` -> ``current_x``, ``current_y``: the known
  current that ``feedforward`` compensates);
* the vehicle's own inputs ``current_x``, ``current_y`` fixed at 0 (the model
  is in the vehicle's parameters; another tool may drive these inputs).

The sea in a run's summary is :mod:`auvsync_orchestrator.results.sea`'s, in its figures :mod:`auvsync_orchestrator.results.figures.sea`'s.
"""

from __future__ import annotations

import math

from auvsync_core.current import MODELS

from ..scenario import COMPENSATIONS, vehicle_limits, vehicle_params

#: vehicle output -> controller input
CONNECTIONS = (("u_r", "u_r"), ("v_r", "v_r"), ("Vc_x", "current_x"), ("Vc_y", "current_y"))
#: vehicle inputs held at these values (the current model lives in the vehicle's parameters)
FIXED_VEHICLE_INPUTS = {"current_x": 0.0, "current_y": 0.0}


def vehicle_parameters(scenario, spec) -> dict:
    """Coefficients, current model and actuator limits of one vehicle FMU."""
    values = dict(vehicle_params(scenario, spec).coefficients())
    c = scenario.current
    if c is not None and not c.still:
        values.update(
            current_model=1 + MODELS.index(c.model),
            current_speed=c.speed,
            current_direction=c.direction,
            current_shear=c.shear,
            current_shear_direction=c.shear_direction,
        )
        if c.model == "gauss_markov":
            values.update(current_mu=c.mu, current_sigma=c.sigma, current_speed_min=c.speed_min,
                          current_speed_max=c.speed_max, current_seed=c.seed, current_dt=c.dt)
    lim = vehicle_limits(scenario, spec)
    if lim.name != "none":
        values.update(actuator_limits=1, tau_F=lim.tau_F, tau_Gamma=lim.tau_Gamma)
        # FMI has no infinite start value: an unlimited side is a very large bound
        for key in ("F_min", "F_max", "Gamma_max"):
            value = getattr(lim, key)
            values[key] = value if math.isfinite(value) else math.copysign(1.0e12, value)
    return values


def controller_parameters(scenario, spec) -> dict:
    """Coefficients of the vehicle the controller drives, and its current compensation."""
    values = dict(vehicle_params(scenario, spec).coefficients())
    values["current_compensation"] = COMPENSATIONS.index(scenario.current_compensation)
    values["estimator_k_p"], values["estimator_k_c"] = scenario.estimator_gains
    return values
