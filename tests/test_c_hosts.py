"""The C FMUs in the hosts the Python FMUs are tested in, reached through ``--impl c`` everywhere a user reaches them.

* fmpy: ``validate_fmu`` finds no problem in any C FMU (FMI 2 and FMI 3, the vehicle, the controller, a sync
  block of 4), and ``simulate_fmu`` of each alone gives the Python FMU's outputs, bit for bit (the same
  arithmetic through the same libm);
* fmu-manipulation-toolbox: ``fmutool -check`` passes every C FMU;
* ``export-fmu --impl c``: the container of C FMUs equals our Gauss-Seidel master on the C FMUs, 0.0;
* ``export-ssp --impl c``: ecos runs the C system as our Jacobi master does;
* ``export-osp --impl c``: libcosim runs it as our Jacobi master does;
* ``doctor --impl c``: every C FMU passes, proved by a run under an empty environment.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from auvsync_orchestrator.cli import main
from auvsync_orchestrator.cosim.master import CoSimulation
from auvsync_orchestrator.fmus.export import PARAMETER_SET
from auvsync_orchestrator.fmus.system import fmu_paths, system
from auvsync_orchestrator.run import run_cosim
from auvsync_orchestrator.scenario import load_scenario
from tests.test_hosts import _libcosim

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")
HORIZON = 3.0  # [s] of case1 in the host comparisons


@pytest.fixture(scope="module")
def fmus(tmp_path_factory, fmu_dir):
    """A folder with the Python FMUs of a fleet of 4 and their C twins (c/, c/fmi3/): the session's, copied."""
    out = tmp_path_factory.mktemp("c_hosts")
    for fmi in (2, 3):
        for impl in ("python", "c"):
            for path in fmu_paths(fmu_dir, 4, fmi, impl).values():
                target = out / path.relative_to(fmu_dir)
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(path, target)
    return out


def _c_fmus(fmus) -> list:
    found = sorted((fmus / "c").glob("*.fmu")) + sorted((fmus / "c" / "fmi3").glob("*.fmu"))
    assert len(found) == 6, found
    return found


def test_fmpy_validates_every_c_fmu_and_simulates_it_as_the_python_fmu(fmus):
    for c_fmu in _c_fmus(fmus):
        assert validate_fmu(str(c_fmu)) == [], c_fmu
        python_fmu = fmus / c_fmu.relative_to(fmus / "c")
        md = read_model_description(str(c_fmu))
        outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type in ("Real", "Float64")
                   and not v.dimensions][:12]
        a = simulate_fmu(str(python_fmu), stop_time=1.0, step_size=0.01, output=outputs)
        b = simulate_fmu(str(c_fmu), stop_time=1.0, step_size=0.01, output=outputs)
        assert len(a) == len(b) == 101
        for name in outputs:
            assert np.array_equal(a[name], b[name]), f"{c_fmu.name} (FMI {md.fmiVersion}): {name}"


def test_fmutool_checks_every_c_fmu(fmus):
    tool = Path(sys.executable).parent / "fmutool"
    if not tool.exists():
        pytest.fail(f"{tool} is missing: install the test extra (pip install -e '.[test]')")
    for fmu in _c_fmus(fmus):
        done = subprocess.run([str(tool), "-input", str(fmu), "-check"], capture_output=True, text=True, timeout=300,
                              cwd=fmu.parent)
        out = done.stdout + done.stderr
        assert done.returncode == 0 and "seems to be compliant with FMI-" in out and "No semantic error" in out, out[-2000:]
        assert not any(line.startswith(("ERROR", "WARNING")) for line in out.splitlines()), out[-2000:]


def test_the_container_of_c_fmus_is_our_gauss_seidel_master(fmus, tmp_path):
    out = tmp_path / "Case1C.fmu"
    assert main(["export-fmu", "case1", str(out), "--fmus", str(fmus), "--impl", "c"]) == 0
    with zipfile.ZipFile(out) as z:  # the C FMUs inside: sources/, no Python model
        names = z.namelist()
    assert any("/sources/" in n for n in names) and not any(n.endswith("slavemodule.txt") for n in names)
    sc = load_scenario("case1")
    h = sc.experiment.step_size
    res = simulate_fmu(str(out), stop_time=HORIZON, step_size=h, output_interval=h)
    ours = run_cosim(sc, fmus, "gauss-seidel", HORIZON, h, impl="c")
    names = list(ours.names)
    assert len(res) == ours.values.shape[0]
    worst = max(float(np.max(np.abs(res[c] - ours.values[:, names.index(c)]))) for c in res.dtype.names[1:])
    assert worst == 0.0
    assert len(res.dtype.names) > 40  # every recorded output, controllers and sync included


