"""Who made the FMUs, under which licence, and which version they are: stated once.

The slave classes inherit these as class attributes (pythonfmu writes them
into the model description); the package version in pyproject.toml is read
from here too.  Every FMU's model description ends with :data:`FRAMES`, the
one statement of the frames (:mod:`auvsync_core.vehicle_model` owns them),
and says how its inputs are held over a communication step: the vehicle's and
the controller's with :data:`COMMAND_HOLD` (what a host must wire for a
first-order hold, :data:`HOLD_CONNECTIONS`), the sync FMU's with
:data:`ZERO_ORDER_HOLD`.
"""

from auvsync_core.vehicle_model import FRAMES

VERSION = "0.1.0"


class AuvsyncMetadata:
    """Mixin of the model-description fields shared by every auvsync FMU."""

    author = "auvsync developers"
    license = "MIT"
    copyright = "Copyright (c) 2026 auvsync developers"
    version = VERSION


#: the connections of the first-order command hold: (controller output, vehicle input); the system, the SSP/OSP
#: and container exports wire them with F and Gamma
HOLD_CONNECTIONS = (("F_dot", "F_dot"), ("Gamma_dot", "Gamma_dot"))

#: how the vehicle holds its commands over a step, and what a host must wire for each hold
COMMAND_HOLD = (
    "Command hold: the vehicle holds its inputs F and Gamma over each communication step (zero-order hold) unless "
    "its inputs F_dot and Gamma_dot are connected to the controller's outputs of the same names (controller "
    "parameter command_hold = first_order, the default): then F(t) = F + F_dot (t - t_k) and Gamma likewise over the "
    "step (first-order hold).  FMI input derivatives are not used (canInterpolateInputs is false): a host that wires "
    "only F and Gamma gets the zero-order hold."
)

#: how the sync FMU holds its inputs
ZERO_ORDER_HOLD = "Inputs are held over each communication step (zero-order hold)."


def described(text: str, hold: str = COMMAND_HOLD) -> str:
    """A model description: ``text``, how the inputs are held, then the frames every FMU shares."""
    return f"{text}. {hold} {FRAMES}"
