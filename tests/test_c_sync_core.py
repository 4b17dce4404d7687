"""The C twin of the consensus, formation and network cores against the Python cores, through ctypes.

Only +-*/, sqrt and libm's atan, exp, fmod and pow are involved, on the same machine and libm as the
Python: every comparison is exact (==), event logs are compared line for line.
"""

from __future__ import annotations

import ctypes
import math
import os
import random
import shutil
import struct
import subprocess

import pytest

from auvsync_core.consensus import Graph, SpeedBand, check_bands, laplacian_apply, linear_gain, lyapunov_VS, speed_command
from auvsync_core.formation import Phase, check_schedule, offsets_at
from auvsync_core.network import (
    Link,
    Loss,
    Network,
    NetworkConfig,
    NetworkError,
    Trigger,
    _link_seed,
    _quantise,
    event_log_lines,
)
from auvsync_orchestrator.fmus.cfmu.compile import SANITIZE

from .c_sync_core import CORE, MAX_N, ROOT, CBand, CEdge, CNetwork, CSchedule, build, c_config, doubles


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return build(tmp_path_factory.mktemp("c_sync_core"))


def _random_double(rng):
    kind = rng.random()
    if kind < 0.3:
        return struct.unpack("<d", struct.pack("<Q", rng.getrandbits(64)))[0]  # any bit pattern
    if kind < 0.5:
        return rng.choice([1.0, -1.0]) * 2.0 ** rng.randint(-1074, 1023)  # powers of two: uneven rounding gaps
    if kind < 0.7:
        return round(rng.uniform(-1e4, 1e4), rng.randint(0, 6))  # what times and stamps look like
    return rng.uniform(-1.0, 1.0) * 10.0 ** rng.randint(-30, 30)


# --- Python's float semantics ---------------------------------------------------------------------------------------

def test_repr_of_a_float_is_pythons(lib):
    rng = random.Random(1)
    out = ctypes.create_string_buffer(32)
    values = [0.0, -0.0, 1e16, 1e15, 1e-4, 1e-5, 0.1, 5e-324, 1.7976931348623157e308, float("inf"), float("-inf"), 123456789012345678.0]
    values += [_random_double(rng) for _ in range(20000)]
    for v in values:
        if math.isnan(v):
            continue
        lib.probe_repr(v, out)
        assert out.value.decode() == repr(v), v


def test_hypot_is_cpythons(lib):
    rng = random.Random(2)
    pairs = [(0.0, 0.0), (3.0, 4.0), (-750.0, 0.0), (1e-310, 3e-310), (1e300, 1e300), (float("inf"), float("nan"))]
    pairs += [(rng.uniform(-3000, 3000), rng.uniform(-3000, 3000)) for _ in range(20000)]
    pairs += [(_random_double(rng), _random_double(rng)) for _ in range(5000)]
    for a, b in pairs:
        if math.isnan(a) or math.isnan(b):
            continue
        assert lib.probe_hypot(a, b) == math.hypot(a, b), (a, b)


def test_quantise_and_link_seeds(lib):
    rng = random.Random(3)
    for _ in range(5000):
        v, span, bits = rng.uniform(-1e5, 1e5), rng.choice([8.0, 65536.0, 1.0]), rng.choice([0, 1, 4, 12, 52])
        got = lib.quantise(v, span, bits)
        want = _quantise(v, span, bits)
        assert got == want and math.copysign(1.0, got) == math.copysign(1.0, want), (v, span, bits)
    assert lib.quantise(-0.3, 8.0, 4) == 0.0 and math.copysign(1.0, lib.quantise(-0.3, 8.0, 4)) == 1.0  # round() has no -0
    for seed in (0, 1, 7, 2**31 - 1, rng.getrandbits(31)):
        for s in range(MAX_N):
            for r in range(MAX_N):
                assert lib.link_seed(seed, s, r) == _link_seed(seed, s, r)


# --- consensus -------------------------------------------------------------------------------------------------------

def _random_graph(rng, n):
    edges = {(min(i, i % n + 1), max(i, i % n + 1)) for i in range(1, n + 1)} if rng.random() < 0.5 else set()  # a ring, or not
    for _ in range(rng.randint(0, 2 * n)):
        i, j = rng.sample(range(1, n + 1), 2)
        edges.add((min(i, j), max(i, j)))
    return Graph.from_edges(n, [(i, j, rng.choice([1.0, rng.uniform(0.1, 3.0)])) for i, j in sorted(edges)])


def _edges(g):
    return (CEdge * max(1, len(g.weights)))(*[CEdge(i, j, w) for i, j, w in g.weights])


