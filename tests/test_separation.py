"""The separation of a large fleet through k-d trees equals the comparison of every pair, to the last bit.

``orchestrator.results.separation`` compares every pair at every recorded time up to
``DIRECT_UP_TO`` vehicles and asks a k-d tree which pairs can matter above it.  Both ways must give
the same closest approach (distance, time and pair, the first pair on a tie) and the same safety
warnings, on random fleets, on fleets of rounded positions (many equal distances) and on a lattice
(every pair of neighbours at the same distance at every time).
"""

from __future__ import annotations

import numpy as np
import pytest

from orchestrator.results import separation


class _Results:
    def __init__(self, xs, ys):
        self.names = [f"v{i}" for i in range(xs.shape[1])]
        self._cols = {f"{n}.x": xs[:, i] for i, n in enumerate(self.names)} | {f"{n}.y": ys[:, i] for i, n in enumerate(self.names)}
        self.time = np.arange(xs.shape[0]) * 0.01

    def column(self, name):
        return self._cols[name]


class _Scenario:
    def __init__(self, names, limit):
        self.vehicles = [type("V", (), {"name": n})() for n in names]
        self.sync = type("S", (), {"safety_distance": limit})()


def _fleets():
    rng = np.random.default_rng(5)
    for trial in range(24):
        n, t = int(rng.integers(3, 70)), int(rng.integers(1, 30))
        digits = int(rng.integers(0, 3))
        xs, ys = (np.round(rng.normal(size=(t, n)) * 10.0, digits) for _ in range(2))
        if trial % 4 == 0:  # a lattice: many pairs at exactly the same distance
            xs = np.tile((np.arange(n) % 7) * 2.0, (t, 1))
            ys = np.tile((np.arange(n) // 7) * 2.0, (t, 1)) + np.arange(t)[:, None] * 0.5
        yield xs, ys


@pytest.mark.parametrize("k", range(24))
def test_the_tree_finds_what_every_pair_finds(k, monkeypatch):
    xs, ys = list(_fleets())[k]
    results, scenario = _Results(xs, ys), _Scenario([f"v{i}" for i in range(xs.shape[1])], 3.0)
    monkeypatch.setattr(separation, "DIRECT_UP_TO", 10**9)
    direct = separation.closest_approach(results, scenario), separation.safety_warnings(results, scenario)
    monkeypatch.setattr(separation, "DIRECT_UP_TO", 0)
    tree = separation.closest_approach(results, scenario), separation.safety_warnings(results, scenario)
    assert tree == direct
    assert direct[0]["min_separation_m"] >= 0.0 and (len(direct[1]) > 0) == (direct[0]["min_separation_m"] < 3.0)


def test_a_diverged_run_is_compared_pair_by_pair(monkeypatch):
    xs, ys = np.zeros((3, 4)), np.arange(12.0).reshape(3, 4)
    xs[1, 2] = np.nan
    results, scenario = _Results(xs, ys), _Scenario([f"v{i}" for i in range(4)], None)
    monkeypatch.setattr(separation, "DIRECT_UP_TO", 10**9)
    direct = separation.closest_approach(results, scenario)
    monkeypatch.setattr(separation, "DIRECT_UP_TO", 0)  # no tree takes a NaN: the pairs are compared instead
    got = separation.closest_approach(results, scenario)
    assert got["min_separation_pair"] == direct["min_separation_pair"] == ["v0", "v2"]
    assert got["min_separation_time_s"] == direct["min_separation_time_s"] == 0.01 and np.isnan(got["min_separation_m"])
