"""The C twin of the consensus, formation and network cores against the Python cores, through ctypes.

Only +-*/, sqrt and libm's atan, exp, fmod and pow are involved, on the same machine and libm as the
Python: every comparison is exact (==), event logs are compared line for line.
"""

from __future__ import annotations

import ctypes
import math
import random
import struct

import pytest

from auvsync_core.consensus import Graph, SpeedBand, check_bands, laplacian_apply, linear_gain, lyapunov_VS, speed_command
from auvsync_core.formation import Phase, check_schedule, offsets_at
from auvsync_core.network import (
    NEVER,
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

from .c_sync_core import MAX_N, CBand, CEdge, CNetwork, CSchedule, build, c_config, doubles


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
        lib.py_repr(v, out)
        assert out.value.decode() == repr(v), v


def test_hypot_is_cpythons(lib):
    rng = random.Random(2)
    pairs = [(0.0, 0.0), (3.0, 4.0), (-750.0, 0.0), (1e-310, 3e-310), (1e300, 1e300), (float("inf"), float("nan"))]
    pairs += [(rng.uniform(-3000, 3000), rng.uniform(-3000, 3000)) for _ in range(20000)]
    pairs += [(_random_double(rng), _random_double(rng)) for _ in range(5000)]
    for a, b in pairs:
        if math.isnan(a) or math.isnan(b):
            continue
        assert lib.py_hypot(a, b) == math.hypot(a, b), (a, b)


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
        u_d, u_d_dot, s_hat = speed_command(*cols, bands, lambda v: laplacian_apply(nbrs, v))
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
