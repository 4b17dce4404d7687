"""Temporary folders this process owns, removed on every way out of it.

A run unzips each FMU it loads into a folder of the temporary directory
(:func:`orchestrator.fmus.archive.extract_fmu`), once per process: the FMU's
binary stays loaded from there (see ``master._extract``), so the folder
lives as long as the process.  A private build of the C stepping loop
(:mod:`orchestrator.cosim.native`) is another such folder.  They are made by
:func:`make` and removed by :func:`remove_all`, which runs

- at a normal interpreter exit (``atexit``);
- in :func:`leave`, the ``os._exit`` that ``auvsync`` and a campaign's
  child end with (they skip the interpreter's teardown, see ``cli.entry``),
  whatever the run's outcome: success, failure, interrupt;
- before the watchdog's forced exit (``orchestrator.cosim.watchdog``) and at the
  end of a ``--jobs`` worker.

Removing a folder whose shared object is loaded is safe on Linux (the
mapping keeps the file).  A process killed by a signal (SIGKILL, a crash)
removes nothing: a campaign therefore gives each child its scratch folder
as ``TMPDIR``, and removes that folder itself.  A forked child does not
remove its parent's folders (each is removed by the process that made it).
"""

from __future__ import annotations

import atexit
import os
import shutil
import sys
import tempfile

#: (pid of the process that made it, folder)
_OURS: list = []


def make(prefix: str) -> str:
    """A new private folder (mode 0700) in the temporary directory, removed when this process ends."""
    folder = tempfile.mkdtemp(prefix=prefix)
    _OURS.append((os.getpid(), folder))
    return folder


def forget(folder: str) -> None:
    """Remove ``folder`` now (made by :func:`make`)."""
    shutil.rmtree(folder, ignore_errors=True)
    _OURS[:] = [(pid, f) for pid, f in _OURS if f != folder]


def remove_all() -> None:
    """Remove every folder this process made with :func:`make`."""
    pid = os.getpid()
    for owner, folder in list(_OURS):
        if owner == pid:
            shutil.rmtree(folder, ignore_errors=True)
    _OURS[:] = [(owner, f) for owner, f in _OURS if owner != pid]


def leave(code: int):
    """End the process now with ``code``, without the interpreter's teardown, once output is flushed and our folders are gone."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):  # closed or None
            pass
    remove_all()
    os._exit(code)


atexit.register(remove_all)
