"""The co-simulation: an execution of a wired system, stepped by a master algorithm, on fmpy (after libcosim's split).

* the execution: :mod:`.execution` (instances: model descriptions, instantiation,
  initialisation, terminate and free), on :mod:`auvsync_orchestrator.fmus.wiring` (the checks of
  the wiring, dependency order, levels and instance-pair levels), :mod:`.transfers` (the values
  moved between instances, per pair or staged);
* :mod:`.algorithms`: the master algorithms behind one interface (Gauss-Seidel,
  Jacobi), :mod:`.stepping` (the fixed-step loop they share);
* :mod:`.calls`: the prepared FMI calls, the shared ctypes prototypes, the call marks;
  :mod:`.native`: the stepping loop in C;
* :mod:`.observers`: result recording into sinks, the divergence check, progress;
* :mod:`.manipulators`: the time signals (e.g. formation offsets);
* :mod:`.master`: :class:`~.master.CoSimulation`, one run of an execution by an algorithm;
* :mod:`.parallel`: the fleet spread over processes;
* :mod:`.reuse`: instances kept between the runs of one process and reset (a campaign's worker);
* :mod:`.watchdog` (FMU calls that take too long) and :mod:`.stopping` (a run ended
  by a signal or by the watchdog).

May import: :mod:`auvsync_orchestrator.common`, :mod:`auvsync_orchestrator.scenario`, :mod:`auvsync_orchestrator.fmus`,
:mod:`auvsync_orchestrator.results` (its stores and network event log, not its figures).  Never
:mod:`auvsync_orchestrator.run`, :mod:`auvsync_orchestrator.results.figures`, :mod:`auvsync_orchestrator.campaign`
or :mod:`auvsync_orchestrator.cli`.
"""
