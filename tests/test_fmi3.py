"""FMI 3.0 FMUs (pythonfmu3) from the same sources as the FMI 2 ones, and the master running them (issue 18)."""

from __future__ import annotations

import subprocess
import sys
import uuid
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from auvsync_orchestrator.cosim.fmi3 import ArrayView
from auvsync_orchestrator.cosim.master import CoSimulation
from auvsync_orchestrator.fmus import build, fmi3
from auvsync_orchestrator.fmus.system import fmu_paths, system
from auvsync_orchestrator.fmus.validate import extra_problems
from auvsync_orchestrator.run import run_cosim
from auvsync_orchestrator.scenario import load_scenario

AUVSYNC = [sys.executable, "-m", "auvsync_orchestrator"]


def fmi3_files(folder):
    return sorted((Path(folder) / build.FMI3_SUBDIR).glob("*.fmu"))


def test_fmi3_fmus_are_written_apart_and_validate(fmi3_dir):
    files = fmi3_files(fmi3_dir)
    assert [f.name for f in files] == ["AuvsyncController.fmu", "AuvsyncSync256.fmu", "AuvsyncSync4.fmu", "AuvsyncVehicle.fmu"]
    for f in files:
        assert validate_fmu(str(f)) == [], f.name
        assert extra_problems(f) == [], f.name  # every variable described, every Float64 with a declared unit
        md = read_model_description(str(f))
        assert md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == f.stem
    for spec in [*build.specs(3).values(), build.sync_spec(4, 3)]:
        assert build.is_current(spec, fmi3_dir / spec.file_name)
        assert not build.is_current(spec, fmi3_dir / f"{spec.model_identifier}.fmu")  # the FMI 2 file beside is another build
    assert (fmi3_dir / "AuvsyncVehicle.fmu").is_file()  # untouched by the FMI 3 build


def test_sync_arrays_keep_the_variable_count_independent_of_n(fmi3_dir):
    mds = {n: read_model_description(str(fmi3_dir / "fmi3" / f"AuvsyncSync{n}.fmu")) for n in (4, 256)}
    assert len(mds[256].modelVariables) == len(mds[4].modelVariables) < 100
    by_name = {v.name: v for v in mds[256].modelVariables}
    for name in ("xi", "xi_dot", "ratio", "ratio_dot", "x", "y", "u_d", "u_d_dot", "tx", "rx", "lost", "age"):
        assert [int(d.start) for d in by_name[name].dimensions] == [256], name
    assert [int(d.start) for d in by_name["link_i"].dimensions] == [4 * 256]
    assert by_name["xi"].causality == "input" and by_name["u_d"].causality == "output"
    # the FMI 2 sync FMU of 4 vehicles already declares more than the FMI 3 one of 256
    assert len(read_model_description(str(fmi3_dir / "AuvsyncSync4.fmu")).modelVariables) > len(mds[256].modelVariables)


def _md_root(fmu):
    from xml.etree import ElementTree as ET

    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml")), z.read("resources/slavemodule.txt").decode().strip()


def test_model_description_corrections(fmi3_dir):
    root, slave = _md_root(fmi3_dir / "fmi3" / "AuvsyncSync256.fmu")
    cosim = root.find("CoSimulation").attrib
    assert cosim["canHandleVariableCommunicationStepSize"] == "true" and cosim["needsExecutionTool"] == "false"
    assert cosim["canGetAndSetFMUState"] == "true" and cosim["canSerializeFMUState"] == "true"
    token = root.get("instantiationToken")
    from auvsync_sync_fmu.slave import variables as sync_variables

    assert token == fmi3.instantiation_token(slave[: -len("_slave")], sync_variables(256))
    assert uuid.UUID(token.strip("{}")).version == 5  # not pythonfmu3's uuid1 (time and MAC address of the build)
    variables = {v.get("name"): v for v in root.find("ModelVariables")}
    # pythonfmu3 cuts a start list longer than 1000 characters to its first character ("1")
    t_off = variables["link_t_off"].get("start").split()
    assert len(t_off) == 1024 and set(t_off) == {"1e+30"}
    assert variables["link_i"].get("start").split()[:3] == ["1", "2", "3"] and variables["link_i"].get("max") == "256"
    units = {u.get("name") for u in root.find("UnitDefinitions")}
    for v in root.find("ModelVariables"):
        if v.tag == "Float64":
            assert v.get("unit") in units, v.get("name")
    assert variables["u_d"].get("unit") == "m/s" and variables["u_d"].get("min") == "0"
    assert variables["time"].get("causality") == "independent"
    assert root.find("DefaultExperiment").get("stepSize") == "0.01"
    outputs = {o.get("valueReference"): o.get("dependencies") for o in root.find("ModelStructure").findall("Output")}
    vr = {name: v.get("valueReference") for name, v in variables.items()}
    assert outputs[vr["s_hat"]] == vr["xi"] and outputs[vr["u_d"]] is None and outputs[vr["age"]] == ""
    root, _ = _md_root(fmi3_dir / "fmi3" / "AuvsyncVehicle.fmu")
    variables = {v.get("name"): v.get("valueReference") for v in root.find("ModelVariables")}
    deps = {o.get("valueReference"): o.get("dependencies") for o in root.find("ModelStructure").findall("Output")}
    assert deps[variables["u"]] == " ".join(sorted((variables["current_x"], variables["current_y"]), key=int))
    assert deps[variables["x"]] == "" and root.get("author") == "auvsync developers"


