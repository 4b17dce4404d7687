"""The execution: the instances of a wired system, from their model descriptions to fmi2FreeInstance.

An :class:`Execution` owns the instances and the wiring (:mod:`auvsync_orchestrator.fmus.wiring`):
it reads and checks the model descriptions, loads and instantiates the
FMUs (:class:`~.calls.Loaded`), initialises them - parameters set,
initialisation mode entered, inputs resolved in dependency order,
initialisation mode left - and terminates and frees them.  An algorithm
(:mod:`.algorithms`) then decides who steps when and moves the values.
"""

from __future__ import annotations

import gc
from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from ..fmus.archive import check_archive, extract_fmu
from ..fmus.system import Instance
from ..fmus.wiring import SystemError_, Wiring, split
from . import transfers
from .calls import Loaded, run_calls
from .fmi3 import ArrayView, is_fmi3
from .manipulators import signal_writers
from .reuse import current_pool

_EXTRACTED: dict = {}


def extract(fmu: str) -> str:
    """Unzip an FMU once per process and file version, so its binary is loaded once."""
    st = Path(fmu).stat()
    key = (fmu, st.st_mtime_ns, st.st_size)
    if key not in _EXTRACTED:
        _EXTRACTED[key] = extract_fmu(fmu)
    return _EXTRACTED[key]


#: (FMU file, size, modification time) -> its model description, read once per process and file version (as extract)
_DESCRIPTIONS: dict = {}


def _read_descriptions(instances) -> dict:
    """The model description of each FMU file (resolved path -> description), each archive checked first."""
    descriptions = {}
    for inst in instances:
        key = str(Path(inst.fmu).resolve())
        if key not in descriptions:
            if not Path(key).exists():
                raise SystemError_(f"instance {inst.name!r}: FMU file {inst.fmu} does not exist")
            st = Path(key).stat()
            version = (key, st.st_size, st.st_mtime_ns)
            if version not in _DESCRIPTIONS:
                _DESCRIPTIONS[version] = _read_description(inst, key)
            descriptions[key] = _DESCRIPTIONS[version]
    return descriptions


def _read_description(inst, key: str):
    check_archive(key)  # a corrupt or unsafe archive is an ArchiveError before anything reads it
    try:
        md = read_model_description(key)
    except Exception as err:  # fmpy and lxml raise many kinds; all mean the same here
        raise SystemError_(f"instance {inst.name!r}: {inst.fmu}: its modelDescription.xml cannot be read: {' '.join(str(err).split())}") from None
    return ArrayView(md, key) if is_fmi3(md) else md  # FMI 3: arrays seen element by element


