"""The slaves' table-driven FMI calls (auvsync_fmu_support.fast_access.FastAccess) against pythonfmu's own."""

import math
import random

import numpy as np
import pytest
from pythonfmu import Fmi2Slave

from auvsync_controller_fmu import slave as controller_module
from auvsync_controller_fmu.path_parameters import parameters_from_path
from auvsync_controller_fmu.slave import LIGHT_OUTPUTS, AuvsyncController
from auvsync_core.control import Gains, control_law, guidance
from auvsync_core.paths import Circle, Polynomial
from auvsync_core.vehicle_model import REMUS100_PRESTERO2001
from auvsync_sync_fmu.slave import AuvsyncSync
from auvsync_vehicle_fmu.slave import AuvsyncVehicle

SLAVES = (AuvsyncVehicle, AuvsyncController, AuvsyncSync)


def _vr(slave):
    return {v.name: v.value_reference for v in slave.vars.values()}


def _by(slave, causality):
    return [vr for vr, v in slave.vars.items() if v.causality.name == causality]


def _started(cls):
    s = cls(instance_name="t")
    if cls is AuvsyncController:
        vr = _vr(s)
        s.set_real([vr["lambda0"], vr["k1"]], [3.0, 0.7])
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s


@pytest.mark.golden
@pytest.mark.parametrize("cls", SLAVES, ids=lambda c: c.__name__)
def test_gets_equal_pythonfmus_getters_for_every_variable(cls):
    fast, plain = _started(cls), _started(cls)
    ins = [vr for vr in _by(fast, "input") if type(fast.vars[vr]).__name__ == "Real"]
    rng = random.Random(3)
    values = [0.5 + rng.random() for _ in ins]
    fast.set_real(ins, values)
    Fmi2Slave.set_real(plain, ins, values)
    for kind, fast_get, base_get in (("Real", fast.get_real, Fmi2Slave.get_real), ("Integer", fast.get_integer, Fmi2Slave.get_integer)):
        vrs = [vr for vr, v in fast.vars.items() if type(v).__name__ == kind]
        if kind == "Integer" and not vrs:
            continue  # the vehicle has no Integer variable
        got = fast_get(vrs)
        want = base_get(plain, vrs)
        assert type(got) is list and len(got) == len(vrs) > 0
        assert got == want  # exact: the same floats
        assert all(type(x) is (float if kind == "Real" else int) for x in got)
        # one value, and the same list again (a cached plan), give the same
        assert fast_get(vrs[-1:]) == want[-1:]
        assert fast_get(vrs) == want
    outs = [vr for vr in _by(fast, "output") if type(fast.vars[vr]).__name__ == "Real"]  # (the sync's counters: Integers)
    assert any(abs(x) > 1e-6 for x in fast.get_real(outs))  # outputs were really computed
    assert fast.get_real([]) == []


@pytest.mark.parametrize("cls", SLAVES, ids=lambda c: c.__name__)
def test_type_errors_and_unknown_references_as_pythonfmu(cls):
    s = _started(cls)
    reals = [vr for vr, v in s.vars.items() if type(v).__name__ == "Real"]
    with pytest.raises(TypeError, match=f"valueReference={reals[0]} is not of type Integer"):
        s.get_integer([reals[0]])
    with pytest.raises(TypeError, match="not of type Integer"):
        s.set_integer([reals[0]], [1])
    with pytest.raises(KeyError):
        s.get_real([len(s.vars) + 5])


def test_set_marks_inputs_dirty_and_parameters_stale():
    s = _started(AuvsyncController)
    vr = _vr(s)
    s.get_real([vr["F"]])
    assert s._dirty is False and s._stale is False
    s.set_real([vr["u_d"]], [1.3])
    assert s._dirty is True and s._stale is False
    s.get_real([vr["F"]])
    assert s._dirty is False
    s.set_real([vr["k1"]], [0.9])
    assert s._stale is True and s._dirty is True
    s.set_integer([vr["speed_mode"]], [1.0])
    assert s.speed_mode == 1 and type(s.speed_mode) is int
    # setting an output (pythonfmu allows it) does not mark anything
    s.get_real([vr["F"]])
    s.set_real([vr["s_e"]], [0.25])
    assert s._dirty is False and s.s_e == 0.25


