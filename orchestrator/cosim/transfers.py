"""The values moved between instances: per instance pair, or staged into fewer, larger FMI calls.

A transfer is the outputs of one instance copied to inputs of another, as
prepared calls (:class:`~.calls.Ready`): its reads (fmi2GetReal into a
buffer) and its writes (fmi2SetReal from that buffer).  An algorithm picks
the order of the calls: :func:`in_order` (each read after the writes before
it: dependency order) or :func:`all_at_once` (every read before any write).
"""

from __future__ import annotations

import ctypes

from ..fmus.wiring import pair, split
from .calls import Ready


class Transfer:
    """Values of some outputs of one instance copied to inputs of another."""

    def __init__(self, src, src_vrs, dst, dst_vrs):
        n = len(src_vrs)
        self.src, self.dst, self.n = src, dst, n
        self.src_vr = (ctypes.c_uint * n)(*src_vrs)
        self.dst_vr = (ctypes.c_uint * n)(*dst_vrs)
        self.buf = (ctypes.c_double * n)()

    def reads(self):
        """The get as a ready call (an FMI function with its arguments bound) and what to raise on its status."""
        return [Ready(self.src, "fmi2GetReal of", self.src.c_get, self.src_vr, self.n, self.buf)]

    def writes(self):
        return [Ready(self.dst, "fmi2SetReal of", self.dst.c_set, self.dst_vr, self.n, self.buf)]


class Staged:
    """Several (source, target) blocks of one level moved with one get (scatter) or one set (gather)."""

    def __init__(self, blocks, gather: bool):
        self.gather = gather
        m = sum(len(b[1]) for b in blocks)
        self.buf = (ctypes.c_double * m)()
        views, offset = [], 0
        for src, src_vrs, dst, dst_vrs in blocks:
            n = len(src_vrs)
            view = (ctypes.c_double * n).from_buffer(self.buf, 8 * offset)
            views.append((src, (ctypes.c_uint * n)(*src_vrs), dst, (ctypes.c_uint * n)(*dst_vrs), n, view))
            offset += n
        self.blocks = views
        self.m = m
        one = blocks[0][2] if gather else blocks[0][0]  # the common target (gather) or source (scatter)
        self.one = one
        key = 3 if gather else 1
        self.one_vr = (ctypes.c_uint * m)(*[vr for b in blocks for vr in b[key]])

    def reads(self):
        if self.gather:
            return [Ready(src, "fmi2GetReal of", src.c_get, src_vr, n, view) for src, src_vr, _, _, n, view in self.blocks]
        return [Ready(self.one, "fmi2GetReal of", self.one.c_get, self.one_vr, self.m, self.buf)]

    def writes(self):
        if self.gather:
            return [Ready(self.one, "fmi2SetReal of", self.one.c_set, self.one_vr, self.m, self.buf)]
        return [Ready(dst, "fmi2SetReal of", dst.c_set, dst_vr, n, view) for _, _, dst, dst_vr, n, view in self.blocks]


def in_order(transfers) -> list:
    """The calls of the transfers with each read after the writes before it (dependency order)."""
    return [r for t in transfers for r in t.reads() + t.writes()]


def all_at_once(transfers) -> list:
    """The calls of the transfers with every source read before any input is set (Jacobi)."""
    return [r for t in transfers for r in t.reads()] + [r for t in transfers for r in t.writes()]


def pairwise(loaded, connections) -> list:
    """One :class:`Transfer` per run of consecutive connections between the same (source, target) pair."""
    by_name = {x.name: x for x in loaded}
    groups = []
    for c in connections:
        si, sv = split(c.source, "source")
        ti, tv = split(c.target, "target")
        if groups and groups[-1][0] == si and groups[-1][2] == ti:
            groups[-1][1].append(by_name[si].vars[sv].valueReference)
            groups[-1][3].append(by_name[ti].vars[tv].valueReference)
        else:
            groups.append((si, [by_name[si].vars[sv].valueReference], ti, [by_name[ti].vars[tv].valueReference]))
    return [Transfer(by_name[si], svr, by_name[ti], tvr) for si, svr, ti, tvr in groups]


def staged(loaded, wiring) -> list:
    """The dependency-ordered transfers of ``wiring`` (:class:`~.wiring.Wiring`), with fewer FMI calls where a level allows it.

    Connections of one level are independent (no read of a level depends on
    a write of the same level), so within a level the inputs of one target
    fed by several sources that feed nothing else there are set in one
    fmi2SetReal (a gather: e.g. every controller's xi into the sync FMU),
    and the outputs of one source read by several targets fed by nothing
    else there are got in one fmi2GetReal (a scatter: the sync FMU's u_d to
    every controller).  Other connections move per (source, target) pair,
    as :func:`pairwise` does.
    """
    by_name = {x.name: x for x in loaded}
    stages = []
    k = 0
    order, levels = wiring.order, wiring.levels
    pair_level = wiring.pair_levels()
    if pair_level is not None:  # every connection of an instance pair at one level: fewer, larger calls
        key = {id(c): pair_level[pair(c)] for c in order}
        order = sorted(order, key=lambda c: key[id(c)])
        levels = [key[id(c)] for c in order]
    while k < len(order):
        j = k
        while j < len(order) and levels[j] == levels[k]:
            j += 1
        stages += _level_stages(by_name, order[k:j])
        k = j
    return stages


def _level_stages(by_name, conns):
    ends = [(split(c.source, "source"), split(c.target, "target")) for c in conns]
    targets_of, sources_of, by_pair = {}, {}, {}
    for (si, sv), (ti, tv) in ends:
        targets_of.setdefault(si, set()).add(ti)
        sources_of.setdefault(ti, set()).add(si)
        by_pair.setdefault((si, ti), []).append((sv, tv))
    stages, done = [], set()
    for si, ti in by_pair:
        if (si, ti) in done:
            continue
        gather = [s for s in sorted(sources_of[ti]) if targets_of[s] == {ti}]
        scatter = [t for t in sorted(targets_of[si]) if sources_of[t] == {si}]
        if len(gather) > 1 and si in gather:
            pairs = [(s, ti) for s in gather]
        elif len(scatter) > 1 and ti in scatter:
            pairs = [(si, t) for t in scatter]
        else:
            pairs = [(si, ti)]
        blocks = []
        for a, b in pairs:
            items = by_pair[(a, b)]
            blocks.append((by_name[a], [by_name[a].vars[sv].valueReference for sv, _ in items],
                           by_name[b], [by_name[b].vars[tv].valueReference for _, tv in items]))
            done.add((a, b))
        stages.append(Transfer(*blocks[0]) if len(blocks) == 1 else Staged(blocks, gather=len(gather) > 1 and si in gather))
    # Gathers first: a many-input FMU (the sync) gets all of this level's
    # inputs before any of its outputs is read here, so it refreshes once.
    return sorted(stages, key=lambda st: not (isinstance(st, Staged) and st.gather))
