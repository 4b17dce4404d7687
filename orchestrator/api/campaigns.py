"""Campaigns from Python: [`campaign`][auvsync.campaign] and the [`Campaign`][auvsync.Campaign] it returns.

The pipeline of ``auvsync campaign run`` (`auvsync_orchestrator.campaign`): the
spec validated, its design made and every run checked as a scenario before
any starts, the runs on a Dask cluster (a LocalCluster by default) in
long-lived worker processes (a run that crashes one ends only that one),
recorded atomically in batches (a campaign stopped resumes), and the report
written.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..campaign.limits import MAX_RUNS
from ..campaign.spec import CampaignError
from .options import RUNS_DIR, default_fmu_dir

if TYPE_CHECKING:
    import pandas as pd

    from ..campaign.runner import Events


def campaign_out(spec_path: Path, base: Path | None = None) -> Path:
    """The folder of a campaign whose ``out`` is not given: ``runs/campaign-<spec name>`` below ``base`` (the current folder)."""
    return (Path.cwd() if base is None else Path(base)) / RUNS_DIR / f"campaign-{spec_path.stem}"


def campaign(spec: str | os.PathLike, out: str | os.PathLike | None = None, *, workers: int | None = None,
             scheduler: str | None = None, fresh: bool = False, fmus: str | os.PathLike | None = None,
             dashboard_address: str | None = None, security: Any = None, events: Events | None = None,
             report: bool = True, max_runs: int = MAX_RUNS) -> Campaign:
    """Run (or resume) the campaign of a spec file and return its [`Campaign`][auvsync.Campaign].

    Args:
        spec: the campaign spec, a TOML file (its format: the campaigns guide).
        out: the campaign's folder, its records and report. Default: ``runs/campaign-<spec name>``
            below the current folder, so that calling again resumes it.
        workers: LocalCluster workers, one run each at a time (default: the cores, at most the runs to do).
        scheduler: address of a running Dask scheduler you trust (default: ``DASK_SCHEDULER_ADDRESS``,
            else a LocalCluster on 127.0.0.1).
        fresh: discard the folder's records and start over (default: resume).
        fmus: folder of the built FMUs (default: [`default_fmu_dir`][auvsync.default_fmu_dir]); missing ones are built first.
        dashboard_address: where a LocalCluster's dashboard listens (``"127.0.0.1:0"``: a free
            port); None (the default): no dashboard.
        security: a ``distributed.Security`` for a ``tls://`` scheduler (default: Dask's configuration).
        events: an object told of the campaign's progress (`auvsync_orchestrator.campaign.runner.Events`:
            ``started(outcome, pending)``, ``finished(record)``, ``closed()``).
        report: write the report (``results.parquet``, ``failures.csv``, ``summary.md``, figures) at the end.
        max_runs: the most runs the spec may ask for (default 10,000, at most 10,000,000); a larger design
            is refused before it is planned.

    Returns:
        The [`Campaign`][auvsync.Campaign]; [`Campaign.interrupted`][auvsync.Campaign.interrupted] says whether Ctrl-C stopped it.

    Raises:
        CampaignError: a bad spec (the message names its entry) or option (a ValueError).
        ImportError: the extra ``auvsync[campaign]`` is not installed.
    """
    from ..campaign.design import make_plan
    from ..campaign.runner import run_campaign
    from ..campaign.spec import load_spec

    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise CampaignError(f"workers must be an integer >= 1, got {workers!r}")
    require_extra()
    spec_path = Path(spec)
    plan = make_plan(load_spec(spec_path), max_runs)
    folder = campaign_out(spec_path) if out is None else Path(out)
    outcome = run_campaign(plan, folder, Path(fmus) if fmus is not None else default_fmu_dir(), workers=workers,
                           scheduler=scheduler, fresh=fresh, events=events, dashboard_address=dashboard_address, security=security)
    done = Campaign(folder, outcome)
    if report and not outcome.interrupted:
        done.write_report()
    return done


def tune(spec: str | os.PathLike, out: str | os.PathLike | None = None, *, workers: int | None = None,
         scheduler: str | None = None, fresh: bool = False, fmus: str | os.PathLike | None = None, security: Any = None,
         events: Events | None = None, report: bool = True, max_runs: int = MAX_RUNS) -> Campaign:
    """Run (or resume) the Optuna search of a spec with a ``[tune]`` table and return its [`Campaign`][auvsync.Campaign].

    Each trial is one run of the spec's scenario, recorded in ``out`` as a campaign's runs are, with
    Optuna's journal (``optuna.journal``) beside them: calling again on the same folder resumes.
    The arguments are [`campaign`][auvsync.campaign]'s (a LocalCluster here has no dashboard);
    ``max_runs`` bounds ``tune.n_trials``.  The report lists the best trials (or the Pareto front of
    several objectives) in ``summary.md`` and ``summary.json`` (``tune``) and draws the history in
    ``figures/tune_history.png``.

    Raises:
        CampaignError: a bad spec (the message names its entry), or one without ``[tune]``.
        ImportError: the extra ``auvsync[campaign]`` is not installed.
    """
    from ..campaign.spec import load_spec
    from ..campaign.tune import run_tune

    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise CampaignError(f"workers must be an integer >= 1, got {workers!r}")
    require_extra()
    spec_path = Path(spec)
    loaded = load_spec(spec_path)
    if loaded.tune is not None and loaded.tune.n_trials > max_runs:
        raise CampaignError(f"tune.n_trials: {loaded.tune.n_trials} trials, more than {max_runs} (max_runs)")
    folder = (Path.cwd() / RUNS_DIR / f"tune-{spec_path.stem}") if out is None else Path(out)
    outcome = run_tune(loaded, folder, Path(fmus) if fmus is not None else default_fmu_dir(), workers=workers, scheduler=scheduler,
                       fresh=fresh, events=events, security=security)
    done = Campaign(folder, outcome)
    if report and not outcome.interrupted:
        done.write_report()
    return done


def require_extra() -> None:
    """Raise ImportError, saying which extra to install, when the campaign's dependencies are missing."""
    try:
        import dask.distributed  # noqa: F401
        import optuna  # noqa: F401
        import SALib  # noqa: F401
        import tomli_w  # noqa: F401
        import tqdm  # noqa: F401
    except ImportError as err:
        raise ImportError(f"campaigns need the extra auvsync[campaign] (pip install -e '.[campaign]'): {err}") from err


