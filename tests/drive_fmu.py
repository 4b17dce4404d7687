"""Drive one FMU with fmpy through a fixed input sequence and print its outputs as JSON.

Run as a script in a clean interpreter (``python -I tests/drive_fmu.py SPEC.json``):
it imports only the standard library and fmpy, and blocks every auvsync
package, so the FMU must bring everything it needs.
"""

import importlib.abc
import json
import sys

BLOCKED = ("auvsync_core", "auvsync_fmu_support", "auvsync_vehicle_fmu", "auvsync_controller_fmu", "auvsync_sync_fmu", "auvsync_orchestrator")


class _Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"{name} must not be imported by a self-contained FMU")
        return None


def drive(spec):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(spec["fmu"])
    vr = {v.name: v.valueReference for v in md.modelVariables}
    types = {v.name: v.type for v in md.modelVariables}
    unzip = extract(spec["fmu"])
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="drive")
    fmu.instantiate()
    for name, value in spec.get("parameters", {}).items():
        if types[name] == "Integer":
            fmu.setInteger([vr[name]], [int(value)])
        elif types[name] == "String":
            fmu.setString([vr[name]], [value])
        else:
            fmu.setReal([vr[name]], [float(value)])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    out_vrs = [vr[n] for n in spec["outputs"]]
    rows = []
    h = spec["step"]
    for k, inputs in enumerate(spec["inputs"]):
        if inputs:
            fmu.setReal([vr[n] for n in inputs], list(inputs.values()))
        rows.append(fmu.getReal(out_vrs))
        fmu.doStep(k * h, h)
    rows.append(fmu.getReal(out_vrs))
    fmu.terminate()
    fmu.fmi2FreeInstance(fmu.component)
    return rows


if __name__ == "__main__":
    sys.meta_path.insert(0, _Block())
    with open(sys.argv[1]) as f:
        spec = json.load(f)
    json.dump({"rows": drive(spec), "modules": sorted(m for m in sys.modules if m.startswith("auvsync"))}, sys.stdout)
    sys.stdout.flush()
    # Leave without running the C exit handlers: pythonfmu 0.7.0's library destroys its
    # static PyState (a std::shared_ptr, via __cxa_atexit) and then, in its
    # __attribute__((destructor)) onLibraryUnload, assigns to it again - a use after free
    # (valgrind: "Invalid read ... in finalizePythonInterpreter") that aborts the process
    # ("corrupted double-linked list") depending on the heap layout, after the run is done.
    import os

    os._exit(0)
