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
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from auvsync_controller_fmu.path_parameters import parameters_from_path
from auvsync_controller_fmu.slave import LIGHT_OUTPUTS, VARIABLES
from auvsync_core.paths import Circle, Line, Offset, Polynomial
from auvsync_core.survey_paths import Lissajous, Spline, Waypoints, lawnmower
from auvsync_orchestrator.fmus import build
from auvsync_orchestrator.fmus.cfmu import compile as cc
from auvsync_orchestrator.fmus.cfmu import package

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

    def __init__(self, path, fmi, name):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.fmi = fmi
        unzip = extract(str(path))
        kwargs = dict(unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)

        if fmi == 2:
            self.fmu = FMU2Slave(guid=md.guid, **kwargs)
            self.fmu.instantiate(loggingOn=True, callbacks=None)
            self._set = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger, "Enumeration": self.fmu.setInteger,
                         "String": self.fmu.setString}
            self._get = self.fmu.getReal
        else:
            self.fmu = FMU3Slave(guid=md.guid, **kwargs)
            self.fmu.instantiate(loggingOn=True, logMessage=None)
            self._set = {"Float64": self.fmu.setFloat64, "Int32": self.fmu.setInt32, "Int64": self.fmu.setInt64,
                         "Enumeration": self.fmu.setInt64, "String": self.fmu.setString}
            self._get = self.fmu.getFloat64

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
    """Drive both FMUs with one input sequence; returns the rows of (light, full) pairs (Python, C) and the last outputs."""
    python_path, c_path = fmus_[fmi]
    py_fmu = Driven(python_path, fmi, "py")
    c_fmu = Driven(c_path, fmi, "c")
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
    return rows, final


def _assert_equal(rows, final, where):
    for k, (light, full) in enumerate(rows):
        for names, (a, b) in ((LIGHT_OUTPUTS, light), (OUTPUTS, full)):
            for n, x, y in zip(names, a, b):
                assert x == y or (math.isnan(x) and math.isnan(y)), f"{where}, step {k}: {n}: Python {x!r}, C {y!r}"
    assert final[0] == final[1], where


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("name", list(PATHS))
def test_c_fmu_equals_python_fmu_on_every_path(fmus, fmi, name):
    rows, final = _run(fmus, fmi, name, compensation=0, seed=hash(name) % 1000)
    _assert_equal(rows, final, f"FMI {fmi} {name}")
    # the run moved the target along the path and commanded something
    out = dict(zip(OUTPUTS, final[1]))
    assert out["s"] > 3.0 and abs(out["F"]) > 0.1


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("compensation, speed_mode, hold", [(1, 0, 1), (2, 0, 1), (2, 1, 0), (0, 1, 1), (1, 1, 0)])
def test_c_fmu_equals_python_fmu_in_every_compensation_mode(fmus, fmi, compensation, speed_mode, hold):
    for name in ("circle", "spline"):
        rows, final = _run(fmus, fmi, name, compensation, speed_mode, hold, seed=7 * compensation + speed_mode)
        _assert_equal(rows, final, f"FMI {fmi} {name} compensation {compensation} speed_mode {speed_mode} hold {hold}")
        out = dict(zip(OUTPUTS, final[1]))
        if compensation == 2:  # the estimator ran: its estimate moved off zero
            assert out["Vc_hat_x"] != 0.0 and abs(out["Vc_hat_x"]) < 1.0
        if compensation == 1:
            assert out["Vc_hat_y"] == -0.05
        if hold == 0:
            assert out["F_dot"] == 0.0 and out["Gamma_dot"] == 0.0


def _drive(fmu, path, steps, rng, t0=0.0):
    """Steps of a vehicle near the path (inputs from the FMU's own lambda); returns the outputs after each step."""
    rows, t = [], t0
    for _ in range(steps):
        p = path.at(fmu.get(["lam"])[0])
        fmu.set(x=p.x + rng.gauss(0, 0.5), y=p.y + rng.gauss(0, 0.5), psi=p.psi_F + rng.gauss(0, 0.1), u=1.0, v=0.02, r=0.01,
                u_d=1.0, u_d_dot=0.0, u_r=0.9, v_r=0.0, current_x=0.1, current_y=0.0)
        rows.append(fmu.get(OUTPUTS))
        fmu.step(t, 0.05)
        t += 0.05
    return rows, t