class Campaign:
    """A campaign folder and what its last [`campaign`][auvsync.campaign] call did.

    Attributes:
        out: the campaign's folder.
        outcome: the counts of the call (``total``, ``skipped``, ``ran``, ``counts`` by status,
            ``interrupted``, ``scheduler``, ``dashboard``); None for a folder opened with `open`.
    """

    def __init__(self, out: Path, outcome=None):
        self.out = Path(out)
        self.outcome = outcome
        self.report_paths: list[Path] = []

    @classmethod
    def open(cls, out: str | os.PathLike) -> Campaign:
        """An existing campaign folder (``campaign run --out``), to read its status or report."""
        return cls(Path(out))

    @property
    def interrupted(self) -> bool:
        """Did Ctrl-C stop the call before every run was recorded (call [`campaign`][auvsync.campaign] again to resume)?"""
        return bool(self.outcome is not None and self.outcome.interrupted)

    def status(self) -> dict[str, Any]:
        """The runs done and pending, and the count of each status (``ok``, ``failed``, ``timeout``, ...)."""
        from ..campaign.records import CampaignDir

        return CampaignDir(self.out).status()

    def write_report(self) -> list[Path]:
        """Write ``results.parquet``, ``failures.csv``, ``summary.md`` and the figures into `out`; their paths."""
        from ..campaign.report import write_report

        self.report_paths = [Path(p) for p in write_report(self.out)]
        return self.report_paths

    @property
    def results(self) -> pd.DataFrame:
        """One row per run (its id, seed, status, parameters and metrics) as a pandas DataFrame, from ``results.parquet``.

        The report is written first when the folder has none.
        """
        import pandas as pd

        path = self.out / "results.parquet"
        if not path.exists():
            self.write_report()
        return pd.read_parquet(path)

    def __repr__(self) -> str:
        if self.outcome is None:
            return f"<Campaign out={str(self.out)!r}>"
        o = self.outcome
        counts = ", ".join(f"{k} {v}" for k, v in sorted(o.counts.items())) or "nothing run"
        return (f"<Campaign {o.total} runs, {o.skipped} done before, {o.ran} run: {counts}"
                f"{' (interrupted)' if o.interrupted else ''}; out={str(self.out)!r}>")
