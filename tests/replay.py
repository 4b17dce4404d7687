"""A recorder of the FMI calls our master makes to each FMU instance, as replay files of tests/c_host/replay_host.c.

:class:`Recorder` wraps the master's Python stepping loop (``orchestrator.cosim.stepping``; run it with
``AUVSYNC_C_LOOP=0``): before the first step it writes down each instance's parameters and inputs (read back
through the FMI getters) and ``init``; then every set and get of the exchange, with the value moved, and every
step.  :func:`replay_text` turns one instance's calls into the host's file (FMI 2, or FMI 3 with the elements of
the arrays addressed as the FMI 3 FMU declares them) and the values its gets must print.
"""

from __future__ import annotations

import contextlib
import functools
import json
import struct
import zipfile

from orchestrator.cosim import stepping


def bits(x: float) -> str:
    """The 16 hex digits of a double's IEEE 754 bits."""
    return format(struct.unpack("<Q", struct.pack("<d", float(x)))[0], "016x")


def from_bits(text: str) -> float:
    return struct.unpack("<d", struct.pack("<Q", int(text, 16)))[0]


class Recorder:
    """The calls per instance name: ("set"|"seti"|"get", vr, value), ("init",), ("step", t, h)."""

    def __init__(self):
        self.calls: dict = {}

    @contextlib.contextmanager
    def recording(self):
        python_steps, run_calls = stepping._python_steps, stepping.run_calls

        def steps_recorded(steps):
            for x in steps.loaded:
                self._begin(x)
            return python_steps(steps)

        def calls_recorded(ready):
            run_calls(ready)
            for r in ready:
                calls = self.calls.get(r.x.name)
                if calls is not None:
                    kind = "set" if r.sets else "get"
                    calls += [(kind, r.vrs[i], r.buf[i]) for i in range(r.n)]

        stepping._python_steps, stepping.run_calls = steps_recorded, calls_recorded
        try:
            yield self
        finally:
            stepping._python_steps, stepping.run_calls = python_steps, run_calls

    def _begin(self, x):
        if x.fmi != 2:
            raise ValueError("the recorder reads FMI 2 instances (their FMI 3 calls are derived, see replay_text)")
        calls = self.calls[x.name] = []
        for var in x.md.modelVariables:
            if var.causality == "parameter" and var.type == "Real":
                calls.append(("set", var.valueReference, x.fmu.getReal([var.valueReference])[0]))
            elif var.causality == "parameter" and var.type == "Integer":
                calls.append(("seti", var.valueReference, x.fmu.getInteger([var.valueReference])[0]))
        calls += [("set", v.valueReference, x.fmu.getReal([v.valueReference])[0])
                  for v in x.md.modelVariables if v.causality == "input" and v.type == "Real"]
        calls.append(("init",))
        step = x.c_step

        def recorded_step(component, t, h, no_prior):
            calls.append(("step", t, h))
            return step(component, t, h, no_prior)

        x.c_step = recorded_step


def _fmi3_places(fmu3) -> dict:
    """FMI 2 name -> (FMI 3 value reference, elements, index) of an FMI 3 FMU (its arrays.json patterns)."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu3))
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
        if call[0] == "init":
            lines.append("init")
        elif call[0] == "step":
            lines.append(f"step {bits(call[1])} {bits(call[2])}")
        elif call[0] == "seti":
            lines.append(f"seti {place(call[1])} {int(call[2])}")
        elif call[0] == "set":
            lines.append(f"set {place(call[1])} {bits(call[2])}")
        else:
            lines.append(f"get {place(call[1])}")
            expected.append(call[2])
    return "\n".join(lines) + "\n", expected


def host_values(stdout: str) -> list:
    """The values a replay printed, in order."""
    return [from_bits(word) for word in stdout.split()]
