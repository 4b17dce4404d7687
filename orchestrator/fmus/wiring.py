"""The wiring of a system, checked, and its dependency order.

The system is data: instances (an FMU file, parameter values), connections
``source_instance.output -> target_instance.input``, fixed input values and
inputs driven by functions of time (signals).  Before the first step every
input must be connected, fixed or a signal, and every connection must name
an existing output and input; a violation is a :class:`SystemError_` naming
the variable.

A connection is applied only after every connection feeding the inputs its
source output depends on (the ``dependencies`` of the model descriptions'
``Outputs``); an algebraic loop is an error.  Connections of one level are
independent, and may be moved together (:func:`pair_levels`,
:mod:`.transfers`).
"""

from __future__ import annotations


class SystemError_(ValueError):
    """The wired system is inconsistent (unconnected input, missing variable, loop)."""


#: the systems whose wiring was checked in this process, newest last: their key -> (order by index, levels, waits)
_CHECKED: dict = {}
#: how many of them are kept
CHECKED_SYSTEMS = 8


def _system_key(instances, connections, fixed_inputs, signals, record, md_of) -> tuple:
    """What the check and the order of a wiring depend on: the instances' names, model descriptions (the objects' ids:
    their entry keeps them alive) and parameter names, the connections, the names of the fixed and signal inputs, the
    recorded outputs."""
    return (tuple((i.name, id(md_of(i)), tuple(i.parameters)) for i in instances),
            tuple((c.source, c.target) for c in connections), tuple(fixed_inputs),
            tuple(tuple(refs) for refs, _ in signals), None if record is None else tuple(record))


def split(ref: str, what: str):
    """``instance.variable`` as (instance, variable)."""
    if ref.count(".") != 1:
        raise SystemError_(f"{what} {ref!r} must be written instance.variable")
    return tuple(ref.split("."))


def pair(c) -> tuple:
    """The (source, target) instance pair of a connection."""
    return split(c.source, "source")[0], split(c.target, "target")[0]