def test_a_fleet_step_evaluates_the_law_once(monkeypatch):
    """State in, the sync's reads (light outputs), u_d in, commands out: one call of the law."""
    calls = []
    real_law = controller_module.control_law

    def counting(*args, **kwargs):
        calls.append(1)
        return real_law(*args, **kwargs)

    monkeypatch.setattr(controller_module, "control_law", counting)
    fast = AuvsyncController(instance_name="fast")
    vr = _vr(fast)
    for name, value in parameters_from_path(Circle(R=20.0)).items():
        (fast.set_integer if isinstance(getattr(fast, name), int) else fast.set_real)([vr[name]], [value])
    fast.enter_initialization_mode()
    fast.exit_initialization_mode()
    state = ["x", "y", "psi", "u", "v", "r"]
    sync_reads = [vr[n] for n in ("xi", "xi_dot", "path_ratio", "path_ratio_dot")]
    commands = [vr[n] for n in ("F", "Gamma", "F_dot", "Gamma_dot")]
    for k in range(20):
        t = 0.1 * k
        fast.set_real([vr[n] for n in state], [20.5 + 0.01 * t, 1.0 * t, 1.57, 1.0, 0.01, 0.05])
        calls.clear()
        light = fast.get_real(sync_reads)
        assert calls == []  # the sync's read is the guidance part only
        fast.set_real([vr["u_d"], vr["u_d_dot"]], [1.0 + 0.01 * k, 0.01])
        cmd = fast.get_real(commands)
        assert len(calls) == 1
        # the light values equal what the full law gives for the same inputs
        assert fast.get_real(sync_reads) == light
        assert all(math.isfinite(c) for c in cmd)
        fast.do_step(t, 0.1)
    assert len(calls) == 1


@pytest.mark.golden
def test_guidance_equals_the_law_bit_for_bit():
    rng = random.Random(11)
    p = REMUS100_PRESTERO2001
    for path in (Circle(R=15.0), Polynomial()):
        for _ in range(200):
            lam = rng.uniform(-5, 30)
            point = path.at(lam)
            x, y = point.x + rng.uniform(-8, 8), point.y + rng.uniform(-8, 8)
            psi, u, v = rng.uniform(-4, 4), rng.uniform(0.2, 2.0), rng.uniform(-0.3, 0.3)
            gains = Gains(k0=rng.uniform(0.1, 5), k1=rng.uniform(0.1, 3))
            full = control_law(x, y, psi, u, v, 0.1, point, 1.0, 0.0, 0.0, p, gains)
            g = guidance(x, y, psi, u, v, point, p, gains)
            for name in g._fields:
                assert getattr(g, name) == getattr(full, name if name != "ratio_dot" else "ratio_dot"), name


def test_light_outputs_depend_on_the_state_only():
    """What _refresh_light computes must not depend on u_d (else the sync would read stale values)."""
    from auvsync_controller_fmu.slave import VARIABLES

    deps = {v.name: v.depends_on for v in VARIABLES if v.causality == "output"}
    for name in LIGHT_OUTPUTS:
        assert "u_d" not in deps[name] and "u_d_dot" not in deps[name], name


@pytest.mark.golden
def test_state_round_trip_is_exact_with_the_fast_calls():
    s = _started(AuvsyncController)
    vr = _vr(s)
    state_vrs = [vr[n] for n in ("x", "y", "psi", "u", "v", "r")]
    outs = _by(s, "output")
    for k in range(5):
        s.set_real(state_vrs, [10.0 + k, 2.0, 0.5, 1.0, 0.0, 0.01])
        s.get_real(outs)
        s.do_step(0.1 * k, 0.1)
    saved = s._fmu_state_from_bytes(s._fmu_state_to_bytes(s._get_fmu_state()))
    s.set_real(state_vrs, [11.0, 2.5, 0.4, 1.1, 0.0, 0.02])
    after = s.get_real(outs)
    s.do_step(0.5, 0.1)
    s._set_fmu_state(saved)
    s.set_real(state_vrs, [11.0, 2.5, 0.4, 1.1, 0.0, 0.02])
    assert s.get_real(outs) == after


