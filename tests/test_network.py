"""The acoustic network (auvsync_core.network) in the sync FMU and the fleet reference."""

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from auvsync_core.network import Link, Loss, Network, NetworkConfig, NetworkError, Trigger
from auvsync_orchestrator.reference.engine import simulate
from auvsync_orchestrator.results.summary import sync_errors
from auvsync_orchestrator.run import run_cosim
from auvsync_orchestrator.scenario import ScenarioError, load_scenario, parse_scenario

BASELINE = Path(__file__).parent / "data" / "ideal_network_baseline.json"


@pytest.mark.golden
@pytest.mark.parametrize("name", ["case1", "case2"])
def test_ideal_network_reproduces_the_paper_exchange(name, fmu_dir):
    """mac = "ideal" equals the co-simulation before the network existed (stored from commit ac9fc81)."""
    base = json.loads(BASELINE.read_text())[name]
    sc = load_scenario(name)
    assert sc.network.mac == "ideal"
    res = run_cosim(sc, fmu_dir, "gauss-seidel", base["stop_time"], 0.01)
    rows = np.arange(0, len(res.time), 100)
    assert np.array_equal(res.time[rows], base["time"])
    worst = max(np.max(np.abs(res.column(c)[rows] - np.array(v)) / np.maximum(1.0, np.abs(v))) for c, v in base["columns"].items())
    # Not bit for bit: the baseline was stored on another machine, and glibc's libm has FMA and plain
    # variants of sin, cos, atan2 ... that differ in the last bit (see tests/test_sea.py).  With the other
    # variant (make test-portable) this run moves by 2e-13 (case2) over its 3000 steps: 1e-12 holds.
    assert worst < 1e-12, worst


# --- the pure network model --------------------------------------------------------------

def _line_net(**kw):
    """Three vehicles in a line 750 m apart (0.5 s of sound between neighbours), links 1-2 and 2-3."""
    cfg = NetworkConfig(links=(Link(0, 1), Link(1, 2)), **kw)
    return Network(cfg, 3, [1.0, 1.0, 1.0]), [0.0, 750.0, 1500.0], [0.0, 0.0, 0.0]


def _run(net, x, y, t_end, h=0.01, xi_dot=(1.0, 1.0, 1.0)):
    for k in range(int(round(t_end / h)) + 1):
        t = k * h
        net.deliver(t)
        net.transmit(t, [v * t for v in xi_dot], list(xi_dot), x, y)
    return net.drain()


def test_tdma_schedule_and_delay():
    net, x, y = _line_net(mac="tdma", slot=5.0, guard=1.0, payload_bytes=20, bit_rate=80.0)
    assert net.config.tx_duration == 2.0
    events = _run(net, x, y, 30.0)
    sent = [(round(t, 6), s) for t, kind, s, r, _ in events if kind == "sent"]
    assert sent == [(0.0, 0), (5.0, 1), (10.0, 2), (15.0, 0), (20.0, 1), (25.0, 2), (30.0, 0)]
    delivered = [(t, s, r, stamp) for t, kind, s, r, stamp in events if kind == "delivered"]
    # vehicle 1 -> 2: sent at 0, 2 s on the air, 0.5 s of sound: in effect at the first point >= 2.5 s
    first = delivered[0]
    assert first[1:] == (0, 1, 0.0) and abs(first[0] - 2.5) < 1e-9
    assert all(r in (s - 1, s + 1) for _, s, r, _ in delivered)  # only along links
    assert net.known[1][0][1] == pytest.approx(15.0)  # the packet of t = 15 s carries xi = 15 m


def test_half_duplex_and_collisions_lose_packets():
    # periodic, all phases 0: every vehicle sends at once and cannot hear the others
    net, x, y = _line_net(mac="periodic", period=5.0, phases=(0.0, 0.0, 0.0), payload_bytes=20, bit_rate=80.0)
    events = _run(net, x, y, 20.0)
    kinds = {kind for _, kind, *_ in events if kind != "sent"}
    assert kinds == {"lost_half_duplex"} and sum(net.rx) == 0 and sum(net.lost) > 0
    # vehicles 1 and 3 send at once to vehicle 2 (equal ranges): the receptions overlap and collide
    net, x, y = _line_net(mac="periodic", period=5.0, phases=(0.0, 2.5, 0.0), payload_bytes=20, bit_rate=80.0)
    events = _run(net, x, y, 4.9)
    to_2 = {(s, kind) for _, kind, s, r, _ in events if r == 1}
    assert to_2 == {(0, "lost_collision"), (2, "lost_collision")}


