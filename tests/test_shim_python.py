"""No path of the build machine inside an FMU: the Python a non-Python host starts comes from the user's file.

A default build records no interpreter in the FMU's ``.shim.cfg`` and writes the builder's
interpreter into the user file of :mod:`auvsync_orchestrator.fmus.user_python`; the loader shim
(``src/fmu_shim``) reads ``AUVSYNC_FMU_PYTHON``, then the FMU's own record (``--python PATH``),
then that file, then the library search path.  The session's builds write into the session's own
``XDG_CONFIG_HOME`` (tests/conftest.py); a test that needs another content uses a folder of its own.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from auvsync_orchestrator.cli import main
from auvsync_orchestrator.fmus import build, interpreter
from auvsync_orchestrator.fmus.doctor import examine
from auvsync_orchestrator.fmus.shim_order import shim_choice
from auvsync_orchestrator.fmus.user_python import user_file, user_file_text, write_user_file
from tests.drive_fmu import drive
from tests.test_c_host import compile_host, host_env, host_files, run_host
from tests.test_fmus import controller_spec, vehicle_spec

SONAME = f"libpython{sys.version_info[0]}.{sys.version_info[1]}.so.1.0"
VERSION = sys.version_info[:2]
pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="needs a C compiler")


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return compile_host(tmp_path_factory, "fmi2_host")


#: folders every Linux machine has (a system Python's prefix): "/usr/bin/env" in a script is no path of this machine
_EVERY_MACHINE = ("", "/usr", "/usr/local", "/opt")


def _machine_paths() -> dict:
    """Absolute paths of this build machine that an FMU must not carry."""
    paths = {"the venv (sys.prefix)": sys.prefix, "the base installation (sys.base_prefix)": sys.base_prefix,
             "the interpreter (sys.executable)": sys.executable, "the repository": str(Path(__file__).resolve().parents[1]),
             "the home folder": os.path.expanduser("~")}
    return {what: p.rstrip("/") for what, p in paths.items() if p.rstrip("/") not in _EVERY_MACHINE}


def _scan(data: bytes, where: str, needles: dict, found: list) -> None:
    """Every needle in ``data`` (as a path: followed by '/' or the end of a name), and inside any zip it holds."""
    for what, needle in needles.items():
        if re.search(re.escape(needle.encode()) + rb"(?=[/\x00\s\"'<]|$)", data):
            found.append(f"{where}: {what} {needle}")
    if data[:4] == b"PK\x03\x04":
        import io

        with zipfile.ZipFile(io.BytesIO(data)) as z:
            for name in z.namelist():
                _scan(z.read(name), f"{where}!{name}", needles, found)


def test_a_default_fmu_holds_no_path_of_the_build_machine(fmi3_dir, tmp_path):
    """Every file of every default-built FMU (FMI 2 and 3) and of a container of them, scanned for the machine's paths."""
    needles = _machine_paths()
    fmus = sorted(fmi3_dir.glob("*.fmu")) + sorted((fmi3_dir / "fmi3").glob("*.fmu"))
    container = tmp_path / "Line.fmu"
    assert main(["export-fmu", "line", str(container), "--fmus", str(fmi3_dir)]) == 0
    fmus.append(container)
    assert len(fmus) >= 9
    found = []
    for fmu in fmus:
        _scan(fmu.read_bytes(), fmu.name, needles, found)
    assert not found, "\n".join(found[:20])
    # the scan would see one: the same FMU built with --python of this interpreter records it
    recorded = build.build_fmu(build.SPECS["vehicle"], tmp_path / "recorded", build.shim_python(sys.executable))
    seen = []
    _scan(recorded.read_bytes(), recorded.name, needles, seen)
    assert any("sys.executable" in s and "shim.cfg" in s for s in seen), seen


def test_the_default_build_writes_the_user_file_and_the_fmu_names_no_interpreter(fmu_dir, user_config):
    with zipfile.ZipFile(fmu_dir / "AuvsyncVehicle.fmu") as z:
        cfg = z.read("binaries/linux64/AuvsyncVehicle.shim.cfg").decode()
    assert re.search(r"^token=\{[0-9a-f-]{36}\}$", cfg, re.M), cfg
    assert not re.search(r"^\s*(executable|libpython)\s*=", cfg, re.M), cfg
    assert f"CPython {VERSION[0]}.{VERSION[1]}" in cfg and SONAME in cfg
    text = (user_config / "auvsync" / f"fmu-python{VERSION[0]}.{VERSION[1]}.cfg").read_text()
    assert f"executable={sys.executable}\n" in text
    libpython = re.search(r"^libpython=(.+)$", text, re.M).group(1)
    assert libpython.endswith(SONAME) and os.path.isfile(libpython)