def test_components_of_random_graphs(lib):
    rng = random.Random(4)
    for _ in range(400):
        n = rng.randint(1, MAX_N)
        g = _random_graph(rng, n) if n > 1 else Graph(1, ())
        parent, root = (ctypes.c_int * n)(), (ctypes.c_int * n)()
        count = lib.components(n, _edges(g), len(g.weights), parent, root)
        text = ctypes.create_string_buffer(256)
        assert lib.components_text(n, root, text, 256) == 0
        assert count == len(g.components()) and text.value.decode() == str(g.components())


def test_speed_command_on_random_graphs_and_bands(lib):
    rng = random.Random(5)
    for _ in range(500):
        n = rng.randint(2, MAX_N)
        g = _random_graph(rng, n)
        nbrs = g.neighbours()
        mid = rng.uniform(0.3, 2.0)
        bands = [SpeedBand(mid - h, mid + h) for h in (rng.uniform(0.01, 0.29) for _ in range(n))]
        cols = [[rng.uniform(-500, 500) for _ in range(n)], [rng.uniform(-2, 2) for _ in range(n)],
                [rng.uniform(0.5, 1.5) for _ in range(n)], [rng.uniform(-0.1, 0.1) for _ in range(n)],
                [rng.uniform(-3, 3) for _ in range(n)], [rng.uniform(-0.1, 0.1) for _ in range(n)],
                [rng.uniform(1.0, 40.0) for _ in range(n)]]
        u_d, u_d_dot, s_hat = speed_command(*cols, bands, lambda v, nbrs=nbrs: laplacian_apply(nbrs, v))
        start = [0]
        for row in nbrs:
            start.append(start[-1] + len(row))
        nbr = (ctypes.c_int * max(1, start[-1]))(*[j for row in nbrs for j, _ in row])
        w = doubles(w for row in nbrs for _, w in row)
        c_bands = (CBand * n)(*[CBand(b.u_min, b.u_max) for b in bands])
        outs = [(ctypes.c_double * n)() for _ in range(3)]
        lib.speed_command(n, *map(doubles, cols), c_bands, (ctypes.c_int * (n + 1))(*start), nbr, w, (ctypes.c_double * (4 * n))(), *outs)
        assert [list(o) for o in outs] == [u_d, u_d_dot, s_hat]
        e = [cols[0][i] / cols[6][i] - cols[4][i] for i in range(n)]
        assert lib.lyapunov_VS(doubles(e), _edges(g), len(g.weights)) == lyapunov_VS(e, g)
        assert lib.linear_gain(c_bands, n) == linear_gain(bands)


@pytest.mark.parametrize("bands", [
    [SpeedBand(0.5, 1.5), SpeedBand(0.5, math.inf)],
    [SpeedBand(0.5, 1.5), SpeedBand(1.5, 1.5)],
    [SpeedBand(-0.5, 2.5), SpeedBand(0.5, 1.5)],
    [SpeedBand(0.5, 1.5), SpeedBand(0.25, 1.5), SpeedBand(0.5, 1.5)],
    [SpeedBand(0.5, 1.5), SpeedBand(0.25, 1.75)],
])
def test_band_errors_are_the_pythons(lib, bands):
    c_bands = (CBand * len(bands))(*[CBand(b.u_min, b.u_max) for b in bands])
    msg = ctypes.create_string_buffer(512)
    rc = lib.check_bands(c_bands, len(bands), 1e-9, msg, 512)
    try:
        check_bands(bands)
        assert rc == 0
    except ValueError as err:
        assert rc == -1 and msg.value.decode() == str(err)


# --- formation -------------------------------------------------------------------------------------------------------

def _schedule(phases, n):
    s = CSchedule(len(phases), n, doubles(p.t_start for p in phases), doubles(p.transition for p in phases),
                  doubles(o for p in phases for o in p.offsets))
    return s


