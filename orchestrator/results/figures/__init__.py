"""The figures of a run (``--plot``): PNG through matplotlib's Agg backend.

* :mod:`.fleet`: trajectories, speeds, tracking errors and, for a fleet, path coordinates,
  synchronisation errors and distances; :func:`~.fleet.figures` yields them,
  :func:`~.fleet.plot_run` writes them;
* :mod:`.network`: over an acoustic network, the packets in time, the age of information,
  the synchronisation error against an ideal network;
* :mod:`.sea`: the current's arrows on the trajectory figure.

May import: :mod:`orchestrator.results` and what it may import (:mod:`orchestrator.common`,
:mod:`orchestrator.scenario`, :mod:`orchestrator.fmus`, :mod:`auvsync_core`), and matplotlib.
Never the co-simulation nor the pipeline of a run (:mod:`orchestrator.cosim`,
:mod:`orchestrator.reference`, :mod:`orchestrator.run`), the CLI or campaigns: the
ideal-network run overlaid on ``network_sync.png`` is made by the caller
(:func:`orchestrator.run.ideal_network_run`) and passed in.
"""
