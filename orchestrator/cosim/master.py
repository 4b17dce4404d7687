"""A fixed-step co-simulation master on ``fmpy.fmi2.FMU2Slave``.

The system is data: instances (an FMU file, parameter values), connections
``source_instance.output -> target_instance.input`` and fixed input values.
Before the first step every input must be connected or fixed and every
connection must name an existing output and input; a violation is a
:class:`SystemError_` naming the variable.

Master algorithms (fixed communication step h, time t_k = t_0 + k h):

* ``gauss-seidel``: at each communication point the inputs are resolved in
  dependency order - a connection is applied only after every connection
  feeding the inputs its source output depends on (the ``dependencies`` of
  the model descriptions' ``Outputs``) - and then every FMU steps.  A sampled
  controller thus acts on the vehicle state at t_k and the vehicle integrates
  that command over [t_k, t_k+1]: no step delay.  An algebraic loop is an error.
* ``jacobi``: every FMU steps with inputs taken from the outputs as they were
  at the end of the previous step (all outputs are read before any input is
  set), so every connection carries a delay of one step.

Both start with the same initialisation: parameters set, initialisation
mode entered, inputs resolved in dependency order, initialisation mode left,
inputs resolved again.  Inputs driven by known functions of time
(``signals``, e.g. a formation schedule) are set at every t_k before the
connections, in both masters.  Results are recorded at t_0 and after every step
(or at the communication points a results sink asks for, see
:mod:`orchestrator.results`), once the inputs of that communication point
are set, so that a row holds every recorded output at the same t_k.

The hot loop moves values with the FMUs' ctypes entry points and
preallocated buffers (no Python float per value); each FMI call of a step
is prepared once (:class:`_Ready`).  The prepared calls run from C, for
blocks of steps (:mod:`orchestrator.native`), or from Python when no C
compiler is found or the watchdog must mark each call: the same calls in
the same order either way.

When things go wrong (see :mod:`orchestrator.faults`): a failing FMU call is
a :class:`CoSimulationError` naming the instance, the call and the time; every
recorded row is checked, in order, once it is written (:class:`DivergenceCheck`);
SIGINT/SIGTERM end the run at the end of the current step (in the C loop,
of the current block of steps: about 50 ms of them)
(:mod:`orchestrator.interrupts`, :class:`RunInterrupted`); a call that
outlives ``fmu_timeout`` is ended by :mod:`orchestrator.watchdog`.  Each
carries the results recorded so far.
"""

from __future__ import annotations

import ctypes
import functools
import gc
import math
import time as _time
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2True

from ..common.errors import ABSURD, FMI2_STATUS, CoSimulationError, DivergenceCheck, DivergenceError, FmuTimeoutError, RunInterrupted
from ..common.interrupts import ForcedStop, stop_on_signals
from ..fmus.archive import check_archive, extract_fmu
from ..fmus.system import Connection, Instance
from ..results.store import MemorySink, Results
from . import native
from .watchdog import FmuTimeout, Watchdog

MASTERS = ("gauss-seidel", "jacobi")

#: wall time of one call of the C stepping loop [s]: it checks for SIGINT/SIGTERM (and reports progress) between calls
BLOCK_SECONDS = 0.05
FMI2_STATUS_FATAL = 4

#: Most communication steps of one run (the results are held in memory: 1e8 rows of a few columns is already gigabytes).
MAX_STEPS = 100_000_000


class SystemError_(ValueError):
    """The wired system is inconsistent (unconnected input, missing variable, loop)."""


def _split(ref: str, what: str):
    if ref.count(".") != 1:
        raise SystemError_(f"{what} {ref!r} must be written instance.variable")
    return tuple(ref.split("."))


_EXTRACTED: dict = {}


def _extract(fmu: str) -> str:
    """Unzip an FMU once per process and file version, so its binary is loaded once."""
    st = Path(fmu).stat()
    key = (fmu, st.st_mtime_ns, st.st_size)
    if key not in _EXTRACTED:
        _EXTRACTED[key] = extract_fmu(fmu)
    return _EXTRACTED[key]


def _python_fmu_on_main_thread():
    """The instance name of the pythonfmu slave whose code the main thread is running, or None."""
    import sys
    import threading

    frame = sys._current_frames().get(threading.main_thread().ident)
    while frame is not None:
        slave = frame.f_locals.get("self")
        name = getattr(slave, "instance_name", None)
        if isinstance(name, str) and hasattr(slave, "do_step"):
            return name
        frame = frame.f_back
    return None


#: fmpy's ctypes prototypes of the FMI functions, per shared library (see FMU2SharedPrototypes)
_FUNCTIONS: dict = {}


class FMU2SharedPrototypes(FMU2Slave):
    """fmpy's FMU2Slave, with the FMI function prototypes built once per shared library.

    ``FMU2Slave.__init__`` inspects the signature of every fmi2 method to set
    the ctypes prototypes of the library's functions - about 5 ms per
    instance, 2.5 s for the 513 FMUs of a 256-vehicle fleet.  The prototypes
    depend on the library only (the library is loaded once per process and
    extracted FMU, see _extract), so instances of one FMU share them.  (fmpy
    picks the FMI version from the class name: it must start with "FMU2".)
    """

    def _loadFunctions(self) -> None:
        key = self.dll._name
        if key not in _FUNCTIONS:
            super()._loadFunctions()
            _FUNCTIONS[key] = self._functions
        self._functions = _FUNCTIONS[key]


