"""The prepared FMI calls: one loaded instance, one value call bound once, the C loop's call marks.

The hot loop moves values with the FMUs' ctypes entry points and
preallocated buffers (no Python float per value): each FMI call of a step
is prepared once (:class:`Ready`), and runs from C for blocks of steps
(:mod:`.native`) or from Python (:func:`run_calls`), the same calls in the
same order either way.  fmpy's ctypes prototypes of the FMI functions are
built once per shared library (:class:`FMU2SharedPrototypes`).
"""

from __future__ import annotations

import ctypes
import functools

from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

from ..common.errors import FMI2_STATUS, CoSimulationError
from ..fmus.system import Instance
from . import native, prototypes
from .fmi3 import Instance3
from .prototypes import SharedPrototypes

#: fmpy's ctypes prototypes of the FMI functions, per shared library (FMI 2 and 3 alike)
_FUNCTIONS = prototypes._FUNCTIONS

FMI2_STATUS_FATAL = 4
FMI2_STATUS_ERROR = 3

#: fmi2GetReal's C signature: what the C loop calls (an Integer read of :func:`integer_getter` has it too)
GET_REAL_TYPE = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p)

class FMU2SharedPrototypes(SharedPrototypes, FMU2Slave):
    """fmpy's FMU2Slave, with the FMI function prototypes built once per shared library (:mod:`.prototypes`)."""


class Loaded:
    """An instantiated FMU with its variable table."""

    def __init__(self, instance: Instance, unzip_dir: str, md, prototype=None):
        self.name = instance.name
        self.md = md
        self.vars = prototype.vars if prototype is not None else {v.name: v for v in md.modelVariables}
        self.messages: list = []
        #: the FMU returned fmi2Fatal: no function of any of its instances may be called again (FMI 2.0, 2.1.3)
        self.fatal = False
        #: terminated cleanly (an instance a pool may keep and reset: :mod:`.reuse`), and its FMU file
        self.terminated = False
        self.fmu_file: str | None = None

        def log(env, instance_name, status, category, message):
            self.messages.append(message.decode("utf-8", "replace") if message else "")

        self._logger = fmi2CallbackLoggerTYPE(log)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        #: FMI version of the FMU: an FMI 3 one is fitted to the FMI 2 calls here (:mod:`.fmi3`)
        self.fmi = 3 if getattr(md, "fmi3", False) else 2
        if self.fmi == 3:
            self.fmu = Instance3(md, unzip_dir, instance.name, self.messages)
            self.c_get, self.c_set, self.c_step = self.fmu.get_real, self.fmu.set_real, self.fmu.do_step
            return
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
        name = str(FMI2_STATUS.get(status, status))
        returned = f" ({name.replace('fmi2', 'fmi3') if self.fmi == 3 else name})" if status is not None else ""
        return f"FMU instance {self.name!r} ({self.md.modelName}): {what} failed{returned}: {detail}"

    def error(self, what: str, status=None, variable=None, time=None) -> CoSimulationError:
        """The error of a failed call; with ``time`` when ``what`` already says when (it is not appended again)."""
        if status == FMI2_STATUS_FATAL:
            self.fatal = True
        return CoSimulationError(self.fail(what, status), instance=self.name, variable=variable, time=time)

    def names_of(self, vrs) -> str:
        by_vr = {v.valueReference: v.name for v in self.md.modelVariables}
        return ", ".join(by_vr.get(vr, str(vr)) for vr in vrs)


def integer_getter(x: Loaded, vrs, n: int, into):
    """An fmi2GetReal-shaped C function that reads the Integer (or Enumeration) outputs ``vrs`` of ``x`` into the
    doubles ``into``: fmi2GetInteger, or for an FMI 3 instance fmi3GetInt32/fmi3GetInt64 (:mod:`.fmi3`).

    It is a ctypes callback bound to these arguments (those it is called with are the same and are not read),
    so the C loop calls it like any get; a Python error in it is returned as fmi2Error with its message.
    """
    if x.fmi == 3:
        def read():
            return x.fmu.get_integer(vrs, into)
    else:
        get, scratch = x.fmu._functions["fmi2GetInteger"], (ctypes.c_int * n)()

        def read():
            status = get(x.fmu.component, vrs, n, scratch)
            if status <= 1:
                into[:n] = scratch[:n]
            return status

    def call(comp, _vrs, _n, _buf):
        try:
            return read()
        except Exception as err:  # (a callback must not raise into C)
            x.messages.append(f"reading the Integer outputs {x.names_of(vrs)}: {type(err).__name__}: {err}")
            return FMI2_STATUS_ERROR

    return GET_REAL_TYPE(call)


class Ready:
    """One FMI value call with every argument bound: ``call()`` runs it in C, no Python frame per call.

    ``plain``: ``fn`` has fmi2GetReal's shape for an FMI 3 instance too (an :func:`integer_getter`), so the
    C loop calls it as it is; the C loop calls an FMI 2 instance's :attr:`integers` instead.
    """

    __slots__ = ("call", "x", "what", "fn", "comp", "vrs", "n", "buf", "sets", "plain", "integers")

    def __init__(self, x: Loaded, what: str, fn, vrs, n, buf, plain: bool = False):
        self.call = functools.partial(fn, x.fmu.component, vrs, n, buf)
        self.x, self.what, self.vrs, self.n = x, what, vrs, n
        self.fn, self.comp, self.buf = fn, x.fmu.component, buf  # for auvsync_orchestrator.cosim.native
        self.sets = fn is x.c_set
        self.plain = plain
        #: an FMI 2 Integer read: (fmi2GetInteger, an int buffer of n) that the C loop calls itself instead of ``fn``
        self.integers = None

    def error(self, status) -> CoSimulationError:
        names = self.x.names_of(self.vrs)
        return self.x.error(f"{self.what} {names}", status, names if self.n == 1 else None)


def run_calls(ready) -> None:
    """Make the prepared calls in order; the first that fails is raised as its :class:`CoSimulationError`."""
    for r in ready:
        status = r.call()
        if status > 1:
            raise r.error(status)


class CallMark:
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
