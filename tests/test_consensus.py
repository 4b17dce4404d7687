"""Consensus math (eqs. (19)-(21)) and formation schedules."""

import math

import numpy as np
import pytest

from auvsync_core.consensus import Graph, GraphError, SpeedBand, check_bands, laplacian_apply, lyapunov_VS, speed_command
from auvsync_core.formation import Phase, check_schedule, offsets_at

CASE1_EDGES = [(1, 2), (2, 3), (2, 4), (3, 4)]


@pytest.mark.golden
def test_case1_laplacian_is_the_papers():
    L = Graph.from_edges(4, CASE1_EDGES).laplacian()
    assert L == [[1, -1, 0, 0], [-1, 3, -1, -1], [0, -1, 2, -1], [0, -1, -1, 2]]
    eig = np.linalg.eigvalsh(np.array(L, dtype=float))
    assert eig[0] == pytest.approx(0.0, abs=1e-12) and eig[1] > 0.5  # connected: one zero eigenvalue


def test_adjacency_and_edges_agree():
    A = [[0, 1, 0, 0], [1, 0, 1, 1], [0, 1, 0, 1], [0, 1, 1, 0]]
    assert Graph.from_adjacency(A) == Graph.from_edges(4, CASE1_EDGES)


def test_disconnected_graph_names_its_components():
    g = Graph.from_edges(5, [(1, 2), (3, 4)])
    with pytest.raises(GraphError, match=r"components are \[\[1, 2\], \[3, 4\], \[5\]\]"):
        g.check_connected()


@pytest.mark.parametrize("matrix, match", [
    ([[0, 1], [0, 0]], "not symmetric"),
    ([[1, 1], [1, 0]], "diagonal must be zero"),
    ([[0, 1, 0], [1, 0]], "square"),
])
def test_bad_adjacency(matrix, match):
    with pytest.raises(GraphError, match=match):
        Graph.from_adjacency(matrix)


def test_bad_edges():
    with pytest.raises(GraphError, match="vertex 5"):
        Graph.from_edges(4, [(1, 5)])
    with pytest.raises(GraphError, match="self-loop"):
        Graph.from_edges(4, [(2, 2)])


def test_bands_must_share_a_midpoint_and_be_ordered():
    check_bands([SpeedBand(0.15, 0.25), SpeedBand(0.1, 0.3)])
    with pytest.raises(ValueError, match=r"eq. \(20\)"):
        check_bands([SpeedBand(0.15, 0.25), SpeedBand(0.2, 0.3)])
    with pytest.raises(ValueError, match="u_min < u_max"):
        check_bands([SpeedBand(0.3, 0.2), SpeedBand(0.2, 0.3)])


def _command(S, S_dot, off=None, off_dot=None, ratio=None, ratio_dot=None):
    g = Graph.from_edges(4, CASE1_EDGES)
    nb = g.neighbours()
    n = 4
    rho = [5.0, 10.0, 15.0, 20.0]
    bands = [SpeedBand(0.15, 0.25)] * n
    off = off or [0.0] * n
    off_dot = off_dot or [0.0] * n
    ratio = ratio or [1.0] * n
    ratio_dot = ratio_dot or [0.0] * n
    return speed_command(S, S_dot, ratio, ratio_dot, off, off_dot, rho, bands, lambda x: laplacian_apply(nb, x))


@pytest.mark.golden
def test_agreement_gives_the_papers_speeds():
    # equal normalised coordinates: every vehicle at the midpoint 0.2 rad/s, i.e. u_d = 0.2 R = [1, 2, 3, 4] m/s
    u_d, u_d_dot, s_hat = _command([5.0, 10.0, 15.0, 20.0], [1.0, 2.0, 3.0, 4.0])
    assert u_d == pytest.approx([1.0, 2.0, 3.0, 4.0], rel=1e-14)
    assert u_d_dot == pytest.approx([0.0] * 4, abs=1e-15)
    assert s_hat == pytest.approx([1.0] * 4)


