"""The Python a built FMU's loader shim starts in a host that is not Python: what the build records, and where.

* :func:`shim_python`: what ``auvsync build --python`` asks the FMUs to
  record (nothing by default: no path of the build machine goes into them);
* :func:`record_builder_python`: the default's other half, the builder's
  interpreter written into the user's file (:mod:`.user_python`);
* :func:`shim_config`: the text of an FMU's ``<id>.shim.cfg``;
* :func:`python_library`: the builder's libpython (its soname is compiled into the shim).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

from .user_python import write_user_file


class InterpreterError(ValueError):
    """An interpreter that cannot be recorded, or a user file that cannot be written; the message names it."""


#: what the interpreter probe prints: (major, minor), INSTSONAME, LIBDIR (the same code runs here and in another Python)
_PROBE = "import json, sys, sysconfig; print(json.dumps([sys.version_info[:2], *map(sysconfig.get_config_var, ('INSTSONAME', 'LIBDIR'))]))"


def _libpython(version, soname, libdir) -> tuple[str, str]:
    """(soname, full path) of libpython from an interpreter's sysconfig values."""
    if not soname or (not soname.endswith(".so") and ".so." not in soname):
        soname = f"libpython{version[0]}.{version[1]}.so.1.0"
    return soname, os.path.join(libdir or "", soname)


def python_library() -> tuple[str, str]:
    """(soname, full path) of the libpython of the interpreter that builds the FMUs."""
    import sysconfig

    return _libpython(sys.version_info[:2], sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LIBDIR"))


def shim_python(python: str | None = None) -> tuple | None:
    """What ``auvsync build --python`` asks the FMUs' .shim.cfg to record: (executable, libpython), () or None.

    ``None`` (the default): no interpreter in the FMU (no path of the build
    machine inside it); the build writes the builder's interpreter
    (``sys.executable``, its venv included) into the user file of
    :mod:`.user_python`, which the shim reads on this machine when
    ``AUVSYNC_FMU_PYTHON`` is not set.  ``"none"``: no interpreter and no user
    file; a host then uses ``AUVSYNC_FMU_PYTHON``, else a user file some other
    build wrote, else the libpython of the build's CPython version on its
    library search path.  A path: that python3 (the same CPython minor version
    as the builder, with a shared libpython), recorded in the FMU as asked,
    e.g. one on the machine the FMUs are meant for.
    """
    if python is None:
        return None
    if python == "none":
        return ()
    exe = os.path.abspath(python)  # as given: a venv's python is a link, and the venv is named by the link's path
    try:
        # -I -S: no environment, no site (its .pth start-up files run only when an FMU starts it)
        done = subprocess.run([exe, "-I", "-S", "-c", _PROBE], capture_output=True, text=True, timeout=60)
        version, soname, libdir = json.loads(done.stdout) if done.returncode == 0 else (None, None, None)
    except (OSError, subprocess.SubprocessError, ValueError, TypeError):
        version = None
    if not version:
        raise InterpreterError(f"--python {python}: not a Python interpreter that runs here")
    if tuple(version) != sys.version_info[:2]:
        here = f"{sys.version_info[0]}.{sys.version_info[1]}"
        raise InterpreterError(f"--python {python}: CPython {version[0]}.{version[1]}, but the FMUs' loader is built for {here} "
                         f"(the version of the Python that builds); give a {here}, or build with a Python of that version")
    library = _libpython(version, soname, libdir)[1]
    if not os.path.isfile(library):
        raise InterpreterError(f"--python {python}: its shared library {library} does not exist (a Python built without --enable-shared)")
    return exe, library


def record_builder_python():
    """The builder's interpreter written into this user's file of :mod:`.user_python` (unchanged when it says so already).

    Returns the file (None when the environment names no place for one); :class:`InterpreterError` when it cannot be
    written.
    """
    try:
        return write_user_file(sys.executable, python_library()[1])
    except OSError as err:
        raise InterpreterError(f"cannot record this Python for the FMUs' non-Python hosts in {err.filename or 'the user file'}: "
                         f"{err.strerror or err}; set XDG_CONFIG_HOME to a writable folder, or build with --python none "
                         "or --python PATH") from None


def shim_config(recorded: tuple, token: str) -> str:
    """The shim's configuration: the FMU's identity (checked at instantiation), and the Python its code runs in only when
    the build was asked to record one (``--python PATH``); nothing of the build machine otherwise."""
    soname, _ = python_library()
    head = ("# written by the auvsync build: the FMU's GUID / instantiation token, which the loader shim checks at\n"
            f"# instantiation; the FMU's code needs CPython {sys.version_info[0]}.{sys.version_info[1]} ({soname}) "
            "when its host is not Python\n"
            f"token={token}\n")
    if not recorded:
        return head + ("# no interpreter recorded: AUVSYNC_FMU_PYTHON=/path/to/python3, else this user's "
                       f"auvsync/fmu-python{sys.version_info[0]}.{sys.version_info[1]}.cfg (written by auvsync build), "
                       f"else {soname} on the library search path\n")
    exe, library = recorded
    return head + ("# recorded as asked (auvsync build --python PATH); AUVSYNC_FMU_PYTHON overrides it\n"
                   f"executable={exe}\nlibpython={library}\n")


__all__ = ["InterpreterError", "python_library", "record_builder_python", "shim_config", "shim_python"]