def test_loss_models_are_seeded_per_link_and_have_their_rates():
    def losses(loss, seed, n_packets=4000):
        net = Network(NetworkConfig(mac="periodic", period=1.0, payload_bytes=4, bit_rate=5000.0, loss=loss, seed=seed,
                                    links=(Link(0, 1),)), 2, [1.0, 1.0])
        return [not net._channel(0, 1, 100.0) for _ in range(n_packets)]

    b1, b1_again, b2 = losses(Loss("bernoulli", p=0.3), 1), losses(Loss("bernoulli", p=0.3), 1), losses(Loss("bernoulli", p=0.3), 2)
    assert b1 == b1_again and b1 != b2
    assert abs(np.mean(b1) - 0.3) < 0.03
    # Gilbert-Elliott: stationary bad fraction p_gb / (p_gb + p_bg) = 0.25, loss 0.25 * 0.9 + 0.75 * 0.02
    ge = losses(Loss("gilbert_elliott", p_gb=0.05, p_bg=0.15, loss_good=0.02, loss_bad=0.9), 3, 20000)
    assert abs(np.mean(ge) - (0.25 * 0.9 + 0.75 * 0.02)) < 0.03
    # bursty: a loss follows a loss far more often than on average
    after_loss = np.mean([ge[k + 1] for k in range(len(ge) - 1) if ge[k]])
    assert after_loss > 0.6 > np.mean(ge)
    rng = Network(NetworkConfig(mac="periodic", loss=Loss("range", range_max=1000.0, p_at_range_max=0.5), links=(Link(0, 1),)), 2, [1, 1])
    near = np.mean([not rng._channel(0, 1, 200.0) for _ in range(4000)])
    at = np.mean([not rng._channel(0, 1, 1000.0) for _ in range(4000)])
    beyond = np.mean([not rng._channel(0, 1, 1001.0) for _ in range(100)])
    assert near < 0.01 and abs(at - 0.5) < 0.04 and beyond == 1.0


def test_predict_compensates_the_age_and_hold_does_not():
    for estimator, expected in (("predict", 0.0), ("hold", None)):
        net, x, y = _line_net(mac="tdma", slot=5.0, guard=1.0, estimator=estimator)
        _run(net, x, y, 14.0)  # xi_j = t for every vehicle: all agree exactly
        t = 14.0
        Le, _ = net.coupling(t, [t, t, t], [1.0] * 3, [0.0] * 3, [0.0] * 3)
        if expected is not None:
            assert max(abs(v) for v in Le) < 1e-9
        else:  # hold: the neighbours look as far behind as their packets are old
            stamp = net.known[1][0][0]
            assert Le[0] == pytest.approx(t - net.known[0][1][0]) and Le[1] > t - stamp - 1e-9 > 0.0


def test_quantisation_and_trigger():
    net, x, y = _line_net(mac="periodic", period=1.0, payload_bytes=4, bit_rate=5000.0, bits=8, xi_range=128.0)
    _run(net, x, y, 3.0, xi_dot=(1.3, 1.3, 1.3))
    stamp, xi, _ = net.known[1][0]
    assert xi != pytest.approx(1.3 * stamp, abs=1e-6) and abs(xi - 1.3 * stamp) <= 0.5 + 1e-12  # step 2 x 128 / 256 = 1 m
    every = _line_net(mac="periodic", period=1.0, payload_bytes=4, bit_rate=5000.0)[0]
    few = _line_net(mac="periodic", period=1.0, payload_bytes=4, bit_rate=5000.0, trigger=Trigger(0.5, 0.0, 0.0))[0]
    _run(every, x, y, 50.0)
    _run(few, x, y, 50.0)  # constant speeds: the prediction stays exact, one packet suffices
    assert every.tx == [51, 50, 50] and few.tx == [1, 1, 1]  # staggered phases 0, 1/3, 2/3 s