def test_fix_of_the_variable_step_flag_does_not_follow_the_state_flag():
    xml = (b'<fmiModelDescription fmiVersion="3.0" instantiationToken="{x}"><CoSimulation modelIdentifier="M" '
           b'canSerializeFMUState="false" canHandleVariableCommunicationStepSize="false"/>'
           b'<ModelVariables/><ModelStructure/></fmiModelDescription>')
    from xml.etree import ElementTree as ET

    root = ET.fromstring(fmi3.finish_model_description(xml, [], {}, "{t}", 10.0, 0.1))
    assert root.find("CoSimulation").get("canHandleVariableCommunicationStepSize") == "true"
    assert root.get("instantiationToken") == "{t}"


def test_simulate_fmu_runs_each_and_the_vehicle_matches_fmi2(fmi3_dir):
    for f in fmi3_files(fmi3_dir):
        result = simulate_fmu(str(f), stop_time=1.0, output_interval=0.5)
        assert result["time"][-1] == pytest.approx(1.0)
    start = {"F": 50.0, "Gamma": 2.0}
    three = simulate_fmu(str(fmi3_dir / "fmi3" / "AuvsyncVehicle.fmu"), stop_time=2.0, output_interval=0.1, start_values=start)
    two = simulate_fmu(str(fmi3_dir / "AuvsyncVehicle.fmu"), stop_time=2.0, output_interval=0.1, start_values=start)
    for name in ("x", "y", "psi", "u", "v", "r"):
        assert np.array_equal(three[name], two[name]), name
    assert three["psi"][-1] > 0.01 and three["u"][-1] > 1.0  # it moved: the comparison is not of start values
    sync = simulate_fmu(str(fmi3_dir / "fmi3" / "AuvsyncSync256.fmu"), stop_time=0.5, output_interval=0.5)
    assert sync["u_d"].shape[-1] == 256 and np.all(sync["u_d"][-1] == 1.0)  # zero inputs: the band's midpoint


def _assert_same_runs(a, b, tol=1e-12):
    assert a.names == b.names and np.array_equal(a.time, b.time)
    worst = float(np.max(np.abs(a.values - b.values)))
    assert worst <= tol, worst


@pytest.mark.parametrize("name, stop", [("case1", 10.0), ("case1_acoustic", 10.0), ("survey_lawnmower", 5.0)])
def test_fmi3_runs_equal_the_fmi2_runs(fmi3_dir, tmp_path, name, stop):
    scenario = load_scenario(name)
    logs = {fmi: tmp_path / f"events{fmi}.csv" for fmi in (2, 3)}
    runs = {fmi: run_cosim(scenario, fmi3_dir, "gauss-seidel", stop, scenario.experiment.step_size, event_log=logs[fmi], fmi=fmi)
            for fmi in (2, 3)}
    _assert_same_runs(runs[2], runs[3])
    assert runs[3].values.shape[0] == round(stop / scenario.experiment.step_size) + 1
    if name == "case1_acoustic":  # the same packets, sent and received at the same times
        assert logs[3].read_text() == logs[2].read_text() and len(logs[2].read_text().splitlines()) > 5  # 3 broadcasts and their deliveries in 10 s


