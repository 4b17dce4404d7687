"""FMI 3 FMUs in hosts that are not our master: a C host (the loader shim, no LD_PRELOAD) and ecos (fmi4c)."""

from __future__ import annotations

import shutil
import subprocess
import zipfile

import pytest
from fmpy import read_model_description
from fmpy.fmi3 import FMU3Slave

from auvsync_orchestrator.cosim.execution import extract
from tests.test_c_host import bare_python, compile_host, host_env  # noqa: F401

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="needs a C compiler")

STEPS, H = 20, 0.1
INPUTS = {"F": 50.0, "Gamma": 2.0}
OUTPUTS = ("x", "y", "psi")


@pytest.fixture(scope="module")
def host3(tmp_path_factory):
    return compile_host(tmp_path_factory, "fmi3_host")


def _fmpy_rows(fmu):
    """The vehicle driven by fmpy's FMU3Slave in this process, as the C host drives it: rows of x, y, psi."""
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=md.coSimulation.modelIdentifier, instanceName="ref")
    s.instantiate()
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    rows, t = [], 0.0
    for i in range(STEPS + 1):
        s.setFloat64([vr[n] for n in INPUTS], list(INPUTS.values()))
        rows.append(s.getFloat64([vr[n] for n in OUTPUTS]))
        if i < STEPS:
            s.doStep(t, H)
            t += H
    s.terminate()
    return rows, md, vr


def _c_host_rows(host3, fmu, md, vr, tmp_path, env):
    folder = tmp_path / "unzipped"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    for p in (folder / "binaries" / "x86_64-linux").iterdir():
        p.chmod(0o755)
    args = [str(host3), str(folder), md.coSimulation.modelIdentifier, md.guid, str(STEPS), str(H)]
    args += [f"s:{vr[n]}:{v}" for n, v in INPUTS.items()] + [f"g:{vr[n]}:1" for n in OUTPUTS]
    done = subprocess.run(args, capture_output=True, text=True, env=env, timeout=120)
    return done, [[float(x) for x in line.split()[1:]] for line in done.stdout.splitlines()]


def test_c_host_runs_the_fmi3_vehicle_with_a_bare_python_and_no_preload(host3, fmi3_dir, bare_python, tmp_path):  # noqa: F811 (bare_python)
    fmu = fmi3_dir / "fmi3" / "AuvsyncVehicle.fmu"
    ours, md, vr = _fmpy_rows(fmu)
    env = host_env(bare_python)
    assert "LD_PRELOAD" not in env
    done, rows = _c_host_rows(host3, fmu, md, vr, tmp_path, env)
    assert done.returncode == 0, done.stderr
    assert rows == ours and rows[-1][0] > 1.0  # the same IEEE arithmetic in the same code: equal values, and it moved


def test_without_the_shim_a_c_host_fails_on_libpython(host3, fmi3_dir, tmp_path):
    """pythonfmu3's own binary (kept beside the shim) is what the shim saves a host from."""
    fmu = fmi3_dir / "fmi3" / "AuvsyncVehicle.fmu"
    md = read_model_description(str(fmu))
    folder = tmp_path / "unzipped"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    done = subprocess.run([str(host3), str(folder), "AuvsyncVehicle_pythonfmu", md.guid, "1", "0.1"],
                          capture_output=True, text=True, env={"PATH": "/usr/bin:/bin"}, timeout=60)
    assert done.returncode == 2 and "_Py_NoneStruct" in done.stderr


def test_ecos_runs_the_fmi3_vehicle(fmi3_dir):
    from ecospy import EcosSimulation, EcosSimulationStructure

    fmu = fmi3_dir / "fmi3" / "AuvsyncVehicle.fmu"
    ours, _, _ = _fmpy_rows(fmu)
    structure = EcosSimulationStructure()
    structure.add_model("v", str(fmu))
    with EcosSimulation(structure=structure, step_size=H) as sim:
        sim.init()
        for _ in range(STEPS):
            for name, value in INPUTS.items():
                sim.set_real(f"v::{name}", value)
            sim.step()
        final = [sim.get_real(f"v::{n}") for n in OUTPUTS]
        sim.terminate()
    assert final == ours[-1]


def test_ssp_of_fmi3_fmus_runs_in_ecos_as_the_fmi2_one(fmi3_dir, tmp_path):
    from ecospy import EcosSimulation

    from auvsync_orchestrator.fmus.export import PARAMETER_SET, ExportError, export_ssp, validate_ssd
    from auvsync_orchestrator.scenario import load_scenario

    scenario = load_scenario("line")
    finals = {}
    for fmi in (2, 3):
        ssp = export_ssp(scenario, tmp_path / f"line{fmi}.ssp", fmi3_dir, fmi=fmi)
        with zipfile.ZipFile(ssp) as z:
            assert validate_ssd(z.read("SystemStructure.ssd")) == []
            md = z.read("resources/AuvsyncVehicle.fmu")
        assert (b'fmiVersion="3.0"' in zipfile.ZipFile(__import__("io").BytesIO(md)).read("modelDescription.xml")) == (fmi == 3)
        with EcosSimulation(step_size=scenario.experiment.step_size, ssp_path=str(ssp)) as sim:
            sim.init(parameter_set=PARAMETER_SET)
            sim.step_until(3.0)
            finals[fmi] = [sim.get_real(f"auv1_vehicle::{n}") for n in OUTPUTS] + [sim.get_real("auv1_ctrl::y_e")]
            sim.terminate()
    assert finals[3] == finals[2] and abs(finals[2][2]) > 0.1  # the same values, and the vehicle turned
    with pytest.raises(ExportError, match="arrays"):
        export_ssp(load_scenario("case1"), tmp_path / "case1.ssp", fmi3_dir, fmi=3)
