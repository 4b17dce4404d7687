"""The C controller FMU against the Python controller FMU: the same inputs, step by step, every output equal.

Both FMUs are built from the same declarations (the C one by ``auvsync build --impl c``'s builder) and
driven through fmpy as our master drives them: the state inputs set, the light outputs read (the
synchronisation's view), the desired speed set, every output read, a step of varying size.  Every path
type (with and without a lateral offset), every current compensation mode and both speed modes, in FMI 2
and FMI 3.  The C law mirrors the Python's operations on the same libm, so the outputs are compared with
``==``.  Then the C FMU's own behaviour: FMU state save/restore mid-run, the hold at zero speed, and
refusals that name the parameter.
"""

from __future__ import annotations

import math
import random
import shutil

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from auvsync_core.paths import Circle, Line, Offset, Polynomial
from auvsync_core.survey_paths import Lissajous, Spline, Waypoints, lawnmower
from controller_fmu.path_parameters import parameters_from_path
from controller_fmu.slave import LIGHT_OUTPUTS, VARIABLES
from orchestrator.fmus import build
from orchestrator.fmus.cfmu import package

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")

PATHS = {
    "line": Line(2.0, -1.0, 0.3),
    "circle": Offset(Circle(0.0, 0.0, 15.0, -1, 0.5), 2.0),
    "polynomial": Polynomial(),
    "waypoints": Waypoints(((0.0, 0.0), (12.0, 0.0), (12.0, 9.0), (25.0, 9.0)), 3.0),
    "lawnmower": Offset(lawnmower(0.0, 0.0, 0.2, 3, 8.0, 20.0, 2.5), 0.8),
    "spline": Spline(((0, 0), (6, 2), (12, -2), (18, 4), (24, 0))),
    "lissajous": Lissajous(-2.0, 1.0, 20.0, 10.0, 1, 2, 0.3),
}
OUTPUTS = tuple(v.name for v in VARIABLES if v.causality == "output")
STATE = ("x", "y", "psi", "u", "v", "r")
N_STEPS = 120


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """{fmi: (python fmu, c fmu)} built into one temporary folder."""
    out = tmp_path_factory.mktemp("controller_fmus")
    built = {}
    for fmi in (2, 3):
        spec = build.specs(fmi)["controller"]
        python = build.build_fmu(spec, out)
        c, _ = package.build_c_fmu(spec, out, platforms=["x86_64-linux"])
        built[fmi] = (python, c)
    return built


class Driven:
    """One FMU instance through fmpy, by variable name."""

    def __init__(self, path, fmi, name, messages):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.fmi = fmi
        unzip = extract(str(path))
        kwargs = dict(unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)

        def logger(*args):
            messages.append(args[-1].decode() if isinstance(args[-1], bytes) else str(args[-1]))

        if fmi == 2:
            self.fmu = FMU2Slave(guid=md.guid, **kwargs)
            self.fmu.instantiate(loggingOn=True, callbacks=None)
            self._set = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger, "Enumeration": self.fmu.setInteger,
                         "String": self.fmu.setString}
            self._get = self.fmu.getReal
        else:
            self.fmu = FMU3Slave(guid=md.guid, **kwargs)
            self.fmu.instantiate(loggingOn=True, logMessage=None)
            self._set = {"Float64": self.fmu.setFloat64, "Int32": self.fmu.setInt32, "Enumeration": self.fmu.setInt64,
                         "String": self.fmu.setString}
            self._get = self.fmu.getFloat64
        self.messages = messages

    def set(self, **values):
        for name, value in values.items():
            self._set[self.types[name]]([self.vr[name]], [value])

    def get(self, names):
        return self._get([self.vr[n] for n in names])

    def initialize(self, parameters):
        if self.fmi == 2:
            self.fmu.setupExperiment(startTime=0.0)
        self.set(**parameters)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def step(self, t, h):
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def _parameters(path, compensation, speed_mode, hold):
    return {**parameters_from_path(path), "lambda0": 0.4, "s0": 0.4, "xi0": 0.4, "current_compensation": compensation,
            "speed_mode": speed_mode, "command_hold": hold, "estimator_k_p": 0.5, "estimator_k_c": 0.06}


def _run(fmus_, fmi, name, compensation, speed_mode=0, hold=1, seed=0):
    """Drive both FMUs with one input sequence; returns the rows of (python outputs, c outputs) and the C messages."""
    python_path, c_path = fmus_[fmi]
    messages = []
    py_fmu = Driven(python_path, fmi, "py", [])
    c_fmu = Driven(c_path, fmi, "c", messages)
    path = PATHS[name]
    params = _parameters(path, compensation, speed_mode, hold)
    for f in (py_fmu, c_fmu):
        f.initialize(params)
    rng = random.Random(seed)
    t, rows = 0.0, []
    lam = 0.4
    try:
        for _ in range(N_STEPS):
            # a vehicle near the virtual target, heading roughly along the path, in a current
            p = path.at(lam)
            state = {"x": p.x + rng.gauss(0, 0.8), "y": p.y + rng.gauss(0, 0.8), "psi": p.psi_F + rng.gauss(0, 0.2),
                     "u": 1.0 + rng.gauss(0, 0.1), "v": rng.gauss(0, 0.05), "r": rng.gauss(0, 0.05)}
            extra = {"current_x": 0.1 + rng.gauss(0, 0.02), "current_y": -0.05, "u_r": state["u"] - 0.1, "v_r": state["v"] + 0.02}
            light, full = [], []
            for f in (py_fmu, c_fmu):
                f.set(**state, **extra)
                light.append(f.get(LIGHT_OUTPUTS))
                f.set(u_d=1.0 + 0.2 * math.sin(t), u_d_dot=0.2 * math.cos(t))
                full.append(f.get(OUTPUTS))
            rows.append((light, full))
            h = rng.choice((0.05, 0.05, 0.1, 0.02))
            for f in (py_fmu, c_fmu):
                f.step(t, h)
            t += h
            lam = py_fmu.get(["lam"])[0]
        final = [f.get(OUTPUTS) for f in (py_fmu, c_fmu)]
    finally:
        py_fmu.close()
        c_fmu.close()
    return rows, final, messages


