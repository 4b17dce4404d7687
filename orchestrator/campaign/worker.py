"""A campaign's long-lived worker process: ``python -m auvsync_orchestrator.campaign.worker --reply-fd FD [--memory-mb N]``.

It runs many campaign runs, one after the other, each exactly as ``auvsync
run`` runs it (:func:`auvsync_orchestrator.cli.main` with the run's arguments, in this
process), so that the interpreter starts, imports and unzips the FMUs once
and not once per run.  What does not change from run to run is done once:
the instances of one run are reset for the next
(:mod:`auvsync_orchestrator.cosim.reuse`) rather than instantiated again, the
command line's parser is made once, and each FMU file is compared with the
FMU sources once (:func:`auvsync_orchestrator.fmus.system.sources_checked_once`).
A run's folder is scratch (the campaign removes it when the run ends and
keeps its record): its files are renamed into place but not flushed to disk
(:func:`auvsync_orchestrator.common.atomic.scratch_files`).

Like the one-run child (:mod:`.child`) it limits its own address space
(``RLIMIT_AS``) and dies with the process that started it
(``PR_SET_PDEATHSIG``).  It reads one request per line on standard input
(JSON: ``{"args": [...], "test_hook": null}``) and writes one reply per line
(JSON: ``{"returncode": ..., "stderr": ..., "seconds": ..., "leaving": ...}``) on ``FD``,
after a first ``{"ready": ...}`` line once its imports are done.  What a run
writes to standard output is dropped and what it writes to ``sys.stderr``
is its reply's ``stderr``; the process's own file descriptors 1 and 2
(C code, a crash's last words) go wherever its parent pointed them.

A run that cannot leave the process in a known state ends it: a
``MemoryError`` (the address-space limit reached) or any exception that
``auvsync run`` does not turn into an exit code is replied as a failure
(exit code :data:`BROKEN`, with the error), then the process leaves.  The
end of standard input ends it too.  The test hooks of :mod:`.child`
(``crash``, ``hang``, ``kill-worker``) and ``swell`` (allocate until the
address-space limit is reached) exist only for the tests of the campaign's
isolation.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import sys
import time
import traceback
from contextlib import redirect_stderr, redirect_stdout

from .child import die_with_parent, limit_memory, test_hook

#: the exit code of a run after which this process leaves (a MemoryError, or an exception ``auvsync run`` did not expect)
BROKEN = 70
#: characters of a run's stderr kept in its reply
STDERR_CHARS = 16_000


def _swell() -> None:
    """TEST ONLY: allocate 64 MiB blocks until the address-space limit refuses one (a MemoryError)."""
    blocks = []
    while True:
        blocks.append(bytearray(64 << 20))


def _warm() -> None:
    """Import what a run needs (numpy, fmpy, pyarrow, the pipeline) before the first: ``ready`` means ready, and a
    run's timeout is the run's, not the imports' (its FMUs are still unzipped and loaded by the first run that needs them)."""
    import fmpy.fmi2  # noqa: F401
    import pyarrow.parquet  # noqa: F401

    from .. import cli, commands  # noqa: F401
    from ..api import runs  # noqa: F401
    from ..results import summary  # noqa: F401
    from ..scenario import preflight  # noqa: F401


def _one_run(request: dict, parser) -> tuple:
    """(reply, keep going) of one request; ``parser``: ``auvsync``'s (:func:`auvsync_orchestrator.cli.make_parser`)."""
    from ..cli import main as cli_main

    hook = request.get("test_hook")
    if hook == "swell":
        request = dict(request, test_hook=None)
    else:
        test_hook(hook)
    err = io.StringIO()
    start = time.perf_counter()
    keep = True
    try:
        with redirect_stdout(io.StringIO()), redirect_stderr(err):
            if hook == "swell":
                _swell()
            code = cli_main(["run", *request["args"]], parser)
    except MemoryError:
        code, keep = BROKEN, False
        err.write("auvsync: run failed: MemoryError: out of memory under the worker's address-space limit (memory_mb)\n")
    except BaseException as exc:  # whatever it was, the process is not trusted with another run
        code, keep = BROKEN, False
        err.write("".join(traceback.format_exception(type(exc), exc, exc.__traceback__)))
    text = err.getvalue()
    return {"returncode": int(code), "stderr": text[-STDERR_CHARS:], "seconds": time.perf_counter() - start}, keep


def serve(requests, reply) -> int:
    """Answer each request line of ``requests`` on ``reply`` until the end of input (0) or a run that broke the process."""
    from ..cli import make_parser
    from ..common.atomic import scratch_files
    from ..cosim.reuse import InstancePool, reusing_instances
    from ..fmus.system import sources_checked_once

    pool = InstancePool()
    parser = make_parser()
    with reusing_instances(pool), sources_checked_once(), scratch_files():
        for line in requests:
            if not line.strip():
                continue
            answer, keep = _one_run(json.loads(line), parser)
            answer.update(reused=pool.reused, created=pool.created, leaving=not keep)
            reply.write(json.dumps(answer) + "\n")
            reply.flush()
            if not keep:
                return BROKEN
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m auvsync_orchestrator.campaign.worker")
    p.add_argument("--reply-fd", type=int, required=True, help="file descriptor the replies are written to")
    p.add_argument("--memory-mb", type=int, default=0, help="address-space limit [MiB]; 0: none")
    args = p.parse_args(argv)
    if args.memory_mb:
        limit_memory(args.memory_mb)
    die_with_parent()
    reply = os.fdopen(args.reply_fd, "w", encoding="utf-8")
    _warm()
    reply.write(json.dumps({"ready": True, "pid": os.getpid()}) + "\n")
    reply.flush()
    return serve(sys.stdin, reply)


if __name__ == "__main__":
    from ..common.tempdirs import leave

    # as the child: leave without the interpreter's teardown (FMU libraries are loaded), the extracted FMUs removed
    leave(main())