@pytest.mark.parametrize("fmi", (2, 3))
def test_c_fmu_state_restores_the_virtual_target_estimator_and_path(fmus, fmi):
    """Save mid-run, run on, restore, run on again: the same outputs; and a serialised state runs on in a fresh instance."""
    path = PATHS["spline"]
    fmu = Driven(fmus[fmi][1], fmi, "c")
    fmu.initialize(_parameters(path, 2, 0, 1))
    _, t = _drive(fmu, path, 30, random.Random(1))
    saved = fmu.fmu.getFMUstate() if fmi == 2 else fmu.fmu.getFMUState()
    first, _ = _drive(fmu, path, 40, random.Random(2), t)
    if fmi == 2:
        fmu.fmu.setFMUstate(saved)
        blob = fmu.fmu.serializeFMUstate(saved)
    else:
        fmu.fmu.setFMUState(saved)
        blob = fmu.fmu.serializeFMUState(saved)
    again, _ = _drive(fmu, path, 40, random.Random(2), t)
    assert again == first
    # the estimator and the target moved in those steps: the state restored them, not a coincidence
    assert first[-1][OUTPUTS.index("s")] > first[0][OUTPUTS.index("s")] + 1.0
    assert first[-1][OUTPUTS.index("Vc_hat_x")] != first[0][OUTPUTS.index("Vc_hat_x")]
    # a fresh instance given only the serialised state (its path is rebuilt from the restored parameters)
    fresh = Driven(fmus[fmi][1], fmi, "c2")
    fresh.initialize(_parameters(PATHS["line"], 0, 0, 1))  # other parameters: replaced by the state's
    state = fresh.fmu.deSerializeFMUstate(blob) if fmi == 2 else fresh.fmu.deserializeFMUState(blob)
    if fmi == 2:
        fresh.fmu.setFMUstate(state)
    else:
        fresh.fmu.setFMUState(state)
    replay, _ = _drive(fresh, path, 40, random.Random(2), t)
    assert replay == first
    fmu.close()
    fresh.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_c_fmu_holds_still_at_zero_speed_as_the_python_one(fmus, fmi, capfd):
    fmus_ = [Driven(fmus[fmi][0], fmi, "py"), Driven(fmus[fmi][1], fmi, "c")]
    rows = []
    for f in fmus_:
        f.initialize(_parameters(PATHS["circle"], 0, 0, 1))
        f.set(x=1.0, y=2.0, psi=0.3, u=0.0, v=0.0, r=0.1)
        rows.append(f.get(OUTPUTS))
        f.step(0.0, 0.1)
        rows.append(f.get(OUTPUTS))
        f.close()
    assert rows[0] == rows[2] and rows[1] == rows[3]
    out = dict(zip(OUTPUTS, rows[2]))
    assert out["F"] == 0.0 and out["Gamma"] == 0.0 and out["lam"] == 0.4
    assert "c: the vehicle's total speed is zero; the law needs v_t > 0: commands set to zero" in capfd.readouterr().out


REFUSALS = [
    ({"path_type": 3, "path_points": "0 0; abc 1"}, "path_points: point 1 is not two numbers: 'abc 1'"),
    ({"path_type": 4, "path_points": "0 0; 1 1"}, "spline path: points needs at least 3 points, got 2"),
    ({"path_type": 3, "path_points": "0 0; 10 0; 10 3", "path_turn_radius": 5.0}, "waypoints path: turn_radius = 5.0 m is too large"),
    ({"path_type": 3, "path_points": "0 0; 10 0; 0 0"}, "waypoints path: points[1] reverses the direction (a 180 degree turn)"),
    ({"path_type": 3, "path_points": "0 0; 1e-10 0"}, "waypoints path: points[1] repeats points[0] ([1e-10, 0.0])"),
    ({"path_type": 1, "circle_R": 4.0, "path_offset": 4.0}, "offset path: lateral offset d = 4.0 m puts the curve through"),
    ({"path_type": 2}, "polynomial path: a and b are constant, the curve is a single point"),
    ({"path_type": 5, "liss_a": 1, "liss_b": 1, "liss_A": 3.0, "liss_B": 3.0}, "lissajous path: the curve has a cusp"),
    ({"Y_ur": -100.0}, "a bow-dominant vehicle is not supported by the torque law"),
]


@pytest.mark.parametrize("fmi", (2, 3))
def test_c_fmu_refuses_bad_parameters_naming_them(fmus, fmi, capfd):
    """The model's own refusals (values the declarations' bounds let through) say what the Python says."""
    for change, message in REFUSALS:
        fmu = Driven(fmus[fmi][1], fmi, "c")
        if fmi == 2:
            fmu.fmu.setupExperiment(startTime=0.0)
        fmu.set(**change)
        with pytest.raises(FMICallException):
            fmu.fmu.enterInitializationMode()
        logged = capfd.readouterr().out
        assert message in logged, (change, logged)
        fmu.fmu.freeInstance()


