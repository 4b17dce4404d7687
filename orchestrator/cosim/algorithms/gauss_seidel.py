"""Gauss-Seidel: the inputs resolved in dependency order at each communication point, no step delay.

At each communication point a connection is applied only after every
connection feeding the inputs its source output depends on (the
``dependencies`` of the model descriptions' ``Outputs``), and then every FMU
steps.  A sampled controller thus acts on the vehicle state at t_k and the
vehicle integrates that command over [t_k, t_k+1].  An algebraic loop is an
error (:mod:`..wiring`).
"""

from __future__ import annotations

from .base import Algorithm


class GaussSeidel(Algorithm):
    name = "gauss-seidel"

    def exchange(self, execution, loaded, resolve) -> list:
        """The dependency-ordered calls of the initialisation, staged (:meth:`Execution.staged_transfers`)."""
        return resolve
