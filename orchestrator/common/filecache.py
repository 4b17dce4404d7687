"""Compiled files kept between builds, in a folder of this user's: used only when they pass its checks.

Three things are compiled from C and kept here: the C stepping loop
(:mod:`auvsync_orchestrator.cosim.native`), the loader shim of the Python
FMUs, and the object files of the C FMUs, one per source file and
platform (:func:`compile_file`; the C FMUs' binaries are linked from them,
so the sources of the C core that every C FMU shares are compiled once,
not once per FMU).  Each entry is named by a hash of what made it: the
compiler (its path and ``--version`` output), the flags, the source's name
and its preprocessed text (so every header it includes), and is written
atomically, so concurrent builds share one compile.

The folder is ``$AUVSYNC_CACHE`` (default ``$XDG_CACHE_HOME/auvsync``,
else ``~/.cache/auvsync``).  What is kept is code, so:

- the folder must be this user's, not a symbolic link, and not writable by
  group or others (``lstat``); so must each entry and its sidecar
  ``<name>.sha256``, which holds the sha256 of the entry as written.  The
  entry is hashed and compared before each use; one that fails a check is
  compiled again (and replaced atomically), never used;
- a folder that cannot be used (not writable, refused by a check) is not
  written: the file is compiled where it is wanted, as without a cache.
  ``AUVSYNC_BUILD_CACHE=0`` turns the cache off for the FMUs' builds.

The folder of objects keeps its newest :data:`MAX_OBJECTS` entries (by
their last use).
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import stat
import subprocess
import tempfile
from pathlib import Path

#: the object files kept (the oldest used are removed past this)
MAX_OBJECTS = 2000


def cache_dir() -> Path:
    """``$AUVSYNC_CACHE``, else ``$XDG_CACHE_HOME/auvsync``, else ``~/.cache/auvsync``."""
    if os.environ.get("AUVSYNC_CACHE"):
        return Path(os.environ["AUVSYNC_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "auvsync"


def enabled() -> bool:
    """Whether the FMUs' builds keep their compiled files (``AUVSYNC_BUILD_CACHE``, default on)."""
    return os.environ.get("AUVSYNC_BUILD_CACHE", "1").lower() not in ("0", "no", "off", "false")


def untrusted(path: Path, folder: bool = False) -> str | None:
    """Why ``path`` is not safe to build into or load from (None if it is): ``lstat`` - its type, owner, mode."""
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        return f"{path}: a symbolic link"
    if not (stat.S_ISDIR(st.st_mode) if folder else stat.S_ISREG(st.st_mode)):
        return f"{path}: not a {'folder' if folder else 'regular file'}"
    if st.st_uid != os.geteuid():
        return f"{path}: owned by uid {st.st_uid}, not by this user (uid {os.geteuid()})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"{path}: writable by group or others (mode {stat.S_IMODE(st.st_mode):o})"
    return None


def sidecar(path: Path) -> Path:
    return path.with_name(path.name + ".sha256")


def verified(path: Path) -> bool:
    """Whether ``path`` is the file we wrote: ours by :func:`untrusted`, with its sidecar's sha256."""
    side = sidecar(path)
    try:
        if untrusted(path) or untrusted(side):
            return False
        expected = side.read_text().strip()
        return hashlib.sha256(path.read_bytes()).hexdigest() == expected
    except OSError:
        return False


