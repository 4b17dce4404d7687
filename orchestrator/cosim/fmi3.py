"""FMI 3.0 instances in the master: array variables seen element by element, FMI calls with the FMI 2 calls' shape.

The master's wiring, transfers and recording name scalar variables
(``sync.xi_3``) and move them with calls shaped as FMI 2's
``fmi2GetReal(c, vrs, nvr, values)``.  An FMI 3 FMU is fitted to that here,
with no change to the wiring:

* :class:`ArrayView` is the FMU's model description as the master reads
  an FMI 2 one: every element of an array variable is a variable of its
  own, named by the FMU's ``resources/arrays.json`` (the FMI 2 name of the
  element, ``xi_3`` for element 3 of ``xi``: see
  :mod:`auvsync_orchestrator.fmus.fmi3`), else ``xi[3]`` (FMI 3's structured
  naming, 1-based); each element has a value reference of the view's own.
  An element output depends on every element of what its array depends on.
  Output arrays of one length are listed element-wise interleaved (element 1
  of each, then element 2 ...), as the FMI 2 FMU declares them.
* :class:`Instance3` holds fmpy's ``FMU3Slave`` and makes the calls:
  a get of some elements gets their arrays (``fmi3GetFloat64`` with
  ``nValues``) and picks the elements; a set of some elements sets their
  whole arrays, the other elements at the values last set (kept here per
  variable, shared by every set of it, read from the FMU when first
  needed); ``fmi3DoStep`` with its out arguments.  Each distinct list of
  elements is planned once.

The master's Python loop calls these; its C loop (:mod:`.native`) makes
the same FMI 3 calls itself, from the plans and kept values here
(:meth:`Instance3.native_plan`), so either loop gives the same calls.

May import: fmpy and :mod:`.prototypes` only.
"""

from __future__ import annotations

import ctypes
import json
import zipfile
from operator import itemgetter

from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64, fmi3LogMessageCallback

from .prototypes import SharedPrototypes

#: the FMI 3 types the master moves, as the FMI 2 type names the wiring and the execution use
TYPES = {"Float64": "Real", "Int32": "Integer", "Int64": "Integer", "Enumeration": "Enumeration", "String": "String",
         "Boolean": "Boolean"}
#: the call kind of each FMI 3 type: an Enumeration is moved as Int64 (FMI 3.0, 2.4.7.2)
_CALL_KINDS = {"Float64": "Real", "Int32": "Integer", "Int64": "Int64", "Enumeration": "Int64"}
#: call kind -> (ctypes type, get function, set function)
_CALLS = {"Real": (ctypes.c_double, "fmi3GetFloat64", "fmi3SetFloat64"), "Integer": (ctypes.c_int32, "fmi3GetInt32", "fmi3SetInt32"),
          "Int64": (ctypes.c_int64, "fmi3GetInt64", "fmi3SetInt64")}
ARRAYS_RESOURCE = "resources/arrays.json"

def is_fmi3(md) -> bool:
    return str(md.fmiVersion).startswith("3")


class FMU3SharedPrototypes(SharedPrototypes, FMU3Slave):
    """fmpy's FMU3Slave, the FMI function prototypes built once per shared library (:mod:`.prototypes`)."""


class Element:
    """One scalar of an FMI 3 model description as the master sees it: a scalar variable, or one element of an array."""

    __slots__ = ("name", "causality", "variability", "type", "kind", "valueReference", "description", "unit", "variable", "index",
                 "size")

    def __init__(self, name, variable, index, size, value_reference):
        self.name, self.variable, self.index, self.size = name, variable, index, size
        self.causality, self.variability, self.description = variable.causality, variable.variability, variable.description
        self.type = TYPES.get(variable.type, variable.type)
        #: how it is moved: "Real", "Integer" (Int32) or "Int64" (Int64 and Enumeration)
        self.kind = _CALL_KINDS.get(variable.type)
        self.unit = getattr(variable, "unit", None)
        self.valueReference = value_reference


class Unknown:
    __slots__ = ("variable", "dependencies")

    def __init__(self, variable, dependencies):
        self.variable, self.dependencies = variable, dependencies