class _Loaded:
    """An instantiated FMU with its variable table."""

    def __init__(self, instance: Instance, unzip_dir: str, md, prototype=None):
        self.name = instance.name
        self.md = md
        self.vars = prototype.vars if prototype is not None else {v.name: v for v in md.modelVariables}
        self.messages: list = []
        #: the FMU returned fmi2Fatal: no function of any of its instances may be called again (FMI 2.0, 2.1.3)
        self.fatal = False

        def log(env, instance_name, status, category, message):
            self.messages.append(message.decode("utf-8", "replace") if message else "")

        self._logger = fmi2CallbackLoggerTYPE(log)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        self.fmu = FMU2SharedPrototypes(
            guid=md.guid,
            unzipDirectory=unzip_dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=instance.name,
        )
        f = self.fmu._functions
        self.c_get = f["fmi2GetReal"]
        self.c_set = f["fmi2SetReal"]
        self.c_step = f["fmi2DoStep"]

    def fail(self, what: str, status=None) -> str:
        detail = "; ".join(m for m in self.messages if m) or "no message from the FMU"
        self.messages.clear()
        returned = f" ({FMI2_STATUS.get(status, status)})" if status is not None else ""
        return f"FMU instance {self.name!r} ({self.md.modelName}): {what} failed{returned}: {detail}"

    def error(self, what: str, status=None, variable=None, time=None) -> CoSimulationError:
        """The error of a failed call; with ``time`` when ``what`` already says when (it is not appended again)."""
        if status == FMI2_STATUS_FATAL:
            self.fatal = True
        return CoSimulationError(self.fail(what, status), instance=self.name, variable=variable, time=time)

    def names_of(self, vrs) -> str:
        by_vr = {v.valueReference: v.name for v in self.md.modelVariables}
        return ", ".join(by_vr.get(vr, str(vr)) for vr in vrs)


class _Transfer:
    """Values of some outputs of one instance copied to inputs of another."""

    def __init__(self, src: _Loaded, src_vrs, dst: _Loaded, dst_vrs):
        n = len(src_vrs)
        self.src, self.dst, self.n = src, dst, n
        self.src_vr = (ctypes.c_uint * n)(*src_vrs)
        self.dst_vr = (ctypes.c_uint * n)(*dst_vrs)
        self.buf = (ctypes.c_double * n)()

    def reads(self):
        """The get as a ready call (an FMI function with its arguments bound) and what to raise on its status."""
        return [_Ready(self.src, "fmi2GetReal of", self.src.c_get, self.src_vr, self.n, self.buf)]

    def writes(self):
        return [_Ready(self.dst, "fmi2SetReal of", self.dst.c_set, self.dst_vr, self.n, self.buf)]


class _Ready:
    """One FMI value call with every argument bound: ``call()`` runs it in C, no Python frame per call."""

    __slots__ = ("call", "x", "what", "fn", "comp", "vrs", "n", "buf", "sets")

    def __init__(self, x: _Loaded, what: str, fn, vrs, n, buf):
        self.call = functools.partial(fn, x.fmu.component, vrs, n, buf)
        self.x, self.what, self.vrs, self.n = x, what, vrs, n
        self.fn, self.comp, self.buf = fn, x.fmu.component, buf  # for orchestrator.native
        self.sets = fn is x.c_set

    def error(self, status) -> CoSimulationError:
        names = self.x.names_of(self.vrs)
        return self.x.error(f"{self.what} {names}", status, names if self.n == 1 else None)


def _run_calls(ready) -> None:
    for r in ready:
        status = r.call()
        if status > 1:
            raise r.error(status)


class _SignalWriter:
    """Inputs of one instance driven by a function of time, set at each communication point where their values change."""

    def __init__(self, x: _Loaded, vrs, positions, fn):
        self.x, self.positions, self.fn = x, positions, fn
        self.n = len(vrs)
        self.vrs = (ctypes.c_uint * self.n)(*vrs)
        self.buf = (ctypes.c_double * self.n)()
        self.last = None  # the values set last: an input holds its value until set again

    def picked(self, t: float) -> list:
        values = self.fn(t)
        return [values[pos] for pos in self.positions]

    def __call__(self, t: float) -> None:
        picked = self.picked(t)
        if picked == self.last:
            return
        self.buf[:] = picked
        status = self.x.c_set(self.x.fmu.component, self.vrs, self.n, self.buf)
        if status > 1:
            raise self.error(status)
        self.last = picked

    def error(self, status) -> CoSimulationError:
        return self.x.error(f"fmi2SetReal of the signal inputs {self.x.names_of(self.vrs)}", status)


class _CallMark:
    """The watchdog's slot ``[instance or phase, step]`` read from the marks the C loop writes before each call."""

    def __init__(self, mark, loaded, exchanging: str):
        self.mark, self.loaded, self.exchanging = mark, loaded, exchanging

    def __len__(self) -> int:
        return 2

    def __getitem__(self, i):
        if i == 0:
            return self.loaded[self.mark[2]] if self.mark[1] == native.FAILED_STEP else self.exchanging
        if i == 1:
            return self.mark[0]
        raise IndexError(i)


