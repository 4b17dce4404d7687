"""``auvsync campaign run | tune | status | report``: the argument parsing of the campaign group and its delegation.

Its exit codes are :data:`RUN_EXIT_CODES` (the epilog of ``auvsync campaign run --help``).
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..api.options import FMU_DIR_WHERE
from .limits import MAX_RUNS, MAX_RUNS_CEILING

#: the epilog of ``auvsync campaign run --help``
RUN_EXIT_CODES = """\
exit codes:
  0    every run recorded, whatever its status (a failed run is a result of
       the study; a closing warning on stderr says how many did not end ok)
  1    some runs could not be run (lost workers, task errors)
  2    bad input: a bad spec (the message names its entry) or option; nothing
       is run
  130  interrupted by Ctrl-C: run the same command again to resume
"""


def _fmus_and_quiet(p, default_fmu_dir: Path) -> None:
    """``--fmus`` and ``--quiet``, the same for ``campaign run`` and ``campaign tune``."""
    p.add_argument("--fmus", type=Path, default=default_fmu_dir, metavar="DIR",
                   help=f"folder of built FMUs, the missing or stale ones built into it first (default: {FMU_DIR_WHERE})")
    p.add_argument("--quiet", action="store_true", help="no progress bar (default: a bar on stderr when it is a terminal)")


def add_parser(sub, default_fmu_dir: Path, command) -> None:
    """``auvsync campaign run | status | report`` on the subcommands ``sub`` of ``auvsync``; every argument has its help.

    ``command(parent, name, help, description, **kwargs)``: the CLI's maker of a subcommand (its
    formatter), passed in so that this package need not import :mod:`auvsync_orchestrator.cli`.
    """
    c = command(sub, "campaign", "many runs of one scenario on Dask: run, status, report",
                "A campaign runs one scenario many times over a design of its parameters\n"
                "(a grid, random, LHS or Sobol points), on a Dask LocalCluster or a\n"
                "cluster, in long-lived worker processes (a crash costs one run), and\n"
                "reports the metrics of every run.")
    csub = c.add_subparsers(dest="campaign_command", required=True, metavar="COMMAND", title="commands")
    r = command(csub, "run", "run (or resume) a campaign spec",
                "Run the runs of a campaign spec that its folder has not recorded yet (a\n"
                "campaign stopped by Ctrl-C resumes with the same command).", epilog=RUN_EXIT_CODES)
    r.add_argument("spec", type=Path, metavar="SPEC", help="the campaign spec (a TOML file)")
    r.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="campaign folder: its records, then its report (default: out/campaign-<spec name>)")
    r.add_argument("--workers", type=int, default=None, metavar="N",
                   help="LocalCluster workers, one run each at a time (default: the number of cores, at most the "
                        "runs to do)")
    r.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="address of a running Dask scheduler you trust: it can run code here and on its workers "
                        "(default: DASK_SCHEDULER_ADDRESS, else a LocalCluster on 127.0.0.1)")
    r.add_argument("--dashboard-address", default=None, metavar="HOST:PORT",
                   help="where the LocalCluster's dashboard listens (default 127.0.0.1:0, a free port on this machine only; "
                        ":PORT listens on every interface, unauthenticated)")
    r.add_argument("--no-dashboard", action="store_true", help="no dashboard for the LocalCluster (default: a dashboard)")
    _add_tls(r)
    r.add_argument("--fresh", action="store_true",
                   help="discard the folder's records and start over (default: resume, the runs recorded kept)")
    _fmus_and_quiet(r, default_fmu_dir)
    r.add_argument("--max-runs", type=int, default=MAX_RUNS, metavar="N",
                   help=f"refuse a spec of more than N runs, before planning (default {MAX_RUNS}, at most {MAX_RUNS_CEILING})")
    t = command(csub, "tune", "search a spec's parameters with Optuna (its [tune] table), or resume the search",
                "Run Optuna's trials of a spec with a [tune] table: each trial one run of the\n"
                "scenario, recorded in the campaign folder with Optuna's journal\n"
                "(optuna.journal); the same command on the same folder resumes. Ends with\n"
                "the report: the best trials (or the Pareto front) and the history.", epilog=RUN_EXIT_CODES)
    t.add_argument("spec", type=Path, metavar="SPEC", help="the campaign spec with a [tune] table (a TOML file)")
    t.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="campaign folder: its journal, records and report (default: out/tune-<spec name>)")
    t.add_argument("--workers", type=int, default=None, metavar="N",
                   help="LocalCluster workers, one trial each at a time (default: the number of cores, at most the trials to do)")
    t.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="address of a running Dask scheduler you trust (default: DASK_SCHEDULER_ADDRESS, else a LocalCluster "
                        "on 127.0.0.1 without a dashboard)")
    _add_tls(t)
    t.add_argument("--fresh", action="store_true", help="discard the folder's trials and start over (default: resume)")
    _fmus_and_quiet(t, default_fmu_dir)
    s = command(csub, "status", "runs done, failed and pending in a campaign folder",
                "Count the runs of a campaign folder: done, pending, and each status\n"
                "(ok, failed, timeout, ...).")
    s.add_argument("dir", type=Path, metavar="DIR", help="the campaign folder (campaign run's --out)")
    p = command(csub, "report", "results.parquet, failures.csv, summary.md and figures of a campaign folder",
                "Write the report of a campaign folder into it: results.parquet (one row\n"
                "per run: its parameters and metrics), failures.csv, summary.md and the\n"
                "figures; prints one path per line.")
    p.add_argument("dir", type=Path, metavar="DIR", help="the campaign folder (campaign run's --out)")


def _add_tls(parser) -> None:
    """The client's TLS options of ``run`` and ``tune`` (:func:`_security` checks them)."""
    parser.add_argument("--tls-ca-file", type=Path, default=None, metavar="CA",
                        help="CA certificate (PEM) of a tls:// scheduler (default: Dask's configuration)")
    parser.add_argument("--tls-cert", type=Path, default=None, metavar="CERT",
                        help="this client's certificate (PEM) for a tls:// scheduler (default: Dask's configuration)")
    parser.add_argument("--tls-key", type=Path, default=None, metavar="KEY",
                        help="this client's private key (PEM; default: in --tls-cert)")


