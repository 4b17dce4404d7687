"""A recorder of the FMI calls our master makes to each FMU instance, as replay files of tests/c_host/replay_host.c.

:class:`Recorder` wraps the master's calls (``auvsync_orchestrator.cosim``: its parameter and fixed-input sets and
initialisation calls, every prepared get and set with the value moved, and the steps of its Python stepping
loop; run it with ``AUVSYNC_C_LOOP=0``), in the order they are made.  :func:`replay_text` turns one
instance's calls into the host's file (FMI 2, or FMI 3 with the elements of the arrays addressed as the
FMI 3 FMU declares them) and the values its gets must print.
"""

from __future__ import annotations

import contextlib
import functools
import json
import struct
import zipfile

from auvsync_orchestrator.cosim import calls as calls_module
from auvsync_orchestrator.cosim import execution, master, stepping


def bits(x: float) -> str:
    """The 16 hex digits of a double's IEEE 754 bits."""
    return format(struct.unpack("<Q", struct.pack("<d", float(x)))[0], "016x")


def from_bits(text: str) -> float:
    return struct.unpack("<d", struct.pack("<Q", int(text, 16)))[0]


class Recorder:
    """The calls per instance name, from its first: ("set"|"seti"|"get", vr, value), ("enter",), ("exit",),
    ("step", t, h), in the order our master made them (parameters, initialisation, exchanges, steps)."""

    def __init__(self):
        self.calls: dict = {}

    @contextlib.contextmanager
    def recording(self):
        run_calls, call, python_steps = calls_module.run_calls, execution.Execution.call, stepping._python_steps
        record = self.calls

        def calls_recorded(ready):
            run_calls(ready)
            for r in ready:
                if r.x.fmi != 2:
                    raise ValueError("the recorder reads FMI 2 instances (their FMI 3 calls are derived, see replay_text)")
                kind = "set" if r.sets else "get" if r.fn is r.x.c_get else "geti"  # (geti: Integer outputs, read as doubles)
                record.setdefault(r.x.name, []).extend((kind, r.vrs[i], r.buf[i]) for i in range(r.n))

        def call_recorded(self_, x, what, fn, *args):
            out = call(self_, x, what, fn, *args)
            calls = record.setdefault(x.name, [])
            if what == "enterInitializationMode":
                calls.append(("enter",))
            elif what == "exitInitializationMode":
                calls.append(("exit",))
            elif what.startswith("set ") and getattr(fn, "__name__", "") in ("setReal", "setInteger"):
                kind = "set" if fn.__name__ == "setReal" else "seti"
                calls.extend((kind, vr, value) for vr, value in zip(args[0], args[1]))
            return out

        def steps_recorded(steps):
            for x in steps.loaded:
                step, calls = x.c_step, record.setdefault(x.name, [])

                def recorded_step(component, t, h, no_prior, step=step, calls=calls):
                    calls.append(("step", t, h))
                    return step(component, t, h, no_prior)

                x.c_step = recorded_step
            return python_steps(steps)

        patched = [(m, "run_calls") for m in (execution, master, stepping)]
        for module, name in patched:
            setattr(module, name, calls_recorded)
        execution.Execution.call, stepping._python_steps = call_recorded, steps_recorded
        try:
            yield self
        finally:
            for module, name in patched:
                setattr(module, name, run_calls)
            execution.Execution.call, stepping._python_steps = call, python_steps


def _fmi3_places(fmu3) -> dict:
    """FMI 2 name -> (FMI 3 value reference, elements, index) of an FMI 3 FMU (its arrays.json patterns)."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu3))
    wide = places_wide = set()
    with zipfile.ZipFile(fmu3) as z:
        arrays = json.loads(z.read("resources/arrays.json"))
    places = {}
    for var in md.modelVariables:
        n = functools.reduce(lambda a, d: a * int(d.start), var.dimensions, 1) if var.dimensions else 1
        if var.name in arrays:
            for i in range(n):
                places[arrays[var.name].format(i=i + 1)] = (var.valueReference, n, i)
        else:
            places[var.name] = (var.valueReference, 1, 0)
        if var.type in ("Enumeration", "Int64"):  # set through fmi3SetInt64
            wide.add(var.valueReference)
    places["_wide"] = places_wide
    return places


def replay_text(calls, token: str, md2, fmu3=None) -> tuple[str, list]:
    """(the host's replay file, the values its gets must print in order) of one instance's calls.

    ``md2``: the FMI 2 model description the calls were made against; ``fmu3``: an FMI 3 FMU of the same
    model to address instead (None: FMI 2).
    """
    name_of = {v.valueReference: v.name for v in md2.modelVariables}
    places = _fmi3_places(fmu3) if fmu3 is not None else None

    def place(vr):
        return f"{vr} 1 0" if places is None else " ".join(map(str, places[name_of[vr]]))

    lines, expected = [f"token {token}"], []
    for call in calls:
        if call[0] in ("enter", "exit"):
            lines.append(call[0])
        elif call[0] == "step":
            lines.append(f"step {bits(call[1])} {bits(call[2])}")
        elif call[0] == "seti":
            wide = places is not None and places[name_of[call[1]]][0] in places["_wide"]
            lines.append(f"{'sete' if wide else 'seti'} {place(call[1])} {int(call[2])}")
        elif call[0] == "set":
            lines.append(f"set {place(call[1])} {bits(call[2])}")
        else:
            lines.append(f"{call[0]} {place(call[1])}")
            expected.append(call[2])
    return "\n".join(lines) + "\n", expected


def host_values(stdout: str) -> list:
    """The values a replay printed, in order."""
    return [from_bits(word) for word in stdout.split()]
