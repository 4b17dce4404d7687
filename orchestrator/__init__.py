"""auvsync orchestrator: builds the FMUs, runs co-simulations and the reference simulator."""

PROJECT_VERSION = "0.1.0"
