"""A process-parallel Gauss-Seidel master for fleets (``auvsync run --jobs N``).

pythonfmu runs every FMU instance of a process on that process's GIL, so
parallel stepping needs processes.  The vehicles (a vehicle FMU and its
controller FMU each) are dealt round-robin to ``jobs`` processes: this one,
the coordinator (:mod:`.coordinator`), which also holds the synchronisation
FMU and the results sink, and ``jobs - 1`` spawned workers (:mod:`.worker`).
The values that cross processes - xi, xi_dot, path_ratio, path_ratio_dot of
every controller, x, y of every vehicle (the acoustic range of a networked
fleet), u_d, u_d_dot of every vehicle, and the recorded outputs - live in
shared memory (:mod:`.shares`).  One communication step, in the serial
master's order, so the results are the serial master's bit for bit:

1. every process steps its FMUs;
2. each process: vehicle state -> controller, controller's xi... and the
   vehicle's x, y -> shared memory; barrier;
3. coordinator: time signals and shared memory -> sync inputs, its u_d... ->
   shared memory; barrier;
4. each process: u_d -> controller, commands -> vehicle, recorded outputs
   -> shared memory (the coordinator hands the row to the sink after the
   next step's first barrier).

Measured (64 vehicles, 300 steps, idle 2-core machine, ``--jobs 2``): the
stepping loop takes 0.37 s against 0.63 s in one process (1.7x); spawning
the worker costs about a second, and on a machine whose cores are busy the
parallel run is slower than the serial one.  A worker's failure aborts the barrier
and is raised here as it was there (a :class:`CoSimulationError` or one of its
kinds, with its instance and time).  As in the serial master: every recorded row
passes the divergence check; under ``fmu_timeout`` the watchdog watches the
coordinator's steps (a hung call in any process stops them); SIGINT/SIGTERM end
the run at the end of a step (:class:`RunInterrupted`), the workers stopped; the
sync FMU's event log is written and fmi2Terminate called at the end.

May import: :mod:`auvsync_orchestrator.common`, :mod:`auvsync_orchestrator.fmus`, :mod:`auvsync_orchestrator.results` (its stores),
and the rest of :mod:`auvsync_orchestrator.cosim`.
"""

from .coordinator import run_parallel

__all__ = ["run_parallel"]
