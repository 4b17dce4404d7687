"""The loader shim's choice of Python, reproduced: which interpreter and libpython ``src/fmu_shim`` loads in a host without Python.

Its order (read from ``src/fmu_shim/auvsync_shim.c``), the first source
that names a file of this machine winning: ``AUVSYNC_FMU_PYTHON`` (and
``AUVSYNC_FMU_LIBPYTHON``; set to a file that does not exist, the shim
refuses to instantiate); the FMU's own ``<id>.shim.cfg`` (an interpreter
there only when the build was asked for one, ``auvsync build --python
PATH``); the user's file of :mod:`.user_python` (written by every default
build); else the soname compiled into the shim on the library search path.
A file whose executable and libpython are both gone is passed over.  A
libpython named by the source, else the one derived from the executable
(its venv's ``pyvenv.cfg`` ``home``, else its real prefix; ``lib``,
``lib64``, ``lib/x86_64-linux-gnu``), else the soname on the search path.
:mod:`.doctor` reports the choice.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from .user_python import user_file

_LIB_SUBDIRS = ("lib", "lib64", "lib/x86_64-linux-gnu")  # the shim's libpython_from_exe
_TIMEOUT = 120.0  # [s] for ldconfig


def _cfg_get(text: str, key: str) -> str:
    """The shim's cfg_get: the first ``key = value`` line (leading blanks skipped, trailing ones trimmed)."""
    for line in text.splitlines():
        v = line.lstrip(" \t")
        if not v.startswith(key):
            continue
        v = v[len(key):].lstrip(" \t")
        if v.startswith("="):
            return v[1:].lstrip(" \t").rstrip("\r\n \t")
    return ""


def libpython_from_exe(exe: str, soname: str) -> str:
    """The shim's libpython_from_exe: the venv's home (pyvenv.cfg beside or above the exe), else the real prefix."""
    bindir = os.path.dirname(exe)
    prefix = None
    for cfg in (os.path.join(bindir, "pyvenv.cfg"), os.path.join(bindir, "..", "pyvenv.cfg")):
        try:
            home = _cfg_get(Path(cfg).read_text(errors="replace"), "home")
        except OSError:
            continue
        if home:
            prefix = home
            break
    if prefix is None:
        if not os.path.exists(exe):
            return ""
        prefix = os.path.dirname(os.path.realpath(exe))
    prefix = prefix.rstrip("/").rsplit("/", 1)[0]  # strip /bin
    for sub in _LIB_SUBDIRS:
        candidate = os.path.join(prefix, sub, soname)
        if os.path.isfile(candidate):
            return candidate
    return ""


def _on_search_path(soname: str, env) -> str:
    """Where dlopen(soname) finds it: LD_LIBRARY_PATH, then the ldconfig cache ("" when nowhere)."""
    for d in (env.get("LD_LIBRARY_PATH") or "").split(":"):
        if d and os.path.isfile(os.path.join(d, soname)):
            return os.path.join(d, soname)
    ldconfig = shutil.which("ldconfig") or ("/sbin/ldconfig" if os.path.exists("/sbin/ldconfig") else None)
    if ldconfig:
        try:
            out = subprocess.run([ldconfig, "-p"], capture_output=True, text=True, timeout=_TIMEOUT).stdout
        except (OSError, subprocess.TimeoutExpired):
            out = ""
        for line in out.splitlines():
            if line.strip().startswith(soname + " ") and "=>" in line:
                return line.split("=>", 1)[1].strip()
    for d in ("/usr/lib/x86_64-linux-gnu", "/usr/lib64", "/usr/lib", "/lib/x86_64-linux-gnu"):
        if os.path.isfile(os.path.join(d, soname)):
            return os.path.join(d, soname)
    return ""


def _exe_of_libpython(lib: str, soname: str) -> str:
    """The shim's exe_from_loaded_libpython: <prefix>/bin/python3.X beside the libpython loaded."""
    version = soname[3:soname.index(".so")]  # "python3.11"
    d = os.path.dirname(os.path.realpath(lib))
    for _ in range(2):
        d = os.path.dirname(d)
        candidate = os.path.join(d, "bin", version)
        if os.path.isfile(candidate):
            return candidate
    return ""


