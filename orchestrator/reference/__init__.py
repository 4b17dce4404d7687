"""The reference engine: the same closed loop as one ODE, integrated by scipy (no FMUs).

May import: :mod:`auvsync_orchestrator.common`, :mod:`auvsync_orchestrator.scenario`, :mod:`auvsync_orchestrator.results`
(its stores).
"""

from .engine import simulate

__all__ = ["simulate"]