def test_bad_network_settings_name_the_setting():
    cases = [
        (dict(mac="tdma", slot=3.0, guard=1.0), "slot"),
        (dict(mac="periodic", period=1.0), "period"),
        (dict(mac="token"), "mac"),
        (dict(loss=Loss("bernoulli", p=1.5)), "loss.p"),
        (dict(mac="ideal", trigger=Trigger(1.0)), "trigger"),
    ]
    for kw, field in cases:
        with pytest.raises(NetworkError, match=f"^{field}:"):
            NetworkConfig(links=(Link(0, 1), Link(1, 2)), **kw).check(3)
    with pytest.raises(NetworkError, match="^topology: .* not connected"):
        NetworkConfig(links=(Link(0, 1),)).check(3)


@pytest.mark.golden
def test_network_state_round_trip_is_exact():
    net, x, y = _line_net(mac="tdma", slot=5.0, loss=Loss("gilbert_elliott", p_gb=0.3, p_bg=0.3, loss_good=0.1, loss_bad=0.8), seed=4)
    _run(net, x, y, 31.7)
    state = json.loads(json.dumps(net.get_state()))
    assert net.flight  # packets in flight are part of it
    a = _run(net, x, y, 60.0)
    net.set_state(state)
    b = _run(net, x, y, 60.0)
    assert a == b


# --- the network in the co-simulation ------------------------------------------------------

CASE1_T = 450.0
#: the FMUs of the long studies of the network's science below: the C twins, 3x faster over 450 s, where a C
#: compiler is (tests/test_c_equality.py, tests/test_c_sync_fmu.py: the C sync FMU is the Python one within
#: 1e-12, packet logs identical, for every MAC, estimator, delay and loss); the Python sync FMU runs case1's
#: periodic broadcasts and case1_acoustic to 450 s here
STUDY_IMPL = "c" if shutil.which("cc") else "python"


@pytest.fixture(scope="module")
def periodic_case1(fmu_dir):
    """case1 with 1 s periodic broadcasts of short packets (0.05 s), predicting estimator."""
    trig = load_scenario("case1_triggered")
    sc = replace(trig, network=replace(trig.network, trigger=None))
    return sc, run_cosim(sc, fmu_dir, "gauss-seidel", CASE1_T, 0.01)


def _tx_total(res, n=4):
    return sum(res.column(f"sync.tx_{i}")[-1] for i in range(1, n + 1))


def test_periodic_broadcasts_with_prediction_synchronise_case1(periodic_case1):
    sc, res = periodic_case1
    e = sync_errors(res, sc)
    assert e[-1] < 1e-3 and e[0] > 0.1
    assert _tx_total(res) == 4 * 450  # one broadcast per vehicle and second (staggered phases, the last one at 449.x s)


def test_event_triggered_broadcasting_sends_far_less(periodic_case1, fmu_dir):
    _, periodic = periodic_case1
    sc = load_scenario("case1_triggered")
    res = run_cosim(sc, fmu_dir, "gauss-seidel", CASE1_T, 0.01, impl=STUDY_IMPL)
    assert sync_errors(res, sc)[-1] < 1e-2
    assert 5 * _tx_total(res) <= _tx_total(periodic), (_tx_total(res), _tx_total(periodic))


def test_case1_acoustic_converges(fmu_dir):
    sc = load_scenario("case1_acoustic")
    res = run_cosim(sc, fmu_dir, "gauss-seidel", CASE1_T, 0.01)
    e = sync_errors(res, sc)
    # measured 1.9e-4 rad (ideal network: 1.65e-4); the bound leaves 5x for other seeds and machines
    assert e[-1] < 1e-3
    assert max(abs(res.column(f"auv{i}_ctrl.y_e")[-1]) for i in range(1, 5)) < 0.01
    lost = sum(res.column(f"sync.lost_{i}")[-1] for i in range(1, 5))
    rx = sum(res.column(f"sync.rx_{i}")[-1] for i in range(1, 5))
    assert 0.1 < lost / (lost + rx) < 0.3  # 20 % Bernoulli loss
    assert _tx_total(res) == 23 + 23 + 22 + 22  # TDMA: vehicle i sends at 5 (i - 1) + 20 m s, in [0, 450)


