"""The reference engine: the same closed loop as one ODE, integrated by scipy (no FMUs).

May import: :mod:`orchestrator.common`, :mod:`orchestrator.scenario`, :mod:`orchestrator.results`
(its stores).
"""

from .engine import simulate

__all__ = ["simulate"]
