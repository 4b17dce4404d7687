"""Third-party hosts run our exports: fmpy.ssp and ecospy (SSP 1.0), libcosimpy (OSP)."""

import math
import zipfile

import numpy as np
import pytest

from auvsync_orchestrator.cosim.master import CoSimulation
from auvsync_orchestrator.fmus.export import PARAMETER_SET, export_osp, export_ssp, validate_ssd
from auvsync_orchestrator.fmus.system import fmu_paths, system
from auvsync_orchestrator.scenario import load_scenario

CASE1_SPEEDS = [1.0, 2.0, 3.0, 4.0]
RADII = [5.0, 10.0, 15.0, 20.0]
#: [s] of case1 in a third-party host: every vehicle is on its circle (within 0.01 m) at its speed (within 1 %)
#: from t = 7 s on (measured under our master), so 60 s decides what the paper's 450 s would; the whole run of
#: case1 to 450 s is reproduced under our master (tests/test_fleet.py)
HOST_T = 60.0
#: case2 in fmpy.ssp: through the triangle -> in-line switch at t = 100 s, until the in-line formation has settled
#: (under our master its leads are 0.0023 m at t = 160 s; the switch back at 200 s takes the same inputs' path)
CASE2_HOST_T = 161.0


@pytest.fixture(scope="module")
def case1():
    return load_scenario("case1")


@pytest.fixture(scope="module")
def ssp(case1, fmu_dir, tmp_path_factory):
    return export_ssp(case1, tmp_path_factory.mktemp("ssp") / "case1.ssp", fmu_dir)


@pytest.fixture(scope="module")
def osp(case1, fmu_dir, tmp_path_factory):
    return export_osp(case1, tmp_path_factory.mktemp("osp") / "case1", fmu_dir).parent


def cross_track(x, y, i):
    """Distance of vehicle i from its circle (centre (0, 10), radius R_i), from its position alone."""
    return abs(math.hypot(x, y - 10.0) - RADII[i])


def test_ssp_archive_is_complete_and_valid(ssp, case1, fmu_dir):
    from fmpy.ssp.ssd import read_ssd

    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
        xml = z.read("SystemStructure.ssd")
    assert {"SystemStructure.ssd", "resources/AuvsyncVehicle.fmu", "resources/AuvsyncController.fmu", "resources/AuvsyncSync4.fmu"} <= names
    assert validate_ssd(xml) == []
    ssd = read_ssd(str(ssp), validate=True)  # fmpy validates against the SSP 1.0 schema too
    comps = {c.name: c for c in ssd.system.elements}
    assert len(comps) == 9 and "sync" in comps
    _, connections, _, _ = system(case1, fmu_paths(fmu_dir, 4))
    assert len(ssd.system.connections) == len(connections)
    params = {p.name: p.value for b in comps["auv4_ctrl"].parameterBindings for s in b.parameterValues for p in s.parameters}
    assert float(params["circle_R"]) == 20.0 and int(params["speed_mode"]) == 1 and float(params["k3"]) == case1.gains.k3
    assert {s.name for b in comps["sync"].parameterBindings for s in b.parameterValues} == {PARAMETER_SET}


def test_broken_ssd_is_caught_by_the_schema():
    bad = b'<?xml version="1.0"?><ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" name="x"/>'
    assert validate_ssd(bad)


def test_fmpy_ssp_runs_case1(ssp, case1):
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssd

    class Parameter:
        def __init__(self, name, value):
            self.name, self.value = name, value

    class ParameterSet:
        parameters = []

    # fmpy.ssp applies one parameter set, with names prefixed by the component: the SSD's own bindings
    ssd = read_ssd(str(ssp))
    ParameterSet.parameters = [
        Parameter(f"{c.name}.{p.name}", p.value) for c in ssd.system.elements for b in c.parameterBindings for s in b.parameterValues for p in s.parameters
    ]
    res = simulate_ssp(str(ssp), stop_time=HOST_T, step_size=case1.experiment.step_size, parameter_set=ParameterSet)
    for i in range(4):
        u = res[f"auv{i + 1}_vehicle.u"][-1]
        assert u == pytest.approx(CASE1_SPEEDS[i], rel=0.01)
        assert cross_track(res[f"auv{i + 1}_vehicle.x"][-1], res[f"auv{i + 1}_vehicle.y"][-1], i) < 0.01


