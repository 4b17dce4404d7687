"""Built FMUs: validator, units, FMU state, self-containment, unique module names."""

import json
import math
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from auvsync_controller_fmu.path_parameters import parameters_from_path
from auvsync_controller_fmu.slave import AuvsyncController
from auvsync_core.paths import Polynomial
from auvsync_orchestrator.fmus.validate import validate_dir
from auvsync_sync_fmu.slave import AuvsyncSync
from auvsync_vehicle_fmu.slave import AuvsyncVehicle

HERE = Path(__file__).parent
STEP = 0.05
N = 120


def vehicle_spec(fmu_dir):
    inputs = [{"F": 15.0 + 5 * math.sin(0.1 * k), "Gamma": 2.0 * math.cos(0.07 * k)} for k in range(N)]
    params = {"x0": 1.0, "y0": -2.0, "psi0": 0.3, "u0": 1.0, "max_substep": 0.02}
    return {"fmu": str(fmu_dir / "AuvsyncVehicle.fmu"), "parameters": params, "inputs": inputs,
            "outputs": ["x", "y", "psi", "u", "v", "r", "v_t", "beta"], "step": STEP}


def controller_spec(fmu_dir):
    params = {**parameters_from_path(Polynomial()), "lambda0": 10.0, "k1": 0.7}
    inputs = []
    for k in range(N):
        t = k * STEP
        inputs.append({"x": 3.0 + 0.6 * t, "y": 8.0 + 0.5 * t, "psi": 0.2 + 0.05 * t, "u": 0.8 + 0.01 * t,
                       "v": 0.02, "r": 0.05 * math.cos(t), "u_d": 1.0, "u_d_dot": 0.0})
    return {"fmu": str(fmu_dir / "AuvsyncController.fmu"), "parameters": params, "inputs": inputs,
            "outputs": ["F", "Gamma", "lam", "s", "s_dot", "s_e", "y_e", "psi_e", "delta", "r_d"], "step": STEP}


def sync_spec(fmu_dir, n=4, n_steps=80):
    inputs = []
    for k in range(n_steps):
        t = 0.05 * k
        row = {}
        for i in range(1, n + 1):
            row[f"xi_{i}"] = (1.0 + 0.1 * i) * t + 0.3 * i
            row[f"xi_dot_{i}"] = 1.0 + 0.1 * i
            row[f"ratio_{i}"] = 1.0 + 0.05 * i * math.sin(t)
            row[f"ratio_dot_{i}"] = 0.05 * i * math.cos(t)
            row[f"offset_{i}"] = 5.0 if i == 1 else 0.0
            row[f"offset_dot_{i}"] = 0.0
        inputs.append(row)
    names = [f"{k}_{i}" for k in ("u_d", "u_d_dot", "s_hat") for i in range(1, n + 1)]
    return {"fmu": str(fmu_dir / f"AuvsyncSync{n}.fmu"), "parameters": {}, "inputs": inputs, "outputs": names, "step": 0.05}


def in_process(cls, spec):
    """The same sequence through the slave class itself, without any FMI layer."""
    slave = cls(instance_name="inproc")
    vr = {v.name: v.value_reference for v in slave.vars.values()}
    for name, value in spec["parameters"].items():
        (slave.set_integer if isinstance(getattr(slave, name), int) else slave.set_real)([vr[name]], [value])
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    out = [vr[n] for n in spec["outputs"]]
    rows = []
    for k, inputs in enumerate(spec["inputs"]):
        slave.set_real([vr[n] for n in inputs], list(inputs.values()))
        rows.append(slave.get_real(out))
        slave.do_step(k * STEP, STEP)
    rows.append(slave.get_real(out))
    return rows


def test_validator_reports_no_problem(fmu_dir):
    report = validate_dir(fmu_dir)
    assert {p.name for p in report} >= {"AuvsyncVehicle.fmu", "AuvsyncController.fmu"}
    assert all(problems == [] for problems in report.values()), report


@pytest.mark.parametrize("name", ["AuvsyncVehicle", "AuvsyncController", "AuvsyncSync3", "AuvsyncSync4"])
def test_every_variable_has_unit_and_description(fmu_dir, name):
    md = read_model_description(str(fmu_dir / f"{name}.fmu"))
    units = {u.name for u in md.unitDefinitions}
    assert "m" in units and "m/s" in units
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit in units, v.name
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.coSimulation.needsExecutionTool is False


