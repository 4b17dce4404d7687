"""A test-only FMU that fails on purpose at a chosen time (fault injection for the master's error paths).

Parameters: ``fault`` (see FAULTS: the index selects the fault), ``fault_time`` [s]
(the first doStep starting at or after it misbehaves) and ``hang_s`` [s] (how long
"hang" sleeps).  Output ``y`` is the time at the end of the last step, ``y_rate``
is 1: a ramp that any row of the results can be checked against.

Faults (all off with fault = 0):

1 ``error``       doStep returns an error status (do_step returns False after logging why at error
                  level; pythonfmu 0.7 turns that into fmi2Discard, the only non-OK status a
                  Python slave can choose without raising)
2 ``fatal``       doStep logs at fatal level and raises (pythonfmu returns fmi2Fatal)
3 ``raise``       doStep raises a ZeroDivisionError
4 ``nan``         y is NaN from the step that ends at fault_time on (the status stays fmi2OK)
5 ``hang``        doStep sleeps hang_s seconds in Python (time.sleep, signals interrupt it)
6 ``hang_native`` doStep blocks in C code that no signal interrupts (a pthread mutex locked twice)
7 ``raise_get``   reading y raises once the time is reached (fmi2GetReal fails)
8 ``inf_growth``  y jumps to 1e100 at fault_time and grows by a factor 1e100 per step until it overflows
9 ``hang_get``    reading y sleeps hang_s seconds once the time is reached (fmi2GetReal hangs)
"""

import ctypes
import math
import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

FAULTS = ("none", "error", "fatal", "raise", "nan", "hang", "hang_native", "raise_get", "inf_growth", "hang_get")


class AuvsyncTestFaulty(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fault = 0
        self.fault_time = 1.0
        self.hang_s = 3600.0
        self._t = 0.0
        self._y = 0.0
        self.y_rate = 1.0
        self.register_variable(Integer("fault", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("fault_time", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("hang_s", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("y", causality=Fmi2Causality.output, getter=self._get_y))
        self.register_variable(Real("y_rate", causality=Fmi2Causality.output))

    def _get_y(self):
        if FAULTS[self.fault] == "raise_get" and self._t >= self.fault_time - 1e-9:
            raise RuntimeError(f"y cannot be read at t = {self._t:g} s (injected fault)")
        if FAULTS[self.fault] == "hang_get" and self._t >= self.fault_time - 1e-9:
            time.sleep(self.hang_s)
        return self._y

    def do_step(self, current_time, step_size):
        kind = FAULTS[self.fault]
        due = current_time >= self.fault_time - 1e-9
        if due and kind == "error":
            self.log(f"injected fault: doStep refuses at t = {current_time:g} s", Fmi2Status.error)
            return False
        if due and kind == "fatal":
            self.log(f"injected fault: fatal at t = {current_time:g} s", Fmi2Status.fatal)
            raise RuntimeError(f"injected fatal fault at t = {current_time:g} s")
        if due and kind == "raise":
            return self.y_rate / 0.0
        if due and kind == "hang":
            time.sleep(self.hang_s)
        if due and kind == "hang_native":
            libc = ctypes.CDLL(None)
            mutex = ctypes.create_string_buffer(64)  # zeroed: a default pthread mutex
            libc.pthread_mutex_lock(mutex)
            libc.pthread_mutex_lock(mutex)  # never returns
        self._t = current_time + step_size
        if kind == "nan" and self._t >= self.fault_time - 1e-9:
            self._y = math.nan
        elif kind == "inf_growth" and self._t >= self.fault_time - 1e-9:
            self._y = self._y * 1e100 if abs(self._y) > 1.0 else 1e100
        elif not math.isnan(self._y):
            self._y = self._t
        return True
