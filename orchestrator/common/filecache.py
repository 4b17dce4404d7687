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
    include folder's path is not part of it, the headers it holds are).  The preprocessor runs once per source,
    flags and compiler: a manifest (:func:`_manifest_key`) keeps the key with every file the preprocessor read and
    its sha256, and while those files are unchanged the key is taken from it.  CompileFailed when the compiler refuses.
    """
    inc = [f"-I{include}"] if include is not None else []
    try:
        folder = usable("objects") if enabled() else None
        key = _manifest_key(command, flags, source, inc, tail) if folder is not None else None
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


_LINKING = {"-c", "-shared", "-static-libgcc"}


def _manifest_key(command: list, flags: list, source: Path, inc: list, tail: tuple) -> str:
    """:func:`_key`, or the key a manifest of the same compiler, flags, source text and folder kept with the files the
    preprocessor read then, if each of them still has the sha256 it had (a file of the source's folder by its name;
    a manifest keeps :data:`MANIFEST_ENTRIES` such variants).

    The manifest's own name hashes the compiler, the flags, the source's name and text, and the names of the files
    beside it (a header added there could hide another); it is kept as the objects are (owner, mode, sha256).
    """
    here = source.parent
    name = _hashed(source.read_bytes(), command, flags, tail, source, " ".join("-I." if i == f"-I{here}" else i for i in inc),
                   "\n".join(sorted(os.listdir(here))))
    manifest = usable("manifests") / f"{name}.deps"
    entries = _entries(manifest)
    for key, files in entries:
        if all(_digest(here / name[2:] if name.startswith("./") else Path(name)) == digest for digest, name in files):
            return key
    key, read = _key(command, flags, source, inc, tail)
    files = [(_digest(f), "./" + f.name if f.parent == here else str(f)) for f in read or ()]
    if read and all(digest is not None for digest, _ in files):
        entries = [(key, files)] + [e for e in entries if e[0] != key][:MANIFEST_ENTRIES - 1]
        text = "\n\n".join("\n".join([k, *(f"{d} {n}" for d, n in fs)]) for k, fs in entries) + "\n"
        try:
            store(manifest, lambda tmp: Path(tmp).write_text(text))
            _prune(manifest.parent)
        except OSError:
            pass
    return key


#: the variants a manifest keeps: the same source in folders whose headers differ (each C FMU's variables.h)
MANIFEST_ENTRIES = 8


def _entries(manifest: Path) -> list:
    """The (key, [(sha256, file)]) entries of a manifest, newest first; none unless it passes :func:`verified`."""
    if not verified(manifest):
        return []
    try:
        blocks = manifest.read_text().strip().split("\n\n")
    except (OSError, ValueError):
        return []
    out = []
    for block in blocks:
        key, *lines = block.splitlines() or [""]
        files = [tuple(line.split(" ", 1)) for line in lines]
        if key and all(len(f) == 2 for f in files):
            out.append((key, files))
    return out


_DIGESTS: dict = {}  # (path, inode, size, mtime) -> sha256: the system headers are read once per process


def _digest(path: Path) -> str | None:
    try:
        st = os.stat(path)
        memo = (str(path), st.st_ino, st.st_size, st.st_mtime_ns)
        if memo not in _DIGESTS:
            _DIGESTS[memo] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
        return _DIGESTS[memo]
    except OSError:
        return None


def _key(command: list, flags: list, source: Path, inc: list, tail: tuple) -> tuple:
    """(the key of the preprocessed text, every file the preprocessor read, None if its list could not be read)."""
    with tempfile.TemporaryDirectory(prefix="auvsync_deps_") as tmp:
        deps = Path(tmp) / "deps.d"
        done = _preprocess([*command, *(f for f in flags if f not in _LINKING), *inc, "-E", "-P", "-MD", "-MF", str(deps),
                            str(source)])
        if done.returncode != 0:
            raise CompileFailed(done.stderr.decode(errors="replace"))
        read = _dependencies(deps.read_text(errors="replace")) if deps.is_file() else None
    return _hashed(done.stdout, command, flags, tail, source), read


def _hashed(text: bytes, command: list, flags: list, tail: tuple, source: Path, *more: str) -> str:
    """The hash of ``text`` with the compiler (its path and ``--version``), the flags, ``tail``, the source's name and ``more``."""
    path, version = compiler(command[0])
    h = hashlib.sha256(text)
    for part in (path, version, " ".join(command[1:]), " ".join(flags), " ".join(tail), source.name, *more):
        h.update(b"\0" + part.encode())
    return h.hexdigest()[:32]


def _preprocess(cmd: list) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True)


def _dependencies(text: str) -> list | None:
    """The files of a make rule the preprocessor wrote (``-MD``); None for names it escaped (a space in a path)."""
    _, _, rest = text.partition(": ")
    words = rest.replace("\\\n", " ").split()
    if not words or any(w.endswith("\\") for w in words):
        return None
    return [Path(w) for w in words]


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