class Wiring:
    """The checked connections, fixed inputs, signals and recorded outputs of some instances, in dependency order.

    ``md_of(instance)``: the instance's model description.  ``order``: the
    connections in the order they are applied; ``levels``: the level of each;
    ``before``: what each connection (by index) waits for.
    """

    def __init__(self, instances, connections, fixed_inputs, signals, record, md_of):
        self.instances, self.connections, self.md_of = instances, connections, md_of
        key = _system_key(instances, connections, fixed_inputs, signals, record, md_of)
        known = self._known = _CHECKED.get(key)
        if known is None:
            self._check(fixed_inputs, signals, record)
            order, self.levels, self.before = self._dependency_order()
            index = {id(c): i for i, c in enumerate(connections)}
            known = self._known = _CHECKED[key] = {"order": [index[id(c)] for c in order], "levels": self.levels, "before": self.before,
                                                   "descriptions": [md_of(i) for i in instances]}  # (alive: their ids are in the key)
            while len(_CHECKED) > CHECKED_SYSTEMS:
                _CHECKED.pop(next(iter(_CHECKED)))
        else:  # the same system as one checked before (a campaign's next run): the same result, without the work
            self.levels, self.before = known["levels"], known["before"]
            order = [connections[i] for i in known["order"]]
        self.order = order

    def pair_levels(self):
        """:func:`pair_levels` of this wiring (computed once per system checked)."""
        if "pair_levels" not in self._known:
            self._known["pair_levels"] = pair_levels(self.connections, self.before)
        return self._known["pair_levels"]

    def _lookup(self, by_name, variables):
        def lookup(ref: str, what: str, causality: str):
            inst, var = split(ref, what)
            if inst not in by_name:
                raise SystemError_(f"{what} {ref!r}: no instance named {inst!r} (instances: {sorted(by_name)})")
            v = variables[inst].get(var)
            if v is None:
                raise SystemError_(f"{what} {ref!r}: {self.md_of(by_name[inst]).modelName} has no variable {var!r}")
            if v.causality != causality:
                raise SystemError_(f"{what} {ref!r} is {v.causality}, not {causality}")
            if v.type not in ("Real", "Float64"):  # (FMI 2, FMI 3)
                raise SystemError_(f"{what} {ref!r} is of type {v.type}; only Real signals can be connected")
            return inst, var

        return lookup

    def _check(self, fixed_inputs, signals, record) -> None:
        by_name = {i.name: i for i in self.instances}
        variables = {i.name: {v.name: v for v in self.md_of(i).modelVariables} for i in self.instances}
        lookup = self._lookup(by_name, variables)
        fed = {}
        for c in self.connections:
            lookup(c.source, "connection source", "output")
            lookup(c.target, "connection target", "input")
            if c.target in fed:
                raise SystemError_(f"input {c.target!r} is connected twice (from {fed[c.target]!r} and {c.source!r})")
            fed[c.target] = c.source
        for ref in fixed_inputs:
            lookup(ref, "fixed input", "input")
            if ref in fed:
                raise SystemError_(f"input {ref!r} is both connected (from {fed[ref]!r}) and fixed")
            fed[ref] = "a fixed value"
        for refs, _ in signals:
            for ref in refs:
                lookup(ref, "signal input", "input")
                if ref in fed:
                    raise SystemError_(f"input {ref!r} is driven twice (signal and {fed[ref]!r})")
                fed[ref] = "a signal"
        for inst in self.instances:
            for v in self.md_of(inst).modelVariables:
                ref = f"{inst.name}.{v.name}"
                if v.causality == "input" and ref not in fed:
                    raise SystemError_(f"input {ref!r} is not connected and has no fixed value")
            for pname in inst.parameters:
                v = variables[inst.name].get(pname)
                if v is None:
                    raise SystemError_(f"instance {inst.name!r}: {self.md_of(inst).modelName} has no parameter {pname!r}")
                if v.causality != "parameter":
                    raise SystemError_(f"instance {inst.name!r}: {pname!r} is {v.causality}, not a parameter")
        if record is not None:
            for ref in record:
                lookup(ref, "recorded variable", "output")

    def _waits(self) -> dict:
        """What each connection (by index) must wait for: connections, or one shared node per instance."""
        deps = {}
        for inst in self.instances:
            md = self.md_of(inst)
            for unknown in md.outputs:
                d = unknown.dependencies
                deps[(inst.name, unknown.variable.name)] = (
                    None if d is None else {x.name for x in d if x.causality == "input"}
                )
        conns = self.connections
        feeding = {}  # (instance, input) -> connection index
        for i, c in enumerate(conns):
            feeding[split(c.target, "target")] = i
        fed_inputs = {}  # instance -> its connected inputs
        for key in feeding:
            fed_inputs.setdefault(key[0], []).append(key)
        # An output that depends on every input of its instance (no dependency list) waits
        # for one shared node per instance, which waits for every connection feeding it:
        # O(connections) edges instead of O(connections^2) for a large sync FMU.
        before = {i: set() for i in range(len(conns))}
        for i, c in enumerate(conns):
            inst, var = split(c.source, "source")
            needed = deps.get((inst, var))
            if needed is None:
                node = ("every input of", inst)
                if node not in before:
                    before[node] = {feeding[key] for key in fed_inputs.get(inst, [])}
                before[i].add(node)
                continue
            for key in [(inst, n) for n in needed]:
                if key in feeding:
                    before[i].add(feeding[key])
        return before

    def _dependency_order(self):
        """Connections sorted so that each is applied after those its source depends on; their levels; the waits."""
        conns = self.connections
        before = self._waits()
        order, done, visiting = [], set(), []

        def describe(i):
            return f"{conns[i].source}->{conns[i].target}" if isinstance(i, int) else f"(every input of {i[1]})"

        def visit(i):
            if i in done:
                return
            if i in visiting:
                cycle = visiting[visiting.index(i):] + [i]
                raise SystemError_("algebraic loop through " + " -> ".join(describe(j) for j in cycle))
            visiting.append(i)
            for j in sorted(before[i], key=lambda j: (not isinstance(j, int), j if isinstance(j, int) else 0, str(j))):
                visit(j)
            visiting.pop()
            done.add(i)
            order.append(i)

        for i in range(len(conns)):
            visit(i)
        ordered, levels = self._by_level(order, before)
        return [conns[i] for i in ordered], levels, before

    def _by_level(self, order, before):
        """The connections (indices) by level, grouped by instance pair within a level; and their levels.

        Level of a connection: 0 when nothing must precede it, else one more
        than the deepest connection it waits for.  Connections of one level
        are independent, so they are grouped by (source, target) instance
        pair: one getReal and one setReal per pair and level.
        """
        conns = self.connections
        level = {}
        for i in order:
            deepest = max((level[j] for j in before[i]), default=-1)
            level[i] = deepest if not isinstance(i, int) else 1 + deepest
        order = [i for i in order if isinstance(i, int)]
        pairs = {i: pair(conns[i]) for i in order}
        first_seen = {}
        for i in order:
            first_seen.setdefault((level[i], pairs[i]), len(first_seen))
        ordered = sorted(order, key=lambda i: (level[i], first_seen[(level[i], pairs[i])]))
        return ordered, [level[i] for i in ordered]


class _PairLoop(Exception):
    """Grouping the connections of an instance pair would make the pair wait for itself."""


def pair_levels(connections, before):
    """Levels of (source, target) instance pairs, each pair's connections moved together; None if that makes a loop.

    ``before``: what each connection waits for (:attr:`Wiring.before`).  A
    connection may be applied later in the step than its own level (e.g. a
    controller's xi, which depends on nothing, together with its rate
    xi_dot, which waits for the vehicle state): what it reads does not change
    meanwhile, since its source output depends on none of the inputs set in
    between.  When grouping a pair would make it wait for itself, the
    per-connection levels stay.
    """
    pairs = [pair(c) for c in connections]  # (each connection's names split once: a fleet's sync has N^2 dependencies)
    deps = {}
    shared = {}  # the pairs behind each shared "every input of an instance" node, computed once
    for i, needs in before.items():
        if not isinstance(i, int):
            continue
        into = deps.setdefault(pairs[i], set())
        for j in needs:
            if isinstance(j, int):
                into.add(pairs[j])
            else:
                if j not in shared:
                    shared[j] = {pairs[m] for m in before[j]}
                into |= shared[j]
    level, visiting = {}, set()

    def visit(g):
        if g not in level:
            if g in visiting:
                raise _PairLoop
            visiting.add(g)
            level[g] = 1 + max((level[h] if h in level else visit(h) for h in deps.get(g, ())), default=-1)
            visiting.discard(g)
        return level[g]

    try:
        for g in pairs:
            visit(g)
    except _PairLoop:
        return None
    return level
