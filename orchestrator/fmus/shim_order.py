"""The loader shim's choice of Python, reproduced: which interpreter and libpython ``src/fmu_shim`` loads in a host without Python.

Its order (read from ``src/fmu_shim/auvsync_shim.c``): ``AUVSYNC_FMU_PYTHON``
(and ``AUVSYNC_FMU_LIBPYTHON``), else the FMU's ``<id>.shim.cfg``; a
libpython file named there, else the one derived from the executable (its
venv's ``pyvenv.cfg`` ``home``, else its real prefix; ``lib``, ``lib64``,
``lib/x86_64-linux-gnu``), else the soname compiled into the shim on the
library search path.  :mod:`.doctor` reports the choice.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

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
    """What the shim of one FMU loads: the interpreter (program name), the libpython, how it got there, what is wrong."""

    executable: str
    libpython: str
    how: str
    problems: tuple = ()


def shim_choice(cfg_text: str, soname: str, env) -> PythonChoice:
    """The shim's choice in a host without Python loaded, from its .shim.cfg text, compiled soname and environment."""
    problems = []
    if env.get("AUVSYNC_FMU_PYTHON"):
        exe = env["AUVSYNC_FMU_PYTHON"]
        lib = env.get("AUVSYNC_FMU_LIBPYTHON") or libpython_from_exe(exe, soname)
        how = "AUVSYNC_FMU_PYTHON"
        if not os.path.isfile(exe):
            problems.append((f"AUVSYNC_FMU_PYTHON={exe} is not a file: the shim ignores it",
                             "point AUVSYNC_FMU_PYTHON at a python3 executable (a venv's bin/python is fine), or unset it"))
        if env.get("AUVSYNC_FMU_LIBPYTHON") and not os.path.isfile(env["AUVSYNC_FMU_LIBPYTHON"]):
            problems.append((f"AUVSYNC_FMU_LIBPYTHON={env['AUVSYNC_FMU_LIBPYTHON']} is not a file",
                             f"point AUVSYNC_FMU_LIBPYTHON at {soname}, or unset it"))
    else:
        exe, lib, how = _cfg_get(cfg_text, "executable"), _cfg_get(cfg_text, "libpython"), ".shim.cfg"
        if exe and not os.path.isfile(exe):
            problems.append((f"the interpreter recorded at build time, {exe}, is not on this machine: the shim ignores it",
                             "set AUVSYNC_FMU_PYTHON=/path/to/python3, or rebuild with auvsync build --python PATH"))
    if exe and not os.path.isfile(exe):
        exe = ""
    if not os.path.isfile(lib or ""):
        lib = libpython_from_exe(exe, soname) if exe else ""
        if not lib:
            lib, how = _on_search_path(soname, env), f"{how}, then {soname} on the library search path"
    if not lib:
        problems.append((f"no {soname} anywhere the shim looks",
                         f"install the Python {soname[9:13]} shared library (Debian: libpython{soname[9:13]}), or set "
                         "AUVSYNC_FMU_PYTHON to a python3 built with --enable-shared"))
    elif not exe:
        exe = _exe_of_libpython(lib, soname)
    return PythonChoice(exe, lib, how, tuple(problems))


__all__ = ["PythonChoice", "libpython_from_exe", "shim_choice"]
