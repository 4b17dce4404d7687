"""``auvsync campaign run | status | report``: the argument parsing of the campaign group and its delegation.

Exit codes as for the other commands: 0 success (every run recorded,
whatever its status), 1 some runs could not be run (lost workers, task
errors), 2 bad input (the message names the spec entry), 130 interrupted
(resume with the same command).
"""

from __future__ import annotations

import sys
from pathlib import Path


def add_parser(sub, default_fmu_dir: Path) -> None:
    c = sub.add_parser("campaign", help="many runs of one scenario on Dask: run, status, report")
    csub = c.add_subparsers(dest="campaign_command", required=True)
    r = csub.add_parser("run", help="run (or resume) a campaign spec")
    r.add_argument("spec", type=Path, help="campaign spec (TOML)")
    r.add_argument("--out", type=Path, default=None, help="campaign folder (default: out/campaign-<spec name>)")
    r.add_argument("--workers", type=int, default=None, help="LocalCluster workers (default: the number of cores)")
    r.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (default: DASK_SCHEDULER_ADDRESS, else a LocalCluster)")
    r.add_argument("--fresh", action="store_true", help="discard the folder's records and start over")
    r.add_argument("--fmus", type=Path, default=default_fmu_dir, help="folder of built FMUs (built when missing)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    s = csub.add_parser("status", help="runs done, failed and pending in a campaign folder")
    s.add_argument("dir", type=Path)
    p = csub.add_parser("report", help="results.parquet, failures.csv, summary.md and figures of a campaign folder")
    p.add_argument("dir", type=Path)


class _Bar:
    """tqdm progress bar on stderr: runs done, failed, time left."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.bar = None
        self.failed = 0

    def started(self, outcome, pending):
        where = outcome.scheduler or "no cluster needed"
        print(f"campaign: {outcome.total} runs, {outcome.skipped} already done, {pending} to run; scheduler {where}", file=sys.stderr)
        if outcome.dashboard:
            print(f"campaign: Dask dashboard {outcome.dashboard}", file=sys.stderr)
        if pending and not self.quiet and sys.stderr.isatty():  # no \r frames in a log
            from tqdm import tqdm

            self.bar = tqdm(total=pending, unit="run", file=sys.stderr, dynamic_ncols=True, desc="runs")
            self.bar.set_postfix(failed=0)

    def finished(self, record):
        if record["status"] != "ok":
            self.failed += 1
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(failed=self.failed)

    def closed(self):
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _error(message: str) -> int:
    print(f"auvsync: error: {message}", file=sys.stderr)
    return 2


def main(args) -> int:
    from .spec import CampaignError

    try:
        if args.campaign_command == "run":
            return _run(args)
        if args.campaign_command == "status":
            return _status(args)
        if args.campaign_command == "report":
            return _report(args)
    except CampaignError as err:
        return _error(str(err))
    return _error(f"unknown campaign command {args.campaign_command}")  # pragma: no cover


def _run(args) -> int:
    from .design import make_plan
    from .runner import run_campaign
    from .spec import load_spec

    if args.workers is not None and args.workers < 1:
        return _error(f"--workers must be >= 1, got {args.workers}")
    try:
        import dask.distributed  # noqa: F401
        import tqdm  # noqa: F401
    except ImportError as err:
        return _error(f"campaigns need the extra auvsync[campaign] (pip install -e '.[campaign]'): {err}")
    plan = make_plan(load_spec(args.spec))
    out = args.out or Path("out") / f"campaign-{args.spec.stem}"
    try:
        outcome = run_campaign(plan, out, args.fmus, workers=args.workers, scheduler=args.scheduler, fresh=args.fresh,
                               events=_Bar(args.quiet))
    except OSError as err:  # an unreachable scheduler
        return _error(f"--scheduler: cannot reach the Dask scheduler: {err}")
    except KeyboardInterrupt:  # before the runs started (while the cluster was starting)
        print("campaign: interrupted before any run finished; run the same command again to resume", file=sys.stderr)
        return 130
    counts = ", ".join(f"{k} {v}" for k, v in sorted(outcome.counts.items())) or "nothing run"
    if outcome.interrupted:
        print(f"campaign: interrupted after {outcome.ran} runs ({counts}); run the same command again to resume", file=sys.stderr)
        return 130
    print(f"campaign {out}: {outcome.total} runs, {outcome.skipped} skipped (done before), {outcome.ran} run: {counts}")
    return 1 if outcome.counts.get("lost") or outcome.counts.get("error") else 0


def _status(args) -> int:
    from .records import STATUSES, CampaignDir

    st = CampaignDir(args.dir).status()
    print(f"{args.dir}: scenario {st['scenario']}, spec {st['spec_source']}")
    print(f"  {st['done']} of {st['total']} runs done, {st['pending']} pending; " + ", ".join(f"{s} {st[s]}" for s in STATUSES))
    return 0


def _report(args) -> int:
    from .report import write_report

    for path in write_report(args.dir):
        print(path)
    return 0
