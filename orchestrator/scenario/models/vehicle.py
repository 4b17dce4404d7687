"""``[vehicle_model]`` (+ ``limits``, ``coefficients``) and ``[[vehicles]]`` (+ ``path``, ``model``)."""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field, field_validator, model_validator

from auvsync_core.vehicle_model import LIMIT_PRESETS, PARAMETER_SETS

from .base import Coordinate, Table, fail, key, number, numbers
from .paths import PathTable

LIMIT_FIELDS = ("F_min", "F_max", "Gamma_max", "tau_F", "tau_Gamma")
ParameterSet = Literal[tuple(PARAMETER_SETS)]
LimitPreset = Literal[tuple(LIMIT_PRESETS)]


class Limits(Table):
    """Actuator saturation and first-order lags: a preset and/or values on top of it (or of the scenario's)."""

    preset: LimitPreset | None = key(None, description=f"a named set of limits to start from: one of {list(LIMIT_PRESETS)}", unit="-")
    F_min: float | None = number("least surge force; may be negative (reverse thrust); < F_max", None, unit="N")
    F_max: float | None = number("greatest surge force, > 0", None, gt=0, unit="N")
    Gamma_max: float | None = number("greatest yaw torque magnitude, > 0: |Gamma| <= Gamma_max", None, gt=0, unit="N.m")
    tau_F: float | None = number("time constant of the surge force's first-order lag, >= 0 (0: no lag)", None, ge=0, unit="s")
    tau_Gamma: float | None = number("time constant of the yaw torque's first-order lag, >= 0 (0: no lag)", None, ge=0, unit="s")

    @model_validator(mode="before")
    @classmethod
    def _preset_or_values(cls, data):
        if isinstance(data, dict) and "preset" not in data and not any(k in data for k in LIMIT_FIELDS):
            raise fail(f"give a preset ({list(LIMIT_PRESETS)}) or at least one of {list(LIMIT_FIELDS)}")
        return data

    def given(self) -> dict:
        return {k: getattr(self, k) for k in LIMIT_FIELDS if getattr(self, k) is not None}


def _c(description: str, unit: str):
    return number(description, None, unit=unit)


class Coefficients(Table):
    """Overrides of the rigid-body and hydrodynamic coefficients (SI units), names as in the vehicle FMU."""

    EXTRA: ClassVar[str] = "unknown coefficient"
    m: float | None = _c("mass", "kg")
    I_z: float | None = _c("moment of inertia about the vertical axis", "kg m^2")
    X_udot: float | None = _c("surge added mass derivative X_udot", "kg")
    Y_vdot: float | None = _c("sway added mass derivative Y_vdot", "kg")
    N_rdot: float | None = _c("yaw added inertia derivative N_rdot", "kg m^2")
    X_uabsu: float | None = _c("quadratic surge drag X_u|u|", "kg/m")
    X_vv: float | None = _c("sway-speed-squared surge term X_vv", "kg/m")
    Y_uv: float | None = _c("sway force from body and fin lift Y_uv", "kg/m")
    Y_vabsv: float | None = _c("quadratic cross-flow sway drag Y_v|v|", "kg/m")
    Y_ur: float | None = _c("added-mass cross term and fin lift in sway Y_ur", "kg/rad")
    N_uv: float | None = _c("Munk moment and fin lift in yaw N_uv", "kg")
    N_vabsv: float | None = _c("quadratic cross-flow yaw moment N_v|v|", "kg")
    N_ur: float | None = _c("yaw damping proportional to speed N_ur", "kg m/rad")
    N_rabsr: float | None = _c("quadratic yaw damping N_r|r|", "kg m^2/rad^2")
    length: float | None = _c("vehicle length l (the guidance look-ahead, eq. (5))", "m")

    def given(self) -> dict:
        return {k: v for k, v in self if v is not None}


class VehicleModel(Table):
    """The vehicle model of every vehicle: a parameter set, coefficient overrides, actuator limits."""

    limits: Limits | None = key(None, description="actuator limits of every vehicle (none: ideal actuators)", unit="-")
    parameter_set: ParameterSet = key("REMUS100_PRESTERO2001", description="the coefficients to start from (Prestero 2001)", unit="-")
    coefficients: Coefficients | None = key(None, description="overrides of the parameter set's coefficients", unit="-")


class VehicleOverride(Table):
    """``[vehicles.model]``: this vehicle's own model, on top of the scenario's."""

    parameter_set: ParameterSet | None = key(None, description="this vehicle's parameter set (default: the scenario's)", unit="-")
    coefficients: Coefficients | None = key(None, description="overrides on top of the scenario's coefficients", unit="-")
    limits: Limits | None = key(None, description="overrides on top of the scenario's actuator limits", unit="-")


def _no_default(schema: dict) -> None:
    schema.pop("default", None)  # the default depends on the vehicle's place in the list
    schema["unit"] = "-"


SpeedBand = numbers(2)


class Vehicle(Table):
    """One vehicle: initial state, path, initial virtual target and desired speed."""

    name: str = Field(None, description="identifier (letters, digits, _); its FMU instances are <name> and "
                      "<name>_ctrl; default auv<k> for the k-th vehicle", json_schema_extra=_no_default)
    x0: Coordinate = number("initial x position", unit="m")
    y0: Coordinate = number("initial y position", unit="m")
    psi0: float = number("initial heading from the x axis, counter-clockwise", unit="rad")
    u0: float = number("initial surge speed; u0 and v0 not both 0", unit="m/s")
    v0: float = number("initial sway speed", 0.0, unit="m/s")
    r0: float = number("initial yaw rate", 0.0, unit="rad/s")
    path: PathTable = key(description="the path to follow", unit="-")
    lambda0: Coordinate = number("initial path parameter of the virtual target (rad for a lissajous path, else m)", 0.0, unit="m or rad")
    u_d: float = number("constant desired surge speed without synchronisation, > 0", 1.0, gt=0, unit="m/s")
    rho: float = number("normalisation length of the synchronised coordinate, s_hat = xi / rho, > 0", 1.0, gt=0, unit="m")
    speed_band: SpeedBand | None = key(None, description="[u_min, u_max] of the normalised speed (m/s when rho = 1 m); "
                                         "required with [sync], u_min < u_max, equal midpoints across the fleet", unit="1/s")
    formation_offset: float = number("constant formation offset when there is no [[formation]] schedule", 0.0, unit="xi/rho")
    model: VehicleOverride | None = key(None, description="this vehicle's own model and limits (default: the scenario's)", unit="-")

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

