"""``auvsync report [RUN_DIR] [--out FILE]``: the handler behind :mod:`auvsync_orchestrator.cli`'s parser."""

from __future__ import annotations

import sys
from pathlib import Path

#: Where ``auvsync report`` looks for the last run when no RUN_DIR is given: the CLI's default ``--out``, the folders
#: below it (``--out out/mine``), and the API's ``runs/<name>-<time>/``.
LAST_RUN_PLACES = ("out", "out/*", "runs/*")


def last_run(here: Path) -> Path | None:
    """The folder of the last run below ``here``: of those in :data:`LAST_RUN_PLACES` with a summary.json, the one
    whose summary.json was written last (None: no run there)."""
    found = []
    for place in LAST_RUN_PLACES:
        for folder in sorted(here.glob(place)):
            summary = folder / "summary.json"
            try:
                if folder.is_dir() and summary.is_file():
                    found.append((summary.stat().st_mtime_ns, str(folder), folder))
            except OSError:
                continue
    return max(found)[2] if found else None


def report(args) -> int:
    """Write the report of the run in ``args.run_dir``; prints its path.  2: not a run's folder, or an unwritable ``--out``."""
    from ..results.folder import record
    from .page import ReportError, write_report

    if args.run_dir is None:
        args.run_dir = last_run(Path.cwd())
        if args.run_dir is None:
            print("auvsync: error: report: no RUN_DIR given and no run here to default to (none of "
                  f"{', '.join(p + '/' for p in LAST_RUN_PLACES)} holds a summary.json)", file=sys.stderr)
            return 2
        args.run_dir = args.run_dir.relative_to(Path.cwd())
    elif not args.run_dir.exists():
        print(f"auvsync: error: report: {args.run_dir}: no such folder (it does not exist)", file=sys.stderr)
        return 2
    try:
        path = write_report(args.run_dir, args.out)
        if path.parent.resolve() == args.run_dir.resolve():  # the next run into the folder removes it with the run's files
            record(args.run_dir, [path.name])
    except ReportError as err:
        print(f"auvsync: error: report: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        where = err.filename if err.filename is not None else "a file"
        print(f"auvsync: error: report: {where}: {err.strerror or err}", file=sys.stderr)
        return 2
    print(path)
    return 0
