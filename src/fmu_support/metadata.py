"""Who made the FMUs, under which licence, and which version they are: stated once.

The slave classes inherit these as class attributes (pythonfmu writes them
into the model description); the package version in pyproject.toml is read
from here too.  Every FMU's model description ends with :data:`FRAMES`, the
one statement of the frames (:mod:`auvsync_core.vehicle_model` owns them).
"""

from auvsync_core.vehicle_model import FRAMES

VERSION = "0.1.0"


class AuvsyncMetadata:
    """Mixin of the model-description fields shared by every auvsync FMU."""

    author = "auvsync developers"
    license = "MIT"
    copyright = "Copyright (c) 2026 auvsync developers"
    version = VERSION


def described(text: str) -> str:
    """A model description: ``text``, then the frames every FMU shares."""
    return f"{text}. {FRAMES}"