@dataclass(frozen=True)
class PythonChoice:
    """What the shim of one FMU loads: the interpreter (program name), the libpython, how it got there, what is wrong.

    ``how`` names the source: ``AUVSYNC_FMU_PYTHON``, ``the FMU's .shim.cfg``, ``the user file <path>`` or
    ``<soname> on the library search path``, each followed by the files passed over on the way (after ``; ``), and by
    ``, then <soname> on the library search path`` when the source's libpython could not be had; ``source`` says which
    in one word: ``env``, ``fmu``, ``user`` or ``search``.
    """

    executable: str
    libpython: str
    how: str
    problems: tuple = ()
    source: str = ""


def _named(text: str) -> tuple[str, str, bool]:
    """(executable, libpython, hits) of a shim config text: the paths that exist here, and whether one does (python_from)."""
    exe, lib = _cfg_get(text, "executable"), _cfg_get(text, "libpython")
    exe, lib = (exe if os.path.isfile(exe) else ""), (lib if os.path.isfile(lib) else "")
    return exe, lib, bool(exe or lib)


def _read(path) -> str:
    try:
        return Path(path).read_text(errors="replace")
    except OSError:
        return ""


def _user_file(soname: str, env):
    """The user file the shim of ``soname`` (``libpython3.11.so.1.0``) reads in ``env`` (the shim is Linux's)."""
    version = tuple(int(x) for x in soname[len("libpython"):soname.index(".so")].split("."))
    return user_file(version, env, platform="linux")


def _source(cfg_text: str, soname: str, env) -> tuple:
    """(executable, libpython, how, source, problems) of the first source that hits, in the shim's order."""
    if env.get("AUVSYNC_FMU_PYTHON"):
        exe, lib_env = env["AUVSYNC_FMU_PYTHON"], env.get("AUVSYNC_FMU_LIBPYTHON")
        if not os.path.isfile(exe):
            return "", "", "AUVSYNC_FMU_PYTHON", "env", [(
                f"AUVSYNC_FMU_PYTHON={exe} is not a file: the shim refuses to instantiate",
                "point AUVSYNC_FMU_PYTHON at a python3 executable (a venv's bin/python is fine), or unset it")]
        if lib_env and not os.path.isfile(lib_env):
            return "", "", "AUVSYNC_FMU_PYTHON", "env", [(
                f"AUVSYNC_FMU_LIBPYTHON={lib_env} is not a file: the shim refuses to instantiate",
                f"point AUVSYNC_FMU_LIBPYTHON at {soname}, or unset it")]
        return exe, lib_env or libpython_from_exe(exe, soname), "AUVSYNC_FMU_PYTHON", "env", []
    passed = []
    if _cfg_get(cfg_text, "executable") or _cfg_get(cfg_text, "libpython"):
        exe, lib, hits = _named(cfg_text)
        if hits:
            return exe, lib, "the FMU's .shim.cfg", "fmu", []
        passed.append(f"the FMU's recorded {_cfg_get(cfg_text, 'executable') or _cfg_get(cfg_text, 'libpython')} "
                      "is not on this machine")
    user = _user_file(soname, env)
    if user is not None:
        exe, lib, hits = _named(_read(user))
        if hits:
            return exe, lib, "; ".join([f"the user file {user}", *passed]), "user", []
        passed.append(f"{user} names no Python of this machine" if user.is_file() else f"no {user}")
    else:
        passed.append("no user file (neither XDG_CONFIG_HOME nor HOME set)")
    return "", "", "; ".join([f"{soname} on the library search path", *passed]), "search", []


def shim_choice(cfg_text: str, soname: str, env) -> PythonChoice:
    """The shim's choice in a host without Python loaded, from its .shim.cfg text, compiled soname and environment."""
    exe, lib, how, source, problems = _source(cfg_text, soname, env)
    if problems:
        return PythonChoice("", "", how, tuple(problems), source)
    if not os.path.isfile(lib or ""):
        lib = libpython_from_exe(exe, soname) if exe else ""
        if not lib:
            lib = _on_search_path(soname, env)
            if source != "search":
                how = f"{how}, then {soname} on the library search path"
    if not lib:
        user = _user_file(soname, env)
        problems.append((f"no {soname} anywhere the shim looks ({how})",
                         f"run auvsync build on this machine (it records its Python in {user or 'the user file'}), set "
                         f"AUVSYNC_FMU_PYTHON=/path/to/python3, or install the Python {soname[9:13]} shared library "
                         f"(Debian: libpython{soname[9:13]})"))
    elif not exe:
        exe = _exe_of_libpython(lib, soname)
    return PythonChoice(exe, lib, how, tuple(problems), source)


__all__ = ["PythonChoice", "libpython_from_exe", "shim_choice"]
