"""The C FMUs' binaries on every platform, fed by a C host with the calls of a recorded run.

Our master runs case1_acoustic for 30 s on x86-64 Linux with the C FMUs of every model written; the
recorder (tests/replay.py) keeps each call it made to one instance of each model.  A C host
(tests/c_host/replay_host.c), built for the platform, makes the same calls to the platform's binary and
prints what it gets, which must be the outputs the master got, within 1e-9 x (1 + |value|) (another
platform's libm may differ in the last bits; the x86-64 Linux binary itself is bit for bit):

* x86-64 Linux under ``env -i`` (no Python anywhere: the host checks that no libpython is mapped);
* the same sources compiled with ``-fsanitize=address,undefined``: a clean run;
* 64-bit ARM Linux (FMI 3: FMI 2 names no such platform) under ``qemu-aarch64 -L /usr/aarch64-linux-gnu``;
* 64-bit Windows (FMI 2 and 3) under ``wine``, in a scratch WINEPREFIX.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

import auvsync
from auvsync_orchestrator.fmus.cfmu import compile as cc
from auvsync_orchestrator.fmus.cfmu.package import C_ROOT
from auvsync_orchestrator.fmus.system import fmu_paths
from tests.replay import Recorder, host_values, replay_text

HOST = Path(__file__).parent / "c_host" / "replay_host.c"
WRITTEN = [role for role in ("vehicle", "controller", "sync") if (C_ROOT / role / "model.c").is_file()]
#: the instance of each model whose calls are replayed
REPLAYED = {"vehicle": "auv2", "controller": "auv2_ctrl", "sync": "sync"}
RELATIVE = 1e-9
pytestmark = pytest.mark.skipif(shutil.which("cc") is None or not WRITTEN, reason="no C compiler or no C model yet")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, fmu_dir):
    """{role: (calls, FMI 2 C FMU, FMI 3 C FMU)} from case1_acoustic over 30 s with the C FMUs written."""
    fmus, out = fmu_dir, tmp_path_factory.mktemp("platforms_run")  # the session's FMUs (built on first use)
    paths = {fmi: fmu_paths(fmus, 4, fmi, "c") for fmi in (2, 3)}
    built = {role: (paths[2][role], paths[3][role]) for role in WRITTEN}
    impl = ",".join(f"{role}={'c' if role in WRITTEN else 'python'}" for role in ("vehicle", "controller", "sync"))
    recorder = Recorder()
    old = os.environ.get("AUVSYNC_C_LOOP")
    os.environ["AUVSYNC_C_LOOP"] = "0"  # the Python stepping loop, which the recorder watches
    try:
        with recorder.recording():
            auvsync.run("case1_acoustic", stop_time=30.0, impl=impl, fmus=fmus, out=out / "run", fmu_timeout=0)
    finally:
        if old is None:
            del os.environ["AUVSYNC_C_LOOP"]
        else:
            os.environ["AUVSYNC_C_LOOP"] = old
    return {role: (recorder.calls[REPLAYED[role]], *built[role]) for role in WRITTEN}


def _host(tmp, platform, fmi, sanitize=False):
    p = cc.BY_NAME[platform]
    if not p.available():
        pytest.skip(f"no {p.command()} (apt-get install {p.package})")
    exe = tmp / f"replay_{platform}_{fmi}{'_asan' if sanitize else ''}{'.exe' if 'windows' in platform else ''}"
    cmd = [p.command(), *cc.FLAGS, *(cc.SANITIZE if sanitize else ()), *(["-DREPLAY_FMI3"] if fmi == 3 else []),
           "-o", str(exe), str(HOST), *([] if "windows" in platform else ["-ldl"])]
    subprocess.run(cmd, check=True, capture_output=True)
    return exe


def _binary(fmu, tmp, platform, fmi):
    folder = platform if fmi == 3 else cc.BY_NAME[platform].fmi2_folder
    suffix = cc.BY_NAME[platform].suffix
    with zipfile.ZipFile(fmu) as z:
        name = f"binaries/{folder}/{Path(fmu).stem}{suffix}"
        target = tmp / f"{Path(fmu).stem}_{platform}_{fmi}{suffix}"
        target.write_bytes(z.read(name))
    return target


def _replay_file(recorded, role, fmi, tmp):
    calls, fmu2, fmu3 = recorded[role]
    md2 = read_model_description(str(fmu2))
    token = md2.guid if fmi == 2 else read_model_description(str(fmu3)).instantiationToken
    text, expected = replay_text(calls, token, md2, fmu3 if fmi == 3 else None)
    path = tmp / f"{role}_{fmi}.replay"
    path.write_text(text)
    return path, expected


def _assert_close(got, expected, exact=False):
    assert len(got) == len(expected) > 0
    if exact:
        assert got == expected
    worst = max(abs(a - b) / (1.0 + abs(b)) for a, b in zip(got, expected))
    assert worst <= RELATIVE, worst


@pytest.mark.parametrize("role", WRITTEN)
@pytest.mark.parametrize("fmi", (2, 3))
def test_x86_64_linux_without_python(recorded, role, fmi, tmp_path):
    host = _host(tmp_path, "x86_64-linux", fmi)
    replay, expected = _replay_file(recorded, role, fmi, tmp_path)
    lib = _binary(recorded[role][fmi - 1], tmp_path, "x86_64-linux", fmi)
    done = subprocess.run(["env", "-i", str(host), str(lib), str(replay), "--check-maps"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    _assert_close(host_values(done.stdout), expected, exact=True)


@pytest.mark.parametrize("role", WRITTEN)
def test_sanitized_build_runs_clean(recorded, role, tmp_path):
    """The FMU's sources/ compiled with -fsanitize=address,undefined, the host too: the replay runs clean."""
    host = _host(tmp_path, "x86_64-linux", 2, sanitize=True)
    replay, expected = _replay_file(recorded, role, 2, tmp_path)
    sources = tmp_path / "sources"
    sources.mkdir()
    with zipfile.ZipFile(recorded[role][1]) as z:
        for name in z.namelist():
            if name.startswith("sources/"):
                (sources / Path(name).name).write_bytes(z.read(name))
    lib = cc.compile_library(cc.BY_NAME["x86_64-linux"], sorted(sources.glob("*.c")), sources, tmp_path / "asan.so", sanitize=True)
    env = {"PATH": os.environ["PATH"], "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0", "UBSAN_OPTIONS": "print_stacktrace=1"}
    done = subprocess.run([str(host), str(lib), str(replay)], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "runtime error" not in done.stderr and "AddressSanitizer" not in done.stderr
    _assert_close(host_values(done.stdout), expected)


@pytest.mark.parametrize("role", WRITTEN)
def test_aarch64_linux_under_qemu(recorded, role, tmp_path):
    if shutil.which("qemu-aarch64") is None:
        pytest.skip("no qemu-aarch64 (apt-get install qemu-user)")
    host = _host(tmp_path, "aarch64-linux", 3)
    replay, expected = _replay_file(recorded, role, 3, tmp_path)
    lib = _binary(recorded[role][2], tmp_path, "aarch64-linux", 3)
    done = subprocess.run(["qemu-aarch64", "-L", "/usr/aarch64-linux-gnu", str(host), str(lib), str(replay)],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    _assert_close(host_values(done.stdout), expected)


@pytest.fixture(scope="module")
def wine_prefix(tmp_path_factory):
    """A scratch WINEPREFIX (and HOME) for this module's wine runs: wine makes it on the first run, which
    takes most of a run's time, and the others reuse it (a prefix holds wine's own set-up, nothing of ours)."""
    home = tmp_path_factory.mktemp("wine")
    return home, home / "wineprefix"


@pytest.mark.parametrize("role", WRITTEN)
@pytest.mark.parametrize("fmi", (2, 3))
def test_x86_64_windows_under_wine(recorded, wine_prefix, role, fmi, tmp_path):
    if shutil.which("wine") is None:
        pytest.skip("no wine (apt-get install wine64)")
    host = _host(tmp_path, "x86_64-windows", fmi)
    replay, expected = _replay_file(recorded, role, fmi, tmp_path)
    lib = _binary(recorded[role][fmi - 1], tmp_path, "x86_64-windows", fmi)
    home, prefix = wine_prefix
    env = {"PATH": os.environ["PATH"], "HOME": str(home), "WINEPREFIX": str(prefix), "WINEDEBUG": "-all"}

    def windows(path):  # the Z: drive of a new prefix is /
        return "Z:" + str(path).replace("/", "\\")

    done = subprocess.run(["wine", str(host), windows(lib), windows(replay)], capture_output=True, text=True, env=env, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    _assert_close(host_values(done.stdout), expected)
