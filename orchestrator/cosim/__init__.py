"""The co-simulation: the execution of a wired system by a master algorithm, on fmpy.

* :mod:`.master`: instances, wiring, dependency order, the Gauss-Seidel and Jacobi algorithms;
* :mod:`.native`: the stepping loop in C;
* :mod:`.parallel`: the fleet spread over processes;
* :mod:`.watchdog`: FMU calls that take too long.

May import: :mod:`orchestrator.common`, :mod:`orchestrator.scenario`, :mod:`orchestrator.fmus`,
:mod:`orchestrator.results` (its stores, not its figures).
"""
