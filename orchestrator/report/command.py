"""``auvsync report RUN_DIR [--out FILE]``: the handler behind :mod:`orchestrator.cli`'s parser."""

from __future__ import annotations

import sys


def report(args) -> int:
    """Write the report of the run in ``args.run_dir``; prints its path.  2: not a run's folder, or an unwritable ``--out``."""
    from ..results.folder import record
    from .page import ReportError, write_report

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
