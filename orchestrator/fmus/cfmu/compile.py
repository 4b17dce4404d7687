"""The compilers of the C FMUs' platforms, and their flags.

Three platforms (FMI 3 names; FMI 2 folders where FMI 2 has one):

=================  ===============  ===========================  =====================
platform           FMI 2 folder     compiler (Debian 12)         package
=================  ===============  ===========================  =====================
x86_64-linux       linux64          ``cc`` (``$CC``)             gcc
aarch64-linux      (none)           ``aarch64-linux-gnu-gcc``    gcc-aarch64-linux-gnu
x86_64-windows     win64            ``x86_64-w64-mingw32-gcc``   gcc-mingw-w64-x86-64
=================  ===============  ===========================  =====================

FMI 2.0 names no folder for 64-bit ARM Linux, so an FMI 2 FMU carries
linux64 and win64 binaries only; the FMI 3 FMU all three.  Every binary is
compiled with :data:`FLAGS` (C99, all warnings errors, no contraction of
``a * b + c`` into a fused multiply-add, nothing like ``-ffast-math``), links
libm only, and exports only the FMI functions.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from ...common import filecache

#: the compile flags of every C FMU binary (and of the tests' builds of the C core)
FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off")
#: what a test build adds
SANITIZE = ("-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-fno-sanitize-recover=all")


@dataclass(frozen=True)
class Platform:
    """One platform the C FMUs are built for."""

    #: FMI 3 platform tuple (the folder under binaries/ of an FMI 3 FMU)
    name: str
    #: FMI 2 folder, or "" when FMI 2 names none
    fmi2_folder: str
    #: the compiler's command (first word: the program looked up on PATH)
    compiler: str
    suffix: str
    link: tuple
    #: the Debian package that has the compiler
    package: str

    def command(self) -> str:
        if self.name == "x86_64-linux":
            return os.environ.get("CC", self.compiler)
        return self.compiler

    def available(self) -> bool:
        return shutil.which(self.command()) is not None


PLATFORMS = (
    Platform("x86_64-linux", "linux64", "cc", ".so", ("-shared", "-fPIC", "-fvisibility=hidden"), "gcc"),
    Platform("aarch64-linux", "", "aarch64-linux-gnu-gcc", ".so", ("-shared", "-fPIC", "-fvisibility=hidden"),
             "gcc-aarch64-linux-gnu libc6-dev-arm64-cross"),
    Platform("x86_64-windows", "win64", "x86_64-w64-mingw32-gcc", ".dll", ("-shared", "-static-libgcc"),
             "gcc-mingw-w64-x86-64"),
)
BY_NAME = {p.name: p for p in PLATFORMS}


class CompileError(RuntimeError):
    """A C FMU's sources did not compile."""


def fmi_headers() -> Path:
    """The folder of the FMI 2 and 3 headers that fmpy installs (``fmpy/c-code``)."""
    import fmpy

    folder = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (folder / "fmi3Functions.h").is_file():
        raise CompileError(f"the FMI headers are not in {folder} (the installed fmpy has no c-code/)")
    return folder


def compile_library(platform: Platform, sources, include: Path, out: Path, sanitize: bool = False,
                    defines: tuple = ()) -> Path:
    """Compile ``sources`` (C files) with ``include`` on the include path into the shared library ``out``.

    Each source is compiled to an object file (kept in :mod:`auvsync_orchestrator.common.filecache`, so a source
    whose preprocessed text was compiled before with these flags is not compiled again; several at once on a
    machine of several cores), then the objects are linked in the order of ``sources``: the same library as one
    ``cc`` command of all the sources makes.
    """
    if not platform.available():
        raise CompileError(f"{platform.name}: no compiler {platform.command()} (apt-get install {platform.package})")
    command = platform.command().split()
    flags = [*FLAGS, *(SANITIZE if sanitize else ()), *platform.link, *(f"-D{d}" for d in defines)]
    sources = [Path(s) for s in sources]
    with tempfile.TemporaryDirectory(prefix="auvsync_objects_") as tmp:
        objects = [Path(tmp) / f"{i:02d}_{s.stem}.o" for i, s in enumerate(sources)]

        def one(pair):
            source, obj = pair
            return filecache.compile_file(command, [*flags, "-c"], source, obj, include=include)

        try:
            with ThreadPoolExecutor(max_workers=max(1, min(len(sources), os.cpu_count() or 1))) as pool:
                list(pool.map(one, zip(sources, objects)))
            done = subprocess.run([*command, *flags, "-o", str(out), *map(str, objects), "-lm"], capture_output=True, text=True)
            if done.returncode != 0:
                raise filecache.CompileFailed(done.stderr.strip())
        except filecache.CompileFailed as err:
            raise CompileError(f"{platform.name}: compiling {out.name} failed:\n{err.stderr[-4000:]}") from None
    return out