def test_ecospy_runs_case1(ssp, case1):
    from ecospy import EcosSimulation

    with EcosSimulation(step_size=case1.experiment.step_size, ssp_path=str(ssp)) as sim:
        sim.init(parameter_set=PARAMETER_SET)
        assert sim.get_real("auv4_ctrl::circle_R") == 20.0  # the SSP's parameters are applied
        sim.step_until(HOST_T)
        for i in range(4):
            v, c = f"auv{i + 1}_vehicle", f"auv{i + 1}_ctrl"
            assert sim.get_real(f"{v}::u") == pytest.approx(CASE1_SPEEDS[i], rel=0.01)
            assert abs(sim.get_real(f"{c}::y_e")) < 0.01
            assert cross_track(sim.get_real(f"{v}::x"), sim.get_real(f"{v}::y"), i) < 0.01
        sim.terminate()


def test_ecospy_matches_our_jacobi_master(ssp, case1, fmu_dir):
    """ecos initialises by iterating the connections and steps like our Jacobi master: the same trajectory."""
    from ecospy import EcosSimulation

    instances, connections, fixed, signals = system(case1, fmu_paths(fmu_dir, 4))
    ours = CoSimulation(instances, connections, fixed, signals=signals).run(5.0, 0.01, "jacobi")
    worst = 0.0
    with EcosSimulation(step_size=0.01, ssp_path=str(ssp)) as sim:
        sim.init(parameter_set=PARAMETER_SET)
        for k in range(1, 501):
            sim.step()
            worst = max(worst, max(math.hypot(sim.get_real(f"auv{i}_vehicle::x") - ours.column(f"auv{i}.x")[k],
                                              sim.get_real(f"auv{i}_vehicle::y") - ours.column(f"auv{i}.y")[k]) for i in range(1, 5)))
        sim.terminate()
    assert worst < 1e-6


def _libcosim(osp, variables, record_steps=0, until=None):
    """libcosim runs the OSP structure in a process of its own (see tests/libcosim_run.py).

    Returns (rows at steps 1..record_steps, values at ``until``), each a dict {(instance, variable): value}.
    """
    import json
    import subprocess
    import sys
    from pathlib import Path

    cmd = [sys.executable, str(Path(__file__).with_name("libcosim_run.py")), str(osp), json.dumps(variables), "--record-steps", str(record_steps)]
    if until is not None:
        cmd += ["--until", repr(until)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout)
    keys = [tuple(v) for v in variables]
    rows = [dict(zip(keys, row)) for row in out["steps"]]
    return rows, (dict(zip(keys, out["final"])) if out["final"] is not None else None)


def test_libcosim_runs_case1_and_matches_our_jacobi(osp, case1, fmu_dir):
    h = case1.experiment.step_size
    instances, connections, fixed, signals = system(case1, fmu_paths(fmu_dir, 4))
    ours = CoSimulation(instances, connections, fixed, signals=signals).run(5.0, h, "jacobi")
    variables = [[f"auv{i}_vehicle", v] for i in range(1, 5) for v in ("x", "y", "u")] + [[f"auv{i}_ctrl", "y_e"] for i in range(1, 5)]
    rows, final = _libcosim(osp, variables, record_steps=500, until=HOST_T)
    worst = 0.0
    for k, row in enumerate(rows, start=1):  # the same algorithm, step and initialisation: the same trajectory
        worst = max(worst, max(math.hypot(row[(f"auv{i}_vehicle", "x")] - ours.column(f"auv{i}.x")[k],
                                          row[(f"auv{i}_vehicle", "y")] - ours.column(f"auv{i}.y")[k]) for i in range(1, 5)))
    assert worst < 1e-6
    for i in range(4):
        v, c = f"auv{i + 1}_vehicle", f"auv{i + 1}_ctrl"
        assert final[(v, "u")] == pytest.approx(CASE1_SPEEDS[i], rel=0.01)
        assert abs(final[(c, "y_e")]) < 0.01
        assert cross_track(final[(v, "x")], final[(v, "y")], i) < 0.01
    assert np.isfinite(worst)