def test_formation_offsets_and_schedule_errors(lib):
    rng = random.Random(6)
    n = 4
    phases = [Phase(0.0, (0.0, 0.1, -0.2, 0.3)), Phase(10.0, (0.5, 0.0, 0.0, -1.0), 7.5), Phase(20.0, (1.0, 1.0, 1.0, 1.0), 0.0),
              Phase(31.0, (-0.25, 0.75, 2.0, 0.0), 3.0)]
    s = _schedule(phases, n)
    o, r = (ctypes.c_double * n)(), (ctypes.c_double * n)()
    for t in [0.0, 10.0, 17.5, 20.0, 31.0, 34.0] + [rng.uniform(-1.0, 40.0) for _ in range(3000)]:
        lib.offsets_at(t, ctypes.byref(s), o, r)
        assert (list(o), list(r)) == offsets_at(t, phases), t
    msg = ctypes.create_string_buffer(256)
    assert lib.check_schedule(ctypes.byref(s), msg, 256) == 0
    for bad in ([Phase(1.5, (0.0,) * n)], [Phase(0.0, (0.0,) * n), Phase(0.0, (0.0,) * n)],
                [Phase(0.0, (0.0,) * n), Phase(5.0, (0.0,) * n, 6.0), Phase(10.0, (0.0,) * n)],
                [Phase(0.0, (0.0,) * n), Phase(5.0, (0.0,) * n, -0.5)]):
        with pytest.raises(ValueError) as err:
            check_schedule(bad, n)
        assert lib.check_schedule(ctypes.byref(_schedule(bad, n)), msg, 256) == -1 and msg.value.decode() == str(err.value)


# --- network ---------------------------------------------------------------------------------------------------------

LOSSES = (Loss(), Loss("bernoulli", p=0.3), Loss("gilbert_elliott", p_gb=0.2, p_bg=0.4, loss_good=0.05, loss_bad=0.9),
          Loss("range", range_max=1200.0, p_at_range_max=0.5))
TOPOLOGIES = ("ring", "switching", "outages", "complete")


