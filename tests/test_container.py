"""auvsync export-fmu: the whole fleet as one container FMU (fmpy.container_fmu), run by fmpy and by a C host.

The container is our Gauss-Seidel master (auvsync_orchestrator.fmus.container: every
component steps, then the connections move one by one in dependency order):
fmpy's simulate_fmu on it gives the trajectory of ``auvsync run --master
gauss-seidel`` to 1e-9 (measured: 0.0 on every recorded column over 30 s of
case1), and differs from the Jacobi master's.
"""

from __future__ import annotations

import json
import os
import subprocess
import uuid
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from auvsync_orchestrator import scenario as scenario_package
from auvsync_orchestrator.cli import main
from auvsync_orchestrator.fmus.container import ContainerError, export_container, identity, plan
from auvsync_orchestrator.fmus.system import fmu_paths, system
from auvsync_orchestrator.run import run_cosim
from auvsync_orchestrator.scenario import load_scenario

HORIZON = 3.0  # [s] of case1 for the trajectory comparisons (the 30 s measurement is in the guide)


@pytest.fixture(scope="module")
def case1_fmu(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("container") / "Case1.fmu"
    assert main(["export-fmu", "case1", str(out), "--fmus", str(fmu_dir)]) == 0
    return out


def _ours(name, fmu_dir, master, stop_time):
    sc = load_scenario(name)
    return run_cosim(sc, fmu_dir, master, stop_time, sc.experiment.step_size)


def _worst(res, ours, columns):
    names = list(ours.names)
    assert len(res) == ours.values.shape[0]
    return max(float(np.max(np.abs(res[c] - ours.values[:, names.index(c)]))) for c in columns)


def test_inputs_outputs_and_parameters_are_named_instance_dot_variable(case1_fmu, fmu_dir):
    sc = load_scenario("case1")
    md = read_model_description(str(case1_fmu))
    by = {v.causality: set() for v in md.modelVariables}
    for v in md.modelVariables:
        by[v.causality].add(v.name)
    n = len(sc.vehicles)
    assert by["input"] == ({f"{v.name}.current_{c}" for v in sc.vehicles for c in "xy"}
                           | {f"sync.offset_{i}" for i in range(1, n + 1)} | {f"sync.offset_dot_{i}" for i in range(1, n + 1)})
    instances, _, _, _ = system(sc, fmu_paths(fmu_dir, n))
    expected = {f"{i.name}.{v.name}" for i in instances for v in read_model_description(str(i.fmu)).modelVariables
                if v.causality == "output"}
    assert by["output"] == expected and {"auv1.x", "auv1_ctrl.y_e", "sync.u_d_1", "sync.rx_4"} <= expected
    start = {v.name: v.start for v in md.modelVariables}
    for inst in instances:  # every parameter value the master would set, as a start value; every other one at its default
        for name, value in inst.parameters.items():
            got = start[f"{inst.name}.{name}"]
            assert (float(got) == float(value)) if not isinstance(value, str) else got == value, (inst.name, name)
        for v in read_model_description(str(inst.fmu)).modelVariables:
            if v.causality == "parameter" and v.name not in inst.parameters:
                got = start[f"{inst.name}.{v.name}"]
                assert (float(got) == float(v.start)) if v.type == "Real" else got == v.start, (inst.name, v.name)
    assert len(by["parameter"]) == sum(v.causality == "parameter" for i in instances
                                       for v in read_model_description(str(i.fmu)).modelVariables)
    assert float(md.defaultExperiment.stepSize) == sc.experiment.step_size
    with zipfile.ZipFile(case1_fmu) as z:
        config = json.loads(z.read("resources/container.json"))
        names = z.namelist()
    assert config["fixedStepSize"] == sc.experiment.step_size and len(config["components"]) == len(instances)
    ident = md.coSimulation.modelIdentifier  # the container's own, of its scenario's system, and its GUID likewise
    assert ident.startswith("auvsync_case1_")
    assert {n for n in names if n.startswith("binaries/")} == {f"binaries/linux64/{ident}.so", f"binaries/win64/{ident}.dll"}
    assert md.generationDateAndTime and uuid.UUID(md.guid.strip("{}")).version == 5
    again = plan(sc, fmu_paths(fmu_dir, n))
    assert identity(again, sc, 2) == (ident, md.guid) and identity(again, load_scenario("case2"), 2)[0] != ident
    assert validate_fmu(str(case1_fmu)) == []


def test_simulate_fmu_gives_our_gauss_seidel_trajectory_not_jacobi(case1_fmu, fmu_dir):
    sc = load_scenario("case1")
    h = sc.experiment.step_size
    res = simulate_fmu(str(case1_fmu), stop_time=HORIZON, step_size=h, output_interval=h)
    gs = _ours("case1", fmu_dir, "gauss-seidel", HORIZON)
    jacobi = _ours("case1", fmu_dir, "jacobi", HORIZON)
    assert np.max(np.abs(res["time"] - gs.time)) == 0.0
    kinematics = [f"{v.name}.{c}" for v in sc.vehicles for c in ("x", "y", "u")]
    assert _worst(res, gs, kinematics) <= 1e-9
    assert _worst(res, gs, res.dtype.names[1:]) <= 1e-9  # every output, controllers and sync included
    assert _worst(res, jacobi, kinematics) > 1e-4  # the comparison tells the two masters apart


def test_the_container_runs_in_a_c_host_as_in_fmpy(case1_fmu, fmu_dir, tmp_path):
    """A non-Python process (the project's C host, dlopen RTLD_LOCAL, no LD_PRELOAD) runs the container."""
    from auvsync_orchestrator.fmus.doctor import compile_c_host

    host, why = compile_c_host(tmp_path)
    if host is None:
        pytest.skip(why)
    folder = tmp_path / "unzipped"
    with zipfile.ZipFile(case1_fmu) as z:
        z.extractall(folder)
    md = read_model_description(str(case1_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    cols = ["auv1.x", "auv1.y", "auv1.u", "auv4.x", "auv4.y", "auv4.u"]
    n_steps = 100
    spec = tmp_path / "spec"
    spec.write_text(f"instances 1\nstep 0.01\ninputs 0\noutputs {len(cols)} " + " ".join(str(vr[c]) for c in cols)
                    + "\n" + "row\n" * n_steps)
    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    done = subprocess.run([str(host), str(folder), str(spec)], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    rows = np.array([[float(x) for x in line.split()[2:]] for line in done.stdout.splitlines()])
    gs = _ours("case1", fmu_dir, "gauss-seidel", n_steps * 0.01)
    names = list(gs.names)
    assert rows.shape == (n_steps + 1, len(cols))
    assert np.max(np.abs(rows - gs.values[:, [names.index(c) for c in cols]])) <= 1e-9


def test_acoustic_container_exchanges_the_same_packets(fmu_dir, tmp_path):
    out = tmp_path / "Acoustic.fmu"
    assert main(["export-fmu", "case1_acoustic", str(out), "--fmus", str(fmu_dir)]) == 0
    stop = 30.0
    res = simulate_fmu(str(out), stop_time=stop, step_size=0.01, output_interval=0.01)
    ours = _ours("case1_acoustic", fmu_dir, "gauss-seidel", stop)
    counters = [c for c in res.dtype.names[1:] if c.split(".")[1].rsplit("_", 1)[0] in ("tx", "rx", "lost")]  # any type
    assert len(counters) == 12
    assert _worst(res, ours, counters) == 0.0  # packet counters at every step
    assert _worst(res, ours, [c for c in res.dtype.names[1:]]) <= 1e-9
    assert sum(res[f"sync.rx_{i}"][-1] for i in range(1, 5)) >= 4  # packets did go through


def test_fmi3_container_validates_and_runs(fmu_dir, tmp_path):
    out = tmp_path / "Case1_fmi3.fmu"
    assert main(["export-fmu", "case1", str(out), "--fmi", "3", "--fmus", str(fmu_dir)]) == 0
    md = read_model_description(str(out))
    assert md.fmiVersion == "3.0" and float(md.coSimulation.fixedInternalStepSize) == 0.01
    assert validate_fmu(str(out)) == []
    with zipfile.ZipFile(out) as z:
        assert f"binaries/x86_64-linux/{md.coSimulation.modelIdentifier}.so" in z.namelist()
    res = simulate_fmu(str(out), stop_time=1.0, step_size=0.01, output_interval=0.01)
    gs = _ours("case1", fmu_dir, "gauss-seidel", 1.0)
    assert _worst(res, gs, res.dtype.names[1:]) <= 1e-9


def test_a_lone_vehicle_takes_its_speed_as_an_input(fmu_dir, tmp_path):
    sc = load_scenario("line")
    out = export_container(sc, tmp_path / "Line.fmu", fmu_dir)
    inputs = {v.name: float(v.start) for v in read_model_description(str(out)).modelVariables if v.causality == "input"}
    assert inputs == {"auv1.current_x": 0.0, "auv1.current_y": 0.0, "auv1_ctrl.u_d": sc.vehicles[0].u_d,
                      "auv1_ctrl.u_d_dot": 0.0}
    res = simulate_fmu(str(out), stop_time=1.0, step_size=sc.experiment.step_size, output_interval=sc.experiment.step_size)
    assert _worst(res, _ours("line", fmu_dir, "gauss-seidel", 1.0), res.dtype.names[1:]) <= 1e-9


def test_bad_input_is_refused_with_one_line_naming_it(fmu_dir, tmp_path, capsys):
    def refused(*argv):
        code = main(["export-fmu", *argv, "--fmus", str(fmu_dir)])
        return code, capsys.readouterr().err

    code, err = refused("no_such_scenario", str(tmp_path / "x.fmu"))
    assert code == 2 and "no_such_scenario" in err
    code, err = refused("case1", str(tmp_path / "x.zip"))
    assert code == 2 and "x.zip" in err and ".fmu" in err
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    code, err = refused("case1", str(blocker / "x.fmu"))
    assert code == 2 and "a_file" in err and not (blocker / "x.fmu").exists()
    text = (Path(scenario_package.__file__).parent / "builtin" / "case1.toml").read_text()
    scheduled = tmp_path / "scheduled.toml"
    scheduled.write_text(text + "\n[[formation]]\nt_start = 0.0\noffsets = [0.0, 0.0, 0.0, 0.0]\n"
                                "[[formation]]\nt_start = 20.0\noffsets = [1.0, 0.0, 0.0, 0.0]\n")
    code, err = refused(str(scheduled), str(tmp_path / "s.fmu"))
    assert code == 2 and "[[formation]]" in err and not (tmp_path / "s.fmu").exists()
    with pytest.raises(ContainerError, match="--fmi must be one of"):
        export_container(load_scenario("case1"), tmp_path / "y.fmu", fmu_dir, fmi_version=4)
    assert main(["export-fmu", "case1", str(tmp_path / "z.fmu"), "--fmi", "4"]) == 2


def test_dependency_order_puts_each_connection_after_what_feeds_its_source():
    from types import SimpleNamespace as NS

    from auvsync_orchestrator.fmus.container import dependency_order
    from auvsync_orchestrator.fmus.system import Connection

    def md(name, deps, inputs):  # output name -> the input names it depends on (None: every input)
        outputs = [NS(variable=NS(name=o), dependencies=None if d is None else [NS(name=i, causality="input") for i in d])
                   for o, d in deps.items()]
        variables = [NS(name=o, causality="output", type="Real") for o in deps] + [NS(name=i, causality="input", type="Real") for i in inputs]
        return NS(modelName=name, outputs=outputs, modelVariables=variables)

    def order(mds, conns):
        instances = [NS(name=name, parameters={}) for name in mds]
        return dependency_order(instances, conns, [], lambda inst: mds[inst.name])

    # plant (x: no feedthrough) -> ctrl (F depends on x) -> plant.F; ctrl.G depends on every input
    conns = [Connection("ctrl.F", "plant.F"), Connection("ctrl.G", "plant.G"), Connection("plant.x", "ctrl.x")]
    ordered = order({"plant": md("plant", {"x": []}, ["F", "G"]), "ctrl": md("ctrl", {"F": ["x"], "G": None}, ["x"])}, conns)
    assert [c.target for c in ordered] == ["ctrl.x", "plant.F", "plant.G"]
    loop = [Connection("a.y", "b.u"), Connection("b.y", "a.u")]
    with pytest.raises(ContainerError, match="algebraic loop through"):
        order({"a": md("a", {"y": ["u"]}, ["u"]), "b": md("b", {"y": None}, ["u"])}, loop)
