"""The master's checks of a wired system, before the first step."""

import re

import pytest

from auvsync_orchestrator.cosim.master import CoSimulation, SystemError_
from auvsync_orchestrator.fmus.system import Connection, Instance, fmu_paths, system
from auvsync_orchestrator.scenario import load_scenario


@pytest.fixture(scope="module")
def wired(fmu_dir):
    return system(load_scenario("circle"), fmu_paths(fmu_dir))


def test_the_wired_system_passes(wired):
    instances, connections, fixed, signals = wired
    CoSimulation(instances, connections, fixed, signals=signals)


def test_the_same_system_again_is_not_checked_again_and_has_the_same_order(wired, monkeypatch):
    from auvsync_orchestrator.fmus import wiring

    instances, connections, fixed, signals = wired
    first = CoSimulation(instances, connections, fixed, signals=signals).wiring
    monkeypatch.setattr(wiring.Wiring, "_check", lambda *a: pytest.fail("checked again"))
    monkeypatch.setattr(wiring.Wiring, "_dependency_order", lambda *a: pytest.fail("ordered again"))
    again_connections = [Connection(c.source, c.target) for c in connections]  # equal, not the same objects
    again = CoSimulation(instances, again_connections, {k: v + 1.0 for k, v in fixed.items()}, signals=signals).wiring
    assert [(c.source, c.target) for c in again.order] == [(c.source, c.target) for c in first.order]
    assert all(any(c is d for d in again_connections) for c in again.order)  # this system's own connections
    assert again.levels == first.levels and again.before == first.before and again.pair_levels() == first.pair_levels()
    assert len(first.order) == len(connections) > 10
    with pytest.raises(pytest.fail.Exception, match="checked again"):  # another system (an input fewer) is checked
        CoSimulation(instances, connections[1:], fixed, signals=signals)


def test_unconnected_input_is_named(wired):
    instances, connections, fixed, _ = wired
    with pytest.raises(SystemError_, match=re.escape("input 'auv1.Gamma' is not connected and has no fixed value")):
        CoSimulation(instances, [c for c in connections if c.target != "auv1.Gamma"], fixed)


@pytest.mark.parametrize("bad, match", [
    (Connection("auv1_ctrl.torque", "auv1.Gamma"), "AuvsyncController has no variable 'torque'"),
    (Connection("auv9.x", "auv1_ctrl.x"), "no instance named 'auv9'"),
    (Connection("auv1.F", "auv1_ctrl.x"), "is input, not output"),
    (Connection("auv1.x", "auv1_ctrl.s_e"), "is output, not input"),
])
def test_bad_connections_are_named(wired, bad, match):
    instances, connections, fixed, _ = wired
    target = bad.target
    rest = [c for c in connections if c.target != target]
    with pytest.raises(SystemError_, match=re.escape(match)):
        CoSimulation(instances, rest + [bad], fixed)


def test_input_driven_twice(wired):
    instances, connections, fixed, _ = wired
    with pytest.raises(SystemError_, match="connected twice"):
        CoSimulation(instances, connections + [Connection("auv1_ctrl.Gamma", "auv1.Gamma")], fixed)


def test_unknown_parameter_is_named(wired):
    instances, connections, fixed, _ = wired
    bad = [Instance(i.name, i.fmu, {**i.parameters, "circle_radius": 3.0}) if i.name == "auv1_ctrl" else i for i in instances]
    with pytest.raises(SystemError_, match="has no parameter 'circle_radius'"):
        CoSimulation(bad, connections, fixed)


def test_algebraic_loop_is_an_error(fmu_dir):
    """Two controllers whose feedthrough outputs feed each other's inputs."""
    paths = fmu_paths(fmu_dir)
    instances = [Instance("a", paths["controller"]), Instance("b", paths["controller"])]
    names = ("x", "y", "psi", "u", "v", "r", "u_d", "u_d_dot", "current_x", "current_y", "u_r", "v_r")
    connections = [Connection("a.Gamma", "b.x"), Connection("b.Gamma", "a.x")]
    fixed = {f"{i}.{n}": 1.0 for i in "ab" for n in names if n != "x"}
    with pytest.raises(SystemError_, match="algebraic loop through"):
        CoSimulation(instances, connections, fixed)


def test_fleets_guide_example_scenario_runs(tmp_path):
    """The complete fleet example of the fleets guide is a valid scenario that converges."""
    from pathlib import Path

    from auvsync_orchestrator.run import RunSettings, run_scenario

    text = (Path(__file__).parent.parent / "docs" / "guides" / "fleets.md").read_text()
    block = text.split("A complete example")[1].split("```toml\n")[1].split("```")[0]
    path = tmp_path / "example.toml"
    path.write_text(block)
    sc = load_scenario(str(path))
    assert len(sc.vehicles) == 2 and sc.sync is not None and len(sc.sync.schedule) == 2
    _, summary = run_scenario(sc, RunSettings(engine="reference"), tmp_path / "out", tmp_path)
    assert summary["final"]["sync_error_abs_max"] < 1e-3
    assert summary["phases"][-1]["formation_error_abs_max"] < 0.05
