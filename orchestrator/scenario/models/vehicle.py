"""``[vehicle_model]`` (+ ``limits``, ``coefficients``) and ``[[vehicles]]`` (+ ``path``, ``model``)."""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field, field_validator, model_validator

from auvsync_core.vehicle_model import LIMIT_PRESETS, PARAMETER_SETS

from .base import Table, fail, number, numbers
from .paths import PathTable

LIMIT_FIELDS = ("F_min", "F_max", "Gamma_max", "tau_F", "tau_Gamma")
ParameterSet = Literal[tuple(PARAMETER_SETS)]
LimitPreset = Literal[tuple(LIMIT_PRESETS)]


class Limits(Table):
    """Actuator saturation and first-order lags: a preset and/or values on top of it (or of the scenario's)."""

    preset: LimitPreset | None = Field(None, description=f"a named set of limits to start from: one of {list(LIMIT_PRESETS)}")
    F_min: float | None = number("least surge force [N]; may be negative (reverse thrust); < F_max", None)
    F_max: float | None = number("greatest surge force [N], > 0", None, gt=0)
    Gamma_max: float | None = number("greatest yaw torque magnitude [N m], > 0: |Gamma| <= Gamma_max", None, gt=0)
    tau_F: float | None = number("time constant of the surge force's first-order lag [s], >= 0 (0: no lag)", None, ge=0)
    tau_Gamma: float | None = number("time constant of the yaw torque's first-order lag [s], >= 0 (0: no lag)", None, ge=0)

    @model_validator(mode="before")
    @classmethod
    def _preset_or_values(cls, data):
        if isinstance(data, dict) and "preset" not in data and not any(k in data for k in LIMIT_FIELDS):
            raise fail(f"give a preset ({list(LIMIT_PRESETS)}) or at least one of {list(LIMIT_FIELDS)}")
        return data

    def given(self) -> dict:
        return {k: getattr(self, k) for k in LIMIT_FIELDS if getattr(self, k) is not None}


def _c(description: str):
    return number(description, None)


class Coefficients(Table):
    """Overrides of the rigid-body and hydrodynamic coefficients (SI units), names as in the vehicle FMU."""

    EXTRA: ClassVar[str] = "unknown coefficient"
    m: float | None = _c("mass [kg]")
    I_z: float | None = _c("moment of inertia about the vertical axis [kg m^2]")
    X_udot: float | None = _c("surge added mass derivative X_udot [kg]")
    Y_vdot: float | None = _c("sway added mass derivative Y_vdot [kg]")
    N_rdot: float | None = _c("yaw added inertia derivative N_rdot [kg m^2]")
    X_uabsu: float | None = _c("quadratic surge drag X_u|u| [kg/m]")
    X_vv: float | None = _c("sway-speed-squared surge term X_vv [kg/m]")
    Y_uv: float | None = _c("sway force from body and fin lift Y_uv [kg/m]")
    Y_vabsv: float | None = _c("quadratic cross-flow sway drag Y_v|v| [kg/m]")
    Y_ur: float | None = _c("added-mass cross term and fin lift in sway Y_ur [kg/rad]")
    N_uv: float | None = _c("Munk moment and fin lift in yaw N_uv [kg]")
    N_vabsv: float | None = _c("quadratic cross-flow yaw moment N_v|v| [kg]")
    N_ur: float | None = _c("yaw damping proportional to speed N_ur [kg m/rad]")
    N_rabsr: float | None = _c("quadratic yaw damping N_r|r| [kg m^2/rad^2]")
    length: float | None = _c("vehicle length l [m] (the guidance look-ahead, eq. (5))")

    def given(self) -> dict:
        return {k: v for k, v in self if v is not None}


class VehicleModel(Table):
    """The vehicle model of every vehicle: a parameter set, coefficient overrides, actuator limits."""

    limits: Limits | None = Field(None, description="actuator limits of every vehicle (none: ideal actuators)")
    parameter_set: ParameterSet = Field("REMUS100_PRESTERO2001", description="the coefficients to start from (Prestero 2001)")
    coefficients: Coefficients | None = Field(None, description="overrides of the parameter set's coefficients")


class VehicleOverride(Table):
    """``[vehicles.model]``: this vehicle's own model, on top of the scenario's."""

    parameter_set: ParameterSet | None = Field(None, description="this vehicle's parameter set (default: the scenario's)")
    coefficients: Coefficients | None = Field(None, description="overrides on top of the scenario's coefficients")
    limits: Limits | None = Field(None, description="overrides on top of the scenario's actuator limits")


def _no_default(schema: dict) -> None:
    schema.pop("default", None)  # the default depends on the vehicle's place in the list


SpeedBand = numbers(2)


class Vehicle(Table):
    """One vehicle: initial state, path, initial virtual target and desired speed."""

    name: str = Field(None, description="identifier (letters, digits, _); its FMU instances are <name> and "
                      "<name>_ctrl; default auv<k> for the k-th vehicle", json_schema_extra=_no_default)
    x0: float = number("initial x position [m]")
    y0: float = number("initial y position [m]")
    psi0: float = number("initial heading from the x axis, counter-clockwise [rad]")
    u0: float = number("initial surge speed [m/s]; u0 and v0 not both 0")
    v0: float = number("initial sway speed [m/s]", 0.0)
    r0: float = number("initial yaw rate [rad/s]", 0.0)
    path: PathTable = Field(description="the path to follow")
    lambda0: float = number("initial path parameter of the virtual target [m, or rad for a lissajous path]", 0.0)
    u_d: float = number("constant desired surge speed without synchronisation [m/s], > 0", 1.0, gt=0)
    rho: float = number("normalisation length of the synchronised coordinate, s_hat = xi / rho [m], > 0", 1.0, gt=0)
    speed_band: SpeedBand | None = Field(None, description="[u_min, u_max] of the normalised speed [1/s] (m/s when rho = 1 m); "
                                         "required with [sync], u_min < u_max, equal midpoints across the fleet")
    formation_offset: float = number("constant formation offset when there is no [[formation]] schedule [units of xi / rho]", 0.0)
    model: VehicleOverride | None = Field(None, description="this vehicle's own model and limits (default: the scenario's)")

    @field_validator("name", mode="after")
    @classmethod
    def _identifier(cls, name):
        if name is not None and not name.isidentifier():
            raise fail(f"must be an identifier (letters, digits, _), got {name!r}")
        return name

    @model_validator(mode="after")
    def _moving(self):
        if self.u0 * self.u0 + self.v0 * self.v0 <= 0.0:
            raise fail("u0 and v0 are both zero; the controller needs a moving vehicle (v_t > 0)")
        return self

