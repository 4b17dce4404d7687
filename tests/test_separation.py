"""The separation's sweep finds what comparing every pair at every time finds, to the last bit.

``auvsync_orchestrator.results.separation`` sorts the vehicles along one axis at every recorded time and
computes the distances of the pairs that can be within the bound only.  The reference here is written
apart from it: every pair (i < j) at every time, ``np.hypot`` of the differences, the smallest distance
and of the pairs at it the first by (i, time, j); a warning for each pair that came closer than the
safety distance.  Random fleets (hypothesis), rounded positions (many equal distances), lattices
(every pair of neighbours at the same distance at every time), coincident vehicles, fleets of one
and two vehicles, and a fleet spread along y (the sweep's axis changes with the time).

The random fleets follow the fuzz profiles (``AUVSYNC_FUZZ``, tests/test_fuzz.py): 300 of them by default and
in ``make fuzz``, 60 in ``make test`` (quick).
"""

from __future__ import annotations

import itertools
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from auvsync_orchestrator.results import separation

#: the random fleets of the sweep's test: the fuzz profile's share of 300
EXAMPLES = {"quick": 60, "short": 60, "nightly": 3000}.get(os.environ.get("AUVSYNC_FUZZ", "ci"), 300)


class _Results:
    def __init__(self, xs, ys):
        self.names = [f"v{i}" for i in range(xs.shape[1])]
        self._cols = {f"{n}.x": xs[:, i] for i, n in enumerate(self.names)} | {f"{n}.y": ys[:, i] for i, n in enumerate(self.names)}
        self.time = np.arange(xs.shape[0]) * 0.01

    def column(self, name):
        return self._cols[name]


class _Scenario:
    def __init__(self, n, limit):
        self.vehicles = [type("V", (), {"name": f"v{i}"})() for i in range(n)]
        self.sync = type("S", (), {"safety_distance": limit})()


def _every_pair(xs, ys):
    """(i, j, distances over time) for every pair i < j: the reference."""
    for i, j in itertools.combinations(range(xs.shape[1]), 2):
        yield i, j, np.hypot(xs[:, j] - xs[:, i], ys[:, j] - ys[:, i])


def _reference_closest(xs, ys):
    best = None  # (distance, i, row, j): the smallest, then the first by (i, time, j)
    for i, j, d in _every_pair(xs, ys):
        for row, value in enumerate(d):
            key = (float(value), i, row, j)
            if best is None or key < best:
                best = key
    if best is None:
        return None
    d, i, row, j = best
    return {"min_separation_m": d, "min_separation_time_s": row * 0.01, "min_separation_pair": [f"v{i}", f"v{j}"]}


def _reference_close(xs, ys, limit):
    """{(i, j): distances over time} of the pairs that came closer than ``limit``."""
    return {(i, j): d for i, j, d in _every_pair(xs, ys) if (d < limit).any()}


def _check(xs, ys, limit):
    results, scenario = _Results(xs, ys), _Scenario(xs.shape[1], limit)
    got = separation.closest_approach(results, scenario)
    want = _reference_closest(xs, ys)
    if want is not None:
        want["min_separation_time_s"] = float(results.time[round(want["min_separation_time_s"] / 0.01)])
    assert got == want
    close = {(i, int(j)): D[:, k] for i, js, D in separation._close_pairs(xs, ys, limit) for k, j in enumerate(js)}
    reference = _reference_close(xs, ys, limit)
    assert list(close) == sorted(reference)  # the same pairs, in fleet order
    for pair, d in reference.items():
        assert np.array_equal(close[pair], d), pair
    warnings = separation.safety_warnings(results, scenario)
    assert len(warnings) == len(reference)
    assert all(w.startswith(f"v{i} and v{j} came closer") for w, (i, j) in zip(warnings, sorted(reference)))


_coordinate = st.one_of(st.integers(-6, 6).map(float), st.floats(-50.0, 50.0, allow_nan=False, width=64))


@st.composite
def _fleets(draw):
    n = draw(st.integers(1, 24))
    t = draw(st.integers(1, 6))
    xs = np.array(draw(st.lists(_coordinate, min_size=n * t, max_size=n * t))).reshape(t, n)
    ys = np.array(draw(st.lists(_coordinate, min_size=n * t, max_size=n * t))).reshape(t, n)
    return xs, ys, draw(st.sampled_from([0.0, 0.5, 1.0, 2.0, 7.5]))


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_fleets())
def test_the_sweep_finds_what_every_pair_finds(fleet):
    _check(*fleet)


def _lattice(n, t, spacing=2.0):
    xs = np.tile((np.arange(n) % 7) * spacing, (t, 1))
    ys = np.tile((np.arange(n) // 7) * spacing, (t, 1)) + np.arange(t)[:, None] * 0.5
    return xs, ys


@pytest.mark.parametrize("case", ["lattice", "rounded", "coincident", "one", "two", "two_equal", "rotating", "wide"])
def test_ties_small_fleets_and_the_sweep_axis(case):
    rng = np.random.default_rng(11)
    if case == "lattice":  # every neighbour pair at 2 m at every time: the first by (i, time, j)
        xs, ys = _lattice(40, 5)
    elif case == "rounded":
        xs, ys = (np.round(rng.normal(size=(30, 60)) * 4.0) for _ in range(2))
    elif case == "coincident":  # several vehicles on one point, and the rest in one column
        xs, ys = np.zeros((4, 9)), np.repeat(np.arange(9.0)[None, :] // 3, 4, axis=0)
    elif case == "one":
        xs, ys = rng.normal(size=(5, 1)), rng.normal(size=(5, 1))
    elif case == "two":
        xs, ys = rng.normal(size=(7, 2)), rng.normal(size=(7, 2))
    elif case == "two_equal":  # the same distance at every time: the first time
        xs, ys = np.tile([0.0, 3.0], (6, 1)), np.tile([1.0, 5.0], (6, 1))
    elif case == "rotating":  # a fleet that turns from a row along x to a column along y: the sweep's axis changes
        angle = np.linspace(0.0, np.pi / 2, 25)[:, None]
        r = np.arange(30.0)[None, :] * 3.0 + rng.uniform(0.0, 0.5, (25, 30))
        xs, ys = r * np.cos(angle), r * np.sin(angle)
    else:  # 300 vehicles spread over a wide area: few pairs within reach
        xs, ys = rng.uniform(0.0, 2000.0, (10, 300)), rng.uniform(0.0, 50.0, (10, 300))
    for limit in (0.5, 2.0, 2.5, 6.0):
        _check(xs, ys, limit)


def test_the_closest_pair_is_not_always_neighbours_along_the_axis():
    # along x the order is a, b, c; a-b and b-c are 10 m apart, a-c only 2 m: b sits between them in x, far in y
    xs = np.array([[0.0, 1.0, 2.0]])
    ys = np.array([[0.0, 10.0, 0.0]])
    got = separation.closest_approach(_Results(xs, ys), _Scenario(3, None))
    assert got["min_separation_pair"] == ["v0", "v2"] and got["min_separation_m"] == 2.0


def test_a_diverged_run_is_compared_pair_by_pair():
    xs, ys = np.zeros((3, 4)), np.arange(12.0).reshape(3, 4)
    xs[1, 2] = np.nan  # no sort orders a NaN: every pair is compared, and the NaN distance comes first
    got = separation.closest_approach(_Results(xs, ys), _Scenario(4, None))
    assert got["min_separation_pair"] == ["v0", "v2"]
    assert got["min_separation_time_s"] == 0.01 and np.isnan(got["min_separation_m"])