def test_mixed_fmi2_and_fmi3_system(fmi3_dir):
    scenario = load_scenario("case1")
    two = fmu_paths(fmi3_dir, 4, 2)
    three = fmu_paths(fmi3_dir, 4, 3)
    mixed = {"vehicle": two["vehicle"], "controller": three["controller"], "sync": three["sync"]}
    results = {}
    for key, fmus in (("fmi2", two), ("mixed", mixed)):
        instances, connections, fixed, signals = system(scenario, fmus)
        results[key] = CoSimulation(instances, connections, fixed, signals=signals).run(4.0, 0.01, "jacobi")
    _assert_same_runs(results["fmi2"], results["mixed"])


def test_array_elements_without_the_names_resource_use_structured_names(fmi3_dir, tmp_path):
    source = fmi3_dir / "fmi3" / "AuvsyncSync4.fmu"
    bare = tmp_path / "AuvsyncSync4.fmu"
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(bare, "w") as dst:
        for item in src.infolist():
            if item.filename != fmi3.ARRAYS_RESOURCE:
                dst.writestr(item, src.read(item))
    md = read_model_description(str(bare))
    names = [v.name for v in ArrayView(md, bare).modelVariables]
    assert "xi[1]" in names and "xi[4]" in names and "link_i[16]" in names and "xi_1" not in names
    named = [v.name for v in ArrayView(md, source).modelVariables]
    assert "xi_1" in named and "link_16_i" in named and named[-7:] == ["u_d_4", "u_d_dot_4", "s_hat_4", "tx_4", "rx_4", "lost_4", "age_4"]


def test_cli_fmi_option(tmp_path):
    done = subprocess.run([*AUVSYNC, "run", "case1", "--engine", "reference", "--fmi", "3", "--out", str(tmp_path)],
                          capture_output=True, text=True)
    assert done.returncode == 2 and "--fmi is for --engine cosim" in done.stderr
    done = subprocess.run([*AUVSYNC, "build", "--fmi", "4"], capture_output=True, text=True)
    assert done.returncode == 2 and "--fmi" in done.stderr


@pytest.mark.parametrize("name, master", [("case1_acoustic", "gauss-seidel"), ("case2", "gauss-seidel"), ("case1", "jacobi")])
def test_fmi3_systems_step_in_the_c_loop_as_in_the_python_loop(fmi3_dir, monkeypatch, name, master):
    """The C loop makes the FMI 3 calls (arrays element by element, partial sets, signals) as the Python loop does."""
    from auvsync_orchestrator.cosim import native

    assert native.load() is not None, native.why_not()
    blocks = []
    run = native.CLoop.run
    monkeypatch.setattr(native.CLoop, "run", lambda self, *a: blocks.append(1) or run(self, *a))
    scenario = load_scenario(name)
    fast = run_cosim(scenario, fmi3_dir, master, 5.0, 0.01, fmi=3)
    assert blocks  # it ran in C
    monkeypatch.setattr(native, "_loaded", {"fn": None})
    slow = run_cosim(scenario, fmi3_dir, master, 5.0, 0.01, fmi=3)
    assert np.array_equal(fast.values, slow.values) and fast.names == slow.names
    _assert_same_runs(fast, run_cosim(scenario, fmi3_dir, master, 5.0, 0.01, fmi=2))


def test_fmi3_fleet_in_processes_equals_the_fmi2_serial_run(fmi3_dir):
    scenario = load_scenario("case1")
    parallel = run_cosim(scenario, fmi3_dir, "gauss-seidel", 3.0, 0.01, jobs=2, fmi=3)
    _assert_same_runs(parallel, run_cosim(scenario, fmi3_dir, "gauss-seidel", 3.0, 0.01, fmi=2))