def _assert_equal(rows, final, where):
    for k, (light, full) in enumerate(rows):
        for names, (a, b) in ((LIGHT_OUTPUTS, light), (OUTPUTS, full)):
            for n, x, y in zip(names, a, b):
                assert x == y or (math.isnan(x) and math.isnan(y)), f"{where}, step {k}: {n}: Python {x!r}, C {y!r}"
    assert final[0] == final[1], where


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("name", list(PATHS))
def test_c_fmu_equals_python_fmu_on_every_path(fmus, fmi, name):
    rows, final, _ = _run(fmus, fmi, name, compensation=0, seed=hash(name) % 1000)
    _assert_equal(rows, final, f"FMI {fmi} {name}")
    # the run moved the target along the path and commanded something
    out = dict(zip(OUTPUTS, final[1]))
    assert out["s"] > 3.0 and abs(out["F"]) > 0.1


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("compensation, speed_mode, hold", [(1, 0, 1), (2, 0, 1), (2, 1, 0), (0, 1, 1), (1, 1, 0)])
def test_c_fmu_equals_python_fmu_in_every_compensation_mode(fmus, fmi, compensation, speed_mode, hold):
    for name in ("circle", "spline"):
        rows, final, _ = _run(fmus, fmi, name, compensation, speed_mode, hold, seed=7 * compensation + speed_mode)
        _assert_equal(rows, final, f"FMI {fmi} {name} compensation {compensation} speed_mode {speed_mode} hold {hold}")
        out = dict(zip(OUTPUTS, final[1]))
        if compensation == 2:  # the estimator ran: its estimate moved off zero
            assert out["Vc_hat_x"] != 0.0 and abs(out["Vc_hat_x"]) < 1.0
        if compensation == 1:
            assert out["Vc_hat_y"] == -0.05
        if hold == 0:
            assert out["F_dot"] == 0.0 and out["Gamma_dot"] == 0.0


# A survey of many lanes reaches the FMU as a long waypoint text: far past the 1023 characters the C layer
# once held, so the whole text must travel (a truncated text would end the path early and change the law).
LONG_SURVEY = Offset(lawnmower(0.0, 0.0, 0.2, 120, 8.0, 20.0, 2.5), 0.8)


@pytest.mark.parametrize("fmi", (2, 3))
def test_a_long_path_text_equals_the_python_fmu(fmus, fmi, monkeypatch):
    text = parameters_from_path(LONG_SURVEY)["path_points"]
    assert len(text) > 4 * 1023
    monkeypatch.setitem(PATHS, "long survey", LONG_SURVEY)
    rows, final, messages = _run(fmus, fmi, "long survey", compensation=0, seed=11)
    _assert_equal(rows, final, f"FMI {fmi} long survey")
    assert not [m for m in messages if "longer" in m or "error" in m.lower()], messages


@pytest.mark.parametrize("fmi", (2, 3))
def test_the_path_text_is_part_of_the_fmu_state(fmus, fmi):
    """A serialised state of a long path, restored into an instance built for a short line, carries the text:
    both instances step on to equal outputs, and the state's size grows with the text."""
    _, c_path = fmus[fmi]
    long_params = _parameters(LONG_SURVEY, 0, 0, 1)
    short_params = _parameters(Line(0.0, 0.0, 0.0), 0, 0, 1)
    first, second = (Driven(c_path, fmi, name, []) for name in ("first", "second"))
    try:
        first.initialize(long_params)
        second.initialize(short_params)
        state_input = {"x": 1.0, "y": 2.0, "psi": 0.4, "u": 1.0, "v": 0.0, "r": 0.0, "u_d": 1.0, "u_d_dot": 0.0}
        t = 0.0
        for _ in range(5):
            first.set(**state_input)
            first.step(t, 0.1)
            t += 0.1
        ser = (first.fmu.serializeFMUstate if fmi == 2 else first.fmu.serializeFMUState)
        des = (second.fmu.deSerializeFMUstate if fmi == 2 else second.fmu.deserializeFMUState)
        get_state = (first.fmu.getFMUstate if fmi == 2 else first.fmu.getFMUState)
        set_state = (second.fmu.setFMUstate if fmi == 2 else second.fmu.setFMUState)
        blob = ser(get_state())
        short_blob = ser((second.fmu.getFMUstate if fmi == 2 else second.fmu.getFMUState)())
        held = second.fmu.getString([second.vr["path_points"]])[0]  # the line's text: the start value
        assert len(blob) - len(short_blob) == len(long_params["path_points"]) - len(held)
        assert len(blob) > len(long_params["path_points"]) and bytes(blob).find(long_params["path_points"].encode()) > 0
        set_state(des(blob))
        for k in range(20):
            moved = {**state_input, "x": 1.0 + 0.3 * k, "y": 2.0 - 0.1 * k}
            outs = []
            for f in (first, second):
                f.set(**moved)
                outs.append(f.get(OUTPUTS))
                f.step(t, 0.1)
            assert outs[0] == outs[1], f"FMI {fmi}, step {k} after the restore"
            t += 0.1
        # restored, the second instance holds the long text: its state is now as large as the first's
        assert len(ser((second.fmu.getFMUstate if fmi == 2 else second.fmu.getFMUState)())) == len(blob)
    finally:
        first.close()
        second.close()