class _Bar:
    """tqdm progress bar on stderr: runs done, failed, time left."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.bar = None
        self.failed = 0
        self.first_failure = None  # the first record that is not ok, for the closing line

    def started(self, outcome, pending):
        where = outcome.scheduler or "no cluster needed"
        print(f"campaign: {outcome.total} runs, {outcome.skipped} already done, {pending} to run; scheduler {where}", file=sys.stderr)
        if outcome.dashboard:
            where = ""
            if outcome.dashboard_listens:
                everywhere = any(a.startswith(("0.0.0.0:", "[::]:")) for a in outcome.dashboard_listens)
                where = (f" (listening on {', '.join(outcome.dashboard_listens)}"
                         + (": every interface, without authentication)" if everywhere else ")"))
            print(f"campaign: Dask dashboard {outcome.dashboard}{where}", file=sys.stderr)
        if pending and not self.quiet and sys.stderr.isatty():  # no \r frames in a log
            from tqdm import tqdm

            self.bar = tqdm(total=pending, unit="run", file=sys.stderr, dynamic_ncols=True, desc="runs")
            self.bar.set_postfix(failed=0)

    def finished(self, record):
        if record["status"] != "ok":
            self.failed += 1
            if self.first_failure is None:
                self.first_failure = record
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
        if args.campaign_command == "tune":
            return _tune(args)
        if args.campaign_command == "status":
            return _status(args)
        if args.campaign_command == "report":
            return _report(args)
    except CampaignError as err:
        return _error(str(err))
    return _error(f"unknown campaign command {args.campaign_command}")  # pragma: no cover


def _dashboard(args) -> str | None:
    """The LocalCluster's dashboard address from --dashboard-address / --no-dashboard; ValueError naming what is wrong."""
    from .cluster import DASHBOARD

    if args.no_dashboard:
        if args.dashboard_address is not None:
            raise ValueError("--dashboard-address and --no-dashboard contradict each other")
        return None
    if args.dashboard_address is None:
        return DASHBOARD
    host, sep, port = args.dashboard_address.rpartition(":")
    if not sep or not port.isdigit() or int(port) > 65535 or " " in host or "/" in host:
        raise ValueError(f"--dashboard-address: expected HOST:PORT or :PORT with a port 0-65535 (e.g. 127.0.0.1:8787), "
                         f"got {args.dashboard_address!r}")
    return args.dashboard_address


