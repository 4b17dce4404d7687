"""Campaigns: many runs of one scenario on Dask distributed (``auvsync campaign``), their sensitivity and tuning.

One module per concern:

* :mod:`.errors`    CampaignError, the one-line error of a spec or a folder
* :mod:`.spec`      the TOML spec -> :class:`~.spec.CampaignSpec` (errors name the entry)
* :mod:`.limits`    the bounds of a spec: runs (``--max-runs``), timeout, memory, seed
* :mod:`.paths`     dotted paths into scenario and summary data (``vehicles[*].u0``)
* :mod:`.design`    design points, run seeds (numpy SeedSequence), validation of every run
* :mod:`.sensitivity` saltelli and morris designs: SALib's samples, and SALib's indices for the report
* :mod:`.tune_spec` the ``[tune]`` table: objectives, trials, sampler
* :mod:`.tune`      ``campaign tune``: Optuna's ask and tell around the runs, its journal in the folder
* :mod:`.tune_report` a tune's best trials or Pareto front, and its history figure
* :mod:`.execute`   one run in this thread's long-lived worker -> its record (what a Dask worker executes)
* :mod:`.supervisor` the parent's side of a long-lived worker: start, send a run, timeout, replace
* :mod:`.worker`    the long-lived worker process: memory limit, then ``auvsync run`` run after run
* :mod:`.toml_write` each run's scenario data back to a TOML file (tomli-w)
* :mod:`.child`     one run's own process: memory limit, then ``auvsync run`` (and the test hooks)
* :mod:`.runner`    LocalCluster or a scheduler address; submission; records as runs finish
* :mod:`.records`   the campaign folder: manifest, design, records, resume
* :mod:`.batches`   records written in atomic Parquet batches
* :mod:`.report`    results.parquet, failures.csv, summary.md, figures
* :mod:`.commands`  the ``campaign`` subcommands of the CLI

The format and use are documented in docs/guides/campaigns.md.

May import: every package of the orchestrator (rank 6, with the CLI).  It uses
:mod:`auvsync_orchestrator.common`, :mod:`auvsync_orchestrator.scenario`, :mod:`auvsync_orchestrator.fmus` and
:mod:`auvsync_orchestrator.cli` (:mod:`.worker` and :mod:`.child` run ``auvsync run`` in their process), and
:mod:`auvsync_orchestrator.cosim` (:mod:`.worker` keeps the instances between runs); a run's results
come back through its ``summary.json``, not through :mod:`auvsync_orchestrator.results`.
Nothing but the CLI and :mod:`auvsync_orchestrator.api` (``auvsync.campaign``) import this package.
"""
