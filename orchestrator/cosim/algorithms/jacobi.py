"""Jacobi: every FMU steps with inputs taken from the outputs as they were at the end of the previous step.

All outputs are read before any input is set, so every connection carries a
delay of one step.
"""

from __future__ import annotations

from ..transfers import all_at_once
from .base import Algorithm


class Jacobi(Algorithm):
    name = "jacobi"

    def exchange(self, execution, loaded, resolve) -> list:
        """One transfer per instance pair (in connection order), every read before any write."""
        return all_at_once(execution.pairwise_transfers(loaded, execution.connections))