def _security(args, address: str | None):
    """The client's distributed.Security from --tls-*, or None (Dask's configuration); ValueError naming what is wrong."""
    from .cluster import tls_security

    given = {flag: path for flag, path in (("--tls-ca-file", args.tls_ca_file), ("--tls-cert", args.tls_cert),
                                           ("--tls-key", args.tls_key)) if path is not None}
    if not given:
        import dask

        if address and address.startswith("tls://") and not (dask.config.get("distributed.comm.tls.ca-file", None)
                                                              and dask.config.get("distributed.comm.tls.client.cert", None)):
            raise ValueError(f"the scheduler {address} needs --tls-ca-file and --tls-cert (or Dask's configuration "
                             "distributed.comm.tls.ca-file and distributed.comm.tls.client.cert)")
        return None
    if not address:
        raise ValueError(f"{', '.join(given)}: for a tls:// scheduler (--scheduler or DASK_SCHEDULER_ADDRESS); "
                         "the LocalCluster listens on 127.0.0.1 only")
    if not address.startswith("tls://"):
        raise ValueError(f"{', '.join(given)}: the scheduler address {address} is not tls://")
    for flag in ("--tls-ca-file", "--tls-cert"):
        if flag not in given:
            raise ValueError(f"{flag} is needed with {', '.join(given)}")
    for flag, path in given.items():
        if not path.is_file():
            raise ValueError(f"{flag} {path}: no such file")
    return tls_security(args.tls_ca_file, args.tls_cert, args.tls_key)


def _warn_if_plain(address: str | None) -> None:
    """The warning of ``run`` and ``tune`` for a scheduler on another machine over plain TCP."""
    from .cluster import is_plain_remote

    if address and is_plain_remote(address):
        print(f"campaign: warning: the scheduler {address} is reached over plain TCP, neither encrypted nor authenticated: "
              "whoever controls it runs code on its workers and in this process; use tls:// or an SSH tunnel "
              "(docs/guides/campaigns.md, On a cluster)", file=sys.stderr)


def _refuse_workers_or_extra(args) -> int | None:
    """Exit 2 with its line for a ``--workers`` below 1 or a missing ``campaign`` extra (run and tune); None: go on."""
    from ..api.campaigns import require_extra

    if args.workers is not None and args.workers < 1:
        return _error(f"--workers must be >= 1, got {args.workers}")
    try:
        require_extra()
    except ImportError as err:
        return _error(str(err))
    return None