def _jacobi(fmus, sc, stop):
    instances, connections, fixed, signals = system(sc, fmu_paths(fmus, 4, impl="c"))
    return CoSimulation(instances, connections, fixed, signals=signals).run(stop, sc.experiment.step_size, "jacobi")


def test_ecos_runs_the_c_system_as_our_jacobi_master(fmus, tmp_path):
    from ecospy import EcosSimulation

    ssp = tmp_path / "case1c.ssp"
    assert main(["export-ssp", "case1", str(ssp), "--fmus", str(fmus), "--impl", "c"]) == 0
    with zipfile.ZipFile(ssp) as z:
        assert any(n.startswith("resources/AuvsyncVehicle.fmu") for n in z.namelist())
        with z.open("resources/AuvsyncVehicle.fmu") as inner, zipfile.ZipFile(inner) as fmu:
            assert any(n.startswith("sources/") for n in fmu.namelist())  # the C FMU, not the Python one
    sc = load_scenario("case1")
    ours = _jacobi(fmus, sc, HORIZON)
    steps = round(HORIZON / sc.experiment.step_size)
    worst = 0.0
    with EcosSimulation(step_size=sc.experiment.step_size, ssp_path=str(ssp)) as sim:
        sim.init(parameter_set=PARAMETER_SET)
        for k in range(1, steps + 1):
            sim.step()
            worst = max(worst, max(math.hypot(sim.get_real(f"auv{i}_vehicle::x") - ours.column(f"auv{i}.x")[k],
                                              sim.get_real(f"auv{i}_vehicle::y") - ours.column(f"auv{i}.y")[k]) for i in range(1, 5)))
        sim.terminate()
    assert worst < 1e-9


def test_libcosim_runs_the_c_system_as_our_jacobi_master(fmus, tmp_path):
    assert main(["export-osp", "case1", str(tmp_path / "osp"), "--fmus", str(fmus), "--impl", "c"]) == 0
    sc = load_scenario("case1")
    ours = _jacobi(fmus, sc, HORIZON)
    steps = round(HORIZON / sc.experiment.step_size)
    variables = [[f"auv{i}_vehicle", v] for i in range(1, 5) for v in ("x", "y")]
    rows, _ = _libcosim(tmp_path / "osp", variables, record_steps=steps)
    worst = max(max(math.hypot(row[(f"auv{i}_vehicle", "x")] - ours.column(f"auv{i}.x")[k],
                               row[(f"auv{i}_vehicle", "y")] - ours.column(f"auv{i}.y")[k]) for i in range(1, 5))
                for k, row in enumerate(rows, start=1))
    assert len(rows) == steps and worst < 1e-9


def test_doctor_passes_the_c_fmus_under_an_empty_environment(fmus, capsys):
    assert main(["doctor", "--impl", "c", "--dir", str(fmus)]) == 0
    out = capsys.readouterr().out
    contained = [ln for ln in out.splitlines() if "self-contained" in ln]
    assert len(contained) == 6 and all(ln.startswith("ok") and "env -i" in ln for ln in contained), out
    assert "libpython:" not in out  # nothing of a Python is looked for


def test_doctor_fails_a_c_fmu_whose_binary_is_broken(fmus, tmp_path, capsys):
    """The proof is a run: a binary that does not load is found failing, with the replay host's reason."""
    good = fmus / "c" / "AuvsyncVehicle.fmu"
    bad = tmp_path / "AuvsyncVehicle.fmu"
    with zipfile.ZipFile(good) as z, zipfile.ZipFile(bad, "w") as w:
        for item in z.infolist():
            data = z.read(item)
            w.writestr(item, b"not an ELF file" if item.filename.endswith("linux64/AuvsyncVehicle.so") else data)
    assert main(["doctor", str(bad)]) == 1
    out = capsys.readouterr().out
    assert "FAILING AuvsyncVehicle.fmu: self-contained: under an empty environment: the binary did not load" in out, out
