"""The master algorithms behind one interface (auvsync_orchestrator.cosim.algorithms): the registry, and one more algorithm added to it."""

import numpy as np
import pytest

from auvsync_orchestrator.cosim import algorithms
from auvsync_orchestrator.cosim.algorithms import ALGORITHMS, MASTERS, Algorithm
from auvsync_orchestrator.cosim.transfers import in_order
from auvsync_orchestrator.run import run_cosim
from auvsync_orchestrator.scenario import load_scenario


def test_the_registry_holds_the_masters_a_scenario_and_a_campaign_may_name():
    from auvsync_orchestrator.campaign import spec
    from auvsync_orchestrator.scenario import MASTERS as SCENARIO_MASTERS

    assert MASTERS == ("gauss-seidel", "jacobi") == tuple(ALGORITHMS)
    assert SCENARIO_MASTERS == MASTERS and spec.MASTERS == MASTERS  # the three lists must not drift apart
    assert all(issubclass(a, Algorithm) and a.name == name for name, a in ALGORITHMS.items())


class _JacobiWritesReversed(Algorithm):
    """Jacobi with its writes made last-first: every read still comes before any write, so the run is Jacobi's."""

    name = "jacobi-writes-reversed"

    def exchange(self, execution, loaded, resolve):
        moves = execution.pairwise_transfers(loaded, execution.connections)
        return [r for t in moves for r in t.reads()] + [r for t in reversed(moves) for r in t.writes()]


class _GaussSeidelCounting(Algorithm):
    """Gauss-Seidel's calls, its own loop: the fixed-step loop, counted (a loop of an algorithm's own is called)."""

    name = "gauss-seidel-counting"
    taken = []

    def exchange(self, execution, loaded, resolve):
        assert [r.what for r in resolve] == [r.what for r in in_order(execution.staged_transfers(loaded))]
        return resolve

    def take_steps(self, steps):
        super().take_steps(steps)
        type(self).taken.append((steps.n_steps, steps.live["rows"]))


def test_an_algorithm_added_to_the_registry_runs_and_the_others_are_unchanged(fmu_dir, monkeypatch):
    sc = load_scenario("circle")
    runs = {m: run_cosim(sc, fmu_dir, m, 2.0, 0.01) for m in MASTERS}
    monkeypatch.setitem(algorithms.ALGORITHMS, _JacobiWritesReversed.name, _JacobiWritesReversed)
    monkeypatch.setitem(algorithms.ALGORITHMS, _GaussSeidelCounting.name, _GaussSeidelCounting)
    reversed_writes = run_cosim(sc, fmu_dir, _JacobiWritesReversed.name, 2.0, 0.01)
    counted = run_cosim(sc, fmu_dir, _GaussSeidelCounting.name, 2.0, 0.01)
    assert _GaussSeidelCounting.taken == [(200, 201)]
    assert reversed_writes.names == runs["jacobi"].names and counted.names == runs["gauss-seidel"].names
    assert np.array_equal(reversed_writes.values, runs["jacobi"].values)
    assert np.array_equal(counted.values, runs["gauss-seidel"].values)
    # and the two masters differ (one step of delay on every connection): the new ones did not fall back to one of them
    assert not np.array_equal(runs["jacobi"].values, runs["gauss-seidel"].values)


def test_an_unknown_master_is_named_with_the_registry(fmu_dir):
    with pytest.raises(ValueError, match=r"master must be one of \('gauss-seidel', 'jacobi'\), got 'seidel'"):
        run_cosim(load_scenario("circle"), fmu_dir, "seidel", 1.0, 0.01)
