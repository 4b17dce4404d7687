"""Drive a Python sync FMU and its C twin side by side with fmpy; print what differed as JSON.

Run in a clean interpreter (``python -I tests/c_sync_pair.py SPEC.json``, from tests/test_c_sync_fmu.py):
Python FMUs loaded into one process share their module names, so each pair gets a process of its own.
SPEC: the two FMUs, the FMI version, N, the parameters and the link table, the start time, the step,
the number of steps and the two event log files.
"""

import json
import math
import sys

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

OUTPUTS = ("u_d", "u_d_dot", "s_hat", "tx", "rx", "lost", "age")
INPUTS = ("xi", "xi_dot", "ratio", "ratio_dot", "offset", "offset_dot", "x", "y")
INTEGERS = {"mac", "payload_bytes", "bits", "loss_model", "seed", "estimator", "trigger"}


class Slave:
    """One instantiated FMU, set and read by variable name, FMI 2 scalars or FMI 3 arrays alike."""

    def __init__(self, path, fmi, n, name):
        md = read_model_description(str(path))
        self.fmi, self.n = fmi, n
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        kwargs = dict(unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu = FMU2Slave(guid=md.guid, **kwargs) if fmi == 2 else FMU3Slave(guid=md.instantiationToken, **kwargs)
        self.fmu.instantiate()

    def _vrs(self, name, count):
        return [self.vr[name]] if self.fmi == 3 else [self.vr[f"{name}_{k}"] for k in range(1, count + 1)]

    def set_array(self, name, values, integer=False):
        f = self.fmu
        if self.fmi == 2:
            vrs = self._vrs(name, len(values)) if not name.startswith("link_") else [self.vr[f"link_{k}_{name[5:]}"] for k in range(1, len(values) + 1)]
            (f.setInteger if integer else f.setReal)(vrs, [int(v) if integer else float(v) for v in values])
        else:
            (f.setInt32 if integer else f.setFloat64)([self.vr[name]], [int(v) if integer else float(v) for v in values])

    def set_scalar(self, name, value):
        f = self.fmu
        if isinstance(value, str):
            f.setString([self.vr[name]], [value])
        elif name in INTEGERS:
            (f.setInteger if self.fmi == 2 else f.setInt32)([self.vr[name]], [int(value)])
        else:
            (f.setReal if self.fmi == 2 else f.setFloat64)([self.vr[name]], [float(value)])

    def get_array(self, name):
        if self.fmi == 2:
            return self.fmu.getReal(self._vrs(name, self.n))
        return self.fmu.getFloat64([self.vr[name]], nValues=self.n)


def _start(slave, n, params, table, log, t0):
    for name, col, integer in (("link_i", 0, True), ("link_j", 1, True), ("link_w", 2, False), ("link_t_on", 3, False),
                               ("link_t_off", 4, False)):
        slave.set_array(name, table[col], integer)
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
    slaves = [Slave(spec["python"], fmi, n, "py"), Slave(spec["c"], fmi, n, "c")]
    for slave, log in zip(slaves, spec["logs"]):
        _start(slave, n, spec["parameters"], spec["links"], log, t0)
    out = None
    for k in range(spec["steps"]):
        t = t0 + k * h
        values = _inputs(n, t, t0)
        for slave in slaves:
            for name in INPUTS:
                slave.set_array(name, values[name])
        out = [{name: s.get_array(name) for name in OUTPUTS} for s in slaves]
        if out[1] != out[0]:
            return {"mismatch": f"t = {t!r}: C {out[1]} != Python {out[0]}"}
        for slave in slaves:
            slave.fmu.doStep(t, h)
    for slave in slaves:
        slave.fmu.terminate()
        slave.fmu.freeInstance()
    return {"mismatch": None, "last": out[0]}


if __name__ == "__main__":
    with open(sys.argv[1]) as f:
        print(json.dumps(main(json.load(f))))
