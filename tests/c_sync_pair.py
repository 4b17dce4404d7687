"""Drive a Python sync FMU and its C twin side by side with fmpy; print what differed as JSON.

Run in a clean interpreter (``python -I tests/c_sync_pair.py SPEC.json``, from tests/test_c_sync_fmu.py):
Python FMUs loaded into one process share their module names, so each pair gets a process of its own.
SPEC: the two FMUs, the FMI version, N, the parameters and the link table, the start time, the step,
the number of steps and the two event log files.  With "python": null the C FMU runs alone (its last
outputs printed, the second log written).
"""

import json
import math
import sys

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

OUTPUTS = ("u_d", "u_d_dot", "s_hat", "tx", "rx", "lost", "age")
INPUTS = ("xi", "xi_dot", "ratio", "ratio_dot", "offset", "offset_dot", "x", "y")


class Slave:
    """One instantiated FMU, set and read by variable name, FMI 2 scalars or FMI 3 arrays alike, by the variables' types."""

    SETTERS = {2: {"Real": "setReal", "Integer": "setInteger", "Enumeration": "setInteger", "String": "setString"},
               3: {"Float64": "setFloat64", "Int32": "setInt32", "Int64": "setInt64", "Enumeration": "setInt64", "String": "setString"}}
    GETTERS = {2: {"Real": "getReal", "Integer": "getInteger", "Enumeration": "getInteger"},
               3: {"Float64": "getFloat64", "Int32": "getInt32", "Int64": "getInt64", "Enumeration": "getInt64"}}

    def __init__(self, path, fmi, n, name):
        md = read_model_description(str(path))
        self.fmi, self.n = fmi, n
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.type = {v.name: v.type for v in md.modelVariables}
        kwargs = dict(unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu = FMU2Slave(guid=md.guid, **kwargs) if fmi == 2 else FMU3Slave(guid=md.instantiationToken, **kwargs)
        self.fmu.instantiate()

    def _elements(self, name, count):
        """The value references of an array's elements (FMI 2: one scalar each; FMI 3: the array)."""
        if self.fmi == 3 or name in self.vr:
            return [self.vr[name]]
        if name.startswith("link_"):
            return [self.vr[f"link_{k}_{name[5:]}"] for k in range(1, count + 1)]
        return [self.vr[f"{name}_{k}"] for k in range(1, count + 1)]

    def _type(self, vrs):
        return self.type[next(k for k, v in self.vr.items() if v == vrs[0])]

    def set_array(self, name, values):
        vrs = self._elements(name, len(values))
        kind = self._type(vrs)
        getattr(self.fmu, self.SETTERS[self.fmi][kind])(vrs, [float(v) if kind in ("Real", "Float64") else int(v) for v in values])

    def set_scalar(self, name, value):
        kind = self.type[name]
        value = value if kind == "String" else float(value) if kind in ("Real", "Float64") else int(value)
        getattr(self.fmu, self.SETTERS[self.fmi][kind])([self.vr[name]], [value])

    def get_array(self, name):
        vrs = self._elements(name, self.n)
        get = getattr(self.fmu, self.GETTERS[self.fmi][self._type(vrs)])
        return list(get(vrs)) if self.fmi == 2 else list(get(vrs, nValues=self.n))


def _start(slave, n, params, table, log, t0):
    for col, name in enumerate(("link_i", "link_j", "link_w", "link_t_on", "link_t_off")):
        slave.set_array(name, table[col])
    slave.set_array("rho", [5.0 + 3.0 * i for i in range(n)])
    slave.set_array("u_min", [0.6 - 0.05 * (i % 3) for i in range(n)])
    slave.set_array("u_max", [1.4 + 0.05 * (i % 3) for i in range(n)])
    for name, value in params.items():
        slave.set_scalar(name, value)
    slave.set_scalar("event_log", str(log))
    f = slave.fmu
    if slave.fmi == 2:
        f.setupExperiment(startTime=t0)
        f.enterInitializationMode()
    else:
        f.enterInitializationMode(startTime=t0)
    f.exitInitializationMode()


def _inputs(n, t, t0):
    return {
        "xi": [(0.8 + 0.1 * i) * (t - t0) + 3.0 * math.sin(0.05 * t + i) for i in range(n)],
        "xi_dot": [0.8 + 0.1 * i + 0.15 * math.cos(0.05 * t + i) for i in range(n)],
        "ratio": [1.0 + 0.02 * math.sin(0.1 * t + i) for i in range(n)],
        "ratio_dot": [0.002 * math.cos(0.1 * t + i) for i in range(n)],
        "offset": [0.1 * i for i in range(n)],
        "offset_dot": [0.0] * n,
        "x": [400.0 * i + 30.0 * math.cos(0.01 * t * (i + 1)) for i in range(n)],
        "y": [150.0 * (i % 2) + 30.0 * math.sin(0.01 * t * (i + 1)) for i in range(n)],
    }


def main(spec):
    fmi, n, t0, h = spec["fmi"], spec["n"], spec["t0"], spec["h"]
    paths = [(spec["python"], "py", spec["logs"][0]), (spec["c"], "c", spec["logs"][1])]
    paths = [p for p in paths if p[0] is not None]
    slaves = [Slave(path, fmi, n, name) for path, name, _ in paths]
    for slave, (_, _, log) in zip(slaves, paths):
        _start(slave, n, spec["parameters"], spec["links"], log, t0)
    out = None
    for k in range(spec["steps"]):
        t = t0 + k * h
        values = _inputs(n, t, t0)
        for slave in slaves:
            for name in INPUTS:
                slave.set_array(name, values[name])
        out = [{name: s.get_array(name) for name in OUTPUTS} for s in slaves]
        if out[-1] != out[0]:
            return {"mismatch": f"t = {t!r}: C {out[1]} != Python {out[0]}"}
        for slave in slaves:
            slave.fmu.doStep(t, h)
    for slave in slaves:
        slave.fmu.terminate()
        slave.fmu.freeInstance()
    return {"mismatch": None, "last": out[0]}


if __name__ == "__main__":
    with open(sys.argv[1]) as f:
        print(json.dumps(main(json.load(f))), flush=True)
    # Leave without the C exit handlers, as tests/drive_fmu.py does: pythonfmu's library uses its static
    # interpreter state after the exit handlers freed it (valgrind: "Invalid read ... in finalizePythonInterpreter"),
    # which now and then aborts the process ("corrupted double-linked list") after the comparison is done.
    import os

    os._exit(0)
