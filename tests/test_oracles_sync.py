"""The synchronisation slave (in process, 4 vehicles) against eq. (21) computed here (issue 20).

u_d_i = rho_i ratio_i (u_mid_i - (u_max_i - u_min_i) / (2 pi) atan((L e)_i)), e = xi / rho - o, on the
slave's default ring 1-2-3-4-1; over a TDMA network, the counters and ages against the schedule.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from auvsync_sync_fmu import slave as sync_module
from auvsync_sync_fmu.slave import AuvsyncSync, default_links, link_capacity, variables

N = sync_module.N_VEHICLES
RHO = [5.0, 10.0, 15.0, 20.0]
U_MIN, U_MAX = [0.15, 0.1, 0.15, 0.12], [0.25, 0.3, 0.25, 0.28]  # common midpoint 0.2 (eq. (20))
XI = [1.0, 2.5, 2.0, 5.0]
XI_DOT = [1.0, 2.1, 2.9, 4.2]
OFF = [0.0, 0.05, -0.03, 0.1]
OFF_DOT = [0.0, 0.001, 0.0, -0.002]
RATIO = [1.0, 0.9, 1.1, 1.0]
RATIO_DOT = [0.0, 0.01, -0.02, 0.0]


def _vr(s):
    return {v.name: v.value_reference for v in s.vars.values()}


def _slave(**integers):
    s = AuvsyncSync(instance_name="oracle")
    vr = _vr(s)
    names = [f"{p}_{i}" for p in ("rho", "u_min", "u_max") for i in range(1, N + 1)]
    s.set_real([vr[n] for n in names], RHO + U_MIN + U_MAX)
    if integers:
        s.set_integer([vr[k] for k in integers], list(integers.values()))
    s.setup_experiment(0.0, None, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s, vr


def _set_inputs(s, vr, **values):
    names, vals = [], []
    for kind, vs in values.items():
        names += [f"{kind}_{i}" for i in range(1, N + 1)]
        vals += list(vs)
    s.set_real([vr[n] for n in names], vals)


def _get(s, vr, kind):
    """The outputs ``kind`` of every vehicle: the packet counters are Integers (ints), the others Reals."""
    vrs = [vr[f"{kind}_{i}"] for i in range(1, N + 1)]
    if kind in ("tx", "rx", "lost"):
        values = s.get_integer(vrs)
        assert all(type(v) is int for v in values), values
        return values
    return s.get_real(vrs)


def eq21(Le, Le_dot):
    u_d, u_d_dot = [], []
    for i in range(N):
        k = (U_MAX[i] - U_MIN[i]) / (2 * math.pi)
        u_hat = 0.5 * (U_MIN[i] + U_MAX[i]) - k * math.atan(Le[i])
        u_hat_dot = -k * Le_dot[i] / (1 + Le[i] ** 2)
        u_d.append(RHO[i] * RATIO[i] * u_hat)
        u_d_dot.append(RHO[i] * (RATIO_DOT[i] * u_hat + RATIO[i] * u_hat_dot))
    return u_d, u_d_dot


def ring_laplacian():
    L = np.zeros((N, N))
    for i, j in default_links(N):
        L[i - 1, j - 1] = L[j - 1, i - 1] = -1.0
    L += np.diag(-L.sum(axis=1))
    return L


def test_ideal_network_gives_eq_21_on_the_ring():
    s, vr = _slave()
    _set_inputs(s, vr, xi=XI, xi_dot=XI_DOT, offset=OFF, offset_dot=OFF_DOT, ratio=RATIO, ratio_dot=RATIO_DOT)
    L = ring_laplacian()
    e = np.array(XI) / RHO - OFF
    e_dot = np.array(XI_DOT) / RHO - OFF_DOT
    u_d, u_d_dot = eq21(L @ e, L @ e_dot)
    assert _get(s, vr, "u_d") == pytest.approx(u_d, rel=1e-13)
    assert _get(s, vr, "u_d_dot") == pytest.approx(u_d_dot, rel=1e-12, abs=1e-15)
    assert _get(s, vr, "s_hat") == pytest.approx(list(np.array(XI) / RHO), rel=1e-15)
    # in agreement (e equal) every vehicle gets its band's midpoint times its scale
    agree = [r * 0.7 + r * o for r, o in zip(RHO, OFF)]
    _set_inputs(s, vr, xi=agree, xi_dot=[r * 0.2 for r in RHO], offset_dot=[0.0] * N)
    assert _get(s, vr, "u_d") == pytest.approx([r * q * 0.2 for r, q in zip(RHO, RATIO)], rel=1e-12)
    # a step changes nothing on an ideal network: no packet, no counter
    s.do_step(0.0, 0.1)
    assert _get(s, vr, "tx") == [0.0] * N and _get(s, vr, "age") == [0.0] * N


def test_a_graph_given_as_parameters_replaces_the_ring():
    s = AuvsyncSync(instance_name="oracle")
    vr = _vr(s)
    names = [f"{p}_{i}" for p in ("rho", "u_min", "u_max") for i in range(1, N + 1)]
    s.set_real([vr[n] for n in names], RHO + U_MIN + U_MAX)
    # a path 1-2-3-4 with weights 1, 2, 0.5 (entry 4 of the ring, 4-1, cleared)
    ints = {"link_1_i": 1, "link_1_j": 2, "link_2_i": 3, "link_2_j": 2, "link_3_i": 3, "link_3_j": 4, "link_4_i": 0, "link_4_j": 0}
    s.set_integer([vr[k] for k in ints], list(ints.values()))
    s.set_real([vr["link_2_w"], vr["link_3_w"]], [2.0, 0.5])
    s.setup_experiment(0.0, None, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    _set_inputs(s, vr, xi=XI, xi_dot=XI_DOT, offset=OFF, offset_dot=OFF_DOT, ratio=RATIO, ratio_dot=RATIO_DOT)
    L = np.array([[1.0, -1.0, 0, 0], [-1.0, 3.0, -2.0, 0], [0, -2.0, 2.5, -0.5], [0, 0, -0.5, 0.5]])
    e = np.array(XI) / RHO - OFF
    u_d, _ = eq21(L @ e, L @ (np.array(XI_DOT) / RHO - OFF_DOT))
    assert _get(s, vr, "u_d") == pytest.approx(u_d, rel=1e-13)


def test_tdma_counters_and_ages_follow_the_schedule():
    # TDMA (mac 2) with slots of 5 s, 32 B at 80 bit/s (3.2 s), hold (estimator 0), no loss
    s, vr = _slave(mac=2, estimator=0)
    x, y = [0.0, 100.0, 200.0, 300.0], [0.0, 0.0, 0.0, 0.0]
    h = 0.5
    for k in range(int(20.0 / h)):
        t = k * h
        _set_inputs(s, vr, xi=[r * 0.2 * t for r in RHO], xi_dot=[r * 0.2 for r in RHO], x=x, y=y)
        s.do_step(t, h)
    # one cycle of 4 slots: each vehicle sent once (at 0, 5, 10, 15 s); every packet reached both ring neighbours
    # by 15 + 3.2 + 0.2 s, and the step at 19.5 s has delivered them
    _set_inputs(s, vr, xi=[r * 0.2 * 20.0 for r in RHO])
    assert _get(s, vr, "tx") == [1.0, 1.0, 1.0, 1.0]
    assert _get(s, vr, "rx") == [2.0, 2.0, 2.0, 2.0] and _get(s, vr, "lost") == [0.0] * N
    # age at t = 20 of each vehicle's oldest neighbour packet: vehicle 1 hears 2 (sent at 5) and 4 (at 15)
    assert _get(s, vr, "age") == pytest.approx([15.0, 20.0, 15.0, 20.0])
    # and the command uses the held packets: vehicle 1 from 2's xi at 5 s and 4's at 15 s
    e = np.array([r * 0.2 * 20.0 for r in RHO]) / RHO
    held = {0: {1: 0.2 * 5.0, 3: 0.2 * 15.0}}
    Le0 = sum(e[0] - v for v in held[0].values())
    assert _get(s, vr, "u_d")[0] == pytest.approx(RHO[0] * (0.2 - 0.1 / (2 * math.pi) * math.atan(Le0)), rel=1e-12)


def test_declared_interface():
    v = {x.name: x for x in variables(3)}
    assert len(v) == 3 * 4 + 5 * link_capacity(3) + 26 + 1 + 8 * 3 + 3 * 7
    assert [(v[f"link_{k}_i"].start, v[f"link_{k}_j"].start) for k in range(1, 5)] == [(1, 2), (2, 3), (3, 1), (0, 0)]
    assert default_links(2) == [(1, 2)] and default_links(4) == [(1, 2), (2, 3), (3, 4), (4, 1)] and link_capacity(5) == 20
    assert (v["rho_2"].causality, v["rho_2"].unit, v["rho_2"].start) == ("parameter", "m", 1.0)
    assert (v["u_min_1"].start, v["u_max_1"].start, v["phase_3"].start) == (0.5, 1.5, -1.0)
    assert (v["link_12_t_off"].start, v["link_12_w"].start, v["link_7_i"].max) == (1e30, 1.0, 3)
    assert (v["ratio_2"].causality, v["ratio_2"].start, v["xi_3"].unit, v["offset_1"].start) == ("input", 1.0, "m", 0.0)
    assert (v["u_d_1"].causality, v["u_d_1"].unit, v["u_d_1"].depends_on) == ("output", "m/s", None)
    assert v["s_hat_2"].depends_on == ("xi_2",) and v["age_3"].unit == "s" and v["lost_1"].causality == "output"
    assert (v["mac"].kind, v["mac"].start, v["estimator"].start, v["bit_rate"].start, v["event_log"].kind) == ("Integer", 0, 1, 80.0, "String")


def test_every_network_parameter_reaches_the_network():
    from auvsync_core.network import Link, Loss, NetworkConfig, Trigger

    s = AuvsyncSync(instance_name="oracle")
    vr = _vr(s)
    reals = {"period": 3.0, "slot": 4.0, "guard": 0.5, "bit_rate": 100.0, "xi_range": 1000.0, "xi_dot_range": 4.0, "sound_speed": 1480.0,
             "extra_delay": 0.1, "loss_p": 0.1, "loss_p_gb": 0.2, "loss_p_bg": 0.7, "loss_good": 0.05, "loss_bad": 0.9, "loss_range_max": 1500.0,
             "loss_p_at_range_max": 0.8, "trigger_c0": 0.01, "trigger_c1": 0.02, "trigger_alpha": 0.03, "topology_period": 50.0,
             "phase_1": 0.5, "phase_2": 1.0, "phase_3": 1.5, "phase_4": 2.0, "link_1_w": 2.0, "link_1_t_on": 1.0, "link_1_t_off": 40.0}
    ints = {"mac": 1, "payload_bytes": 16, "bits": 10, "loss_model": 2, "seed": 42, "estimator": 0, "trigger": 1, "link_1_i": 2, "link_1_j": 1}
    s.set_real([vr[k] for k in reals], list(reals.values()))
    s.set_integer([vr[k] for k in ints], list(ints.values()))
    links = (Link(0, 1, 2.0, 1.0, 40.0), Link(0, 3), Link(1, 2), Link(2, 3))
    want = NetworkConfig(mac="periodic", period=3.0, phases=(0.5, 1.0, 1.5, 2.0), slot=4.0, guard=0.5, payload_bytes=16, bit_rate=100.0,
                         bits=10, xi_range=1000.0, xi_dot_range=4.0, sound_speed=1480.0, extra_delay=0.1,
                         loss=Loss("gilbert_elliott", 0.1, 0.2, 0.7, 0.05, 0.9, 1500.0, 0.8), seed=42, estimator="hold",
                         trigger=Trigger(0.01, 0.02, 0.03), links=links, topology_period=50.0)
    assert s._config() == want
    s.set_integer([vr["trigger"], vr["link_4_i"], vr["link_4_j"]], [0, 0, 0])
    s.set_real([vr["phase_2"]], [-1.0])
    got = s._config()
    assert got.trigger is None and got.links == links[:1] + links[2:] and got.phases == (0.5, -1.0, 1.5, 2.0)
    s.set_real([vr[f"phase_{i}"] for i in range(1, N + 1)], [-1.0, -0.5, -2.0, -1.0])
    assert s._config().phases is None  # all negative: staggered


@pytest.mark.parametrize("setting, message", [
    ({"link_5_i": 5, "link_5_j": 1}, "link_5_i, link_5_j = 5, 1: an edge joins two different vehicles of 1..4"),
    ({"link_5_i": 3, "link_5_j": 3}, "link_5_i, link_5_j = 3, 3: an edge joins two different vehicles of 1..4"),
    ({"link_5_i": 0, "link_5_j": 2}, "link_5_i, link_5_j = 0, 2: an edge joins two different vehicles of 1..4"),
    ({"mac": 7}, "mac = 7: must be one of 0 (ideal), 1 (periodic), 2 (tdma)"),
    ({"estimator": -1}, "estimator = -1: must be one of 0 (hold), 1 (predict)"),
])
def test_bad_sync_parameters_are_named(setting, message):
    s = AuvsyncSync(instance_name="oracle")
    vr = _vr(s)
    s.set_integer([vr[k] for k in setting], list(setting.values()))
    with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
        s._config()


def test_a_normalisation_length_of_zero_is_named():
    s = AuvsyncSync(instance_name="oracle")
    vr = _vr(s)
    s.set_real([vr["rho_2"]], [0.0])
    with pytest.raises(ValueError, match=re.escape("rho_2 = 0.0: normalisation lengths must be > 0")):
        s._configure()


def test_state_of_the_slave_restores_into_another_instance():
    a, vr = _slave(mac=2, estimator=0)
    x, y = [0.0, 100.0, 200.0, 300.0], [0.0, 0.0, 0.0, 0.0]

    def steps(s, k0, k1):
        out = []
        for k in range(k0, k1):
            t = 0.5 * k
            _set_inputs(s, vr, xi=[r * 0.2 * t for r in RHO], xi_dot=[r * 0.2 for r in RHO], x=x, y=y)
            out.append((_get(s, vr, "u_d"), _get(s, vr, "rx"), _get(s, vr, "age")))
            s.do_step(t, 0.5)
        return out

    steps(a, 0, 15)  # to 7.5 s: packets in flight, some known
    state = a._get_fmu_state()
    b, _ = _slave(mac=2, estimator=0)
    b._set_fmu_state(state)
    assert steps(a, 15, 40) == steps(b, 15, 40)


def test_a_non_finite_input_is_named_in_the_error():
    """Reported as an Error through the logger (pythonfmu would make a raise Fatal), the outputs left as they were."""
    from pythonfmu.enums import Fmi2Status

    s, vr = _slave()
    before = s.get_real([vr["u_d_1"]])
    s.log_queue.clear()
    _set_inputs(s, vr, xi=[1.0, math.nan, 2.0, 3.0])
    assert s.get_real([vr["u_d_1"]]) == before
    errors = [m for m in s.log_queue if m.status == Fmi2Status.error]
    assert len(errors) == 1 and "xi_2 = nan" in errors[0].msg and errors[0].msg.startswith(f"{s.instance_name}: ")


def test_every_declared_variable_of_a_fleet_of_3():
    """The interface of the module docstring, variable by variable (descriptions only checked to name their vehicle)."""
    from auvsync_fmu_support.declare import POSITIVE
    from auvsync_sync_fmu.slave import INPUT_KINDS, NETWORK_PARAMETERS

    n = 3
    got = {v.name: v for v in variables(n)}
    want = {}
    for i in range(1, n + 1):
        want[f"rho_{i}"] = ("parameter", "m", "Real", 1.0, POSITIVE, None)
        want[f"u_min_{i}"] = ("parameter", "1/s", "Real", 0.5, POSITIVE, None)
        want[f"u_max_{i}"] = ("parameter", "1/s", "Real", 1.5, None, None)
        want[f"phase_{i}"] = ("parameter", "s", "Real", -1.0, None, None)
    ring = [(1, 2), (2, 3), (3, 1)]
    for k in range(1, 4 * n + 1):
        i, j = ring[k - 1] if k <= 3 else (0, 0)
        want[f"link_{k}_i"] = ("parameter", "1", "Integer", i, 0, n)
        want[f"link_{k}_j"] = ("parameter", "1", "Integer", j, 0, n)
        want[f"link_{k}_w"] = ("parameter", "1", "Real", 1.0, POSITIVE, None)
        want[f"link_{k}_t_on"] = ("parameter", "s", "Real", 0.0, None, None)
        want[f"link_{k}_t_off"] = ("parameter", "s", "Real", 1e30, None, None)
    for name, kind, unit, start, _, extra in NETWORK_PARAMETERS:
        items = extra.get("items", ())
        lo = min(v for v, _, _ in items) if items else extra.get("min")
        hi = max(v for v, _, _ in items) if items else extra.get("max")
        want[name] = ("parameter", unit, kind, start, lo, hi)
    want["event_log"] = ("parameter", "1", "String", "", None, None)
    for kind in INPUT_KINDS:
        for i in range(1, n + 1):
            want[f"{kind[0]}_{i}"] = ("input", kind[1], "Real", kind[3] if len(kind) > 3 else 0.0, None, None)
    for i in range(1, n + 1):
        want[f"u_d_{i}"] = ("output", "m/s", "Real", 0.0, 0.0, None)
        want[f"u_d_dot_{i}"] = ("output", "m/s2", "Real", 0.0, None, None)
        want[f"s_hat_{i}"] = ("output", "1", "Real", 0.0, None, None)
        for c in ("tx", "rx", "lost"):
            want[f"{c}_{i}"] = ("output", "1", "Integer", 0, 0, None)
        want[f"age_{i}"] = ("output", "s", "Real", 0.0, None, None)
    assert set(got) == set(want) and len(got) == len(variables(n))
    for name, (causality, unit, kind, start, lo, hi) in want.items():
        v = got[name]
        assert (v.causality, v.unit, v.kind, v.start, v.min, v.max) == (causality, unit, kind, start, lo, hi), name
        assert isinstance(v.description, str) and len(v.description) > 10, name
    for i in range(1, n + 1):
        assert got[f"u_d_{i}"].depends_on is None and got[f"u_d_dot_{i}"].depends_on is None
        assert got[f"s_hat_{i}"].depends_on == (f"xi_{i}",) and got[f"age_{i}"].depends_on == () and got[f"tx_{i}"].depends_on == ()
        for name in (f"rho_{i}", f"u_min_{i}", f"xi_{i}", f"u_d_{i}", f"age_{i}", f"lost_{i}"):
            assert str(i) in got[name].description, name