def test_prediction_removes_the_steady_error_of_a_delay(fmu_dir):
    """A fixed 2 s delay: hold sees every neighbour behind and leaves a steady error; predict does not."""
    trig = load_scenario("case1_triggered")
    tails = {}
    for estimator in ("hold", "predict"):
        sc = replace(trig, network=replace(trig.network, trigger=None, extra_delay=2.0, estimator=estimator))
        res = run_cosim(sc, fmu_dir, "gauss-seidel", CASE1_T, 0.01, impl=STUDY_IMPL)
        e = sync_errors(res, sc)
        tails[estimator] = float(np.sqrt(np.mean(e[res.time >= 0.8 * CASE1_T] ** 2)))
    assert tails["predict"] * 10 <= tails["hold"], tails


@pytest.mark.golden
def test_total_loss_leaves_every_vehicle_at_its_band_midpoint(fmu_dir):
    sc = load_scenario("case1_acoustic")
    sc = replace(sc, network=replace(sc.network, loss=Loss("bernoulli", p=1.0)))
    res = run_cosim(sc, fmu_dir, "gauss-seidel", 60.0, 0.01)
    for i, v in enumerate(sc.vehicles, start=1):
        target = 0.2 * v.rho  # band midpoint 0.2 rad/s on a circle of radius rho
        assert np.max(np.abs(res.column(f"sync.u_d_{i}") - target)) < 1e-12
        assert abs(res.column(f"{v.name}_ctrl.y_e")[-1]) < 1e-3
        assert res.column(f"sync.rx_{i}")[-1] == 0 and res.column(f"sync.lost_{i}")[-1] > 0


@pytest.mark.golden
def test_same_seed_same_run_other_seed_other_losses(fmu_dir):
    sc = load_scenario("case1_acoustic")
    lossy = replace(sc, network=replace(sc.network, loss=Loss("bernoulli", p=0.5)))
    # two TDMA cycles and a second: each vehicle broadcasts twice (packets lost by 41 s: 2, 4, 2, 2 under seed 7; 2, 1, 1, 1 under 8)
    runs = [run_cosim(replace(lossy, network=replace(lossy.network, seed=s)), fmu_dir, "gauss-seidel", 41.0, 0.01) for s in (7, 7, 8)]
    assert np.array_equal(runs[0].values, runs[1].values)
    lost = [[r.column(f"sync.lost_{i}")[-1] for i in range(1, 5)] for r in runs]
    assert lost[0] != lost[2]
    assert np.max(np.abs(runs[0].column("sync.u_d_2") - runs[2].column("sync.u_d_2"))) > 1e-6


@pytest.mark.golden
def test_cosim_matches_the_reference_over_tdma(fmu_dir):
    sc = load_scenario("case1_acoustic")
    sc = replace(sc, network=replace(sc.network, loss=Loss()))
    horizon = 2 * 20.0  # two TDMA cycles of 4 x 5 s: every vehicle sends twice (the 450 s studies: make test-long)
    c = run_cosim(sc, fmu_dir, "gauss-seidel", horizon, 0.01)
    r = simulate(sc, horizon, 0.01)
    for i in range(1, 5):
        assert np.array_equal(c.column(f"sync.tx_{i}"), r.column(f"sync.tx_{i}"))
        assert np.array_equal(c.column(f"sync.rx_{i}"), r.column(f"sync.rx_{i}"))
    d = max(np.max(np.hypot(c.column(f"auv{i}.x") - r.column(f"auv{i}.x"), c.column(f"auv{i}.y") - r.column(f"auv{i}.y"))) for i in range(1, 5))
    assert d < 0.05, d
    assert np.max(np.abs(sync_errors(c, sc) - sync_errors(r, sc))) < 1e-3


def _lines(n=3, network=None, **sync):
    data = {
        "experiment": {"stop_time": 100.0},
        "controller": {"speed_reference": "total"},
        "sync": sync,
        "vehicles": [
            {"x0": 4.0 * i, "y0": 6.0 * i + 1.0, "psi0": 0.2, "u0": 1.0, "lambda0": 2.0 * i, "speed_band": [0.5, 1.5], "path": {"type": "line", "y0": 6.0 * i}}
            for i in range(n)
        ],
    }
    if network is not None:
        data["network"] = network
    return data