def _size(variable, by_vr) -> int:
    n = 1
    for d in getattr(variable, "dimensions", None) or ():
        if d.start is not None:
            n *= int(d.start)
        else:  # a structural parameter
            n *= int(by_vr[d.valueReference].start)
    return n


def read_arrays(fmu_path) -> dict:
    """The FMU's ``resources/arrays.json`` (array name -> pattern of its elements' names), or {}."""
    try:
        with zipfile.ZipFile(fmu_path) as z:
            return json.loads(z.read(ARRAYS_RESOURCE).decode())
    except (KeyError, OSError, ValueError, zipfile.BadZipFile):
        return {}


class ArrayView:
    """An FMI 3 model description with every array element a variable (see the module)."""

    fmi3 = True

    def __init__(self, md, fmu_path):
        self.md3 = md
        self.fmiVersion = md.fmiVersion
        self.guid = md.guid  # (fmpy reads instantiationToken into guid)
        self.modelName = md.modelName
        self.coSimulation = md.coSimulation
        patterns = read_arrays(fmu_path)
        by_vr = {v.valueReference: v for v in md.modelVariables}
        self.elements_of = {}  # FMI 3 variable name -> its Elements
        plain, outputs = [], []
        for v in md.modelVariables:
            if v.causality == "independent":
                continue
            n = _size(v, by_vr)
            arrayed = bool(getattr(v, "dimensions", None))
            pattern = patterns.get(v.name, v.name + "[{i}]") if arrayed else None
            els = [Element(pattern.replace("{i}", str(i + 1)) if arrayed else v.name, v, i, n, 0) for i in range(n)]
            self.elements_of[v.name] = els
            (outputs if v.causality == "output" else plain).append(els)
        ordered = [e for els in plain for e in els] + _interleaved(outputs)
        for vr, e in enumerate(ordered):
            e.valueReference = vr
        self.modelVariables = ordered
        self.outputs = []
        for unknown in md.outputs:
            deps = None if unknown.dependencies is None else [e for d in unknown.dependencies for e in self.elements_of.get(d.name, ())]
            self.outputs += [Unknown(e, deps) for e in self.elements_of[unknown.variable.name]]


def _interleaved(arrays) -> list:
    """Runs of consecutive arrays of one length, element-wise interleaved; scalars as they come."""
    out, run = [], []

    def flush():
        out.extend(e for group in zip(*run) for e in group)
        run.clear()

    for els in arrays:
        if run and len(els) != len(run[0]):
            flush()
        run.append(els)
    if run:
        flush()
    return out


class _Plan:
    """One list of elements of one kind: the FMI 3 value references of their variables and where each element sits."""

    __slots__ = ("vrs", "nvr", "raw", "n_values", "spans", "picks", "pick", "c_picks", "shadows", "c_spans")

    def __init__(self, elements, ctype):
        seen, spans, offset = {}, [], 0
        for e in elements:
            vr = e.variable.valueReference
            if vr not in seen:
                seen[vr] = offset
                spans.append((vr, offset, e.size))
                offset += e.size
        self.spans = spans
        self.vrs = (ctypes.c_uint32 * len(spans))(*[vr for vr, _, _ in spans])
        self.nvr = len(spans)
        self.n_values = offset
        self.raw = (ctype * offset)()
        self.picks = [seen[e.variable.valueReference] + e.index for e in elements]
        self.pick = itemgetter(*self.picks) if len(self.picks) > 1 else None
        self.c_picks = (ctypes.c_size_t * len(self.picks))(*self.picks)  # for the C loop (auvsync_orchestrator.cosim.native)
        self.shadows, self.c_spans = [], None  # a set's: the values each variable was last set to (Instance3._shadow_of)

    def keep(self, shadows) -> None:
        """A set plan's shadows (one per span), and their table for the C loop: (address, offset, size) each."""
        self.shadows = shadows
        self.c_spans = (Span * len(shadows))(*[Span(ctypes.addressof(sh), off, size)
                                               for sh, (_, off, size) in zip(shadows, self.spans)])


class Span(ctypes.Structure):
    """One variable of a set for the C loop: where its values are kept, where they go in the call's buffer."""

    _fields_ = [("shadow", ctypes.c_void_p), ("offset", ctypes.c_size_t), ("size", ctypes.c_size_t)]


