"""Survey paths through the built controller FMU: String parameter, clean subprocess, FMU state, exports."""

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
from auvsync_core.paths import Offset
from auvsync_core.survey_paths import Lissajous, Spline, Waypoints, lawnmower

HERE = Path(__file__).parent
STEP = 0.05
N = 160
PATHS = {
    "waypoints": Waypoints(((0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (9.0, 4.0)), 1.5),
    "lawnmower_offset": Offset(lawnmower(0.0, 0.0, 0.2, 3, 4.0, 5.0, 1.5), 0.8),
    "spline": Spline(((0, 0), (3, 1), (6, -1), (9, 2), (12, 0))),
    "lissajous": Lissajous(-2.3, -2.0, 6.0, 3.0, 1, 2, 0.3),
}


def _spec(fmu_dir, path):
    params = {**parameters_from_path(path), "lambda0": 0.5}
    inputs = []
    for k in range(N):
        t = k * STEP
        # a vehicle sweeping across the path's region, so the target passes joints and knots
        inputs.append({"x": -0.5 + 0.9 * t, "y": 0.3 + 0.4 * math.sin(0.5 * t), "psi": 0.1 + 0.2 * math.sin(0.3 * t),
                       "u": 1.0, "v": 0.02, "r": 0.05 * math.cos(t), "u_d": 1.0, "u_d_dot": 0.0})
    return {"fmu": str(fmu_dir / "AuvsyncController.fmu"), "parameters": params, "inputs": inputs,
            "outputs": ["F", "Gamma", "lam", "s", "s_dot", "s_e", "y_e", "psi_e", "delta", "r_d", "path_ratio"], "step": STEP}


def _in_process(spec):
    slave = AuvsyncController(instance_name="inproc")
    vars_ = {v.name: v for v in slave.vars.values()}
    for name, value in spec["parameters"].items():
        v = vars_[name]
        setter = {str: slave.set_string, int: slave.set_integer}.get(type(getattr(slave, name)), slave.set_real)
        setter([v.value_reference], [value])
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    out = [vars_[n].value_reference for n in spec["outputs"]]
    rows = []
    for k, inputs in enumerate(spec["inputs"]):
        slave.set_real([vars_[n].value_reference for n in inputs], list(inputs.values()))
        rows.append(slave.get_real(out))
        slave.do_step(k * STEP, STEP)
    rows.append(slave.get_real(out))
    return rows


@pytest.mark.golden
@pytest.mark.parametrize("name", list(PATHS))
def test_built_controller_in_a_clean_subprocess_matches_the_class(fmu_dir, tmp_path, name):
    spec = _spec(fmu_dir, PATHS[name])
    assert isinstance(spec["parameters"].get("path_points", ""), str)
    spec_file = tmp_path / "spec.json"
    spec_file.write_text(json.dumps(spec))
    done = subprocess.run([sys.executable, "-I", str(HERE / "drive_fmu.py"), str(spec_file)], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    rows = json.loads(done.stdout)["rows"]
    expected = _in_process(spec)
    assert max(abs(a - b) for ra, rb in zip(rows, expected) for a, b in zip(ra, rb)) <= 1e-12
    # the virtual target really travelled along the path, past its first joint or knot
    assert rows[-1][3] - rows[0][3] > 2.0  # s [m]
    # and the FMU used the path it was given: y_e at the first sample is the path-frame error of that path
    p = PATHS[name].at(0.5)
    first = spec["inputs"][0]
    y_e = -(first["x"] - p.x) * math.sin(p.psi_F) + (first["y"] - p.y) * math.cos(p.psi_F)
    assert rows[0][6] == pytest.approx(y_e, abs=1e-12)


def _open(fmu_path, name, params):
    md = read_model_description(str(fmu_path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_path)), modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    fmu.instantiate()
    var = {v.name: v for v in md.modelVariables}
    for k, value in params.items():
        setter = {"Integer": fmu.setInteger, "String": fmu.setString}.get(var[k].type, fmu.setReal)
        setter([var[k].valueReference], [value])
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


@pytest.mark.golden
@pytest.mark.parametrize("serialize", [False, True])
def test_state_round_trip_with_a_survey_path_is_exact(fmu_dir, serialize):
    """Save the controller and vehicle mid-run on the lawnmower, continue, restore, continue: the same numbers."""
    from auvsync_orchestrator.fmus.system import controller_parameters, vehicle_parameters
    from auvsync_orchestrator.scenario import load_scenario

    sc = load_scenario("survey_lawnmower")
    spec = sc.vehicles[0]
    ctrl, cvr = _open(fmu_dir / "AuvsyncController.fmu", "c", controller_parameters(sc, spec))
    veh, vvr = _open(fmu_dir / "AuvsyncVehicle.fmu", "v", vehicle_parameters(sc, spec))
    for fmu in (ctrl, veh):
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    state = ["x", "y", "psi", "u", "v", "r"]
    ctrl.setReal([cvr["u_d"], cvr["u_d_dot"]], [1.0, 0.0])
    ctrl.setReal([cvr[n] for n in state], veh.getReal([vvr[n] for n in state]))
    for fmu in (ctrl, veh):
        fmu.exitInitializationMode()
    h = 0.05

    def step(k):
        ctrl.setReal([cvr[n] for n in state], veh.getReal([vvr[n] for n in state]))
        veh.setReal([vvr["F"], vvr["Gamma"]], ctrl.getReal([cvr["F"], cvr["Gamma"]]))
        ctrl.doStep(k * h, h)
        veh.doStep(k * h, h)
        return veh.getReal([vvr[n] for n in state]) + ctrl.getReal([cvr["lam"], cvr["s"], cvr["y_e"]])

    for k in range(700):  # 35 s: past the end of the first lane
        step(k)
    saved = [f.getFMUstate() for f in (ctrl, veh)]
    if serialize:
        saved = [f.deSerializeFMUstate(f.serializeFMUstate(s)) for f, s in zip((ctrl, veh), saved)]
    first = [step(k) for k in range(700, 1000)]  # through the first U-turn (curvature jumps)
    for f, s in zip((ctrl, veh), saved):
        f.setFMUstate(s)
    second = [step(k) for k in range(700, 1000)]
    assert max(abs(a - b) for ra, rb in zip(first, second) for a, b in zip(ra, rb)) <= 1e-12
    assert first[-1][6] - first[0][6] > 10.0  # the target moved 15 m of path between save and end
    assert abs(first[-1][2] - first[0][2]) > 2.0  # and the vehicle turned
    for f in (ctrl, veh):
        f.terminate()
        f.fmi2FreeInstance(f.component)


def test_a_bad_points_string_fails_initialisation_naming_the_parameter(fmu_dir):
    """Another tool may set path_points to anything: the FMU refuses text that is not numbers, and says which."""
    from dataclasses import replace

    from auvsync_orchestrator.common.errors import CoSimulationError
    from auvsync_orchestrator.cosim.master import CoSimulation
    from auvsync_orchestrator.fmus.system import fmu_paths, system
    from auvsync_orchestrator.scenario import load_scenario

    instances, connections, fixed, signals = system(load_scenario("survey_spline"), fmu_paths(fmu_dir))
    instances = [replace(i, parameters={**i.parameters, "path_points": "0 0; 1 x; 2 2"}) if i.name.endswith("_ctrl") else i
                 for i in instances]
    with pytest.raises(CoSimulationError, match="path_points: point 1 is not two numbers"):
        CoSimulation(instances, connections, fixed, signals=signals).run(1.0, 0.1)


def test_ssp_and_osp_exports_carry_the_points_as_string_parameters(fmu_dir, tmp_path):
    from auvsync_orchestrator.fmus.export import export_osp, export_ssp, validate_ssd
    from auvsync_orchestrator.scenario import load_scenario

    sc = load_scenario("survey_lawnmower")
    ssp = export_ssp(sc, tmp_path / "mower.ssp", fmu_dir)
    with zipfile.ZipFile(ssp) as z:
        xml = z.read("SystemStructure.ssd")
    assert validate_ssd(xml) == []
    text = xml.decode()
    expected = parameters_from_path(sc.vehicles[1].path)["path_points"]
    assert f'<ssv:String value="{expected}"' in text
    osp = export_osp(sc, tmp_path / "osp", fmu_dir).read_text()
    assert f'<String value="{expected}"' in osp


def test_ecos_and_libcosim_set_the_string_parameters_and_fly_the_lawnmower(fmu_dir, tmp_path):
    """Third-party C++ masters read path_points from the SSP/OSP exports: the same turn as our Jacobi master."""
    from ecospy import EcosSimulation

    from auvsync_orchestrator.cosim.master import CoSimulation
    from auvsync_orchestrator.fmus.export import PARAMETER_SET, export_osp, export_ssp
    from auvsync_orchestrator.fmus.system import fmu_paths, system
    from auvsync_orchestrator.scenario import load_scenario
    from tests.test_hosts import _libcosim

    sc = load_scenario("survey_lawnmower")
    instances, connections, fixed, signals = system(sc, fmu_paths(fmu_dir, 2))
    steps = 4500  # 45 s: into the first U-turn
    ours = CoSimulation(instances, connections, fixed, signals=signals).run(steps * 0.01, 0.01, "jacobi")

    def gap(get, k):
        return max(math.hypot(get(f"auv{i}_vehicle", "x") - ours.column(f"auv{i}.x")[k],
                              get(f"auv{i}_vehicle", "y") - ours.column(f"auv{i}.y")[k]) for i in (1, 2))

    ssp = export_ssp(sc, tmp_path / "mower.ssp", fmu_dir)
    worst = 0.0
    with EcosSimulation(step_size=0.01, ssp_path=str(ssp)) as sim:
        sim.init(parameter_set=PARAMETER_SET)
        for k in range(1, steps + 1):
            sim.step()
            worst = max(worst, gap(lambda inst, var: sim.get_real(f"{inst}::{var}"), k))
        y_ecos = sim.get_real("auv1_vehicle::y")
        sim.terminate()
    assert worst < 1e-6
    assert y_ecos > 4.0  # turning towards the second lane: the waypoints, not the default path, were set
    rows, _ = _libcosim(export_osp(sc, tmp_path / "osp", fmu_dir).parent, [[f"auv{i}_vehicle", v] for i in (1, 2) for v in ("x", "y")],
                        record_steps=steps)
    worst = max(gap(lambda inst, var, row=row: row[(inst, var)], k) for k, row in enumerate(rows, start=1))
    assert worst < 1e-6 and rows[-1][("auv1_vehicle", "y")] > 4.0
