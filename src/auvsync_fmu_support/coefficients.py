"""The vehicle model's coefficients as FMU parameters, declared once for every FMU that takes them.

Units and descriptions of :class:`auvsync_core.vehicle_model.VehicleParameters`;
defaults are the REMUS 100 set of Prestero (2001).
"""

from __future__ import annotations

from auvsync_core.vehicle_model import REMUS100_PRESTERO2001, VehicleParameters
from auvsync_fmu_support.declare import POSITIVE, Var

#: name: (unit, description, lower bound or None)
_INFO = {
    "m": ("kg", "mass m", POSITIVE),
    "I_z": ("kg.m2", "moment of inertia about the vertical axis I_z", POSITIVE),
    "X_udot": ("kg", "surge added mass derivative X_udot", None),
    "Y_vdot": ("kg", "sway added mass derivative Y_vdot", None),
    "N_rdot": ("kg.m2", "yaw added inertia derivative N_rdot", None),
    "X_uabsu": ("kg/m", "quadratic surge drag X_u|u|", None),
    "X_vv": ("kg/m", "sway-speed-squared surge term X_vv", None),
    "Y_uv": ("kg/m", "sway force from body and fin lift Y_uv", None),
    "Y_vabsv": ("kg/m", "quadratic cross-flow sway drag Y_v|v|", None),
    "Y_ur": ("kg/rad", "added-mass cross term and fin lift in sway Y_ur", None),
    "N_uv": ("kg", "Munk moment and fin lift in yaw N_uv", None),
    "N_vabsv": ("kg", "quadratic cross-flow yaw moment N_v|v|", None),
    "N_ur": ("kg.m/rad", "speed-proportional yaw damping N_ur", None),
    "N_rabsr": ("kg.m2/rad2", "quadratic yaw damping N_r|r|", None),
    "length": ("m", "vehicle length l (look-ahead Delta = 2l - l sat(k0|c_c|))", POSITIVE),
}

COEFFICIENTS = tuple(
    Var(name, "parameter", unit, f"{text} (default REMUS 100, Prestero 2001)", getattr(REMUS100_PRESTERO2001, name), min=low)
    for name, (unit, text, low) in _INFO.items()
)


def parameters_of(slave) -> VehicleParameters:
    """The slave's current coefficient values as a validated parameter object."""
    return VehicleParameters(name="fmu", **{v.name: getattr(slave, v.name) for v in COEFFICIENTS})