@pytest.mark.parametrize("fmi", (2, 3))
def test_c_fmu_refuses_out_of_bounds_values_when_they_are_set(fmus, fmi, capfd):
    fmu = Driven(fmus[fmi][1], fmi, "c")
    for name, value in (("circle_R", 0.0), ("path_type", 7), ("k1", -1.0), ("k2", 0.0)):
        with pytest.raises(FMICallException):
            fmu.set(**{name: value})
        assert f"{name} = " in capfd.readouterr().out
    # a path text of any length is held whole (as by the Python FMU), and read back as it was set
    text = "; ".join(f"{k}.5 {k % 7}.25" for k in range(1200))
    assert len(text) > 10 * 1023
    fmu.set(path_points=text)
    held = fmu.fmu.getString([fmu.vr["path_points"]])[0]
    assert (held.decode() if isinstance(held, bytes) else held) == text  # (fmpy: bytes in FMI 2, str in FMI 3)
    fmu.fmu.freeInstance()


def test_c_fmu_names_the_input_when_the_law_fails(fmus, capfd):
    """A law that overflows: the message is auvsync_fmu_support.diagnose's for the same values."""
    from auvsync_core.control import Gains, control_law
    from auvsync_core.vehicle_model import REMUS100_PRESTERO2001
    from auvsync_fmu_support.diagnose import explain

    fmu = Driven(fmus[2][1], 2, "c")
    path = PATHS["line"]
    fmu.initialize(_parameters(path, 0, 0, 1))
    inputs = {"x": 1.0, "y": 2.0, "psi": 0.3, "u": 1e200, "v": 0.0, "r": 0.0}
    fmu.set(**inputs)
    with pytest.raises(FMICallException):
        fmu.get(["F"])
    out = control_law(*inputs.values(), path.at(0.4), 1.0, 0.0, 0.0, REMUS100_PRESTERO2001, Gains())
    quantities = [*inputs.items(), ("u_d", 1.0), ("u_d_dot", 0.0), ("current_x", 0.0), ("current_y", 0.0), ("lambda", 0.4), ("s", 0.4)]
    expected = explain("c", f"the control law (non-finite result: F = {out.F}, Gamma = {out.Gamma}, lambda_dot = {out.lam_dot})", 0.0,
                       quantities)
    assert "largest: u = 1e+200" in expected and "probably diverged" in expected
    assert expected in capfd.readouterr().out
    fmu.fmu.freeInstance()


def test_c_controller_under_address_and_undefined_behaviour_sanitizers(fmus, tmp_path):
    """The FMU's own sources/ and a host that drives every path type through state, reset and a refusal."""
    with zipfile.ZipFile(fmus[2][1]) as z:
        z.extractall(tmp_path, [n for n in z.namelist() if n.startswith("sources/")])
    sources = tmp_path / "sources"
    host = Path(__file__).parent / "c_host" / "controller_sanitize.c"
    exe = tmp_path / "controller_sanitize"
    subprocess.run(["cc", *cc.FLAGS, *cc.SANITIZE, "-g", "-I", str(sources), *map(str, sorted(sources.glob("*.c"))), str(host),
                    "-o", str(exe), "-lm"], check=True)
    done = subprocess.run([str(exe)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "ERROR: AddressSanitizer" not in done.stderr and "runtime error" not in done.stderr
    assert "c: path_points: point 1 is not two numbers: '1 x'" in done.stderr
    rows = [line.split() for line in done.stdout.splitlines()]
    assert [int(r[0]) for r in rows] == [0, 1, 2, 3, 4, 5]
    assert all(float(r[1]) > 0.05 and math.isfinite(float(r[3])) for r in rows)  # every target moved; commands finite


# A survey of many lanes reaches the FMU as a long waypoint text: far past the 1023 characters the C layer
# once held, so the whole text must travel (a truncated text would end the path early and change the law).
LONG_SURVEY = Offset(lawnmower(0.0, 0.0, 0.2, 120, 8.0, 20.0, 2.5), 0.8)


@pytest.mark.parametrize("fmi", (2, 3))
def test_a_long_path_text_equals_the_python_fmu(fmus, fmi, monkeypatch):
    text = parameters_from_path(LONG_SURVEY)["path_points"]
    assert len(text) > 4 * 1023
    monkeypatch.setitem(PATHS, "long survey", LONG_SURVEY)
    rows, final = _run(fmus, fmi, "long survey", compensation=0, seed=11)
    _assert_equal(rows, final, f"FMI {fmi} long survey")


@pytest.mark.parametrize("fmi", (2, 3))
def test_the_path_text_is_part_of_the_fmu_state(fmus, fmi):
    """A serialised state of a long path, restored into an instance built for a short line, carries the text:
    both instances step on to equal outputs, and the state's size grows with the text."""
    _, c_path = fmus[fmi]
    long_params = _parameters(LONG_SURVEY, 0, 0, 1)
    short_params = _parameters(Line(0.0, 0.0, 0.0), 0, 0, 1)
    first, second = (Driven(c_path, fmi, name) for name in ("first", "second"))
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