def test_fmpy_ssp_drives_case2s_formation_schedule_through_system_inputs(fmu_dir, tmp_path):
    """A scheduled formation becomes inputs of the SSP system; fmpy.ssp drives them and the fleet follows."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssd

    from auvsync_orchestrator.scenario import formation_offsets

    sc = load_scenario("case2")
    path = export_ssp(sc, tmp_path / "case2.ssp", fmu_dir)
    ssd = read_ssd(str(path))
    names = [c.name for c in ssd.system.connectors]
    assert names == [f"offset_{i}" for i in (1, 2, 3)] + [f"offset_dot_{i}" for i in (1, 2, 3)]

    class Parameter:
        def __init__(self, name, value):
            self.name, self.value = name, value

    class ParameterSet:
        parameters = [Parameter(f"{c.name}.{p.name}", p.value) for c in ssd.system.elements for b in c.parameterBindings
                      for s in b.parameterValues for p in s.parameters]

    schedule = formation_offsets(sc)
    inputs = {name: (lambda t, k=k: schedule(t)[k]) for k, name in enumerate(names)}
    res = simulate_ssp(str(path), stop_time=CASE2_HOST_T, step_size=0.01, parameter_set=ParameterSet, input=inputs)
    assert res["time"][-1] == pytest.approx(CASE2_HOST_T)
    for t, lead in ((95.0, 5.0), (160.0, 0.0)):
        k = int(round(t / 0.01))
        xi = [res[f"auv{i}_ctrl.xi"][k] for i in (1, 2, 3)]
        assert xi[0] - xi[1] == pytest.approx(lead, abs=0.05) and xi[0] - xi[2] == pytest.approx(lead, abs=0.05)
    assert all(abs(res[f"auv{i}_vehicle.u"][-1] - 1.0) < 0.01 for i in (1, 2, 3))


def test_the_network_lives_in_the_fmu_ecos_and_libcosim_run_it_as_we_do(fmu_dir, tmp_path):
    """case1_acoustic exported: ecos (SSP) and libcosim (OSP) exchange and lose the same packets as our Jacobi master."""
    from ecospy import EcosSimulation

    sc = load_scenario("case1_acoustic")
    ssp_path = export_ssp(sc, tmp_path / "acoustic.ssp", fmu_dir)
    osp_path = export_osp(sc, tmp_path / "acoustic_osp", fmu_dir).parent
    instances, connections, fixed, signals = system(sc, fmu_paths(fmu_dir, 4))
    T = 45.0
    steps = int(round(T / 0.01))
    ours = CoSimulation(instances, connections, fixed, signals=signals).run(T, 0.01, "jacobi")
    counters = [f"{k}_{i}" for k in ("tx", "rx", "lost") for i in range(1, 5)]
    assert sum(ours.column(f"sync.rx_{i}")[-1] for i in range(1, 5)) >= 10
    worst = 0.0
    with EcosSimulation(step_size=0.01, ssp_path=str(ssp_path)) as sim:
        sim.init(parameter_set=PARAMETER_SET)
        assert sim.get_integer("sync::mac") == 2 and sim.get_real("sync::loss_p") == 0.2
        for k in range(1, steps + 1):
            sim.step()
            if k % 50 == 0 or k == steps:
                worst = max(worst, max(abs(sim.get_real(f"auv{i}_vehicle::x") - ours.column(f"auv{i}.x")[k]) for i in range(1, 5)))
        # (the counters are Integers: ecos reads them with get_integer)
        assert [float(sim.get_integer(f"sync::{c}")) for c in counters] == [ours.column(f"sync.{c}")[-1] for c in counters]
        sim.terminate()
    assert worst < 1e-6
    _, final = _libcosim(osp_path, [["sync", c] for c in counters] + [[f"auv{i}_vehicle", "x"] for i in range(1, 5)], until=T)
    assert [final[("sync", c)] for c in counters] == [ours.column(f"sync.{c}")[-1] for c in counters]
    assert max(abs(final[(f"auv{i}_vehicle", "x")] - ours.column(f"auv{i}.x")[-1]) for i in range(1, 5)) < 1e-6
