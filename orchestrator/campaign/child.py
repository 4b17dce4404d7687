"""One campaign run's process: ``python -m auvsync_orchestrator.campaign.child [options] -- RUN-ARGS``.

It limits its own address space (``RLIMIT_AS``), asks the kernel to kill it
when the worker that started it dies (``PR_SET_PDEATHSIG``, Linux), then
hands ``RUN-ARGS`` to ``auvsync run``; it ends with ``os._exit`` (see the
end of this file), once its extracted FMUs are removed.  The limit is set here, first thing
in the fresh process, rather than in a ``preexec_fn``: Dask workers run
tasks in threads, and ``preexec_fn`` is unsafe in a threaded parent (see the
``subprocess`` documentation).

``--test-hook crash`` (a real SIGSEGV: a read at address 0), ``--test-hook
hang`` and ``--test-hook kill-worker`` (SIGKILL to the worker process that
started it) exist only for the tests of the campaign's isolation.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys


def limit_memory(mb: int) -> None:
    import resource

    limit = mb * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def die_with_parent() -> None:
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        return
    if os.getppid() == 1:  # the parent died before the call
        os._exit(1)


def test_hook(hook: str | None) -> None:
    """TEST ONLY: ``crash`` (SIGSEGV), ``hang`` (forever), ``kill-worker`` (SIGKILL to the parent, then hang); None: nothing."""
    if hook == "crash":
        import ctypes
        import faulthandler

        faulthandler.disable()
        ctypes.string_at(0)  # SIGSEGV
    elif hook == "kill-worker":
        os.kill(os.getppid(), signal.SIGKILL)
    if hook in ("hang", "kill-worker"):
        import time

        while True:
            time.sleep(3600)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m auvsync_orchestrator.campaign.child")
    p.add_argument("--memory-mb", type=int, default=0, help="address-space limit [MiB]; 0: none")
    p.add_argument("--test-hook", choices=("crash", "hang", "kill-worker"), default=None, help="TEST ONLY: segfault or hang instead of running")
    p.add_argument("run_args", nargs=argparse.REMAINDER)
    args = p.parse_args(argv)
    if args.memory_mb:
        limit_memory(args.memory_mb)
    die_with_parent()
    test_hook(args.test_hook)
    run_args = args.run_args[1:] if args.run_args[:1] == ["--"] else args.run_args
    from ..cli import main as cli_main

    return cli_main(["run", *run_args])


if __name__ == "__main__":
    from ..common.tempdirs import leave

    # Leave without the interpreter's teardown: with FMU libraries loaded it corrupts the heap
    # now and then ("corrupted double-linked list", SIGABRT after a complete run: about 1 exit
    # in 15 of `auvsync run case1` here).  Every file of the run is written and closed by now;
    # the extracted FMUs are removed on the way out.
    leave(main())
