"""The Python API of auvsync, for scripts and notebooks: ``import auvsync`` re-exports it.

* :mod:`.runs`: :func:`~.runs.run` a scenario, :func:`~.runs.load` a run folder, :class:`~.runs.Run` both return;
* :mod:`.scenarios`: :func:`load_scenario` and the :class:`Scenario` you change with :meth:`Scenario.replace`;
* :mod:`.campaigns`: :func:`campaign`, many runs of one scenario, and the :class:`Campaign` it returns;
* :mod:`.options`: the settings of a run checked once for the API and the CLI, and where the FMUs
  and results go by default (:func:`default_fmu_dir`, :func:`default_out`).

The command line (:mod:`orchestrator.commands`, :mod:`orchestrator.campaign.commands`) runs
through these functions; it prints, they return or raise.  This ``__init__`` imports nothing, so
that the command line, which imports :mod:`.options` to start, stays light; the names users call
are gathered by :mod:`auvsync`.

May import: every package of the orchestrator (rank 6, with the CLI and campaigns); only the CLI,
campaigns' commands and the top-level :mod:`auvsync` package import it.
"""