def _links(kind, n, rng):
    ring = [(i, (i + 1) % n) for i in range(n)] if n > 2 else [(0, 1)]
    if kind == "ring":
        return tuple(Link(min(i, j), max(i, j), rng.choice([1.0, 0.5, 2.0])) for i, j in ring), 0.0
    if kind == "complete":
        return tuple(Link(i, j) for i in range(n) for j in range(i + 1, n)), 0.0
    if kind == "switching":  # a ring in halves that alternate within a period of 20 s (the union is the ring)
        return tuple(Link(min(i, j), max(i, j), 1.0, 0.0 if k % 2 else 7.5, 12.5 if k % 2 else 20.0) for k, (i, j) in enumerate(ring)), 20.0
    # outages: the ring, each link down once, and a chord from 30 s on
    out = [Link(min(i, j), max(i, j), 1.0, 0.0, 8.0 + 3.0 * k) for k, (i, j) in enumerate(ring)]
    out += [Link(min(i, j), max(i, j), 1.0, 10.0 + 3.0 * k) for k, (i, j) in enumerate(ring)]
    if n > 3:
        out.append(Link(0, n // 2, 1.5, 30.0))
    return tuple(out), 0.0


def _config(case, rng):
    mac = ("periodic", "tdma")[case % 2]
    loss = LOSSES[case // 2 % 4]
    estimator = ("hold", "predict")[case // 8 % 2]
    trigger = Trigger(0.002, 0.05, 0.05) if case // 16 % 2 else None
    topology = TOPOLOGIES[case // 32 % 4]
    n = 2 + case % 7
    links, period = _links(topology, n, rng)
    T = 8.0 * 24 / 80.0  # 2.4 s on the air
    kw = {}
    if mac == "periodic":
        kw["period"] = rng.choice([2.5, 4.0, 7.0])  # 2.5 s: broadcasts overlap (collisions, half-duplex)
        if rng.random() < 0.5:
            kw["phases"] = tuple(rng.uniform(0.0, kw["period"]) for _ in range(n))
    else:
        kw["guard"] = rng.choice([0.2, 1.0])  # 0.2 s: the far vehicles' packets spill into the next slot
        kw["slot"] = T + kw["guard"] + rng.choice([0.0, 0.5])
    return n, NetworkConfig(mac=mac, payload_bytes=24, bits=rng.choice([0, 10]), xi_range=512.0, extra_delay=rng.choice([0.0, 0.3]),
                            loss=loss, seed=rng.randint(0, 2**31 - 1), estimator=estimator, trigger=trigger, links=links,
                            topology_period=period, **kw)


def _drive(lib, n, cfg, rng, t0, steps=700, h=0.1):
    """Both networks through the same communication points; everything they report must be equal."""
    rho = [rng.uniform(5.0, 30.0) for _ in range(n)]
    py, c = Network(cfg, n, rho, t0), CNetwork(lib, cfg, n, rho, t0)
    x0 = [rng.uniform(-1500.0, 1500.0) for _ in range(n)]
    y0 = [rng.uniform(-1500.0, 1500.0) for _ in range(n)]
    speed = [rng.uniform(0.5, 2.0) for _ in range(n)]
    offsets = [rng.uniform(-0.5, 0.5) for _ in range(n)]
    zero = [0.0] * n
    lines = 0
    for k in range(steps):
        t = t0 + k * h
        xi = [speed[i] * (t - t0) + 3.0 * math.sin(0.05 * t + i) for i in range(n)]
        xi_dot = [speed[i] + 0.15 * math.cos(0.05 * t + i) for i in range(n)]
        x = [x0[i] + 40.0 * math.cos(0.01 * t * (i + 1)) for i in range(n)]
        y = [y0[i] + 40.0 * math.sin(0.01 * t * (i + 1)) for i in range(n)]
        py.deliver(t)
        c.deliver(t)
        assert c.coupling(t, xi, xi_dot, offsets, zero) == py.coupling(t, xi, xi_dot, offsets, zero), t
        assert c.age(t) == py.age(t), t
        py.transmit(t, xi, xi_dot, x, y)
        c.transmit(t, xi, xi_dot, x, y)
        want = list(event_log_lines(py.drain()))
        assert c.drain_lines() == want, t
        lines += len(want)
        assert c.counters() == [py.tx, py.rx, py.lost, py.next_tx], t
        assert c.n_flight() == len(py.flight)
        assert c.next_event(t) == py.next_event(t), t
    return py, lines


@pytest.mark.parametrize("case", range(128))
def test_network_equals_the_python_step_by_step(lib, case):
    """mac x loss x estimator x trigger x topology (2 x 4 x 2 x 2 x 4), N = 2..8, random timing and quantisation."""
    rng = random.Random(1000 + case)
    n, cfg = _config(case, rng)
    py, lines = _drive(lib, n, cfg, rng, t0=rng.choice([0.0, 3.7, -2.5]))
    assert sum(py.tx) > 0 and lines > sum(py.tx)  # broadcasts went out and reached someone
    if cfg.loss.model != "none":
        assert sum(py.lost) > 0


def test_the_drives_meet_every_kind_of_event(lib):
    """The random cases above do lose packets to the channel, to half-duplex and to collisions."""
    kinds = set()
    for case in range(0, 128, 5):
        rng = random.Random(1000 + case)
        n, cfg = _config(case, rng)
        rho = [1.0] * n
        net = Network(cfg, n, rho)
        x, y = [300.0 * i for i in range(n)], [0.0] * n
        for k in range(400):
            t = 0.1 * k
            net.deliver(t)
            net.transmit(t, [t] * n, [1.0] * n, x, y)
        kinds |= {kind for _, kind, _, _, _ in net.drain()}
    assert kinds == {"sent", "delivered", "lost_channel", "lost_half_duplex", "lost_collision"}


@pytest.mark.parametrize("topology", TOPOLOGIES)
def test_ideal_network_coupling_and_switches(lib, topology):
    rng = random.Random(7)
    n = 5
    links, period = _links(topology, n, rng)
    cfg = NetworkConfig(mac="ideal", links=links, topology_period=period)
    rho = [rng.uniform(5.0, 30.0) for _ in range(n)]
    py, c = Network(cfg, n, rho, 1.5), CNetwork(lib, cfg, n, rho, 1.5)
    for k in range(500):
        t = 1.5 + 0.13 * k
        vals = [[rng.uniform(-100, 100) for _ in range(n)] for _ in range(4)]
        assert c.coupling(t, *vals) == py.coupling(t, *vals)
        assert c.age(t) == py.age(t) == [0.0] * n and c.next_event(t) == py.next_event(t)
    assert c.drain_lines() == [] and c.counters()[0] == [0] * n


BAD = [
    dict(period=-1.0), dict(slot=math.inf), dict(guard=-0.5), dict(payload_bytes=0), dict(bits=53), dict(seed=-3), dict(seed=2**31),
    dict(loss=Loss("bernoulli", p=1.5)), dict(loss=Loss("range", range_max=0.0)), dict(loss=Loss("gilbert_elliott", p_bg=-0.1)),
    dict(mac="ideal", trigger=Trigger(0.1)), dict(mac="tdma", trigger=Trigger(0.0, 0.0)), dict(mac="tdma", trigger=Trigger(-1.0)),
    dict(mac="periodic", period=2.0), dict(mac="tdma", slot=3.5), dict(mac="periodic", phases=(0.0, 1.0, 5.0)),
    dict(links=(Link(0, 1), Link(1, 1))), dict(links=(Link(0, 1), Link(1, 2, -1.0))), dict(links=(Link(0, 1), Link(1, 2, 1.0, 5.0, 5.0))),
    dict(links=(Link(0, 1), Link(1, 2, 1.0, 0.0, 50.0))), dict(links=(Link(0, 1), Link(1, 2, 1.0, 12.0)), topology_period=10.0),
    dict(links=(Link(0, 1, 1.0, 0.0, 4.0), Link(1, 2))),
]


@pytest.mark.parametrize("kw", BAD, ids=[",".join(k) for k in map(sorted, BAD)])
def test_bad_settings_are_refused_with_the_pythons_message(lib, kw):
    kw = dict(kw)
    kw.setdefault("links", (Link(0, 1), Link(1, 2)))
    cfg = NetworkConfig(**kw)
    with pytest.raises(NetworkError) as err:
        cfg.check(3)
    msg = ctypes.create_string_buffer(512)
    assert lib.network_check(ctypes.byref(c_config(cfg)), 3, msg, 512) == -1
    assert msg.value.decode() == str(err.value)


def test_too_many_packets_in_flight_is_an_error_naming_the_capacity(lib):
    # eight vehicles 300 km apart (200 s of sound) on a ring with both diagonals of each square (4 N = 32 links, each vehicle
    # linked to eight others counted with repetition): four broadcasts of each fill 8 x 32 = 32 N = 256 places
    n = MAX_N
    ring = [Link(i, (i + 1) % n) for i in range(n)] + [Link(i, (i + 2) % n) for i in range(n)]
    cfg = NetworkConfig(mac="periodic", period=2.5, payload_bytes=24, links=tuple(ring + ring))
    net = CNetwork(lib, cfg, n, [1.0] * n)
    x, y = [3e5 * i for i in range(n)], [0.0] * n
    with pytest.raises(RuntimeError, match=r"network packets in flight: more than 256 at t = \d+\.\d+ \(capacity 32 N for N = 8\)"):
        for k in range(1000):
            net.deliver(0.1 * k)
            net.transmit(0.1 * k, [0.0] * n, [0.0] * n, x, y)
            net.drain_lines()
    assert net.n_flight() == 32 * n


# --- the sanitizer build ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sanitized_drive(tmp_path_factory):
    out = tmp_path_factory.mktemp("c_sync_asan")
    exe = out / "network_drive"
    cmd = [shutil.which("cc") or "gcc", "-std=c99", "-O1", "-g", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off", *SANITIZE,
           f"-DNETWORK_MAX_N={MAX_N}", f"-I{CORE}", "-o", str(exe), str(ROOT / "tests" / "c_core" / "network_drive.c"),
           *(str(CORE / f"{m}.c") for m in ("consensus", "network")), "-lm"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode:
        pytest.skip(f"no sanitizer build here: {done.stderr.strip().splitlines()[-1:]}")
    return exe


@pytest.mark.parametrize("case", [1, 6, 13, 22, 35, 46, 67, 90, 101, 126])
def test_sanitized_build_runs_clean_and_equal(sanitized_drive, tmp_path, case):
    """The core under -fsanitize=address,undefined (any report aborts the run) gives the Python's lines."""
    rng = random.Random(1000 + case)
    n, cfg = _config(case, rng)
    t0, steps, h = 0.0, 500, 0.1
    rho = [rng.uniform(5.0, 30.0) for _ in range(n)]
    py = Network(cfg, n, rho, t0)
    data, expected = [n, t0, *rho, steps], []
    for k in range(steps):
        t = t0 + k * h
        xi = [(0.8 + 0.1 * i) * t + math.sin(0.05 * t + i) for i in range(n)]
        xi_dot = [0.8 + 0.1 * i + 0.05 * math.cos(0.05 * t + i) for i in range(n)]
        x, y = [350.0 * i for i in range(n)], [100.0 * (i % 2) for i in range(n)]
        offsets = [0.05 * i for i in range(n)]
        data += [t, *xi, *xi_dot, *x, *y, *offsets]
        py.deliver(t)
        Le, Le_dot = py.coupling(t, xi, xi_dot, offsets, [0.0] * n)
        expected.append(",".join(f"{a!r},{b!r},{c!r}" for a, b, c in zip(Le, Le_dot, py.age(t))) + "\n")
        py.transmit(t, xi, xi_dot, x, y)
        expected += event_log_lines(py.drain())
    (tmp_path / "config").write_bytes(bytes(c_config(cfg)))
    (tmp_path / "inputs").write_bytes(struct.pack(f"<{len(data)}d", *data))
    done = subprocess.run([str(sanitized_drive), str(tmp_path / "config"), str(tmp_path / "inputs")], capture_output=True, text=True,
                          env={**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0", "UBSAN_OPTIONS": "halt_on_error=1"})
    assert done.returncode == 0 and done.stderr == "", done.stderr[-2000:]
    assert done.stdout.splitlines(keepends=True) == expected