def test_where_the_user_file_is():
    name = f"fmu-python{VERSION[0]}.{VERSION[1]}.cfg"
    assert user_file(VERSION, {"XDG_CONFIG_HOME": "/x/cfg", "HOME": "/h"}, "linux") == Path("/x/cfg/auvsync") / name
    # a relative XDG_CONFIG_HOME is ignored (XDG Base Directory Specification): $HOME/.config
    assert user_file(VERSION, {"XDG_CONFIG_HOME": "cfg", "HOME": "/h"}, "linux") == Path("/h/.config/auvsync") / name
    assert user_file(VERSION, {"HOME": "/h"}, "linux") == Path("/h/.config/auvsync") / name
    assert user_file((3, 12), {"HOME": "/h"}, "linux").name == "fmu-python3.12.cfg"
    assert user_file(VERSION, {}, "linux") is None
    assert user_file(VERSION, {"APPDATA": r"C:\Users\u\AppData\Roaming", "HOME": "/h"}, "win32") == \
        Path(r"C:\Users\u\AppData\Roaming") / "auvsync" / name
    assert user_file(VERSION, {"HOME": "/h"}, "win32") is None


def test_the_user_file_is_written_whole_and_left_alone_when_it_says_the_same(tmp_path):
    env = {"XDG_CONFIG_HOME": str(tmp_path / "cfg")}
    path = write_user_file("/opt/py/bin/python3", "/opt/py/lib/" + SONAME, VERSION, env)
    assert path == tmp_path / "cfg" / "auvsync" / f"fmu-python{VERSION[0]}.{VERSION[1]}.cfg"
    assert path.read_text() == user_file_text("/opt/py/bin/python3", "/opt/py/lib/" + SONAME, VERSION)
    inode = path.stat().st_ino
    assert write_user_file("/opt/py/bin/python3", "/opt/py/lib/" + SONAME, VERSION, env) == path
    assert path.stat().st_ino == inode  # the same content: not rewritten
    write_user_file("/other/bin/python3", "/other/lib/" + SONAME, VERSION, env)
    assert path.stat().st_ino != inode and "executable=/other/bin/python3\n" in path.read_text()
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]  # no temporary left
    assert write_user_file("/a", "/b", VERSION, {}) is None


def test_a_user_file_that_cannot_be_written_is_a_build_error(tmp_path, monkeypatch):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    monkeypatch.setenv("XDG_CONFIG_HOME", str(blocker))
    with pytest.raises(interpreter.InterpreterError, match=r"cannot record this Python .*not-a-folder.*--python none"):
        interpreter.record_builder_python()
    with pytest.raises(build.BuildError, match=r"cannot record this Python .*not-a-folder"):
        build.build_fmu(build.SPECS["vehicle"], tmp_path / "fmus")
    assert not (tmp_path / "fmus" / "AuvsyncVehicle.fmu").exists()  # refused before building


def _venv_with_marker(tmp_path):
    """A venv whose start-up (.pth) writes a marker file: (its python, the marker)."""
    venv = tmp_path / "users-venv"
    subprocess.run([getattr(sys, "_base_executable", sys.executable), "-m", "venv", "--without-pip", str(venv)], check=True)
    marker = tmp_path / "ran-the-venvs-code"
    site = next((venv / "lib").glob("python3*/site-packages"))
    (site / "zz_startup.pth").write_text(f"import pathlib; pathlib.Path({str(marker)!r}).write_text('yes')\n")
    return venv / "bin" / "python", marker


def _debug_source(stderr: str) -> str:
    found = re.search(r"\[auvsync-shim\] python from (AUVSYNC_FMU_PYTHON|the FMU's|the user file|the library search path)",
                      stderr)
    return found.group(1) if found else ""


