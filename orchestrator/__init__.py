"""auvsync orchestrator: builds the FMUs, runs co-simulations and the reference simulator."""

from fmu_support.metadata import VERSION as PROJECT_VERSION

__all__ = ["PROJECT_VERSION"]
