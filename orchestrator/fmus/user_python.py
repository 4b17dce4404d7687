"""The per-user record of the Python that our FMUs run in when their host is not Python: where it is, what it says.

An FMU built by default records no interpreter (no path of the build
machine travels inside it).  The build writes the building interpreter
into a file of the user instead, one per CPython minor version, which the
loader shim (``src/fmu_shim/auvsync_shim.c``) reads after
``AUVSYNC_FMU_PYTHON`` and the FMU's own record (``auvsync build --python
PATH``):

* Linux and other POSIX systems: ``$XDG_CONFIG_HOME/auvsync/fmu-python3.X.cfg``
  when ``XDG_CONFIG_HOME`` is an absolute path (XDG Base Directory
  Specification 0.8), else ``$HOME/.config/auvsync/fmu-python3.X.cfg``; no
  file when neither is set;
* Windows: ``%APPDATA%\\auvsync\\fmu-python3.X.cfg`` (written for the
  record: the Windows binary is pythonfmu's own, which finds Python on
  ``PATH``).

Its lines are the shim's ``key=value`` form: ``executable=`` (the
interpreter, a venv's ``bin/python`` as it was called) and ``libpython=``
(its shared library).  Every default build on the machine writes the same
two lines for the same interpreter; the last build wins.  The file is
written whole (:mod:`auvsync_orchestrator.common.atomic`), and not at all when it
already says the same.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from ..common.atomic import write_text_atomic

_FOLDER = "auvsync"


def file_name(version: tuple) -> str:
    """``fmu-python3.11.cfg`` for ``version`` (3, 11)."""
    return f"fmu-python{version[0]}.{version[1]}.cfg"


def user_file(version: tuple = sys.version_info[:2], env=None, platform: str = sys.platform) -> Path | None:
    """The user file of CPython ``version`` in environment ``env`` (default: this process's), or None when there is none."""
    env = os.environ if env is None else env
    if platform == "win32":
        base = env.get("APPDATA")
        return Path(base) / _FOLDER / file_name(version) if base else None
    xdg = env.get("XDG_CONFIG_HOME") or ""
    if xdg.startswith("/"):
        return Path(xdg) / _FOLDER / file_name(version)
    home = env.get("HOME") or ""
    return Path(home) / ".config" / _FOLDER / file_name(version) if home else None


def user_file_text(executable: str, libpython: str, version: tuple) -> str:
    """What the user file says of ``executable`` (and its ``libpython``), a CPython ``version``."""
    return (f"# written by auvsync build: the CPython {version[0]}.{version[1]} that auvsync's FMUs run in when their host\n"
            "# is not Python (read by their loader shim when AUVSYNC_FMU_PYTHON is not set and the FMU records\n"
            "# no interpreter of its own); every build rewrites it, the last one wins\n"
            f"executable={executable}\nlibpython={libpython}\n")


def write_user_file(executable: str, libpython: str, version: tuple = sys.version_info[:2], env=None) -> Path | None:
    """Record ``executable`` and ``libpython`` in the user file (atomically; untouched when it says so already).

    Returns the file, or None when the environment names no place for it
    (neither ``XDG_CONFIG_HOME`` nor ``HOME``).  Raises :class:`OSError`
    when it cannot be written.
    """
    path = user_file(version, env)
    if path is None:
        return None
    text = user_file_text(executable, libpython, version)
    try:
        if path.read_text() == text:
            return path
    except (OSError, UnicodeDecodeError):
        pass
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, text)
    return path


__all__ = ["file_name", "user_file", "user_file_text", "write_user_file"]