def test_a_c_host_runs_a_default_fmu_through_the_user_file(host, fmu_dir, tmp_path):
    """A default-built FMU in the C host (no AUVSYNC_FMU_PYTHON, no python3 of ours on PATH): the user file's interpreter
    runs it, found under XDG_CONFIG_HOME, and under $HOME/.config without it."""
    python, marker = _venv_with_marker(tmp_path)
    libpython = interpreter.python_library()[1]
    spec = controller_spec(fmu_dir)
    expected = drive(spec)
    xdg = tmp_path / "xdg"
    write_user_file(str(python), libpython, VERSION, {"XDG_CONFIG_HOME": str(xdg)})
    (tmp_path / "a").mkdir()
    rows = run_host(host, fmu_dir / "AuvsyncController.fmu", spec, tmp_path / "a", 1, 0.0, None, {"XDG_CONFIG_HOME": xdg})
    assert max(abs(a - b) for ra, rb in zip(rows[0], expected) for a, b in zip(ra, rb)) <= 1e-12
    assert marker.read_text() == "yes"  # the user file's venv started in the host's process
    marker.unlink()
    home = tmp_path / "home"
    write_user_file(str(python), libpython, VERSION, {"HOME": str(home)})
    (tmp_path / "b").mkdir()
    folder, spec_file = host_files(fmu_dir / "AuvsyncController.fmu", spec, tmp_path / "b", 1, 0.0)
    done = subprocess.run([str(host), str(folder), str(spec_file)], capture_output=True, text=True, timeout=300,
                          env=host_env(None, {"XDG_CONFIG_HOME": None, "HOME": home, "AUVSYNC_SHIM_DEBUG": 1}))
    assert done.returncode == 0, done.stderr[-3000:]
    assert _debug_source(done.stderr) == "the user file" and str(home / ".config" / "auvsync") in done.stderr
    assert marker.read_text() == "yes"


def test_an_fmi3_fmu_finds_its_python_through_the_user_file_too(tmp_path_factory, fmi3_dir, tmp_path):
    """The FMI 3 shim (-DAUVSYNC_SHIM_FMI3) reads the same user file: the FMI 3 C host, no AUVSYNC_FMU_PYTHON."""
    from fmpy import read_model_description

    host3 = compile_host(tmp_path_factory, "fmi3_host")
    fmu = fmi3_dir / "fmi3" / "AuvsyncVehicle.fmu"
    md = read_model_description(str(fmu))
    folder = tmp_path / "unzipped"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    python, marker = _venv_with_marker(tmp_path)
    xdg = tmp_path / "xdg"
    write_user_file(str(python), interpreter.python_library()[1], VERSION, {"XDG_CONFIG_HOME": str(xdg)})
    out = next(v for v in md.modelVariables if v.name == "x")
    done = subprocess.run([str(host3), str(folder), "AuvsyncVehicle", md.guid, "2", "0.1", f"g:{out.valueReference}:1"],
                          capture_output=True, text=True, timeout=300,
                          env=host_env(None, {"XDG_CONFIG_HOME": xdg, "AUVSYNC_SHIM_DEBUG": 1}))
    assert done.returncode == 0, done.stderr[-2000:]
    assert _debug_source(done.stderr) == "the user file" and str(xdg / "auvsync") in done.stderr
    assert marker.read_text() == "yes" and len(done.stdout.splitlines()) == 3


def test_with_no_user_file_the_search_path_or_a_clear_message(host, fmu_dir, tmp_path):
    """HOME and XDG_CONFIG_HOME empty, no AUVSYNC_FMU_PYTHON: the libpython on the library search path (here: the
    system's, if it has one), as the doctor predicts; a shim whose CPython is nowhere says what to do, naming the file."""
    empty = tmp_path / "empty"
    empty.mkdir()
    changes = {"XDG_CONFIG_HOME": empty, "HOME": empty, "AUVSYNC_SHIM_DEBUG": 1}
    spec = vehicle_spec(fmu_dir)
    folder, spec_file = host_files(fmu_dir / "AuvsyncVehicle.fmu", spec, tmp_path, 1, 0.0)
    done = subprocess.run([str(host), str(folder), str(spec_file)], capture_output=True, text=True, timeout=300,
                          env=host_env(None, changes))
    assert _debug_source(done.stderr) == "the library search path", done.stderr[-2000:]
    predicted = shim_choice("", SONAME, host_env(None, changes))
    assert predicted.source == "search" and f"no {empty / 'auvsync'}" in predicted.how
    if predicted.libpython:
        assert done.returncode == 0, done.stderr[-2000:]
        assert re.search(rf"loaded {re.escape(SONAME)} RTLD_GLOBAL", done.stderr)
        assert f"using {predicted.executable} " in done.stderr  # <prefix>/bin/python3.X of the libpython loaded
    else:
        assert done.returncode != 0 and "run auvsync build on this machine" in done.stderr
    # a shim for a CPython this machine has nowhere (3.99): instantiation fails, saying where it looked and what to do
    cc = shutil.which("cc") or shutil.which("gcc")
    shim = folder / "binaries" / "linux64" / "AuvsyncVehicle.so"
    subprocess.run([cc, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", '-DAUVSYNC_SHIM_SONAME="libpython3.99.so.1.0"',
                    "-o", str(shim), str(build.shim_source()), "-ldl", "-lpthread"], check=True)
    done = subprocess.run([str(host), str(folder), str(spec_file)], capture_output=True, text=True, timeout=300,
                          env=host_env(None, changes))
    assert done.returncode != 0
    message = next(line for line in done.stderr.splitlines() if line.startswith("auvsync-shim: cannot load"))
    assert "libpython3.99.so.1.0" in message and str(empty / "auvsync" / "fmu-python3.99.cfg") in message
    assert "run auvsync build on this machine, or set AUVSYNC_FMU_PYTHON=/path/to/python3" in message


