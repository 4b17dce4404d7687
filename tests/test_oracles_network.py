"""The network's coupling against the Laplacian computed here from the packets received (issue 20).

``Network.coupling`` gives each vehicle its (L e)_i, e = xi / rho - o, from what it knows.  The expected
values below come from the test's own bookkeeping: what each sender's xi was at each time stamp (the test
chose it), which packets the event log says were delivered, and the Laplacian D - A built here from the
links.  Offsets differ per vehicle, so using o_i where o_j is meant (or the reverse) shows.
"""

from __future__ import annotations

import numpy as np
import pytest

from auvsync_core.network import Link, Network, NetworkConfig

RHO = [5.0, 10.0, 15.0, 20.0]
OFFSETS = [0.0, 0.3, -0.2, 0.55]  # normalised formation offsets o_i (distinct: an i/j swap changes every term)
OFFSETS_DOT = [0.0, 0.01, -0.02, 0.005]
# (i, j, w), 0-based: the Case 1 graph (Laplacian [[1,-1,0,0],[-1,3,-1,-1],[0,-1,2,-1],[0,-1,-1,2]]) with weights
EDGES = [(0, 1, 1.0), (1, 2, 0.5), (1, 3, 2.0), (2, 3, 1.5)]
POS_X, POS_Y = [0.0, 40.0, 90.0, 30.0], [0.0, 20.0, -10.0, 70.0]


def laplacian(n, edges):
    L = np.zeros((n, n))
    for i, j, w in edges:
        L[i, j] -= w
        L[j, i] -= w
        L[i, i] += w
        L[j, j] += w
    return L


def xi_of(t):
    """The coordinates the vehicles send: xi_k = rho_k (0.2 t + c_k) + a wobble, so no two samples agree."""
    return [r * (0.2 * t + c) + 0.3 * np.sin(0.7 * t + k) for k, (r, c) in enumerate(zip(RHO, (0.0, 0.4, -0.3, 0.1)))]


def xi_dot_of(t):
    return [r * 0.2 + 0.21 * np.cos(0.7 * t + k) for k, r in enumerate(RHO)]


def expected(t, known, n, offsets, offsets_dot, estimator):
    """(L e)_i and its rate from what vehicle i has received: known[i][j] = (stamp, xi_j, xi_dot_j)."""
    L = laplacian(n, EDGES)
    xi, xi_dot = xi_of(t), xi_dot_of(t)
    Le, Le_dot = [], []
    for i in range(n):
        e_i = xi[i] / RHO[i] - offsets[i]
        e_dot_i = xi_dot[i] / RHO[i] - offsets_dot[i]
        s = s_dot = 0.0
        for j in range(n):
            if j == i or L[i, j] == 0.0 or j not in known[i]:
                continue
            stamp, xj, xj_dot = known[i][j]
            if estimator == "predict":
                xj, xj_dot = xj + xj_dot * (t - stamp), xj_dot
            else:
                xj_dot = 0.0
            s += -L[i, j] * (e_i - (xj / RHO[j] - offsets[j]))
            s_dot += -L[i, j] * (e_dot_i - (xj_dot / RHO[j] - offsets_dot[j]))
        Le.append(s)
        Le_dot.append(s_dot)
    return Le, Le_dot


def run_network(config, t_end=14.0, h=0.1, check=None):
    """Step a network as its owner does (deliver, then transmit) and book what was sent and delivered."""
    n = len(RHO)
    net = Network(config, n, RHO)
    sent = {}  # (sender, stamp) -> (xi, xi_dot) the test handed over
    known = [{} for _ in range(n)]  # the test's view: receiver -> sender -> (stamp, xi, xi_dot)
    delivered = 0
    for k in range(int(round(t_end / h)) + 1):
        t = k * h
        net.deliver(t)
        xi, xi_dot = xi_of(t), xi_dot_of(t)
        for _, kind, s, r, stamp in net.drain():
            if kind == "delivered":
                delivered += 1
                if s not in known[r] or stamp > known[r][s][0]:
                    known[r][s] = (stamp,) + sent[(s, stamp)]
        net.transmit(t, xi, xi_dot, POS_X, POS_Y)
        for _, kind, s, _r, stamp in net.drain():
            if kind == "sent":
                sent[(s, stamp)] = (xi[s], xi_dot[s])
            elif kind == "delivered":  # (delivery happens in deliver only)
                raise AssertionError("a packet was delivered by transmit")
        if check is not None:
            check(net, t, known)
    return net, known, delivered


@pytest.mark.parametrize("estimator", ["hold", "predict"])
@pytest.mark.parametrize("mac", ["periodic", "tdma", "periodic-reversed"])
def test_coupling_is_the_laplacian_of_what_was_received(mac, estimator):
    # (reversed: vehicle 4 speaks first, so vehicles hear their neighbours in the opposite order of their lists)
    phases = (3.0, 2.0, 1.0, 0.0) if mac == "periodic-reversed" else None
    config = NetworkConfig(mac=mac.split("-")[0], period=4.0, slot=1.5, guard=0.5, payload_bytes=8, bit_rate=80.0, estimator=estimator,
                           links=tuple(Link(i, j, w) for i, j, w in EDGES), phases=phases)
    checked = []

    def check(net, t, known):
        got, got_dot = net.coupling(t, xi_of(t), xi_dot_of(t), OFFSETS, OFFSETS_DOT)
        want, want_dot = expected(t, known, len(RHO), OFFSETS, OFFSETS_DOT, estimator)
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12), f"t = {t}"
        assert got_dot == pytest.approx(want_dot, rel=1e-12, abs=1e-12), f"t = {t}"
        checked.append([len(k) for k in known])

    net, known, delivered = run_network(config, check=check)
    # every vehicle heard every neighbour several times (packets of 0.8 s, no loss, no collision)
    degree = [sum(1 for i, j, _ in EDGES if v in (i, j)) for v in range(len(RHO))]
    assert [len(k) for k in known] == degree and delivered >= 2 * sum(degree)
    assert checked[0] == [0, 0, 0, 0]  # before the first arrival nobody knows anything: (L e)_i = 0
    assert net.coupling(0.0, xi_of(0.0), xi_dot_of(0.0), OFFSETS, OFFSETS_DOT)[0] != [0.0] * 4


