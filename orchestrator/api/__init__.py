"""The Python API of auvsync, for scripts and notebooks: ``import auvsync`` re-exports it.

* `runs`: [`run`][auvsync.run] a scenario, [`load`][auvsync.load] a run folder, [`Run`][auvsync.Run] both return;
* `scenarios`: [`load_scenario`][auvsync.load_scenario] and the [`Scenario`][auvsync.Scenario] you change with [`Scenario.replace`][auvsync.Scenario.replace];
* `campaigns`: [`campaign`][auvsync.campaign], many runs of one scenario, [`tune`][auvsync.tune], Optuna's search over them,
  and the [`Campaign`][auvsync.Campaign] both return;
* `callbacks`: the user's progress callback, guarded ([`ProgressCallbackError`][auvsync.ProgressCallbackError]);
* `options`: the settings of a run checked once for the API and the CLI, and where the FMUs
  and results go by default ([`default_fmu_dir`][auvsync.default_fmu_dir], `default_out`).

The command line (`auvsync_orchestrator.commands`, `auvsync_orchestrator.campaign.commands`) runs
through these functions; it prints, they return or raise.  This ``__init__`` imports nothing, so
that the command line, which imports `options` to start, stays light; the names users call
are gathered by `auvsync`.

May import: every package of the orchestrator (rank 6, with the CLI and campaigns); only the CLI,
campaigns' commands and the top-level `auvsync` package import it.
"""