def test_output_dependencies_describe_feedthrough(fmu_dir):
    veh = read_model_description(str(fmu_dir / "AuvsyncVehicle.fmu"))
    veh_deps = {u.variable.name: {d.name for d in u.dependencies} for u in veh.outputs}
    # states: no direct feedthrough; over-ground speeds and the current follow the current inputs
    assert all(veh_deps[name] == set() for name in ("x", "y", "psi", "r", "u_r", "v_r"))
    assert veh_deps["u"] == {"current_x", "current_y"} and veh_deps["Vc_x"] == {"current_x"}
    assert veh_deps["F_applied"] == {"F"} and veh_deps["Gamma_applied"] == {"Gamma"}
    ctrl = read_model_description(str(fmu_dir / "AuvsyncController.fmu"))
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in ctrl.outputs}
    assert deps["s"] == set() and "u_d" not in deps["s_dot"] and "u_d" in deps["F"]


@pytest.mark.golden
@pytest.mark.parametrize("which", ["vehicle", "controller", "sync"])
def test_clean_subprocess_run_matches_in_process_class(fmu_dir, tmp_path, which):
    spec = {"vehicle": vehicle_spec, "controller": controller_spec, "sync": sync_spec}[which](fmu_dir)
    cls = {"vehicle": AuvsyncVehicle, "controller": AuvsyncController, "sync": AuvsyncSync}[which]
    spec_file = tmp_path / "spec.json"
    spec_file.write_text(json.dumps(spec))
    done = subprocess.run([sys.executable, "-I", str(HERE / "drive_fmu.py"), str(spec_file)], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert all(m.startswith("auvsync_" + which) for m in result["modules"])
    expected = in_process(cls, spec)
    assert len(result["rows"]) == len(spec["inputs"]) + 1
    worst = max(abs(a - b) for ra, rb in zip(result["rows"], expected) for a, b in zip(ra, rb))
    assert worst <= 1e-12
    # the run did something: the outputs move
    assert max(abs(a - b) for a, b in zip(result["rows"][0], result["rows"][-1])) > 0.1


def _open(fmu_path, name, params):
    md = read_model_description(str(fmu_path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_path)), modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate()
    var = {v.name: v for v in md.modelVariables}
    for k, value in params.items():
        (fmu.setInteger if var[k].type in ("Integer", "Enumeration") else fmu.setReal)([var[k].valueReference], [value])
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


@pytest.mark.golden
@pytest.mark.parametrize("serialize", [False, True])
def test_state_save_restore_reproduces_a_continued_closed_loop_run(fmu_dir, serialize):
    """Save both FMUs mid-run, continue, restore, continue again: the same numbers."""
    from auvsync_orchestrator.fmus.system import controller_parameters, vehicle_parameters
    from auvsync_orchestrator.scenario import load_scenario

    sc = load_scenario("polynomial")
    spec = sc.vehicles[0]
    ctrl, cvr = _open(fmu_dir / "AuvsyncController.fmu", "c", controller_parameters(sc, spec))
    veh, vvr = _open(fmu_dir / "AuvsyncVehicle.fmu", "v", vehicle_parameters(sc, spec))
    for fmu in (ctrl, veh):
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    state = ["x", "y", "psi", "u", "v", "r"]
    ctrl.setReal([cvr["u_d"], cvr["u_d_dot"]], [1.0, 0.0])
    ctrl.setReal([cvr[n] for n in state], veh.getReal([vvr[n] for n in state]))
    ctrl.exitInitializationMode()
    veh.exitInitializationMode()
    h = 0.02

    def step(k):
        ctrl.setReal([cvr[n] for n in state], veh.getReal([vvr[n] for n in state]))
        veh.setReal([vvr["F"], vvr["Gamma"]], ctrl.getReal([cvr["F"], cvr["Gamma"]]))
        ctrl.doStep(k * h, h)
        veh.doStep(k * h, h)
        return veh.getReal([vvr[n] for n in state]) + ctrl.getReal([cvr["lam"], cvr["s"], cvr["s_e"]])

    for k in range(150):
        step(k)
    saved = [f.getFMUstate() for f in (ctrl, veh)]
    if serialize:
        blobs = [f.serializeFMUstate(s) for f, s in zip((ctrl, veh), saved)]
    first = [step(k) for k in range(150, 400)]
    if serialize:
        saved = [f.deSerializeFMUstate(b) for f, b in zip((ctrl, veh), blobs)]
    for f, s in zip((ctrl, veh), saved):
        f.setFMUstate(s)
    second = [step(k) for k in range(150, 400)]
    worst = max(abs(a - b) for ra, rb in zip(first, second) for a, b in zip(ra, rb))
    assert worst <= 1e-12
    # the virtual target moved between save and end, so its memory was part of the state
    assert abs(first[-1][6] - first[0][6]) > 1.0
    for f in (ctrl, veh):
        f.terminate()
        f.fmi2FreeInstance(f.component)


def test_module_names_are_unique_per_fmu(fmu_dir):
    tops = {}
    for name in ("AuvsyncVehicle", "AuvsyncController"):
        with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as z:
            slave = z.read("resources/slavemodule.txt").decode().strip()
            entries = {n.split("/")[1] for n in z.namelist() if n.startswith("resources/") and n.count("/") >= 1}
            tops[name] = {e[:-3] if e.endswith(".py") else e for e in entries} - {"slavemodule.txt", "pythonfmu"}
            assert slave in tops[name]
            assert all(t.startswith(f"auvsync_{name[7:].lower()}_") for t in tops[name]), tops[name]
    assert not tops["AuvsyncVehicle"] & tops["AuvsyncController"]


@pytest.mark.parametrize("name, equation", [("AuvsyncVehicle", "m_u = m - X_udot"), ("AuvsyncController", "eq. (15)"), ("AuvsyncSync3", "eq. (21)")])
def test_documentation_and_metadata(fmu_dir, name, equation):
    with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as z:
        page = z.read("documentation/index.html").decode()
    md = read_model_description(str(fmu_dir / f"{name}.fmu"))
    assert equation in page and "Prestero" in page and "Xiang" in page
    for v in md.modelVariables:
        assert f"<code>{v.name}</code>" in page
    assert md.author and md.version == "0.1.0" and md.license == "MIT" and md.copyright
    assert md.defaultExperiment is not None and md.defaultExperiment.stepSize == "0.01"
    assert md.coSimulation.needsExecutionTool is False


@pytest.mark.golden
def test_sync_fmu_state_restores_its_outputs(fmu_dir):
    spec = sync_spec(fmu_dir, 3)
    sync, vr = _open(fmu_dir / "AuvsyncSync3.fmu", "s", {})
    sync.setupExperiment(startTime=0.0)
    sync.enterInitializationMode()
    sync.exitInitializationMode()
    outs = [vr[n] for n in spec["outputs"]]
    ins = list(spec["inputs"][0])

    def apply(row):
        sync.setReal([vr[n] for n in ins], [row[n] for n in ins])
        return sync.getReal(outs)

    first = apply(spec["inputs"][10])
    saved = sync.serializeFMUstate(sync.getFMUstate())
    sync.doStep(0.0, 0.05)
    other = apply(spec["inputs"][60])
    assert max(abs(a - b) for a, b in zip(first, other)) > 1e-3
    sync.setFMUstate(sync.deSerializeFMUstate(saved))
    assert sync.getReal(outs) == first
    sync.terminate()
    sync.fmi2FreeInstance(sync.component)


def test_parameters_set_during_initialisation_mode_are_honoured(fmu_dir):
    """FMI 2.0 lets a host set fixed parameters in initialisation mode (ecos does): outputs follow them."""
    veh, vvr = _open(fmu_dir / "AuvsyncVehicle.fmu", "v", {})
    veh.setupExperiment(startTime=0.0)
    veh.enterInitializationMode()
    veh.setReal([vvr["x0"], vvr["u0"]], [7.0, 1.5])
    assert veh.getReal([vvr["x"], vvr["u"]]) == [7.0, 1.5]
    veh.exitInitializationMode()
    assert veh.getReal([vvr["x"], vvr["u"]]) == [7.0, 1.5]
    ctrl, cvr = _open(fmu_dir / "AuvsyncController.fmu", "c", {})
    ctrl.setupExperiment(startTime=0.0)
    ctrl.enterInitializationMode()
    ctrl.setReal([cvr["line_y0"], cvr["y"]], [3.0, 5.0])  # the path moves: the vehicle is 2 m left of it
    assert ctrl.getReal([cvr["y_e"]]) == [2.0]
    ctrl.exitInitializationMode()
    assert ctrl.getReal([cvr["y_e"]]) == [2.0]
    for f in (veh, ctrl):
        f.terminate()
        f.fmi2FreeInstance(f.component)
