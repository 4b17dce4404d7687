"""The FMUs in a host that is not Python: our C host (dlopen RTLD_NOW | RTLD_LOCAL, no LD_PRELOAD)."""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from tests.drive_fmu import drive
from tests.test_fmus import controller_spec, sync_spec, vehicle_spec

HERE = Path(__file__).parent
pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="needs a C compiler")


def compile_host(tmp_path_factory, name: str):
    """tests/c_host/<name>.c compiled into a temporary folder."""
    out = tmp_path_factory.mktemp(name) / name
    cc = shutil.which("cc") or shutil.which("gcc")
    subprocess.run([cc, "-O1", "-o", str(out), str(HERE / "c_host" / f"{name}.c"), "-ldl"], check=True)
    return out


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return compile_host(tmp_path_factory, "fmi2_host")


@pytest.fixture(scope="module")
def bare_python(tmp_path_factory):
    """A Python with nothing installed: a venv of the base interpreter, no site packages, no pip."""
    folder = tmp_path_factory.mktemp("barepy") / "venv"
    base = getattr(sys, "_base_executable", sys.executable)
    subprocess.run([base, "-m", "venv", "--without-pip", str(folder)], check=True)
    python = folder / "bin" / "python"
    for module in ("numpy", "scipy", "fmpy"):
        probe = subprocess.run([str(python), "-c", f"import {module}"], capture_output=True)
        assert probe.returncode != 0, f"the bare Python should not have {module}"
    return python


def host_env(python, changes=None):
    """The C host's environment: no python3 of ours on PATH, AUVSYNC_FMU_PYTHON=python (unless None), then ``changes``
    (a value None removes the variable)."""
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME", "LD_LIBRARY_PATH")}
    env["PATH"] = "/usr/bin:/bin"  # no venv or pyenv python3 on the search path
    if python is not None:
        env["AUVSYNC_FMU_PYTHON"] = str(python)
    for key, value in (changes or {}).items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = str(value)
    return env


def unzip(fmu, folder):
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    return folder


def host_files(fmu_path, spec, tmp_path, instances, delta):
    """(unzipped FMU folder, spec file) for the C host to run ``spec`` on ``instances`` instances."""
    md = read_model_description(str(fmu_path))
    var = {v.name: v for v in md.modelVariables}
    inputs = list(spec["inputs"][0])
    lines = [f"instances {instances}", f"step {spec['step']!r}", f"delta {delta!r}"]
    for name, value in spec["parameters"].items():
        kind = "integer" if var[name].type in ("Integer", "Enumeration") else "real"
        lines.append(f"{kind} {var[name].valueReference} {value!r}")
    lines.append(f"inputs {len(inputs)} " + " ".join(str(var[n].valueReference) for n in inputs))
    lines.append(f"outputs {len(spec['outputs'])} " + " ".join(str(var[n].valueReference) for n in spec["outputs"]))
    for row in spec["inputs"]:
        lines.append("row " + " ".join(repr(float(row[n])) for n in inputs))
    spec_file = tmp_path / "host.spec"
    spec_file.write_text("\n".join(lines) + "\n")
    return unzip(fmu_path, tmp_path / "unzipped"), spec_file


