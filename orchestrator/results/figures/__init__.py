"""The figures of a run (``--plot``): PNG through matplotlib's Agg backend.

* :mod:`.fleet`: trajectories, speeds, tracking errors and, for a fleet, path coordinates,
  synchronisation errors and distances; :func:`~.fleet.figures` yields them,
  :func:`~.fleet.plot_run` writes them;
* :mod:`.network`: over an acoustic network, the packets in time, the age of information,
  the synchronisation error against an ideal network;
* :mod:`.sea`: the current's arrows on the trajectory figure.

May import: :mod:`auvsync_orchestrator.results` and what it may import (:mod:`auvsync_orchestrator.common`,
:mod:`auvsync_orchestrator.scenario`, :mod:`auvsync_orchestrator.fmus`, :mod:`auvsync_core`), and matplotlib.
Never the co-simulation nor the pipeline of a run (:mod:`auvsync_orchestrator.cosim`,
:mod:`auvsync_orchestrator.reference`, :mod:`auvsync_orchestrator.run`), the CLI or campaigns: the
ideal-network run overlaid on ``network_sync.png`` is made by the caller
(:func:`auvsync_orchestrator.run.ideal_network_run`) and passed in.
"""
