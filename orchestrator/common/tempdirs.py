"""Temporary folders this process owns, removed on every way out of it.

A run unzips each FMU it loads into a folder of the temporary directory
(:func:`auvsync_orchestrator.fmus.archive.extract_fmu`), once per process: the FMU's
binary stays loaded from there (see ``master._extract``), so the folder
lives as long as the process.  A private build of the C stepping loop
(:mod:`auvsync_orchestrator.cosim.native`) is another such folder.  They are made by
:func:`make` and removed by :func:`remove_all`, which runs

- at a normal interpreter exit (``atexit``);
- in :func:`leave`, the ``os._exit`` that ``auvsync`` and a campaign's
  child end with (they skip the interpreter's teardown, see ``cli.entry``),
  whatever the run's outcome: success, failure, interrupt;
- before the watchdog's forced exit (``auvsync_orchestrator.cosim.watchdog``) and at the
  end of a ``--jobs`` worker.

Removing a folder whose shared object is loaded is safe on Linux (the
mapping keeps the file).  A process killed by a signal (SIGKILL, a crash)
removes nothing: a campaign therefore gives each child its scratch folder
as ``TMPDIR``, and removes that folder itself; outside a campaign, each
folder's name carries the process id that made it
(``<prefix><pid>-<random>``), and the first :func:`make` of a process
removes the folders of this user whose process is gone
(:func:`sweep_dead`).  A forked child does not remove its parent's folders
(each is removed by the process that made it).
"""

from __future__ import annotations

import atexit
import os
import shutil
import sys
import tempfile

#: (pid of the process that made it, folder)
_OURS: list = []


#: the prefixes of the folders made here (``make``'s callers), for :func:`sweep_dead`
PREFIXES = ("auvsync_fmu_", "auvsync-native-")
#: processes that have swept the temporary directory already
_SWEPT: set = set()


def make(prefix: str) -> str:
    """A new private folder (mode 0700) in the temporary directory, removed when this process ends.

    Its name is ``<prefix><pid>-<random>``; the first call of a process removes the folders of dead processes first.
    """
    pid = os.getpid()
    if pid not in _SWEPT:
        _SWEPT.add(pid)
        sweep_dead()
    folder = tempfile.mkdtemp(prefix=f"{prefix}{pid}-")
    _OURS.append((pid, folder))
    return folder


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):  # (another user's process, or no way to tell: taken as alive)
        return True
    return True


def sweep_dead(base: str | None = None) -> list:
    """Remove the folders :func:`make` made in ``base`` (the temporary directory) for processes that no longer run.

    Only this user's folders, named ``<prefix><pid>-...`` with a prefix of :data:`PREFIXES`; a process id
    that runs again (reused) keeps its folder.  Returns the folders removed.
    """
    base = base or tempfile.gettempdir()
    uid = os.getuid() if hasattr(os, "getuid") else None
    removed = []
    try:
        entries = list(os.scandir(base))
    except OSError:
        return removed
    for entry in entries:
        prefix = next((p for p in PREFIXES if entry.name.startswith(p)), None)
        pid_text = entry.name[len(prefix):].split("-", 1)[0] if prefix else ""
        if not pid_text.isdigit() or int(pid_text) == os.getpid():
            continue
        try:
            if not entry.is_dir(follow_symlinks=False) or (uid is not None and entry.stat(follow_symlinks=False).st_uid != uid):
                continue
        except OSError:
            continue
        if not _alive(int(pid_text)):
            shutil.rmtree(entry.path, ignore_errors=True)
            removed.append(entry.path)
    return removed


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
