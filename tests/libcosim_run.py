"""Run an OSP system structure in libcosim in a process of its own and print what was asked for as JSON.

    python tests/libcosim_run.py OSP_DIR VARS_JSON [--record-steps K] [--until T]

VARS_JSON: a list of [instance, variable].  Prints {"steps": [[values at step 1], ...,
[values at step K]], "final": [values after simulating until T seconds]}.

libcosim runs the FMUs on worker threads and destroys them when its Python
objects are collected; inside a long pytest process that collection has
crashed the interpreter now and then (in the garbage collector, during a
later libcosim call).  A process per run keeps that away from the test
process, and the process leaves with os._exit once its output is out.
"""

import argparse
import json
import os
import sys


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("osp")
    ap.add_argument("variables")
    ap.add_argument("--record-steps", type=int, default=0)
    ap.add_argument("--until", type=float, default=None)
    args = ap.parse_args()
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_osp_config_file(args.osp)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    index = {(s.name.decode() if isinstance(s.name, bytes) else s.name): s.index for s in ex.slave_infos()}
    refs, integer = {}, set()
    for name, idx in index.items():
        for v in ex.slave_variables(idx):
            key = (name, v.name.decode() if isinstance(v.name, bytes) else v.name)
            refs[key] = v.reference
            if v.type == 1:  # CosimVariableType.INTEGER (the sync FMU's packet counters)
                integer.add(key)
    wanted = [tuple(x) for x in json.loads(args.variables)]

    def value(inst, var):
        last = obs.last_integer_values if (inst, var) in integer else obs.last_real_values
        return float(last(index[inst], [refs[(inst, var)]])[0])

    def values():
        return [value(inst, var) for inst, var in wanted]

    out = {"steps": [], "final": None}
    for _ in range(args.record_steps):
        ex.step()
        out["steps"].append(values())
    if args.until is not None:
        if not ex.simulate_until(int(round(args.until * 1e9))):
            print("libcosim: simulate_until failed", file=sys.stderr)
            os._exit(1)
        out["final"] = values()
    sys.stdout.write(json.dumps(out))
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