class Execution:
    """A wired system of FMU instances, checked: its instances' life from instantiation to release.

    ``signals``: list of (input refs, f) with f(t) -> one value per ref, set
    at every t_k (:mod:`.manipulators`); ``record``: the outputs to record
    (None: every Real output).
    """

    def __init__(self, instances, connections, fixed_inputs=None, record=None, signals=None):
        self.instances = list(instances)
        self.connections = list(connections)
        self.fixed_inputs = dict(fixed_inputs or {})
        self.signals = [(list(refs), fn) for refs, fn in (signals or [])]
        self.record = record
        #: what the run is doing, for the watchdog's messages (set again by each run), and its slot [instance or phase, step]
        self.live = {"rows": 0, "times": None, "partial": None, "call": "instantiate"}
        self.slot = [None, -1]
        names = [i.name for i in self.instances]
        duplicates = {n for n in names if names.count(n) > 1}
        if duplicates:
            raise SystemError_(f"instance names must be unique, repeated: {sorted(duplicates)}")
        for inst in self.instances:
            if "." in inst.name:
                raise SystemError_(f"instance name {inst.name!r} must not contain '.'")
        self._descriptions = _read_descriptions(self.instances)
        self._resolved: dict = {}  # an instance's FMU path -> its resolved path, the key of its description
        self.wiring = Wiring(self.instances, self.connections, self.fixed_inputs, self.signals, self.record, self.md)

    def md(self, inst: Instance):
        """The model description of an instance's FMU (its path resolved once per Execution: the wiring asks often)."""
        key = self._resolved.get(inst.fmu)
        if key is None:
            key = self._resolved[inst.fmu] = str(Path(inst.fmu).resolve())
        return self._descriptions[key]

    # --- instances ------------------------------------------------------------
    def instantiate(self):
        """Instantiate every FMU, with Python's cyclic garbage collector held off.

        Each pythonfmu instance creates a few hundred Python objects (its
        variables, getters, setters), and the collector's full passes over
        them made instantiation quadratic in the fleet size (6.2 s against
        2.5 s for 513 FMUs).  The objects of the instances are then frozen
        (``gc.freeze``: left out of later passes, which also spares the
        stepping loop) until :meth:`free`; not when someone else froze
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
        pool = current_pool()
        try:
            for inst in self.instances:
                key = str(Path(inst.fmu).resolve())
                if key not in unzipped:
                    unzipped[key] = extract(key)
                x = self._reset_from_pool(inst, key)
                if x is None:
                    x = Loaded(inst, unzipped[key], self._descriptions[key], first.get(key))
                    self.live["call"] = "instantiate"
                    self.slot[0] = x
                    try:
                        x.fmu.instantiate(callbacks=x._callbacks, loggingOn=True)
                    except Exception:
                        raise x.error("instantiate") from None
                    if pool is not None:
                        pool.created += 1
                first.setdefault(key, x)
                x.fmu_file = key
                loaded.append(x)
        except BaseException:
            self.free(loaded)
            raise
        return loaded

    def _reset_from_pool(self, inst: Instance, key: str):
        """An instance of the pool (:mod:`.reuse`) reset for this run, or None (none there, or no pool)."""
        pool = current_pool()
        x = None if pool is None else pool.take(key, inst.name)
        if x is None:
            return None
        x.messages.clear()
        x.terminated = False
        self.live["call"] = "reset"
        self.slot[0] = x
        try:
            x.fmu.reset()
        except Exception:
            x.fatal = True  # (an instance that cannot be reset is not called again)
            raise x.error("reset") from None
        pool.reused += 1
        return x

    def enter_initialisation(self, x: Loaded, inst: Instance, start_time, stop_time) -> None:
        """One instance's parameters (Real, Integer, String), setupExperiment, enterInitializationMode."""
        reals, ints, strings = [], [], []
        for pname, value in inst.parameters.items():
            v = x.vars[pname]
            kind = ints if v.type in ("Integer", "Enumeration") else strings if v.type == "String" else reals
            kind.append((v.valueReference, value))
        if reals:
            self.call(x, "set parameters", x.fmu.setReal, [vr for vr, _ in reals], [float(val) for _, val in reals])
        if ints:
            self.call(x, "set parameters", x.fmu.setInteger, [vr for vr, _ in ints], [int(val) for _, val in ints])
        if strings:
            self.call(x, "set parameters", x.fmu.setString, [vr for vr, _ in strings], [str(val) for _, val in strings])
        self.call(x, "setupExperiment", x.fmu.setupExperiment, None, start_time, stop_time)
        self.call(x, "enterInitializationMode", x.fmu.enterInitializationMode)

    def set_fixed(self, x: Loaded, ref: str, value) -> None:
        """A fixed input's value (in initialisation mode)."""
        var = split(ref, "fixed input")[1]
        self.call(x, f"set {ref}", x.fmu.setReal, [x.vars[var].valueReference], [float(value)])

    def initialise(self, loaded, start_time, stop_time) -> None:
        """Parameters, initialisation mode, fixed inputs and signals, the connections in dependency order, its end."""
        by_name = {x.name: x for x in loaded}
        for inst in self.instances:
            self.enter_initialisation(by_name[inst.name], inst, start_time, stop_time)
        for ref, value in self.fixed_inputs.items():
            self.set_fixed(by_name[split(ref, "fixed input")[0]], ref, value)
        for write_signal in signal_writers(loaded, self.signals):
            write_signal(start_time)
        run_calls(transfers.in_order(self.staged_transfers(loaded)))
        for x in loaded:
            self.call(x, "exitInitializationMode", x.fmu.exitInitializationMode)

    def call(self, x: Loaded, what: str, fn, *args) -> None:
        """One fmpy call of an instance, marked for the watchdog; a failure is its :class:`CoSimulationError`."""
        self.live["call"] = what
        self.slot[0] = x
        try:
            fn(*args)
        except FMICallException as err:
            raise x.error(what, err.status) from None
        except Exception:
            raise x.error(what) from None

    @staticmethod
    def terminate(loaded) -> None:
        for x in loaded:
            try:
                x.fmu.terminate()
            except FMICallException as err:
                raise x.error("terminate", err.status) from None
            except Exception:
                raise x.error("terminate") from None
            x.terminated = True

    def free(self, loaded) -> None:
        """fmi2FreeInstance of every instance that may still be called; the garbage collector's freeze undone."""
        # fmi2FreeInstance only: fmpy's freeInstance() also unloads the shared
        # library, and unloading a pythonfmu binary inside a Python process
        # corrupts the heap now and then (seen here as "corrupted
        # double-linked list" at exit).  The libraries stay loaded, once per
        # extracted FMU (see extract).
        # After fmi2Fatal no function of any instance of that FMU may be called
        # (FMI 2.0, section 2.1.3); pythonfmu 0.7 indeed corrupts the heap when
        # an instance whose Python code raised is freed (a segmentation fault
        # at the next garbage collection): those instances are left alone.
        # In a pool (:mod:`.reuse`) an instance that terminated cleanly is kept for the next run instead.
        fatal = {x.md.guid for x in loaded if x.fatal}
        pool = current_pool()
        for x in loaded:
            if x.md.guid in fatal:
                continue
            if pool is not None and getattr(x, "terminated", False) and pool.give(x.fmu_file, x):
                continue
            try:
                x.fmu.fmi2FreeInstance(x.fmu.component)
            except Exception:
                pass
        if getattr(self, "_froze", False):  # see instantiate
            self._froze = False
            gc.unfreeze()

    # --- the values between instances ----------------------------------------
    def pairwise_transfers(self, loaded, connections) -> list:
        """One transfer per run of consecutive connections of an instance pair (:func:`.transfers.pairwise`)."""
        return transfers.pairwise(loaded, connections)

    def staged_transfers(self, loaded) -> list:
        """The dependency-ordered transfers, with fewer FMI calls where a level allows it (:func:`.transfers.staged`)."""
        return transfers.staged(loaded, self.wiring)