@pytest.mark.golden
def test_staged_transfers_give_the_same_run_with_fewer_calls(fmu_dir, monkeypatch):
    """One set into the sync FMU for all controllers, one get of its u_d for all: same numbers, bit for bit."""
    from auvsync_orchestrator.cosim.master import CoSimulation
    from auvsync_orchestrator.fmus.system import fmu_paths, system
    from auvsync_orchestrator.run import run_cosim
    from auvsync_orchestrator.scenario import ring_fleet

    n = 6
    sc = ring_fleet(n, 1.0)
    staged = run_cosim(sc, fmu_dir, "gauss-seidel", 1.0, 0.01)
    sim = CoSimulation(*system(sc, fmu_paths(fmu_dir, n))[:3], signals=system(sc, fmu_paths(fmu_dir, n))[3])
    loaded = sim.instantiate()
    try:
        n_staged = len(sim.staged_transfers(loaded))
        n_pairs = len(sim.pairwise_transfers(loaded, sim.wiring.order))
    finally:
        sim.free(loaded)
    # per vehicle: state, xi & ratio, their rates, u_d, u_d_dot, commands, x & y into the sync (6 pairs);
    # staged: per vehicle its state, its commands and its position into the sync (the acoustic ranges; the
    # vehicle feeds its controller too, so it is no gather), one set of every controller's xi... into the
    # sync, one get of its u_d... for all
    assert n_pairs == 6 * n and n_staged == 3 * n + 2
    monkeypatch.setattr(CoSimulation, "staged_transfers", lambda self, loaded: self.pairwise_transfers(loaded, self.wiring.order))
    pairwise = run_cosim(sc, fmu_dir, "gauss-seidel", 1.0, 0.01)
    assert staged.names == pairwise.names
    assert np.array_equal(staged.values, pairwise.values)


def test_instantiation_leaves_the_garbage_collector_as_it_found_it(fmu_dir):
    import gc

    from auvsync_orchestrator.cosim import calls, execution
    from auvsync_orchestrator.run import run_cosim
    from auvsync_orchestrator.scenario import load_scenario, ring_fleet

    assert gc.isenabled() and gc.get_freeze_count() == 0
    res = run_cosim(ring_fleet(3, 0.5), fmu_dir, "gauss-seidel", 0.5, 0.01)
    assert res.values.shape[0] == 51
    assert gc.isenabled() and gc.get_freeze_count() == 0  # frozen during the run, unfrozen by _free
    gc.disable()
    try:
        run_cosim(load_scenario("circle"), fmu_dir, "gauss-seidel", 0.2, 0.01)
        assert not gc.isenabled()
    finally:
        gc.enable()
    # the FMI prototypes are built once per shared library, not per instance
    libraries = [k for k in calls._FUNCTIONS if "Auvsync" in k]
    assert libraries and all(len(calls._FUNCTIONS[k]) > 30 for k in libraries)
    assert len(calls._FUNCTIONS) <= len(execution._EXTRACTED)  # one per extracted FMU, however many instances


def test_pair_grouping_falls_back_when_it_would_make_a_loop():
    """A -> B carries a (no dependency) and b (waits for B -> A, which waits for a): not one group."""
    from auvsync_orchestrator.fmus.system import Connection
    from auvsync_orchestrator.fmus.wiring import pair_levels

    connections = [Connection("A.a", "B.a_in"), Connection("B.c", "A.c_in"), Connection("A.b", "B.b_in")]
    assert pair_levels(connections, {0: set(), 1: {0}, 2: {1}}) is None
    # b waits for B -> A only: A -> B after it
    assert pair_levels(connections, {0: set(), 1: set(), 2: {1}}) == {("B", "A"): 0, ("A", "B"): 1}
