"""The doctor's check of a C FMU (``auvsync build --impl c``): it needs nothing of the host, proved by running it so.

A C FMU carries its whole model in its binary (C99 and libm, see
``src/auvsync_c``): no interpreter, no libpython, no environment variable.
:func:`check_self_contained` proves it on this machine: the project's replay
host (``tests/c_host/replay_host.c``, compiled here with ``cc``) loads the
FMU's Linux binary with an EMPTY environment (as ``env -i`` starts it),
instantiates it, initialises it, reads its first scalar outputs, takes one
step of the default experiment and reads them again; the host exits 4 when a
libpython is mapped into its process after instantiation (``/proc/self/maps``).

Imports: the standard library only (the caller passes fmpy's model description).
"""

from __future__ import annotations

import shutil
import struct
import subprocess
from pathlib import Path

#: the replay host of the C FMUs' platform tests: FMI 2, or FMI 3 with -DREPLAY_FMI3
REPLAY_HOST_SOURCE = Path(__file__).resolve().parents[2] / "tests" / "c_host" / "replay_host.c"
_TIMEOUT = 60.0
#: the replay host's exit codes (replay_host.c)
_EXITS = {2: "the binary did not load", 3: "an FMI call failed", 4: "a libpython is mapped into the host's process"}


def is_c_fmu(folder: Path) -> bool:
    """An unzipped FMU is one of our C FMUs: it carries ``sources/`` and no Python model (``resources/slavemodule.txt``)."""
    return (folder / "sources").is_dir() and not (folder / "resources" / "slavemodule.txt").is_file()


def compile_replay_host(tmp: Path, fmi: int) -> tuple[Path | None, str]:
    """The replay host of FMI version ``fmi`` compiled into ``tmp``: (its path, "") or (None, why not)."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None, "no C compiler (cc) to build the replay host"
    if not REPLAY_HOST_SOURCE.is_file():
        return None, f"{REPLAY_HOST_SOURCE} is missing (an installed copy without the repository's tests/)"
    out = tmp / f"replay_host{fmi}"
    if out.is_file():
        return out, ""
    command = [cc, "-std=c99", "-O1", *(["-DREPLAY_FMI3"] if fmi == 3 else []), "-o", str(out), str(REPLAY_HOST_SOURCE), "-ldl"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=_TIMEOUT)
    return (out, "") if done.returncode == 0 else (None, f"cc failed: {done.stderr.strip()[-300:]}")


def replay_text(md) -> str:
    """The calls the host makes: the token, initialisation, up to four scalar outputs read, one step, read again."""
    fmi3 = md.fmiVersion.startswith("3")
    kind = "Float64" if fmi3 else "Real"
    outs = [v for v in md.modelVariables if v.causality == "output" and v.type == kind and not getattr(v, "dimensions", None)][:4]
    step = (md.defaultExperiment.stepSize if md.defaultExperiment and md.defaultExperiment.stepSize else None) or 0.01
    gets = "".join(f"get {v.valueReference} 1 0\n" for v in outs)
    token = md.instantiationToken if fmi3 else md.guid
    return f"token {token}\nenter\nexit\n{gets}step {_bits(0.0)} {_bits(float(step))}\n{gets}"


def _bits(x: float) -> str:
    """The replay host's numbers: the 16 hex digits of a double's IEEE 754 bits."""
    return f"{struct.unpack('<Q', struct.pack('<d', x))[0]:016x}"


def check_self_contained(name: str, folder: Path, md, tmp: Path):
    """(ok, message, fix) of the C FMU unzipped in ``folder``: True when its Linux binary runs under an empty
    environment with no libpython mapped, False when it does not, None when the check could not be made."""
    fmi = 3 if md.fmiVersion.startswith("3") else 2
    binaries = "x86_64-linux" if fmi == 3 else "linux64"
    library = folder / "binaries" / binaries / f"{md.coSimulation.modelIdentifier}.so"
    if not library.is_file():
        return False, f"no binaries/{binaries}/{library.name}: nothing to load on Linux", "compile sources/ (auvsync build --impl c)"
    host, why = compile_replay_host(tmp, fmi)
    if host is None:
        return None, f"not run: {why}", "apt-get install gcc to let doctor run it"
    replay = tmp / (name.replace("/", "_").replace("\\", "_") + ".replay")  # (a name may hold a folder: fmi3/...)
    replay.write_text(replay_text(md))
    try:
        done = subprocess.run([str(host), str(library), str(replay), "--check-maps"], capture_output=True, text=True,
                              env={}, timeout=_TIMEOUT)
    except subprocess.TimeoutExpired:
        return False, f"the replay host did not finish in {_TIMEOUT:g} s", "report it: a C FMU step takes microseconds"
    if done.returncode:
        lines = [ln for ln in done.stderr.strip().splitlines() if ln.strip()]
        what = _EXITS.get(done.returncode, f"exit {done.returncode}")
        return False, f"under an empty environment: {what}: " + (" | ".join(lines[-3:]) or "(no message)")[-400:], \
            "rebuild it with auvsync build --impl c"
    return True, ("needs nothing of the host: loads, instantiates, initialises and steps in a C process started with an "
                  "empty environment (env -i), no libpython mapped"), ""