def test_switching_topology_whose_union_is_connected_synchronises(fmu_dir):
    # each graph alone leaves one vehicle out; together, over every 10 s, they connect all three
    topology = [{"t_start": 0.0, "edges": [[1, 2]]}, {"t_start": 5.0, "edges": [[2, 3]]}]
    sc = parse_scenario(_lines(network={"topology_period": 10.0, "topology": topology}), "switching")
    assert len(sc.network.links) == 2
    res = run_cosim(sc, fmu_dir, "gauss-seidel", 200.0, 0.01)
    e = sync_errors(res, sc)
    assert e[0] > 3.0 and e[-1] < 1e-3
    ref = simulate(sc, 200.0, 0.01)
    assert np.max(np.abs(ref.column("auv3.x") - res.column("auv3.x"))) < 0.05
    # without the switching (the first graph forever) vehicle 3 is alone: rejected before the run
    with pytest.raises(ScenarioError, match=r"network.topology: .*not connected; its components are \[\[1, 2\], \[3\]\]"):
        parse_scenario(_lines(network={"topology": topology[:1]}), "cut")


@pytest.mark.parametrize("network, field", [
    ({"mac": "tdma", "slot": 2.0}, r"network\.slot: 2 s cannot hold one packet"),
    ({"loss": {"model": "bernoulli", "p": 1.2}}, r"network\.loss\.p: a probability must lie in \[0, 1\]"),
    ({"mac": "token-ring"}, r"network\.mac: unknown value 'token-ring'"),
    ({"topology_period": 10.0, "topology": [{"t_start": 0.0, "edges": [[1, 2]]}]}, r"network\.topology: the union .* not connected"),
    ({"mac": "periodic", "period": 1.0}, r"network\.period: 1 s is shorter than one packet"),
    ({"phases": [0.0, 1.0]}, r"network\.phases: must have 3 entries"),
    ({"estimator": "kalman"}, r"network\.estimator: unknown value"),
    ({"trigger": {"c0": 0.1}}, r"network\.trigger: event-triggered broadcasting needs mac"),
    ({"slots": 5.0}, r"network\.slots: unknown field \(did you mean 'slot'\?\)"),
])
def test_bad_network_tables_exit_2_naming_the_field(network, field, tmp_path, capsys):
    from auvsync_orchestrator.cli import main

    sync = {} if "topology" in network else {"edges": [[1, 2], [2, 3]]}
    data = _lines(network=network, **sync)
    path = tmp_path / "bad.toml"
    path.write_text(_toml(data))
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert __import__("re").search(field, err), err
    assert not (tmp_path / "out").exists()


def _toml(data):
    import tomli_w

    return tomli_w.dumps(data)


NET_PARAMS = {"mac": 2, "slot": 2.0, "guard": 0.5, "payload_bytes": 8, "bit_rate": 80.0, "loss_model": 2, "loss_p_gb": 0.3,
              "loss_p_bg": 0.4, "loss_good": 0.1, "loss_bad": 0.9, "seed": 11, "estimator": 1, "u_min_1": 0.5}


def _drive_rows(set_inputs, get_outputs, step, t0, t1, h=0.05):
    rows = []
    for k in range(int(round(t0 / h)), int(round(t1 / h))):
        t = k * h
        row = {}
        for i in range(1, 5):
            row.update({f"xi_{i}": (1.0 + 0.1 * i) * t + 0.3 * i, f"xi_dot_{i}": 1.0 + 0.1 * i, f"ratio_{i}": 1.0, f"ratio_dot_{i}": 0.0,
                        f"offset_{i}": 0.0, f"offset_dot_{i}": 0.0, f"x_{i}": 300.0 * i + 2.0 * t, f"y_{i}": 0.0})
        set_inputs(row)
        rows.append(get_outputs())
        step(t, h)
    return rows


def _outputs(n=4):
    return [f"{k}_{i}" for k in ("u_d", "u_d_dot", "s_hat", "tx", "rx", "lost", "age") for i in range(1, n + 1)]


