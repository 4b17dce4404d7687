"""Decentralised speed adaptation: eqs. (19)-(21) of Xiang et al. (2012).

Graph.  An undirected, connected communication graph on N vehicles
(numbered 1..N in messages, 0..N-1 in code), Laplacian L = D - A with
symmetric non-negative weights a_ij (1 for a link in the paper).

Normalised coordinate.  Vehicles on paths of different length cannot agree
on arc length.  Each vehicle reports xi_i, the arc length of its *base*
curve at its virtual target (for a lateral offset of a curve, the curve's own
arc length at the same parameter; otherwise its own arc length), and the
consensus acts on s_hat_i = xi_i / rho_i with a normalisation length rho_i
[m].  Concentric circles of radii R_i with rho_i = R_i give the paper's
s_hat_i = s_i / R_i (Case 1); parallel offsets of one curve with a common
rho give vehicles abreast of each other (Case 2).  Formation offsets o_i
(in units of s_hat) shift the agreement: s_hat_i - o_i -> common value.

Speed law, eq. (21), on normalised speeds with per-vehicle bands
[u_hat_min_i, u_hat_max_i] of a common midpoint u_hat_0 (eq. (20)):

    e = s_hat - o,   u_hat_d = u_hat_0 - (u_hat_max - u_hat_min) / (2 pi) * atan(L e)

and its derivative u_hat_d' = -(u_hat_max - u_hat_min) / (2 pi) * (L e') / (1 + (L e)^2).
Each vehicle's own desired speed along its path is u_d_i = rho_i k_i u_hat_d_i,
with k_i = ds_i / dxi_i the ratio of its path's arc length to its base
curve's at the virtual target (1 - d c_base for an offset d), so that
xi_i' = rho_i u_hat_d_i; u_d' follows by the product rule.

Why the midpoint of eq. (20) must be common: at agreement (L e = 0) every
vehicle moves at u_hat_0, so differing midpoints leave no agreement state.

Plain Python (standard library only): the sync FMU runs it on floats; the
fleet reference simulator calls it with numpy arrays (``laplacian_apply``
is the only operation that differs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


class GraphError(ValueError):
    """The communication graph is not usable by the consensus law."""


@dataclass(frozen=True)
class Graph:
    """Undirected weighted graph on ``n`` vertices: ``weights[(i, j)]`` for i < j."""

    n: int
    weights: tuple  # ((i, j, a_ij), ...) with i < j, a_ij > 0

    @staticmethod
    def from_edges(n: int, edges) -> "Graph":
        """Edges as pairs (or triples with a weight) of 1-based vertex numbers."""
        if not isinstance(n, int) or n < 1:
            raise GraphError(f"the graph needs at least one vertex, got n = {n!r}")
        seen = {}
        for k, edge in enumerate(edges):
            if len(edge) not in (2, 3):
                raise GraphError(f"edge {k + 1} ({edge!r}) must be [i, j] or [i, j, weight]")
            i, j = int(edge[0]), int(edge[1])
            w = float(edge[2]) if len(edge) == 3 else 1.0
            for v in (i, j):
                if not 1 <= v <= n:
                    raise GraphError(f"edge {k + 1} ({i}, {j}) names vertex {v}, but vertices are 1..{n}")
            if i == j:
                raise GraphError(f"edge {k + 1} ({i}, {j}) is a self-loop")
            if not (w > 0.0 and math.isfinite(w)):
                raise GraphError(f"edge {k + 1} ({i}, {j}) has weight {w!r}; weights must be finite and > 0")
            key = (min(i, j) - 1, max(i, j) - 1)
            if key in seen:
                raise GraphError(f"edge ({key[0] + 1}, {key[1] + 1}) is given twice")
            seen[key] = w
        return Graph(n, tuple((i, j, w) for (i, j), w in sorted(seen.items())))

    @staticmethod
    def from_adjacency(matrix) -> "Graph":
        """A square, symmetric adjacency matrix with a zero diagonal."""
        n = len(matrix)
        edges = []
        for i, row in enumerate(matrix):
            if len(row) != n:
                raise GraphError(f"adjacency row {i + 1} has {len(row)} entries, expected {n} (the matrix must be square)")
        for i in range(n):
            if matrix[i][i] != 0:
                raise GraphError(f"adjacency[{i + 1}][{i + 1}] = {matrix[i][i]!r}: the diagonal must be zero (no self-loops)")
            for j in range(i + 1, n):
                a, b = matrix[i][j], matrix[j][i]
                if a != b:
                    raise GraphError(f"adjacency is not symmetric: a[{i + 1}][{j + 1}] = {a!r} but a[{j + 1}][{i + 1}] = {b!r} (links must be bidirectional)")
                if a < 0:
                    raise GraphError(f"adjacency[{i + 1}][{j + 1}] = {a!r} is negative")
                if a > 0:
                    edges.append((i + 1, j + 1, a))
        return Graph.from_edges(n, edges)

    @staticmethod
    def ring(n: int) -> "Graph":
        if n == 1:
            return Graph(1, ())
        if n == 2:
            return Graph.from_edges(2, [(1, 2)])
        return Graph.from_edges(n, [(i, i % n + 1) for i in range(1, n + 1)])

    def components(self) -> list:
        """Connected components as sorted lists of 1-based vertex numbers."""
        parent = list(range(self.n))

        def root(v):
            while parent[v] != v:
                parent[v] = parent[parent[v]]
                v = parent[v]
            return v

        for i, j, _ in self.weights:
            parent[root(i)] = root(j)
        groups = {}
        for v in range(self.n):
            groups.setdefault(root(v), []).append(v + 1)
        return sorted(groups.values())

    def check_connected(self) -> None:
        parts = self.components()
        if len(parts) > 1:
            raise GraphError(f"the communication graph is not connected; its components are {parts}")

    def neighbours(self) -> list:
        """For each vertex, the list of (neighbour, weight)."""
        out = [[] for _ in range(self.n)]
        for i, j, w in self.weights:
            out[i].append((j, w))
            out[j].append((i, w))
        return out

    def laplacian(self) -> list:
        """L = D - A as a list of rows."""
        L = [[0.0] * self.n for _ in range(self.n)]
        for i, j, w in self.weights:
            L[i][j] -= w
            L[j][i] -= w
            L[i][i] += w
            L[j][j] += w
        return L


def laplacian_apply(neighbours, values) -> list:
    """(L x)_i = sum_j a_ij (x_i - x_j), for a list of floats."""
    return [sum(w * (values[i] - values[j]) for j, w in nbrs) for i, nbrs in enumerate(neighbours)]


@dataclass(frozen=True)
class SpeedBand:
    """Normalised speed band of one vehicle [1/s] (m/s when rho = 1 m)."""

    u_min: float
    u_max: float

    @property
    def mid(self) -> float:
        return 0.5 * (self.u_min + self.u_max)


def check_bands(bands, rel_tol: float = 1e-9) -> None:
    """u_min < u_max for every vehicle and a common midpoint, eq. (20)."""
    for k, b in enumerate(bands):
        if not (math.isfinite(b.u_min) and math.isfinite(b.u_max)):
            raise ValueError(f"vehicle {k + 1}: speed band [{b.u_min}, {b.u_max}] must be finite")
        if not b.u_min < b.u_max:
            raise ValueError(f"vehicle {k + 1}: speed band needs u_min < u_max, got [{b.u_min}, {b.u_max}]")
        if b.u_min <= 0.0:
            raise ValueError(f"vehicle {k + 1}: speed band needs u_min > 0 (the controller needs a moving vehicle), got {b.u_min}")
    mids = [b.mid for b in bands]
    if max(mids) - min(mids) > rel_tol * max(abs(m) for m in mids):
        raise ValueError(
            "speed bands break eq. (20): their midpoints (u_min + u_max)/2 must be equal, got "
            + ", ".join(f"vehicle {k + 1}: {m:g}" for k, m in enumerate(mids))
        )


def speed_command(xi, xi_dot, ratio, ratio_dot, offsets, offsets_dot, rho, bands, L_apply, atan=math.atan):
    """Desired speeds along each vehicle's own path and their derivatives.

    ``xi``, ``xi_dot``: base-curve arc lengths of the virtual targets [m] and
    their rates [m/s]; ``ratio``, ``ratio_dot``: ds_i/dxi_i and its rate;
    ``offsets``, ``offsets_dot``: formation offsets of s_hat and their rates;
    ``rho``: normalisation lengths [m]; ``bands``: :class:`SpeedBand` per
    vehicle; ``L_apply``: x -> L x.  Sequences are indexed by vehicle.
    Returns (u_d, u_d_dot, s_hat) as lists (or arrays, with array inputs).
    """
    n = len(bands)
    s_hat = [xi[i] / rho[i] for i in range(n)]
    e = [s_hat[i] - offsets[i] for i in range(n)]
    e_dot = [xi_dot[i] / rho[i] - offsets_dot[i] for i in range(n)]
    u_d, u_d_dot = speed_from_coupling(L_apply(e), L_apply(e_dot), ratio, ratio_dot, rho, bands, atan)
    return u_d, u_d_dot, s_hat


def speed_from_coupling(Le, Le_dot, ratio, ratio_dot, rho, bands, atan=math.atan):
    """Eq. (21) given each vehicle's coupling term (L e)_i and its rate.

    On an ideal network (L e)_i uses the neighbours' exact coordinates; over a
    real one each vehicle forms it from what it has received
    (:meth:`auvsync_core.network.Network.coupling`).  Returns (u_d, u_d_dot).
    """
    u_d, u_d_dot = [], []
    for i, b in enumerate(bands):
        gain = (b.u_max - b.u_min) / (2.0 * math.pi)
        u_hat = b.mid - gain * atan(Le[i])
        u_hat_dot = -gain * Le_dot[i] / (1.0 + Le[i] * Le[i])
        scale = rho[i] * ratio[i]
        u_d.append(scale * u_hat)
        u_d_dot.append(rho[i] * (ratio_dot[i] * u_hat + ratio[i] * u_hat_dot))
    return u_d, u_d_dot


def linear_gain(bands) -> float:
    """The law's gain linearised at agreement, k = max_i (u_max_i - u_min_i) / (2 pi) [1/s per unit of L e]."""
    return max((b.u_max - b.u_min) / (2.0 * math.pi) for b in bands)


def lyapunov_VS(e, graph: Graph) -> float:
    """V_S of eq. (19) on offset-corrected normalised coordinates e: e^T L e / 2.

    Evaluated as sum over links of a_ij (e_i - e_j)^2 / 2 (Lemma 1 of the
    paper), which does not lose digits when all e_i grow together.
    """
    return 0.5 * sum(w * (e[i] - e[j]) ** 2 for i, j, w in graph.weights)