def test_coupling_with_everything_heard_is_L_times_e_of_the_held_values():
    """Hold, every neighbour heard: (L e)_i = D_ii e_i - sum_j A_ij e_j(last packet) in matrix form."""
    config = NetworkConfig(mac="periodic", period=4.0, payload_bytes=8, estimator="hold", links=tuple(Link(i, j, w) for i, j, w in EDGES))
    net, known, _ = run_network(config, t_end=10.0)
    t = 10.0
    L = laplacian(4, EDGES)
    assert [sorted(k) for k in known] == [[1], [0, 2, 3], [1, 3], [1, 2]]
    e = np.array(xi_of(t)) / RHO - OFFSETS
    E = np.array([[known[i][j][1] / RHO[j] - OFFSETS[j] if j in known[i] else 0.0 for j in range(4)] for i in range(4)])
    want = np.diag(L) * e + np.einsum("ij,ij->i", L - np.diag(np.diag(L)), E)
    got, _ = net.coupling(t, xi_of(t), xi_dot_of(t), OFFSETS, OFFSETS_DOT)
    assert got == pytest.approx(list(want), abs=1e-12)
    # the coupling is not the one of current values (the packets are up to 4 s old) ...
    assert np.max(np.abs(np.array(got) - L @ e)) > 1e-3
    # ... and the offsets matter: without them it is another vector
    assert np.max(np.abs(np.array(got) - np.array(net.coupling(t, xi_of(t), xi_dot_of(t), [0.0] * 4, [0.0] * 4)[0]))) > 0.1


@pytest.mark.parametrize("t", [0.0, 3.7])
def test_ideal_network_coupling_is_L_e_of_the_current_values(t):
    config = NetworkConfig(mac="ideal", links=tuple(Link(i, j, w) for i, j, w in EDGES))
    net = Network(config, 4, RHO)
    L = laplacian(4, EDGES)
    e = np.array(xi_of(t)) / RHO - OFFSETS
    e_dot = np.array(xi_dot_of(t)) / RHO - OFFSETS_DOT
    got, got_dot = net.coupling(t, xi_of(t), xi_dot_of(t), OFFSETS, OFFSETS_DOT)
    assert got == pytest.approx(list(L @ e), abs=1e-13)
    assert got_dot == pytest.approx(list(L @ e_dot), abs=1e-13)
    # the rows of L sum to zero: a common shift of every e leaves the coupling unchanged, a shift of one does not
    shifted, _ = net.coupling(t, [x + 0.25 * r for x, r in zip(xi_of(t), RHO)], xi_dot_of(t), OFFSETS, OFFSETS_DOT)
    assert shifted == pytest.approx(got, abs=1e-12)
    moved, _ = net.coupling(t, xi_of(t), xi_dot_of(t), [0.1, 0.3, -0.2, 0.55], OFFSETS_DOT)
    assert moved == pytest.approx(list(L @ (e - np.array([0.1, 0, 0, 0]))), abs=1e-13)


def test_coupling_of_a_switched_graph_uses_the_links_of_that_time():
    """Link 2-4 (weight 2) is down during [5, 9): its term leaves rows 2 and 4 then, and comes back after."""
    links = tuple(Link(i, j, w) for i, j, w in EDGES if (i, j) != (1, 3)) + (Link(1, 3, 2.0, 0.0, 5.0), Link(1, 3, 2.0, 9.0))
    net = Network(NetworkConfig(mac="ideal", links=links), 4, RHO)
    e = np.array(xi_of(6.0)) / RHO - OFFSETS
    without = laplacian(4, [ed for ed in EDGES if ed[:2] != (1, 3)])
    assert net.coupling(6.0, xi_of(6.0), xi_dot_of(6.0), OFFSETS, OFFSETS_DOT)[0] == pytest.approx(list(without @ e), abs=1e-13)
    e = np.array(xi_of(10.0)) / RHO - OFFSETS
    assert net.coupling(10.0, xi_of(10.0), xi_dot_of(10.0), OFFSETS, OFFSETS_DOT)[0] == pytest.approx(list(laplacian(4, EDGES) @ e), abs=1e-13)
    # the reference simulator's call: values over an array of times, the graph of one scalar time
    ts = np.array([5.5, 6.0, 8.5])
    xis = [np.array([xi_of(t)[k] for t in ts]) for k in range(4)]
    xds = [np.array([xi_dot_of(t)[k] for t in ts]) for k in range(4)]
    got, got_dot = net.coupling(ts, xis, xds, OFFSETS, OFFSETS_DOT, t_graph=6.0)
    for m, t in enumerate(ts):
        e = np.array(xi_of(t)) / RHO - OFFSETS
        assert [g[m] for g in got] == pytest.approx(list(without @ e), abs=1e-13)