def test_a_vehicle_ahead_slows_down_and_the_others_speed_up():
    u_d, _, _ = _command([10.0, 10.0, 15.0, 20.0], [1, 2, 3, 4])  # vehicle 1 at s_hat = 2, the rest at 1
    assert u_d[0] < 1.0 and u_d[1] > 2.0
    assert u_d[2] == pytest.approx(3.0) and u_d[3] == pytest.approx(4.0)  # not neighbours of vehicle 1
    # speeds stay inside the band even far from agreement (atan saturates)
    u_far, _, _ = _command([1e6, 0.0, 0.0, 0.0], [0, 0, 0, 0])
    assert 0.15 * 5 < u_far[0] < 0.25 * 5


def test_speed_command_derivative_matches_finite_differences():
    def traj(t):
        S = [5.0 + 1.1 * t, 9.0 + 2.3 * t + 0.1 * t * t, 16.0 + 2.9 * t, 20.0 + 4.2 * math.sin(t)]
        S_dot = [1.1, 2.3 + 0.2 * t, 2.9, 4.2 * math.cos(t)]
        off = [0.1 * math.sin(t), 0.0, 0.05 * t, 0.0]
        off_dot = [0.1 * math.cos(t), 0.0, 0.05, 0.0]
        ratio = [1.0 + 0.1 * math.sin(t), 1.0, 0.9, 1.0]
        ratio_dot = [0.1 * math.cos(t), 0.0, 0.0, 0.0]
        return _command(S, S_dot, off, off_dot, ratio, ratio_dot)

    h = 1e-5
    for t in (0.3, 1.7, 4.0):
        _, u_d_dot, _ = traj(t)
        up, _, _ = traj(t + h)
        um, _, _ = traj(t - h)
        assert u_d_dot == pytest.approx([(a - b) / (2 * h) for a, b in zip(up, um)], rel=1e-6, abs=1e-9)


def test_pure_consensus_makes_VS_decrease_to_zero():
    """Integrate s_hat' = u_hat_d (vehicles on their paths) and watch V_S of eq. (19)."""
    g = Graph.from_edges(4, CASE1_EDGES)
    nb = g.neighbours()
    bands = [SpeedBand(0.15, 0.25)] * 4
    s = [-1.0, -0.5, -0.3, -0.25]
    V = []
    dt = 0.05
    for _ in range(20000):
        u, _, _ = speed_command(s, [0.0] * 4, [1.0] * 4, [0.0] * 4, [0.0] * 4, [0.0] * 4, [1.0] * 4, bands, lambda x: laplacian_apply(nb, x))
        s = [a + dt * b for a, b in zip(s, u)]
        V.append(lyapunov_VS(s, g))
    assert max(np.diff(V)) <= 0.0
    assert V[-1] < 1e-8 * V[0]


def test_formation_schedule_is_smooth():
    phases = [Phase(0.0, (5.0, 0.0)), Phase(10.0, (0.0, 0.0), 4.0), Phase(20.0, (5.0, 1.0), 2.0)]
    check_schedule(phases, 2)
    assert offsets_at(5.0, phases) == ([5.0, 0.0], [0.0, 0.0])
    assert offsets_at(12.0, phases)[0][0] == pytest.approx(2.5)  # halfway through the blend
    assert offsets_at(15.0, phases) == ([0.0, 0.0], [0.0, 0.0])
    h = 1e-6
    for t in (10.5, 12.0, 13.9, 21.0):
        o_dot = offsets_at(t, phases)[1]
        fd = [(a - b) / (2 * h) for a, b in zip(offsets_at(t + h, phases)[0], offsets_at(t - h, phases)[0])]
        assert o_dot == pytest.approx(fd, rel=1e-5, abs=1e-8)
    # continuous at the ends of a blend
    assert offsets_at(10.0, phases)[0][0] == pytest.approx(5.0)
    assert offsets_at(14.0 - 1e-9, phases)[0][0] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("phases, match", [
    ([Phase(1.0, (0.0,))], "start at t = 0"),
    ([Phase(0.0, (0.0,)), Phase(5.0, (1.0,), 10.0), Phase(8.0, (0.0,))], "overlaps"),
    ([Phase(0.0, (0.0, 1.0))], "2 offsets for 1 vehicles"),
])
def test_bad_schedules(phases, match):
    with pytest.raises(ValueError, match=match):
        check_schedule(phases, 1)
