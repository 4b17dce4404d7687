"""Files written whole or not at all: a temporary file in the same folder, then ``os.replace``.

A reader (a neighbour's script, a resumed campaign) sees either the old
file or the new one, never half of one, and a crash leaves at most a
hidden temporary file (``.<name>.<random>.tmp``).  The temporary name is
unique (``mkstemp``), so two processes writing the same target (two runs
building into one ``fmus/``) do not write into each other's file; the last
rename wins, with a whole file.  ``mkstemp`` creates the file with mode
0600; before the rename it gets the mode an ordinary ``open`` would give
(0666 less the umask), so a group can read results on a shared file system
when the umask lets it.

* :func:`atomic_path` - a temporary path to write by any means (zipfile,
  pyarrow, a subprocess), renamed over the target on success;
* :func:`write_text_atomic`, :func:`write_json_atomic` - the common cases;
* :func:`umask` - the process's umask, read without changing it;
* :func:`scratch_files` - the same without the flush to disk, for files
  that are removed soon (a campaign worker's run folders); :func:`sync_folder`
  - a folder's renames flushed to disk.
"""

from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path


def umask() -> int:
    """The process's file mode creation mask.

    Read from ``/proc/self/status`` (Linux 4.7+), which does not change it; elsewhere
    ``os.umask`` is set and put back (briefly visible to the process's other threads).
    """
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def temporary_path(path) -> Path:
    """A new, empty, uniquely named file next to ``path`` (``.<name>.<random>.tmp``); the caller removes or renames it."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    return Path(tmp)


#: whether :func:`commit` flushes a file to disk before its rename (False inside :func:`scratch_files`)
_FSYNC = [True]


@contextmanager
def scratch_files():
    """Within it, files are still written whole and renamed into place, but not flushed to disk (no ``fsync``).

    For a process whose files are scratch: a campaign's worker writes each
    run's folder into a temporary folder that is removed when the run ends;
    what is kept of a run is its record, which the campaign's process writes
    (and flushes) in a record batch.  A crash of the machine loses nothing
    such a process wrote that anyone would read.
    """
    before, _FSYNC[0] = _FSYNC[0], False
    try:
        yield
    finally:
        _FSYNC[0] = before


def sync_folder(folder) -> None:
    """Flush ``folder``'s entries (the renames into it) to disk; a no-op where folders cannot be opened (Windows)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def commit(tmp, path, mode: int = 0o666) -> Path:
    """Flush ``tmp`` to disk (unless :func:`scratch_files`), give it ``mode`` less the umask, and rename it to ``path`` (atomic on POSIX)."""
    with open(tmp, "rb+") as f:
        if _FSYNC[0]:
            os.fsync(f.fileno())
        os.fchmod(f.fileno(), mode & ~umask())
    os.replace(tmp, path)
    return Path(path)


@contextmanager
def atomic_path(path, mode: int = 0o666):
    """``with atomic_path(p) as tmp:`` write ``tmp``; on success it becomes ``p``, on an exception it is removed."""
    tmp = temporary_path(path)
    try:
        yield tmp
        commit(tmp, path, mode)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomic(path, text: str, newline: str | None = None) -> Path:
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline=newline) as f:
        f.write(text)
    return Path(path)


def write_json_atomic(path, data, indent: int = 1) -> Path:
    return write_text_atomic(path, json.dumps(data, indent=indent, allow_nan=True) + "\n")