def _run(args) -> int:
    """``auvsync campaign run``: the options checked here, the campaign run by :func:`auvsync_orchestrator.api.campaigns.campaign`."""
    from ..api.campaigns import campaign
    from .cluster import scheduler_address

    refused = _refuse_workers_or_extra(args)
    if refused is not None:
        return refused
    address = scheduler_address(args.scheduler)
    try:
        dashboard = _dashboard(args)
        if address and (args.dashboard_address is not None or args.no_dashboard):
            raise ValueError(f"--dashboard-address and --no-dashboard are for the LocalCluster; the scheduler {address} has its own "
                             "(dask scheduler --dashboard-address / --no-dashboard)")
        security = _security(args, address)
    except ValueError as err:
        return _error(str(err))
    out = args.out or Path("out") / f"campaign-{args.spec.stem}"
    _warn_if_plain(address)
    events = _Bar(args.quiet)
    try:
        outcome = campaign(args.spec, out, workers=args.workers, scheduler=args.scheduler, fresh=args.fresh, fmus=args.fmus,
                           dashboard_address=dashboard, security=security, events=events, report=False,
                           max_runs=args.max_runs).outcome
    except OSError as err:  # an unreachable scheduler, or one that refused our certificate
        return _error(f"--scheduler: cannot reach the Dask scheduler: {err}")
    except KeyboardInterrupt:  # before the runs started (while the cluster was starting)
        print("campaign: interrupted before any run finished; run the same command again to resume", file=sys.stderr)
        return 130
    counts = ", ".join(f"{k} {v}" for k, v in sorted(outcome.counts.items())) or "nothing run"
    if outcome.interrupted:
        print(f"campaign: interrupted after {outcome.ran} runs ({counts}); run the same command again to resume", file=sys.stderr)
        return 130
    print(f"campaign {out}: {outcome.total} runs, {outcome.skipped} skipped (done before), {outcome.ran} run: {counts}")
    _say_failures(out, events)
    return 1 if outcome.counts.get("lost") or outcome.counts.get("error") else 0


def _tune(args) -> int:
    """``auvsync campaign tune``: delegated to :func:`auvsync_orchestrator.api.campaigns.tune`."""
    from ..api.campaigns import tune
    from .cluster import scheduler_address

    refused = _refuse_workers_or_extra(args)
    if refused is not None:
        return refused
    address = scheduler_address(args.scheduler)
    try:
        security = _security(args, address)
    except ValueError as err:
        return _error(str(err))
    out = args.out or Path("out") / f"tune-{args.spec.stem}"
    _warn_if_plain(address)
    events = _Bar(args.quiet)
    try:
        done = tune(args.spec, out, workers=args.workers, scheduler=args.scheduler, fresh=args.fresh, fmus=args.fmus, security=security,
                    events=events)
    except OSError as err:
        return _error(f"--scheduler: cannot reach the Dask scheduler: {err}")
    except KeyboardInterrupt:
        print("campaign tune: interrupted before any trial finished; run the same command again to resume", file=sys.stderr)
        return 130
    outcome = done.outcome
    counts = ", ".join(f"{k} {v}" for k, v in sorted(outcome.counts.items())) or "nothing run"
    if outcome.interrupted:
        print(f"campaign tune: interrupted after {outcome.ran} trials ({counts}); run the same command again to resume", file=sys.stderr)
        return 130
    print(f"campaign tune {out}: {outcome.total} trials, {outcome.skipped} done before, {outcome.ran} run: {counts}")
    for path in done.report_paths:
        print(path)
    return 1 if outcome.counts.get("lost") or outcome.counts.get("error") else 0


def _say_failures(out: Path, events: _Bar) -> None:
    """The closing warning when runs of the campaign (this time or before) did not end ok: how many, and the first error."""
    from .records import STATUSES, CampaignDir

    st = CampaignDir(out).status()
    bad = {s: st[s] for s in STATUSES if s != "ok" and st[s]}
    if not bad:
        return
    n_bad = sum(bad.values())
    print(f"auvsync: warning: {n_bad} of {st['total']} runs did not end ok ("
          + ", ".join(f"{s} {n}" for s, n in bad.items()) + f"); `auvsync campaign report {out}` lists them in failures.csv",
          file=sys.stderr)
    first = events.first_failure
    if first is not None:
        lines = (first.get("error") or "").strip().splitlines()
        said = [x for x in lines if x.startswith(("auvsync: run failed", "auvsync: error"))]  # what `auvsync run` said
        print(f"auvsync: first: {first['run_id']} ({first['status']}): {(said or lines or ['no message'])[0]}", file=sys.stderr)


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