def test_a_bad_python_variable_is_refused_by_the_shim_and_the_doctor(host, fmu_dir, tmp_path):
    """AUVSYNC_FMU_PYTHON naming no file: the shim does not fall back to another Python, it refuses, naming it."""
    spec = vehicle_spec(fmu_dir)
    folder, spec_file = host_files(fmu_dir / "AuvsyncVehicle.fmu", spec, tmp_path, 1, 0.0)
    for changes, named in (({"AUVSYNC_FMU_PYTHON": "/no/such/python3"}, "AUVSYNC_FMU_PYTHON=/no/such/python3 is not a file"),
                           ({"AUVSYNC_FMU_PYTHON": sys.executable, "AUVSYNC_FMU_LIBPYTHON": "/no/lib.so"},
                            "AUVSYNC_FMU_LIBPYTHON=/no/lib.so is not a file")):
        done = subprocess.run([str(host), str(folder), str(spec_file)], capture_output=True, text=True, timeout=300,
                              env=host_env(None, changes))
        assert done.returncode != 0 and f"auvsync-shim: {named}" in done.stderr, done.stderr[-2000:]
        choice = shim_choice("", SONAME, host_env(None, changes))
        assert choice.source == "env" and choice.problems and named in choice.problems[0][0]


def test_the_doctor_names_each_source_as_the_shim_does(host, fmu_dir, tmp_path, monkeypatch):
    """The doctor's source and libpython against the shim's own (AUVSYNC_SHIM_DEBUG=1), for the user file, the FMU's
    record (--python PATH) and AUVSYNC_FMU_PYTHON."""
    monkeypatch.delenv("AUVSYNC_FMU_PYTHON", raising=False)
    recorded = build.build_fmu(build.SPECS["vehicle"], tmp_path / "recorded", build.shim_python(sys.executable))
    cases = [("the user file", fmu_dir / "AuvsyncVehicle.fmu", {}),
             ("the FMU's", recorded, {}),
             ("AUVSYNC_FMU_PYTHON", fmu_dir / "AuvsyncVehicle.fmu", {"AUVSYNC_FMU_PYTHON": sys.executable})]
    spec = tmp_path / "spec"
    spec.write_text("instances 1\nstep 0.01\ninputs 0\noutputs 0\n")
    for k, (source, fmu, changes) in enumerate(cases):
        env = host_env(None, changes)
        findings = [f for f in examine([fmu], env=env) if f.item == "libpython"]
        assert len(findings) == 1 and findings[0].ok, [f.line() for f in findings]
        predicted, how = findings[0].message.split(" ", 1)
        assert how.startswith(f"(via {source}"), (source, how)
        folder = tmp_path / f"fmu{k}"
        with zipfile.ZipFile(fmu) as z:
            z.extractall(folder)
        done = subprocess.run([str(host), str(folder), str(spec)], capture_output=True, text=True, timeout=300,
                              env={**env, "AUVSYNC_SHIM_DEBUG": "1"})
        assert done.returncode == 0, done.stderr[-2000:]
        assert _debug_source(done.stderr) == source, done.stderr[-2000:]
        loaded = re.search(r"loaded (\S+) RTLD_GLOBAL", done.stderr)
        assert loaded and loaded.group(1) == predicted, (source, done.stderr[-2000:])


def test_python_none_records_nothing_and_writes_no_user_file(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "cfg"))
    assert main(["build", "--out", str(tmp_path / "fmus"), "--python", "none"]) == 0
    assert not (tmp_path / "cfg").exists()
    for name in ("AuvsyncVehicle", "AuvsyncController"):
        with zipfile.ZipFile(tmp_path / "fmus" / f"{name}.fmu") as z:
            cfg = z.read(f"binaries/linux64/{name}.shim.cfg").decode()
        assert "token=" in cfg and not re.search(r"^\s*(executable|libpython)\s*=", cfg, re.M)


@pytest.mark.parametrize("fmi", [2, 3])
def test_the_shim_compiles_without_a_warning(tmp_path, fmi):
    """The loader shim, as the build compiles it, with -Wall -Wextra as errors: no truncated path, nothing
    of the FMI 2 shim left unused in the FMI 3 one."""
    from auvsync_orchestrator.fmus.build import shim_command

    done = subprocess.run(shim_command(tmp_path / "shim.so", fmi, "-Werror"), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "shim.so").stat().st_size > 10_000