class _PairLoop(Exception):
    """Grouping the connections of an instance pair would make the pair wait for itself."""


def _pair(c: Connection):
    return _split(c.source, "source")[0], _split(c.target, "target")[0]


class _Staged:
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
            return [_Ready(src, "fmi2GetReal of", src.c_get, src_vr, n, view) for src, src_vr, _, _, n, view in self.blocks]
        return [_Ready(self.one, "fmi2GetReal of", self.one.c_get, self.one_vr, self.m, self.buf)]

    def writes(self):
        if self.gather:
            return [_Ready(self.one, "fmi2SetReal of", self.one.c_set, self.one_vr, self.m, self.buf)]
        return [_Ready(dst, "fmi2SetReal of", dst.c_set, dst_vr, n, view) for _, _, dst, dst_vr, n, view in self.blocks]


def _in_order(transfers) -> list:
    """The calls of the transfers with each read after the writes before it (dependency order)."""
    return [r for t in transfers for r in t.reads() + t.writes()]


def _all_at_once(transfers) -> list:
    """The calls of the transfers with every source read before any input is set (Jacobi)."""
    return [r for t in transfers for r in t.reads()] + [r for t in transfers for r in t.writes()]


class CoSimulation:
    """A wired system of FMU instances, ready to run."""

    def __init__(self, instances, connections, fixed_inputs=None, record=None, signals=None):
        """``signals``: list of (input refs, f) with f(t) -> one value per ref, set at every t_k."""
        self.instances = list(instances)
        self.connections = list(connections)
        self.fixed_inputs = dict(fixed_inputs or {})
        self.signals = [(list(refs), fn) for refs, fn in (signals or [])]
        self.record = record
        # what the run is doing, for the watchdog's messages (set again by each run)
        self._live = {"rows": 0, "times": None, "partial": None, "call": "instantiate"}
        self._slot = [None, -1]
        names = [i.name for i in self.instances]
        duplicates = {n for n in names if names.count(n) > 1}
        if duplicates:
            raise SystemError_(f"instance names must be unique, repeated: {sorted(duplicates)}")
        for inst in self.instances:
            if "." in inst.name:
                raise SystemError_(f"instance name {inst.name!r} must not contain '.'")
        self._descriptions = {}
        for inst in self.instances:
            key = str(Path(inst.fmu).resolve())
            if key not in self._descriptions:
                if not Path(key).exists():
                    raise SystemError_(f"instance {inst.name!r}: FMU file {inst.fmu} does not exist")
                check_archive(key)  # a corrupt or unsafe archive is an ArchiveError before anything reads it
                try:
                    self._descriptions[key] = read_model_description(key)
                except Exception as err:  # fmpy and lxml raise many kinds; all mean the same here
                    raise SystemError_(f"instance {inst.name!r}: {inst.fmu}: its modelDescription.xml cannot be read: {' '.join(str(err).split())}") from None
        self._check()

    # --- static checks ------------------------------------------------------
    def _md(self, inst: Instance):
        return self._descriptions[str(Path(inst.fmu).resolve())]

    def _check(self) -> None:
        by_name = {i.name: i for i in self.instances}
        variables = {i.name: {v.name: v for v in self._md(i).modelVariables} for i in self.instances}

        def lookup(ref: str, what: str, causality: str):
            inst, var = _split(ref, what)
            if inst not in by_name:
                raise SystemError_(f"{what} {ref!r}: no instance named {inst!r} (instances: {sorted(by_name)})")
            v = variables[inst].get(var)
            if v is None:
                raise SystemError_(f"{what} {ref!r}: {self._md(by_name[inst]).modelName} has no variable {var!r}")
            if v.causality != causality:
                raise SystemError_(f"{what} {ref!r} is {v.causality}, not {causality}")
            if v.type != "Real":
                raise SystemError_(f"{what} {ref!r} is of type {v.type}; only Real signals can be connected")
            return inst, var

        fed = {}
        for c in self.connections:
            lookup(c.source, "connection source", "output")
            lookup(c.target, "connection target", "input")
            if c.target in fed:
                raise SystemError_(f"input {c.target!r} is connected twice (from {fed[c.target]!r} and {c.source!r})")
            fed[c.target] = c.source
        for ref in self.fixed_inputs:
            lookup(ref, "fixed input", "input")
            if ref in fed:
                raise SystemError_(f"input {ref!r} is both connected (from {fed[ref]!r}) and fixed")
            fed[ref] = "a fixed value"
        for refs, _ in self.signals:
            for ref in refs:
                lookup(ref, "signal input", "input")
                if ref in fed:
                    raise SystemError_(f"input {ref!r} is driven twice (signal and {fed[ref]!r})")
                fed[ref] = "a signal"
        for inst in self.instances:
            for v in self._md(inst).modelVariables:
                ref = f"{inst.name}.{v.name}"
                if v.causality == "input" and ref not in fed:
                    raise SystemError_(f"input {ref!r} is not connected and has no fixed value")
            for pname in inst.parameters:
                v = variables[inst.name].get(pname)
                if v is None:
                    raise SystemError_(f"instance {inst.name!r}: {self._md(inst).modelName} has no parameter {pname!r}")
                if v.causality != "parameter":
                    raise SystemError_(f"instance {inst.name!r}: {pname!r} is {v.causality}, not a parameter")
        if self.record is not None:
            for ref in self.record:
                lookup(ref, "recorded variable", "output")
        self._order = self._dependency_order()

    def _dependency_order(self):
        """Connections sorted so that each is applied after those its source depends on."""
        deps = {}
        for inst in self.instances:
            md = self._md(inst)
            for unknown in md.outputs:
                d = unknown.dependencies
                deps[(inst.name, unknown.variable.name)] = (
                    None if d is None else {x.name for x in d if x.causality == "input"}
                )
        conns = self.connections
        feeding = {}  # (instance, input) -> connection index
        for i, c in enumerate(conns):
            feeding[_split(c.target, "target")] = i
        fed_inputs = {}  # instance -> its connected inputs
        for key in feeding:
            fed_inputs.setdefault(key[0], []).append(key)
        # An output that depends on every input of its instance (no dependency list) waits
        # for one shared node per instance, which waits for every connection feeding it:
        # O(connections) edges instead of O(connections^2) for a large sync FMU.
        before = {i: set() for i in range(len(conns))}
        for i, c in enumerate(conns):
            inst, var = _split(c.source, "source")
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
        # Level of a connection: 0 when nothing must precede it, else one more
        # than the deepest connection it waits for.  Connections of one level
        # are independent, so they are grouped by (source, target) instance
        # pair: one getReal and one setReal per pair and level.
        level = {}
        for i in order:
            deepest = max((level[j] for j in before[i]), default=-1)
            level[i] = deepest if not isinstance(i, int) else 1 + deepest
        order = [i for i in order if isinstance(i, int)]
        pair = {i: (_split(conns[i].source, "source")[0], _split(conns[i].target, "target")[0]) for i in order}
        first_seen = {}
        for i in order:
            first_seen.setdefault((level[i], pair[i]), len(first_seen))
        ordered = sorted(order, key=lambda i: (level[i], first_seen[(level[i], pair[i])]))
        self._levels = [level[i] for i in ordered]
        self._before = before
        return [conns[i] for i in ordered]

    # --- run ----------------------------------------------------------------
    def run(self, stop_time: float, step_size: float, master: str = "gauss-seidel", start_time: float = 0.0, progress=None,
            fmu_timeout: float | None = None, on_abandon=None, divergence_limit: float = ABSURD, sink=None) -> Results:
        """Run from ``start_time`` to ``stop_time`` with communication step ``step_size``.

        See the module docstring for what is raised when things go wrong.
        ``fmu_timeout`` [s]: end an FMU call that takes longer (None: no watchdog);
        ``on_abandon(error)``: called (from the watchdog's thread) before the process
        ends when a hung call cannot be interrupted; ``divergence_limit``: the
        largest magnitude a recorded output may take.

        Without a ``sink`` every row is kept in memory and returned in the
        Results.  With one (see :mod:`orchestrator.results`), the rows go to
        it: only the communication points it asks for are read, checked and
        handed over, and the returned Results carry the times of those rows,
        no values (``values`` is None) and the timings.
        """
        if master not in MASTERS:
            raise ValueError(f"master must be one of {MASTERS}, got {master!r}")
        if not (step_size > 0.0 and math.isfinite(step_size)):
            raise ValueError(f"step size must be a positive number, got {step_size!r}")
        if not (stop_time > start_time and math.isfinite(stop_time)):
            raise ValueError(f"stop time must be a finite number after the start time {start_time}, got {stop_time!r}")
        n_steps = int(round((stop_time - start_time) / step_size))
        if abs(start_time + n_steps * step_size - stop_time) > 1e-9 * max(1.0, abs(stop_time)):
            raise ValueError(f"stop time {stop_time} is not a whole number of steps of {step_size} from {start_time}")
        if n_steps > MAX_STEPS:
            raise ValueError(f"{n_steps:.3g} steps of {step_size:g} s to t = {stop_time:g} s: more than {MAX_STEPS:.0e}; use a larger step size")
        with stop_on_signals() as stop:
            if fmu_timeout is None:
                return self._run(stop_time, step_size, master, start_time, progress, stop, None, divergence_limit, n_steps, sink)
            watchdog = Watchdog(fmu_timeout, self._timeout_error, on_abandon)
            self._watchdog = watchdog
            with watchdog:
                return self._run(stop_time, step_size, master, start_time, progress, stop, watchdog, divergence_limit, n_steps, sink)

    def _timeout_error(self, slot, waited):
        """The error for a hung call (called by the watchdog's thread); partial results from the rows recorded so far."""
        what, k = slot
        state = self._live
        exchanging = isinstance(what, str) and "exchange" in what
        if not isinstance(what, _Loaded):  # between FMU calls of ours: a Python FMU's frame on the main thread says which one
            name = _python_fmu_on_main_thread()
            what = next((x for x in self._loaded_now if x.name == name), what)
        times = state.get("times")
        t = float(times[min(max(k, 0) + (1 if exchanging else 0), len(times) - 1)]) if times is not None else None
        doing = "fmi2GetReal/fmi2SetReal (the exchange of values)" if exchanging else state.get("call", "a call")
        call = f"FMU instance {what.name!r} ({what.md.modelName}): {doing}" if isinstance(what, _Loaded) else (what or "an FMU call")
        at = f" at t = {t:g} s" if t is not None else ""
        err = FmuTimeoutError(
            f"{call}{at} did not return within --fmu-timeout {self._watchdog.timeout:g} s (waited {waited:.1f} s); the run was ended",
            instance=what.name if isinstance(what, _Loaded) else None, time=t,
        )
        if state.get("pending") is not None:  # rows the C loop recorded in the block it is stuck in
            state["pending"]()
        rows = state.get("rows", 0)
        if rows and state.get("partial") is not None:
            err.partial = state["partial"](rows)
        return err

    @staticmethod
    def _take_rows(c_loop, out, times, live) -> None:
        """From the watchdog's thread, while the main thread hangs in the C loop: its rows so far, to the sink."""
        if not c_loop.lock.acquire(timeout=1.0):  # the main thread hangs while handing rows on: they are its
            return
        try:
            n = c_loop.n_rows.value
            if n:
                steps = c_loop.row_steps[:n]
                CoSimulation._hand_on(out, steps, times[steps], c_loop.rows[:n], live)
                c_loop.n_rows.value = 0
        finally:
            c_loop.lock.release()

    _loaded_now: list = []

    def _run(self, stop_time, step_size, master, start_time, progress, stop, watchdog, divergence_limit, n_steps, sink) -> Results:
        wall0 = _time.perf_counter()
        slot = self._slot = watchdog.slot if watchdog is not None else [None, -1]
        live = self._live = {"rows": 0, "times": None, "partial": None, "call": "instantiate"}
        rows = 0
        rec_names, times = [], None
        out, recorded, check = None, None, None
        phase_t = start_time
        try:
            slot[0] = "instantiation of the FMUs"
            loaded = self._instantiate()
        except (FmuTimeout, ForcedStop):
            raise self._stopped(stop, watchdog, None, start_time, "") from None
        except CoSimulationError:
            if stop.signum is not None or (watchdog is not None and watchdog.fired is not None):
                raise self._stopped(stop, watchdog, None, start_time, "") from None
            raise
        try:
            self._loaded_now = loaded
            live["call"] = "initialisation"
            slot[0] = "initialisation of the FMUs"
            self._initialise(loaded, start_time, stop_time)
            transfers = _in_order(self._staged_transfers(loaded))
            exchange = transfers if master == "gauss-seidel" else _all_at_once(self._transfers(loaded, self.connections))
            signals = self._signal_writers(loaded)
            rec_names, row, recorders = self._recorders(loaded)
            times = start_time + step_size * np.arange(n_steps + 1)
            out = sink if sink is not None else MemorySink()
            wanted = out.open(rec_names, times)
            record_at = np.ones(n_steps + 1, dtype=bool) if wanted is None else np.isin(np.arange(n_steps + 1), wanted)
            recorded = np.flatnonzero(record_at)
            check = DivergenceCheck(rec_names, step_size, divergence_limit)
            live.update(times=times, partial=lambda rows: self._partial(out, sink, recorded, times, rows, rec_names, wall0))
            _run_calls(transfers)
            if record_at[0]:
                _run_calls(recorders)
                out.write(0, float(times[0]), row)
            rows = live["rows"] = 1
            if record_at[0]:
                check(float(times[0]), row)
            live["call"] = "doStep"
            steppers = [(x, functools.partial(x.c_step, x.fmu.component)) for x in loaded]
            fmu_time = transfer_time = record_time = 0.0
            perf = _time.perf_counter
            t_list, record_list = times.tolist(), record_at.tolist()
            exchanging = "the exchange of values between the FMUs (fmi2GetReal/fmi2SetReal)"
            # the same calls from C, for blocks of steps
            c_loop = None
            if n_steps > 0 and (fn := native.load(release_gil=watchdog is not None)) is not None:
                c_loop = native.CLoop(fn, [(x.c_step, x.fmu.component) for x in loaded], signals, exchange, recorders, row, times,
                                      record_at.astype(np.uint8))
                if watchdog is not None:  # it samples the C loop's marks instead of this list
                    watchdog.slot = _CallMark(c_loop.mark, loaded, exchanging)
                    live["pending"] = lambda: self._take_rows(c_loop, out, times, live)
            loop0 = perf()
            k = 0
            block = 8  # steps per C call, adapted so that a call lasts about BLOCK_SECONDS (the latency of Ctrl-C)
            while c_loop is not None and k < n_steps:
                if stop.signum is not None:
                    break
                b0 = perf()
                k_end, (failed, index, status) = c_loop.run(k, min(n_steps, k + block), step_size)
                took = perf() - b0
                block = max(1, min(c_loop.block_rows, int(block * BLOCK_SECONDS / took) if took > 0.0 else c_loop.block_rows))
                with c_loop.lock:
                    n_rows = c_loop.n_rows.value  # (fewer than the loop recorded if the watchdog took some: it is ending the run)
                    if n_rows:
                        steps_done = c_loop.row_steps[:n_rows]
                        try:
                            self._block_out(out, check, steps_done, times[steps_done], c_loop.rows[:n_rows], live)
                        finally:
                            c_loop.n_rows.value = 0
                            rows = live["rows"]
                rows = live["rows"] = k_end + 1
                if failed == native.FAILED_STEP:
                    x = loaded[index]
                    t_k = phase_t = float(times[k_end])
                    raise x.error(f"doStep at t = {t_k:g} s", status, time=t_k)
                if failed != native.FAILED_NONE:
                    phase_t = float(times[k_end + 1])
                    calls = {native.FAILED_SIGNAL: signals, native.FAILED_EXCHANGE: exchange, native.FAILED_RECORD: recorders}[failed]
                    raise calls[index].error(status)
                if progress is not None:
                    progress(k_end, n_steps)
                k = k_end
                phase_t = float(times[k])
            if c_loop is not None:
                fmu_time, transfer_time, record_time = c_loop.spent
                if watchdog is not None:
                    watchdog.slot = slot
            for k in range(n_steps if c_loop is None else 0):
                if stop.signum is not None:
                    break
                t_k = phase_t = t_list[k]
                slot[1] = k
                t0 = perf()
                for x, step in steppers:
                    slot[0] = x
                    status = step(t_k, step_size, fmi2True)
                    if status > 1:
                        raise x.error(f"doStep at t = {t_k:g} s", status, time=t_k)
                t1 = perf()
                fmu_time += t1 - t0
                phase_t = t_list[k + 1]
                slot[0] = exchanging
                for write_signal in signals:
                    write_signal(phase_t)
                _run_calls(exchange)
                t2 = perf()
                transfer_time += t2 - t1
                if record_list[k + 1]:
                    _run_calls(recorders)
                    out.write(k + 1, phase_t, row)
                    rows = live["rows"] = k + 2
                    check(phase_t, row)
                    record_time += perf() - t2
                rows = live["rows"] = k + 2
                if progress is not None and (k & 63) == 0:
                    progress(k + 1, n_steps)
            loop_time = perf() - loop0
            if stop.signum is not None:
                raise RunInterrupted(stop.signum, self._partial(out, sink, recorded, times, rows, rec_names, wall0), float(times[rows - 1]))
            slot[0] = "terminate"
            self._terminate(loaded)
        except CoSimulationError as err:
            rows = live["rows"]  # (the C loop's watchdog may have handed on rows since)
            self._free(loaded)
            if stop.signum is not None or (watchdog is not None and watchdog.fired is not None):
                raise self._stopped(stop, watchdog, self._partial(out, sink, recorded, times, rows, rec_names, wall0), phase_t, str(err)) from None
            if err.time is None:
                err.time = phase_t
                err.args = (f"{err} (at t = {phase_t:g} s)",)
            if not isinstance(err, DivergenceError) and check is not None:
                err.args = (str(err) + check.growth_hint(),)
            err.partial = self._partial(out, sink, recorded, times, rows, rec_names, wall0)
            raise err from None
        except (FmuTimeout, ForcedStop):
            rows = live["rows"]
            self._free(loaded)
            raise self._stopped(stop, watchdog, self._partial(out, sink, recorded, times, rows, rec_names, wall0), phase_t, "") from None
        except BaseException:
            self._free(loaded)
            raise
        self._free(loaded)
        kept_times, kept_values = self._kept(out, sink, recorded, times, n_steps + 1)
        return Results(rec_names, kept_times, kept_values, _time.perf_counter() - wall0, fmu_time, n_steps, transfer_time, record_time,
                       loop_time)

    @staticmethod
    def _block_out(out, check, steps, ts, block, live):
        """Rows a block of the C loop recorded: to the sink and through the check, as the Python loop passes them."""
        bad = check.rows(ts, block)
        m = len(ts) if bad is None else bad[0] + 1  # a diverged row is written, then reported
        CoSimulation._hand_on(out, steps[:m], ts[:m], block[:m], live)
        if bad is not None:
            raise bad[1]

    @staticmethod
    def _hand_on(out, steps, ts, block, live):
        """Rows to the sink (as a block if it takes blocks), and ``live["rows"]`` past the last one it got."""
        write_block = getattr(out, "write_block", None)
        if write_block is not None:
            write_block(steps, ts, block)
        else:
            for j in range(len(ts)):
                out.write(int(steps[j]), float(ts[j]), block[j])
                live["rows"] = int(steps[j]) + 1
        live["rows"] = int(steps[-1]) + 1

    @staticmethod
    def _kept(out, sink, recorded, times, rows):
        """(times, values) of the rows recorded among the first ``rows`` communication points."""
        if sink is None:
            return out.kept()
        return times[recorded[recorded < rows]], None

    @classmethod
    def _partial(cls, out, sink, recorded, times, rows, names, wall0):
        """The rows recorded among the first ``rows`` communication points (with a sink: their times only)."""
        if not rows or out is None:
            return None
        kept_times, kept_values = cls._kept(out, sink, recorded, times, rows)
        return Results(names, kept_times.copy(), None if kept_values is None else kept_values.copy(), _time.perf_counter() - wall0, 0.0, rows - 1)

    @staticmethod
    def _stopped(stop, watchdog, partial, t, detail):
        """The exception for a run ended by a signal or by the watchdog (whatever the FMU made of it)."""
        if stop.signum is not None:
            return RunInterrupted(stop.signum, partial, float(partial.time[-1]) if partial is not None else None)
        err = watchdog.fired if watchdog is not None and watchdog.fired is not None else FmuTimeoutError(f"an FMU call timed out at t = {t:g} s")
        err.partial = partial
        return err
    def _instantiate(self):
        """Instantiate every FMU, with Python's cyclic garbage collector held off.

        Each pythonfmu instance creates a few hundred Python objects (its
        variables, getters, setters), and the collector's full passes over
        them made instantiation quadratic in the fleet size (6.2 s against
        2.5 s for 513 FMUs).  The objects of the instances are then frozen
        (``gc.freeze``: left out of later passes, which also spares the
        stepping loop) until :meth:`_free`; not when someone else froze
        objects before (their freeze is theirs to undo).
        """
        enabled = gc.isenabled()
        gc.disable()
        try:
            loaded = self._instantiate_all()
            self._froze = gc.get_freeze_count() == 0
            if self._froze:
                gc.freeze()
            return loaded
        finally:
            if enabled:
                gc.enable()

    def _instantiate_all(self):
        unzipped = {}
        first = {}  # FMU file -> its first loaded instance
        loaded = []
        try:
            for inst in self.instances:
                key = str(Path(inst.fmu).resolve())
                if key not in unzipped:
                    unzipped[key] = _extract(key)
                x = _Loaded(inst, unzipped[key], self._descriptions[key], first.get(key))
                first.setdefault(key, x)
                self._live["call"] = "instantiate"
                self._slot[0] = x
                try:
                    x.fmu.instantiate(callbacks=x._callbacks, loggingOn=True)
                except Exception:
                    raise x.error("instantiate") from None
                loaded.append(x)
        except BaseException:
            self._free(loaded)
            raise
        return loaded

    def _enter_initialisation(self, x: _Loaded, inst: Instance, start_time, stop_time) -> None:
        """One instance's parameters (Real, Integer, String), setupExperiment, enterInitializationMode."""
        reals, ints, strings = [], [], []
        for pname, value in inst.parameters.items():
            v = x.vars[pname]
            kind = ints if v.type in ("Integer", "Enumeration") else strings if v.type == "String" else reals
            kind.append((v.valueReference, value))
        if reals:
            self._call(x, "set parameters", x.fmu.setReal, [vr for vr, _ in reals], [float(val) for _, val in reals])
        if ints:
            self._call(x, "set parameters", x.fmu.setInteger, [vr for vr, _ in ints], [int(val) for _, val in ints])
        if strings:
            self._call(x, "set parameters", x.fmu.setString, [vr for vr, _ in strings], [str(val) for _, val in strings])
        self._call(x, "setupExperiment", x.fmu.setupExperiment, None, start_time, stop_time)
        self._call(x, "enterInitializationMode", x.fmu.enterInitializationMode)

    def _initialise(self, loaded, start_time, stop_time):
        by_name = {x.name: x for x in loaded}
        for inst in self.instances:
            self._enter_initialisation(by_name[inst.name], inst, start_time, stop_time)
        for ref, value in self.fixed_inputs.items():
            inst, var = _split(ref, "fixed input")
            x = by_name[inst]
            self._call(x, f"set {ref}", x.fmu.setReal, [x.vars[var].valueReference], [float(value)])
        for write_signal in self._signal_writers(loaded):
            write_signal(start_time)
        _run_calls(_in_order(self._staged_transfers(loaded)))
        for x in loaded:
            self._call(x, "exitInitializationMode", x.fmu.exitInitializationMode)

    def _call(self, x: _Loaded, what: str, fn, *args):
        self._live["call"] = what
        self._slot[0] = x
        try:
            fn(*args)
        except FMICallException as err:
            raise x.error(what, err.status) from None
        except Exception:
            raise x.error(what) from None

    def _transfers(self, loaded, connections):
        by_name = {x.name: x for x in loaded}
        groups = []
        for c in connections:
            si, sv = _split(c.source, "source")
            ti, tv = _split(c.target, "target")
            if groups and groups[-1][0] == si and groups[-1][2] == ti:
                groups[-1][1].append(by_name[si].vars[sv].valueReference)
                groups[-1][3].append(by_name[ti].vars[tv].valueReference)
            else:
                groups.append((si, [by_name[si].vars[sv].valueReference], ti, [by_name[ti].vars[tv].valueReference]))
        return [_Transfer(by_name[si], svr, by_name[ti], tvr) for si, svr, ti, tvr in groups]

    def _staged_transfers(self, loaded):
        """The dependency-ordered transfers, with fewer FMI calls where a level allows it.

        Connections of one level are independent (no read of a level
        depends on a write of the same level), so within a level the inputs
        of one target fed by several sources that feed nothing else there
        are set in one fmi2SetReal (a gather: e.g. every controller's xi into
        the sync FMU), and the outputs of one source read by several targets
        fed by nothing else there are got in one fmi2GetReal (a scatter: the
        sync FMU's u_d to every controller).  Other connections move per
        (source, target) pair, as :meth:`_transfers` does.
        """
        by_name = {x.name: x for x in loaded}
        stages = []
        k = 0
        order, levels = self._order, self._levels
        pair_level = self._pair_levels()
        if pair_level is not None:  # every connection of an instance pair at one level: fewer, larger calls
            key = {id(c): pair_level[_pair(c)] for c in order}
            order = sorted(order, key=lambda c: key[id(c)])
            levels = [key[id(c)] for c in order]
        while k < len(order):
            j = k
            while j < len(order) and levels[j] == levels[k]:
                j += 1
            stages += self._level_stages(by_name, order[k:j])
            k = j
        return stages

    def _pair_levels(self):
        """Levels of (source, target) instance pairs, each pair's connections moved together; None if that makes a loop.

        A connection may be applied later in the step than its own level
        (e.g. a controller's xi, which depends on nothing, together with its
        rate xi_dot, which waits for the vehicle state): what it reads does
        not change meanwhile, since its source output depends on none of
        the inputs set in between.  When grouping a pair would make it wait
        for itself, the per-connection levels stay.
        """
        deps = {}
        shared = {}  # the pairs behind each shared "every input of an instance" node, computed once
        for i, needs in self._before.items():
            if not isinstance(i, int):
                continue
            g = _pair(self.connections[i])
            into = deps.setdefault(g, set())
            for j in needs:
                if isinstance(j, int):
                    into.add(_pair(self.connections[j]))
                else:
                    if j not in shared:
                        shared[j] = {_pair(self.connections[m]) for m in self._before[j]}
                    into |= shared[j]
        level, visiting = {}, set()

        def visit(g):
            if g not in level:
                if g in visiting:
                    raise _PairLoop
                visiting.add(g)
                level[g] = 1 + max((visit(h) for h in deps.get(g, ())), default=-1)
                visiting.discard(g)
            return level[g]

        try:
            for c in self.connections:
                visit(_pair(c))
        except _PairLoop:
            return None
        return level

    @staticmethod
    def _level_stages(by_name, conns):
        ends = [(_split(c.source, "source"), _split(c.target, "target")) for c in conns]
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
            stages.append(_Transfer(*blocks[0]) if len(blocks) == 1 else _Staged(blocks, gather=len(gather) > 1 and si in gather))
        # Gathers first: a many-input FMU (the sync) gets all of this level's
        # inputs before any of its outputs is read here, so it refreshes once.
        return sorted(stages, key=lambda st: not (isinstance(st, _Staged) and st.gather))

    def _signal_writers(self, loaded):
        by_name = {x.name: x for x in loaded}
        writers = []
        for refs, fn in self.signals:
            groups = {}
            for pos, ref in enumerate(refs):
                inst, var = _split(ref, "signal input")
                groups.setdefault(inst, []).append((pos, by_name[inst].vars[var].valueReference))
            for inst, items in groups.items():
                writers.append(_SignalWriter(by_name[inst], [vr for _, vr in items], [pos for pos, _ in items], fn))
        return writers

    def _recorders(self, loaded):
        """The recorded outputs: their names, a row buffer, and one fmi2GetReal per instance that writes into that row."""
        names, outs_of = [], []
        wanted = None if self.record is None else set(self.record)
        for x in loaded:
            outs = [v for v in x.md.modelVariables if v.causality == "output" and v.type == "Real"]
            if wanted is not None:
                outs = [v for v in outs if f"{x.name}.{v.name}" in wanted]
            if outs:
                outs_of.append((x, outs, len(names)))
                names.extend(f"{x.name}.{v.name}" for v in outs)
        row = np.empty(len(names))
        recorders = []
        for x, outs, start in outs_of:
            n = len(outs)
            vrs = (ctypes.c_uint * n)(*[v.valueReference for v in outs])
            into = (ctypes.c_double * n).from_buffer(row, 8 * start)  # the FMU writes into the row
            recorders.append(_Ready(x, "fmi2GetReal of the recorded outputs", x.c_get, vrs, n, into))
        return names, row, recorders

    @staticmethod
    def _terminate(loaded):
        for x in loaded:
            try:
                x.fmu.terminate()
            except FMICallException as err:
                raise x.error("terminate", err.status) from None
            except Exception:
                raise x.error("terminate") from None

    def _free(self, loaded):
        # fmi2FreeInstance only: fmpy's freeInstance() also unloads the shared
        # library, and unloading a pythonfmu binary inside a Python process
        # corrupts the heap now and then (seen here as "corrupted
        # double-linked list" at exit).  The libraries stay loaded, once per
        # extracted FMU (see _extract).
        # After fmi2Fatal no function of any instance of that FMU may be called
        # (FMI 2.0, section 2.1.3); pythonfmu 0.7 indeed corrupts the heap when
        # an instance whose Python code raised is freed (a segmentation fault
        # at the next garbage collection): those instances are left alone.
        fatal = {x.md.guid for x in loaded if x.fatal}
        for x in loaded:
            if x.md.guid in fatal:
                continue
            try:
                x.fmu.fmi2FreeInstance(x.fmu.component)
            except Exception:
                pass
        if getattr(self, "_froze", False):  # see _instantiate
            self._froze = False
            gc.unfreeze()
