"""fmpy's ctypes prototypes of the FMI functions, built once per shared library.

``FMU2Slave.__init__`` (and ``FMU3Slave``'s) inspects the signature of every
FMI method to set the ctypes prototypes of the library's functions - about
5 ms per instance, 2.5 s for the 513 FMUs of a 256-vehicle fleet.  The
prototypes depend on the library only (the library is loaded once per
process and extracted FMU, see :func:`auvsync_orchestrator.cosim.execution.extract`),
so instances of one FMU share them.
"""

from __future__ import annotations

#: the prototypes per shared library
_FUNCTIONS: dict = {}


class SharedPrototypes:
    """Mixin before fmpy's FMU2Slave or FMU3Slave (fmpy picks the FMI version from the class name: "FMU2..."/"FMU3...")."""

    def _loadFunctions(self) -> None:
        key = self.dll._name
        if key not in _FUNCTIONS:
            super()._loadFunctions()
            _FUNCTIONS[key] = self._functions
        self._functions = _FUNCTIONS[key]