@pytest.mark.golden
def test_built_sync_fmu_state_holds_packets_in_flight_and_matches_the_class(fmu_dir):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from auvsync_sync_fmu.slave import AuvsyncSync

    path = fmu_dir / "AuvsyncSync4.fmu"
    md = read_model_description(str(path))
    var = {v.name: v for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier, instanceName="s")
    fmu.instantiate()
    params = dict(NET_PARAMS, u_max_1=1.5)
    for k, value in params.items():
        (fmu.setInteger if var[k].type in ("Integer", "Enumeration") else fmu.setReal)([var[k].valueReference], [value])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    outs = [var[n].valueReference for n in _outputs()]

    def set_inputs(row):
        fmu.setReal([var[n].valueReference for n in row], list(row.values()))

    counters = {var[n].valueReference for n in _outputs() if var[n].type == "Integer"}

    def get_outputs():
        """The outputs in _outputs() order: the counters with fmi2GetInteger (as floats), the others with fmi2GetReal."""
        ints = [vr for vr in outs if vr in counters]
        got = dict(zip(ints, map(float, fmu.getInteger(ints))))
        reals = [vr for vr in outs if vr not in counters]
        got.update(zip(reals, fmu.getReal(reals)))
        return [got[vr] for vr in outs]

    def run(t0, t1):
        return _drive_rows(set_inputs, get_outputs, lambda t, h: fmu.doStep(t, h), t0, t1)

    before = run(0.0, 7.3)
    saved = fmu.serializeFMUstate(fmu.getFMUstate())
    after = run(7.3, 40.0)
    fmu.setFMUstate(fmu.deSerializeFMUstate(saved))
    again = run(7.3, 40.0)
    assert after == again
    tx, lost = after[-1][12:16], after[-1][20:24]
    assert sum(tx) >= 15 and sum(lost) > 0  # it did exchange and lose packets
    fmu.terminate()
    fmu.fmi2FreeInstance(fmu.component)

    slave = AuvsyncSync(instance_name="inproc")
    vr = {v.name: v.value_reference for v in slave.vars.values()}
    for k, value in params.items():
        (slave.set_integer if isinstance(getattr(slave, k), int) else slave.set_real)([vr[k]], [value])
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    def get_slave_outputs():
        return [float(slave.get_integer([vr[n]])[0]) if n.split("_")[0] in ("tx", "rx", "lost") else slave.get_real([vr[n]])[0]
                for n in _outputs()]

    rows = _drive_rows(lambda row: slave.set_real([vr[n] for n in row], list(row.values())), get_slave_outputs, slave.do_step, 0.0, 40.0)
    assert rows == before + after


def test_summary_and_event_log_agree_in_both_engines(tmp_path, fmu_dir, capsys):
    from auvsync_orchestrator.cli import main

    sc_name = "case1_acoustic"
    blocks = {}
    for engine in ("cosim", "reference"):
        out = tmp_path / engine
        fmus = ["--fmus", str(fmu_dir)] if engine == "cosim" else []  # (run refuses --fmus with the reference engine)
        assert main(["run", sc_name, "--engine", engine, "--stop-time", "45", "--out", str(out), *fmus, "--quiet"]) == 0
        printed = capsys.readouterr().out
        assert "lambda_2 1, lambda_max 4" in printed and "tau* = 24.7 s" in printed and "broadcasts, delivery ratio" in printed
        s = json.loads((out / "summary.json").read_text())
        net = s["network"]
        log = (out / "network_events.csv").read_text().splitlines()
        assert log[0] == "time,event,sender,receiver,stamp"
        kinds = [line.split(",")[1] for line in log[1:]]
        assert kinds.count("sent") == net["transmissions_total"] == sum(net["transmissions"]) == 9  # TDMA cycle 20 s: 3 + 2 + 2 + 2 slots in [0, 45)
        assert kinds.count("delivered") == net["delivered"] == sum(lk["delivered"] for lk in net["links"])
        assert len(kinds) - kinds.count("sent") - kinds.count("delivered") == net["lost"] == sum(net["lost_by_reason"].values())
        assert 0.0 < net["age_mean_s"] < net["age_max_s"] <= 45.0  # (45: a vehicle that heard no one in the 45 s)
        # 45 s is two TDMA cycles: the error is still above the 1e-2 of "settled" at the end, and says so
        assert s["final"]["sync_error_abs_max"] > 1e-2 and s["final"]["sync_settling_time_s"] is None
        assert s["final"]["sync_error_rms_tail"] > 0 and "not settled" in printed
        blocks[engine] = net
    assert blocks["cosim"] == blocks["reference"]
