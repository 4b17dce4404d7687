"""The ``[network]`` table of a scenario, and the sync FMU parameters it becomes.

Keys, defaults and meaning are those of :mod:`auvsync_core.network`; the
README's section "The acoustic network" lists them with their sources.
Every error is a :class:`~orchestrator.scenario.ScenarioError` naming the
field (``network.slot: ...``).
"""

from __future__ import annotations

import math

from auvsync_core import SEED_MAX
from auvsync_core.consensus import Graph
from auvsync_core.network import ESTIMATORS, LOSS_MODELS, MACS, NEVER, Link, Loss, NetworkConfig, NetworkError, Trigger, links_from_edges

#: the bounds of every seed field of a scenario (the FMUs hold seeds in 32-bit FMI Integers)
SEED_RANGE = {"minimum": 0, "maximum": SEED_MAX, "why": " (the FMUs hold seeds in a 32-bit FMI Integer)"}


def parse_network(t, n: int, graph: Graph | None, error) -> tuple:
    """(NetworkConfig, union graph) from the ``[network]`` table ``t`` for n vehicles.

    ``graph``: the static graph of ``[sync]``, or None when the scenario gives
    ``[[network.topology]]`` instead.  ``error``: the exception class to raise.
    """
    mac = t.string("mac", "ideal", choices=MACS)
    phases = t.numbers("phases", None, length=n) if t.has("phases") else None
    values = dict(
        mac=mac,
        period=t.number("period", 5.0, positive=True),
        phases=phases,
        slot=t.number("slot", 5.0, positive=True),
        guard=t.number("guard", 1.0, nonnegative=True),
        payload_bytes=t.integer("payload_bytes", 32, minimum=1, maximum=SEED_MAX, why=" (a 32-bit FMI Integer)"),
        bit_rate=t.number("bit_rate", 80.0, positive=True),
        bits=t.integer("bits", 0),
        xi_range=t.number("xi_range", 65536.0, positive=True),
        xi_dot_range=t.number("xi_dot_range", 8.0, positive=True),
        sound_speed=t.number("sound_speed", 1500.0, positive=True),
        extra_delay=t.number("extra_delay", 0.0, nonnegative=True),
        seed=t.integer("seed", 0, **SEED_RANGE),
        estimator=t.string("estimator", "predict", choices=ESTIMATORS),
        topology_period=t.number("topology_period", 0.0, nonnegative=True),
    )
    loss = Loss()
    if t.has("loss"):
        lt = t.table("loss")
        loss = Loss(
            model=lt.string("model", "none", choices=LOSS_MODELS),
            p=lt.number("p", 0.0),
            p_gb=lt.number("p_gb", 0.0),
            p_bg=lt.number("p_bg", 1.0),
            loss_good=lt.number("loss_good", 0.0),
            loss_bad=lt.number("loss_bad", 1.0),
            range_max=lt.number("range_max", 2000.0),
            p_at_range_max=lt.number("p_at_range_max", 1.0),
        )
        lt.done()
    trigger = None
    if t.has("trigger"):
        tt = t.table("trigger")
        trigger = Trigger(tt.number("c0", 0.0), tt.number("c1", 0.0), tt.number("alpha", 0.0))
        tt.done()
    if t.has("topology"):
        if graph is not None:
            raise error(f"{t._path('topology')}: the graph is given in [sync] already; give it in one place only")
        links, union = _schedule(t, n, values["topology_period"], error)
    else:
        if graph is None:
            raise error("sync: the graph is missing ('edges' or 'adjacency' in [sync], or [[network.topology]])")
        links, union = links_from_edges((i + 1, j + 1, w) for i, j, w in graph.weights), graph
    t.done()
    config = NetworkConfig(loss=loss, trigger=trigger, links=links, **values)
    try:
        config.check(n)
    except NetworkError as err:
        raise error(f"{t.where}.{err}") from None
    return config, union


def _schedule(t, n, period, error):
    """Links with windows from ``[[network.topology]]`` (each phase holds until the next one)."""
    phases = []
    from .tables import _edge_graph  # the same edge list as [sync] edges (scenario imports this module)

    for ph in t.tables("topology"):
        t_start = ph.number("t_start", nonnegative=True)
        graph = _edge_graph(ph, "edges", n)
        ph.done()
        if phases and t_start <= phases[-1][0]:
            raise error(f"{ph.where}.t_start: phases must start in increasing order, got {t_start:g} after {phases[-1][0]:g}")
        if period > 0.0 and t_start >= period:
            raise error(f"{ph.where}.t_start: {t_start:g} s is not inside the topology period of {period:g} s")
        phases.append((t_start, graph))
    if phases[0][0] != 0.0:
        raise error(f"{t._path('topology')}[0].t_start: the first phase must start at 0 s, got {phases[0][0]:g}")
    windows = {}  # (i, j, w) -> list of [t_on, t_off]
    for k, (t_start, graph) in enumerate(phases):
        t_end = phases[k + 1][0] if k + 1 < len(phases) else (period if period > 0.0 else NEVER)
        for i, j, w in graph.weights:
            spans = windows.setdefault((i, j, w), [])
            if spans and spans[-1][1] == t_start:  # the link stays up: one window
                spans[-1][1] = t_end
            else:
                spans.append([t_start, t_end])
    links = tuple(Link(i, j, w, on, off) for (i, j, w), spans in sorted(windows.items()) for on, off in spans)
    union = Graph.from_edges(n, sorted({(i + 1, j + 1, w) for i, j, w in windows}))
    return links, union


def consensus_bounds(graph: Graph, gain: float) -> dict:
    """Classical bounds of linear consensus x' = -k L x on this graph (Olfati-Saber & Murray, IEEE TAC 2004).

    ``delay_max_s``: pi / (2 k lambda_max), the largest uniform delay (own state
    delayed too); ``sampling_max_s``: 2 / (k lambda_max), the largest sampling
    period of the discrete analogue.  ``gain`` is the law's linearised gain.
    """
    import numpy as np

    eig = np.linalg.eigvalsh(np.array(graph.laplacian(), dtype=float))
    lam2, lam_max = float(eig[1]) if len(eig) > 1 else 0.0, float(eig[-1])
    return {
        "lambda_2": lam2,
        "lambda_max": lam_max,
        "gain": gain,
        "delay_max_s": math.pi / (2.0 * gain * lam_max) if lam_max > 0 else math.inf,
        "sampling_max_s": 2.0 / (gain * lam_max) if lam_max > 0 else math.inf,
        "settling_time_scale_s": 1.0 / (gain * lam2) if lam2 > 0 else math.inf,
    }