def run_host(host, fmu_path, spec, tmp_path, instances, delta, python, changes=None):
    """The rows the C host prints for ``spec`` (see :func:`host_env` for ``python`` and ``changes``); it must succeed."""
    folder, spec_file = host_files(fmu_path, spec, tmp_path, instances, delta)
    done = subprocess.run([str(host), str(folder), str(spec_file)], capture_output=True, text=True,
                          env=host_env(python, changes), timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    rows = {}
    for line in done.stdout.splitlines():
        k, i, *values = line.split()
        rows.setdefault(int(k), []).append([float(v) for v in values])
    return rows


CASES = {
    "vehicle": (vehicle_spec, "AuvsyncVehicle.fmu", 3, 2.0),
    "controller": (controller_spec, "AuvsyncController.fmu", 2, 0.01),
    "sync": (lambda d: sync_spec(d, 3), "AuvsyncSync3.fmu", 1, 0.0),
}


@pytest.mark.golden
@pytest.mark.parametrize("which", list(CASES))
def test_c_host_matches_fmpy_with_a_bare_python(which, host, bare_python, fmu_dir, tmp_path):
    make, name, instances, delta = CASES[which]
    spec = make(fmu_dir)
    rows = run_host(host, fmu_dir / name, spec, tmp_path, instances, delta, bare_python)
    assert sorted(rows) == list(range(instances))
    for k in range(instances):
        shifted = dict(spec, inputs=[{n: v + k * delta for n, v in row.items()} for row in spec["inputs"]])
        expected = drive(shifted)
        assert len(rows[k]) == len(expected) == len(spec["inputs"]) + 1
        worst = max(abs(a - b) for ra, rb in zip(rows[k], expected) for a, b in zip(ra, rb))
        assert worst <= 1e-12, (which, k, worst)
    if instances > 1:  # the instances are independent: different inputs, different outputs
        assert max(abs(a - b) for a, b in zip(rows[0][-1], rows[1][-1])) > 1e-3


@pytest.mark.golden
def test_c_host_finds_the_build_python_without_any_setting(host, fmu_dir, tmp_path):
    """No AUVSYNC_FMU_PYTHON, no python3 of ours on PATH: the user file the build wrote is enough (tests/test_shim_python.py)."""
    spec = vehicle_spec(fmu_dir)
    rows = run_host(host, fmu_dir / "AuvsyncVehicle.fmu", spec, tmp_path, 1, 0.0, None)
    expected = drive(spec)
    assert max(abs(a - b) for ra, rb in zip(rows[0], expected) for a, b in zip(ra, rb)) <= 1e-12


DEBIAN_PYTHON = Path("/usr/bin/python3.11")


@pytest.mark.skipif(not (DEBIAN_PYTHON.exists() and Path("/usr/lib/x86_64-linux-gnu/libpython3.11.so.1.0").exists()),
                    reason="needs Debian's python3.11 with its shared library")
@pytest.mark.golden
def test_c_host_with_the_system_python(host, fmu_dir, tmp_path):
    """Another CPython 3.11 build (Debian's) as the embedded interpreter, chosen by AUVSYNC_FMU_PYTHON."""
    spec = controller_spec(fmu_dir)
    rows = run_host(host, fmu_dir / "AuvsyncController.fmu", spec, tmp_path, 1, 0.0, DEBIAN_PYTHON)
    expected = drive(spec)
    assert max(abs(a - b) for ra, rb in zip(rows[0], expected) for a, b in zip(ra, rb)) <= 1e-12


def test_the_recorded_python_is_the_one_a_c_host_starts_and_build_can_choose_it(host, fmu_dir, tmp_path):
    """Who is trusted: an FMU built with ``--python PATH`` starts the interpreter its .shim.cfg names, with that venv's
    start-up files.

    A venv whose site-packages holds a ``.pth`` file (code Python runs at
    start-up) is recorded with ``--python``: a C host without
    AUVSYNC_FMU_PYTHON runs it.  ``--python none`` records no interpreter:
    with no user file either, the host's own libpython runs the FMU, and the
    venv's code does not.
    """
    from auvsync_orchestrator.fmus import build

    venv = tmp_path / "someones-venv"
    subprocess.run([getattr(sys, "_base_executable", sys.executable), "-m", "venv", "--without-pip", str(venv)], check=True)
    marker = tmp_path / "ran-the-venvs-code"
    site = next((venv / "lib").glob("python3*/site-packages"))
    (site / "zz_startup.pth").write_text(f"import pathlib; pathlib.Path({str(marker)!r}).write_text('yes')\n")
    python = venv / "bin" / "python"
    spec = controller_spec(fmu_dir)
    expected = drive(spec)
    recorded = build.shim_python(str(python))
    assert recorded[0] == str(python) and recorded[1].endswith(".so.1.0")
    fmu = build.build_fmu(build.SPECS["controller"], tmp_path / "chosen", recorded)
    with zipfile.ZipFile(fmu) as z:
        cfg = z.read("binaries/linux64/AuvsyncController.shim.cfg").decode()
    assert f"executable={python}\n" in cfg
    assert not marker.exists()  # the build's probe of --python ran it without site (and its start-up files)
    (tmp_path / "a").mkdir()
    rows = run_host(host, fmu, spec, tmp_path / "a", 1, 0.0, None)
    assert max(abs(a - b) for ra, rb in zip(rows[0], expected) for a, b in zip(ra, rb)) <= 1e-12
    assert marker.read_text() == "yes"  # the recorded venv's start-up code ran in the host's process

    if not Path("/usr/lib/x86_64-linux-gnu/libpython3.11.so.1.0").exists():
        pytest.skip("--python none needs a libpython3.11 on the system's library path")
    marker.unlink()
    none = build.build_fmu(build.SPECS["controller"], tmp_path / "none", build.shim_python("none"))
    with zipfile.ZipFile(none) as z:
        cfg = z.read("binaries/linux64/AuvsyncController.shim.cfg").decode()
    assert "executable=" not in cfg and "libpython=" not in cfg
    (tmp_path / "b").mkdir()
    (tmp_path / "no-config").mkdir()
    rows = run_host(host, none, spec, tmp_path / "b", 1, 0.0, None, {"XDG_CONFIG_HOME": tmp_path / "no-config"})
    assert max(abs(a - b) for ra, rb in zip(rows[0], expected) for a, b in zip(ra, rb)) <= 1e-12
    assert not marker.exists()  # nobody's venv ran


@pytest.mark.parametrize("python, message", [
    ("/bin/true", "--python /bin/true: not a Python interpreter that runs here"),
    ("/no/such/python3", "--python /no/such/python3: not a Python interpreter"),
])
def test_build_refuses_a_python_it_cannot_record(python, message, tmp_path, capsys):
    from auvsync_orchestrator.cli import main

    assert main(["build", "--out", str(tmp_path / "fmus"), "--python", python]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"auvsync: error: {message}") and err.count("\n") == 1, err
    assert not (tmp_path / "fmus").exists()  # refused before building anything