def test_fmi3_sync_state_is_saved_restored_and_serialised(fmi3_dir):
    """canGetAndSetFMUState / canSerializeFMUState hold: a lossy TDMA network replays the same packets after a restore."""
    from fmpy.fmi3 import FMU3Slave

    from auvsync_orchestrator.cosim.execution import extract

    fmu = str(fmi3_dir / "fmi3" / "AuvsyncSync4.fmu")
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier, instanceName="s")
    s.instantiate()
    s.setInt64([vr["mac"], vr["loss_model"]], [2, 1])  # Enumerations: fmi3SetInt64 (FMI 3.0)
    s.setFloat64([vr["loss_p"]], [0.3])
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    clock = [0.0]

    def go(n):
        out = []
        for _ in range(n):
            t = clock[0]
            s.setFloat64([vr["xi"], vr["xi_dot"]], [t, 2 * t, 3 * t, 4 * t, 1.0, 2.0, 3.0, 4.0])
            s.doStep(t, 0.5)
            clock[0] = t + 0.5
            out.append(s.getFloat64([vr["u_d"]], nValues=4) + s.getInt64([vr["rx"], vr["lost"]], nValues=8))  # counters: Int64
        return out

    go(20)
    state, t0 = s.getFMUState(), clock[0]
    serialised = s.serializeFMUState(state)
    ahead = go(30)
    s.setFMUState(state)
    clock[0] = t0
    assert go(30) == ahead
    s.setFMUState(s.deserializeFMUState(serialised))
    clock[0] = t0
    assert go(30) == ahead
    assert sum(ahead[-1][4:8]) > 0 and sum(ahead[-1][8:12]) > 0  # packets were received and lost: the state is not trivial
    s.terminate()


def test_the_shims_fast_path_serves_fmi3_instances_with_the_same_results(fmi3_dir, tmp_path):
    """The loader shim serves the FMI 3 FMUs' Float64 values and steps (arrays element by element) without pythonfmu3's
    wrapper: every instance takes the fast path, and the run's files equal those with AUVSYNC_FMU_FAST=0."""
    import os

    texts = {}
    for fast in ("1", "0"):
        out = tmp_path / f"fast{fast}"
        env = dict(os.environ, AUVSYNC_FMU_FAST=fast, AUVSYNC_SHIM_DEBUG="1")
        done = subprocess.run([*AUVSYNC, "run", "case1_acoustic", "--fmi", "3", "--fmus", str(fmi3_dir), "--stop-time", "10",
                               "--format", "csv", "--out", str(out), "--quiet"], env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr[-2000:]
        assert done.stderr.count(": fast path on") == (9 if fast == "1" else 0)
        texts[fast] = [(out / name).read_text() for name in ("results.csv", "network_events.csv")]
    assert texts["1"] == texts["0"] and len(texts["1"][0].splitlines()) == 1002


def test_an_fmi3_models_error_names_the_quantity_and_the_fmi3_status(fmi3_dir):
    from dataclasses import replace

    from auvsync_orchestrator.cosim.master import CoSimulationError

    instances, connections, fixed, signals = system(load_scenario("case1"), fmu_paths(fmi3_dir, 4, 3))
    instances = [replace(i, parameters={**i.parameters, "rho_2": 0.0}) if i.name == "sync" else i for i in instances]
    with pytest.raises(CoSimulationError) as err:
        CoSimulation(instances, connections, fixed, signals=signals).run(1.0, 0.01)
    assert "rho_2 = 0.0 is below its bound: rho_2 must be > 0" in str(err.value) and "(fmi3Error)" in str(err.value)


def test_the_fmi3_sync_fmu_starts_at_the_start_time_of_enter_initialization_mode(fmi3_dir):
    """pythonfmu3 drops fmi3EnterInitializationMode's startTime: the adapter takes it from the first fmi3DoStep."""
    from fmpy.fmi3 import FMU3Slave

    from auvsync_orchestrator.cosim.execution import extract

    fmu = str(fmi3_dir / "fmi3" / "AuvsyncSync4.fmu")
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier, instanceName="t0")
    s.instantiate()
    s.setInt64([vr["mac"]], [2])  # TDMA, 5 s slots: vehicle k's first at t0 + 5 (k - 1); 32 B at 80 bit/s take 3.2 s
    s.enterInitializationMode(startTime=1.5)
    s.exitInitializationMode()
    t, h, ages, tx = 1.5, 0.1, [], []
    for _ in range(45):
        s.doStep(t, h)
        t += h
        ages.append(s.getFloat64([vr["age"]], nValues=4))
        tx.append(s.getInt64([vr["tx"]], nValues=4))
    assert s.getFloat64([vr["time"]])[0] == pytest.approx(6.0, abs=1e-12)
    assert ages[0] == [pytest.approx(0.1, abs=1e-12)] * 4  # nothing received yet: t - t0 (a start at 0 gave 1.6 s)
    assert tx[0] == [1, 0, 0, 0] and tx[-1] == [1, 0, 0, 0]  # at t = 6.0 vehicle 2's slot (6.5 s) has not come
    assert max(ages[-1]) == pytest.approx(6.0 - 1.5, abs=1e-9)  # vehicle 1 has heard nobody since the start
    s.terminate()
