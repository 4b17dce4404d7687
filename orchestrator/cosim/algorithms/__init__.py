"""The master algorithms behind one interface (:class:`.base.Algorithm`): who steps when, how values move.

* :mod:`.gauss_seidel`: inputs resolved in dependency order, no step delay;
* :mod:`.jacobi`: every output read before any input is set, one step of delay.

A new algorithm is one module here and one line in :data:`ALGORITHMS` (see :mod:`.base`).

May import: :mod:`auvsync_orchestrator.common`, and of :mod:`auvsync_orchestrator.cosim` the execution, calls, transfers, stepping and
observers modules (never :mod:`.master`, which imports this package).
"""

from __future__ import annotations

from .base import Algorithm
from .gauss_seidel import GaussSeidel
from .jacobi import Jacobi

#: the algorithms by name (``master = "..."`` of a scenario, ``--master``), the default first
ALGORITHMS: dict = {
    GaussSeidel.name: GaussSeidel,
    Jacobi.name: Jacobi,
}

MASTERS = tuple(ALGORITHMS)

__all__ = ["ALGORITHMS", "MASTERS", "Algorithm", "GaussSeidel", "Jacobi"]
