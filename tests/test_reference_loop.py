"""The reference engine's closed loop evaluated vehicle by vehicle on floats equals its evaluation on arrays.

The integrator calls the float evaluation for fleets up to ``FLOATS_UP_TO`` vehicles and the array one above
(:mod:`auvsync_orchestrator.reference.loop`); the samples are always computed on arrays.  Both must be the same
function of the state: checked at states away from the start (every block, every branch: a current fed forward,
estimated, a drifting one, limits with lags on one vehicle, coefficients of its own on another, a lossy network,
formation phases), and over whole runs.  The two use ``math`` and numpy, which may differ in a last bit on some
CPUs: the bounds are 1e-12 relative, not bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

from auvsync_orchestrator.reference import engine, loop
from auvsync_orchestrator.scenario import builtin_names, parse_scenario
from tests.test_sea import builtin, with_current


def _variant(name: str, change) -> object:
    data = builtin(name)
    change(data)
    return parse_scenario(data, name)


def _own_vehicle(d):
    d["vehicles"][0]["model"] = {"limits": {"Gamma_max": 3.6, "tau_Gamma": 0.1, "F_max": 9.0}}
    d["vehicles"][1]["model"] = {"coefficients": {"X_uabsu": -2.0, "m": 33.0}}


VARIANTS = {
    **{name: lambda name=name: parse_scenario(builtin(name), name) for name in builtin_names()},
    "line+feedforward": lambda: with_current("line", "feedforward", direction=1.0),
    "line+estimate": lambda: with_current("line", "estimate", direction=1.0),
    "case1+gauss_markov": lambda: with_current("case1", "estimate", direction=1.0, model="gauss_markov", mu=0.05, sigma=0.05,
                                               speed_max=0.5, seed=7),
    "case2+remus100_limits": lambda: _variant("case2", lambda d: d["vehicle_model"].update(limits={"preset": "REMUS100"})),
    "case1+own_vehicles": lambda: _variant("case1", _own_vehicle),
}


def _arrays(closed_loop, t, z):
    saved = loop.FLOATS_UP_TO
    loop.FLOATS_UP_TO = 0
    try:
        return closed_loop(t, z)
    finally:
        loop.FLOATS_UP_TO = saved


@pytest.mark.parametrize("case", VARIANTS)
def test_floats_and_arrays_give_the_same_right_hand_side(case):
    scenario = VARIANTS[case]()
    closed_loop = loop.ClosedLoop(scenario)
    assert closed_loop.n <= loop.FLOATS_UP_TO  # (the integrator evaluates these on floats)
    rng = np.random.default_rng(3)
    z0 = closed_loop.initial_state()
    for t in (0.0, 0.37, 4.2):
        z = z0 + 0.2 * rng.standard_normal(z0.size) * np.maximum(1.0, np.abs(z0))
        floats, arrays = closed_loop._each(t, z), _arrays(closed_loop, t, z)
        assert floats.shape == arrays.shape == z.shape
        assert np.all(np.isfinite(arrays)) and np.any(floats != 0.0)
        gap = np.max(np.abs(floats - arrays) / (1.0 + np.abs(arrays)))
        assert gap <= 1e-12, f"{case} at t = {t}: {gap:.3g}"


@pytest.mark.parametrize("case", ["case1_acoustic", "case2+remus100_limits", "case1+own_vehicles"])
def test_a_run_on_floats_equals_the_run_on_arrays(case, monkeypatch):
    scenario = VARIANTS[case]()
    on_floats = engine.simulate(scenario, 3.0, 0.01)
    monkeypatch.setattr(loop, "FLOATS_UP_TO", 0)
    on_arrays = engine.simulate(scenario, 3.0, 0.01)
    assert on_floats.names == on_arrays.names
    scale = 1.0 + np.nanmax(np.abs(on_arrays.values), axis=0)
    assert np.nanmax(np.abs(on_floats.values - on_arrays.values) / scale) <= 1e-9
    assert on_floats.rhs_evaluations > 100