def store(path: Path, make) -> None:
    """``make(tmp)`` writes a temporary file beside ``path``; its sidecar (the sha256) is written, then both renamed into place."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    fd, side = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=".sha256", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            make(tmp)
            f.write(hashlib.sha256(Path(tmp).read_bytes()).hexdigest() + "\n")
        os.replace(side, sidecar(path))
        os.replace(tmp, path)
    finally:
        for leftover in (tmp, side):
            if os.path.exists(leftover):
                os.unlink(leftover)


def usable(sub: str = "") -> Path:
    """The cache folder (and its subfolder ``sub``), made (mode 0700) if missing; OSError naming why it cannot be used."""
    folder = cache_dir() / sub if sub else cache_dir()
    for each in dict.fromkeys((cache_dir(), folder)):  # (the folder itself once when sub is empty)
        each.mkdir(mode=0o700, parents=True, exist_ok=True)
        problem = untrusted(each, folder=True)
        if problem:
            raise OSError(problem)
        if not os.access(each, os.W_OK | os.X_OK):
            raise OSError(f"{each}: not writable")
    return folder


def compiler(command: str) -> tuple:
    """(full path of the compiler ``command``, what its ``--version`` says); OSError without one."""
    path = shutil.which(command)
    if path is None:
        raise OSError(f"no C compiler ({command})")
    st = os.stat(path)
    return _identity(os.path.realpath(path), st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=16)
def _identity(path: str, mtime_ns: int, size: int) -> tuple:
    try:
        done = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        raise OSError(f"the C compiler {path} did not answer --version") from None
    return path, done.stdout + done.stderr


class CompileFailed(RuntimeError):
    """The compiler refused a source: ``stderr`` is what it said."""

    def __init__(self, stderr: str):
        super().__init__(stderr)
        self.stderr = stderr


def compile_file(command: list, flags: list, source: Path, out: Path, include: Path | None = None, tail: tuple = ()) -> Path:
    """``command flags [-I include] -o out source tail``, or its output kept from an earlier compile of the same key.

    The key: the compiler, ``flags``, ``tail``, the source's file name and its preprocessed text (``-E -P``; the
    include folder's path is not part of it, the headers it holds are).  CompileFailed when the compiler refuses.
    """
    inc = [f"-I{include}"] if include is not None else []
    try:
        folder = usable("objects") if enabled() else None
        key = _key(command, flags, source, inc, tail) if folder is not None else None
    except OSError:
        folder = key = None
    if key is not None:
        kept = folder / f"{key}{out.suffix}"
        try:
            if not verified(kept):
                store(kept, lambda tmp: _run([*command, *flags, *inc, "-o", tmp, str(source), *tail]))
                _prune(folder)
            if verified(kept):
                os.utime(kept)
                shutil.copyfile(kept, out)
                return out
        except OSError:  # the folder changed under us (another process pruned it): compiled here instead
            pass
    _run([*command, *flags, *inc, "-o", str(out), str(source), *tail])
    return out


def _key(command: list, flags: list, source: Path, inc: list, tail: tuple) -> str:
    path, version = compiler(command[0])
    linking = {"-c", "-shared", "-static-libgcc"}
    done = subprocess.run([*command, *(f for f in flags if f not in linking), *inc, "-E", "-P", str(source)],
                          capture_output=True)
    if done.returncode != 0:
        raise CompileFailed(done.stderr.decode(errors="replace"))
    h = hashlib.sha256(done.stdout)
    for part in (path, version, " ".join(command[1:]), " ".join(flags), " ".join(tail), source.name):
        h.update(b"\0" + part.encode())
    return h.hexdigest()[:32]


def _run(cmd: list) -> None:
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise CompileFailed(done.stderr.strip())


def _prune(folder: Path) -> None:
    """Keep the newest :data:`MAX_OBJECTS` entries of ``folder`` (by modification time, which a use renews)."""
    try:
        entries = [e for e in os.scandir(folder) if not e.name.endswith(".sha256") and not e.name.startswith(".")]
        if len(entries) <= MAX_OBJECTS:
            return
        entries.sort(key=lambda e: e.stat().st_mtime_ns)
        for e in entries[:len(entries) - MAX_OBJECTS // 2]:
            for path in (Path(e.path), sidecar(Path(e.path))):
                path.unlink(missing_ok=True)
    except OSError:
        pass


__all__ = ["MAX_OBJECTS", "CompileFailed", "cache_dir", "compile_file", "compiler", "enabled", "sidecar", "store", "untrusted",
           "usable", "verified"]