class Instance3:
    """fmpy's FMU3Slave behind the FMI 2 shaped calls the master makes (see the module)."""

    fmi = 3

    def __init__(self, view: ArrayView, unzip_dir: str, instance_name: str, messages: list):
        self.view = view
        self.messages = messages
        self.fmu = FMU3SharedPrototypes(guid=view.guid, unzipDirectory=unzip_dir,
                                        modelIdentifier=view.coSimulation.modelIdentifier, instanceName=instance_name)
        self.by_vr = {e.valueReference: e for e in view.modelVariables}
        f = self.fmu._functions
        self._get = {kind: f[get] for kind, (_, get, _) in _CALLS.items()}
        self._set = {kind: f[set_] for kind, (_, _, set_) in _CALLS.items()}
        self._step = f["fmi3DoStep"]
        self._plans = {}  # (kind, "get"/"set", id of the vrs buffer or tuple) -> (the key object, plan)
        self._shadow = {}  # (kind, FMI 3 value reference) -> the values it was last set to (a ctypes array)
        self._experiment = (None, 0.0, None)
        self._out = (fmi3Boolean(), fmi3Boolean(), fmi3Boolean(), fmi3Float64())
        self._out_refs = tuple(ctypes.byref(o) for o in self._out)

    @property
    def component(self):
        return self.fmu.component

    # --- life cycle (what auvsync_orchestrator.cosim.execution calls on an FMI 2 fmpy instance) ----------
    def instantiate(self, callbacks=None, loggingOn=True):
        def log(env, status, category, message):
            self.messages.append(message.decode("utf-8", "replace") if message else "")

        self._logger = fmi3LogMessageCallback(log)
        self.fmu.instantiate(loggingOn=loggingOn, logMessage=self._logger)

    def setupExperiment(self, tolerance=None, startTime=0.0, stopTime=None):
        self._experiment = (tolerance, startTime, stopTime)

    def enterInitializationMode(self):
        tolerance, start, stop = self._experiment
        self.fmu.enterInitializationMode(tolerance=tolerance, startTime=start, stopTime=stop)

    def exitInitializationMode(self):
        self.fmu.exitInitializationMode()

    def terminate(self):
        self.fmu.terminate()

    def fmi2FreeInstance(self, component):
        self.fmu.fmi3FreeInstance(component)

    def reset(self):
        """fmi3Reset; what this object kept of the run before (plans, the values last set) is dropped with it."""
        self.fmu.reset()
        self._plans.clear()
        self._shadow.clear()
        self._experiment = (None, 0.0, None)

    # --- values, from Python (parameters, fixed inputs) ---------------------------------------------
    def _checked(self, name, status):
        if status > 1:
            raise FMICallException(function=name, status=status)

    def setReal(self, vrs, values):
        buf = (ctypes.c_double * len(values))(*values)
        self._checked("fmi3SetFloat64", self.set_values("Real", tuple(vrs), buf))

    def setInteger(self, vrs, values):
        """Integer and Enumeration elements: fmi3SetInt32 of the Int32 ones, fmi3SetInt64 of the others."""
        by_kind = {}
        for vr, value in zip(vrs, values):
            by_kind.setdefault(self.by_vr[vr].kind, []).append((vr, value))
        for kind, pairs in by_kind.items():
            if kind not in ("Integer", "Int64"):
                raise TypeError(f"{self.by_vr[pairs[0][0]].name} is not an Integer or Enumeration")
            buf = (_CALLS[kind][0] * len(pairs))(*[int(value) for _, value in pairs])
            self._checked(_CALLS[kind][2], self.set_values(kind, tuple(vr for vr, _ in pairs), buf))

    def get_integer(self, vrs, into) -> int:
        """The Integer or Enumeration elements ``vrs`` into the doubles ``into``: one get per call kind."""
        key = ("split", id(vrs))
        found = self._plans.get(key)
        if found is None or found[0] is not vrs:
            parts = {}
            for j, vr in enumerate(vrs):
                parts.setdefault(self.by_vr[vr].kind, []).append((j, vr))
            split = [(kind, tuple(vr for _, vr in pairs), [j for j, _ in pairs], (_CALLS[kind][0] * len(pairs))())
                     for kind, pairs in parts.items()]
            found = self._plans[key] = (vrs, split)
        for kind, sub, places, buf in found[1]:
            status = self.get_values(kind, sub, buf)
            if status > 1:
                return status
            for j, value in zip(places, buf):
                into[j] = value
        return 0

    def setString(self, vrs, values):
        elements = [self.by_vr[vr] for vr in vrs]
        if any(e.size != 1 for e in elements):
            raise ValueError("String arrays are not supported")
        self.fmu.setString([e.variable.valueReference for e in elements], list(values))

    # --- values, the hot calls: fmi2GetReal / fmi2SetReal / fmi2DoStep shaped --------------------
    def _plan(self, kind, mode, vrs):
        key = (kind, mode, id(vrs))
        found = self._plans.get(key)
        if found is not None and found[0] is vrs:
            return found[1]
        elements = [self.by_vr[vr] for vr in vrs]
        for e in elements:
            if e.kind != kind:
                raise TypeError(f"{e.name} is {e.variable.type}, not moved as {kind}")
        plan = _Plan(elements, _CALLS[kind][0])
        if mode == "set":
            plan.keep([self._shadow_of(kind, vr, size) for vr, _, size in plan.spans])
        self._plans[key] = (vrs, plan)
        return plan

    def _shadow_of(self, kind, vr, size):
        """The values variable ``vr`` was last set to, shared by every set of it: read from the FMU the first time."""
        key = (kind, vr)
        if key not in self._shadow:
            now = (_CALLS[kind][0] * size)()
            self._checked(_CALLS[kind][1], self._get[kind](self.component, (ctypes.c_uint32 * 1)(vr), 1, now, size))
            self._shadow[key] = now
        return self._shadow[key]

    def get_values(self, kind, vrs, buf) -> int:
        plan = self._plan(kind, "get", vrs)
        status = self._get[kind](self.component, plan.vrs, plan.nvr, plan.raw, plan.n_values)
        if status <= 1:
            raw = plan.raw
            if plan.pick is not None:
                buf[:len(plan.picks)] = plan.pick(raw)
            else:
                buf[0] = raw[plan.picks[0]]
        return status

    def set_values(self, kind, vrs, buf) -> int:
        """Set some elements: their whole variables, the other elements at the values last set (as the C loop does)."""
        plan = self._plan(kind, "set", vrs)
        raw = plan.raw
        for shadow, (_, offset, size) in zip(plan.shadows, plan.spans):
            raw[offset:offset + size] = shadow[:]
        for j, p in enumerate(plan.picks):
            raw[p] = buf[j]
        status = self._set[kind](self.component, plan.vrs, plan.nvr, raw, plan.n_values)
        if status <= 1:
            for shadow, (_, offset, size) in zip(plan.shadows, plan.spans):
                shadow[:] = raw[offset:offset + size]
        return status

    def get_real(self, component, vrs, n, buf) -> int:
        """``fmi2GetReal(c, vrs, n, buf)`` of the view's value references."""
        return self.get_values("Real", vrs, buf)

    def set_real(self, component, vrs, n, buf) -> int:
        """``fmi2SetReal(c, vrs, n, buf)`` of the view's value references."""
        return self.set_values("Real", vrs, buf)

    def native_plan(self, vrs, sets: bool):
        """What the C loop needs to make this Real get or set itself: (fmi3 function, vrs, nvr, values, nValues,
        positions, spans, number of spans), addresses and counts (spans: a set's shadows, see :class:`Span`)."""
        plan = self._plan("Real", "set" if sets else "get", vrs)
        fn = self._set["Real"] if sets else self._get["Real"]
        address = ctypes.addressof
        spans = address(plan.c_spans) if sets else None
        return (ctypes.cast(fn, ctypes.c_void_p).value, address(plan.vrs), plan.nvr, address(plan.raw), plan.n_values,
                address(plan.c_picks), spans, len(plan.shadows))

    def native_step(self):
        """fmi3DoStep's address, for the C loop."""
        return ctypes.cast(self._step, ctypes.c_void_p).value

    def do_step(self, component, t, h, no_set_prior) -> int:
        """``fmi2DoStep(c, t, h, noSetFMUStatePriorToCurrentPoint)``: fmi3DoStep, its out arguments kept."""
        return self._step(component, t, h, no_set_prior, *self._out_refs)
