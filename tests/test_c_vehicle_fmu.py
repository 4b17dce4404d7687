"""The C vehicle FMU against the Python vehicle FMU: the same inputs, step by step, every output equal.

Both FMUs are built from the same declarations (the C one by ``auvsync build --impl c``'s builder) and
driven through fmpy: the commands (held or ramped), the current inputs and a step of varying size set, every
output read (the lazy refresh after an input changed), then a step.  Still water with ideal actuators, a
sheared constant current with the REMUS 100 limits, a Gauss-Markov current with lags shorter than the
sub-step, current inputs alone; FMI 2 and FMI 3.  The C plant mirrors the Python's operations on the same
libm, so the outputs are compared with ``==``.  Then an FMU state saved and restored mid-run, and refusals
and a diverged step with the Python's messages.
"""

from __future__ import annotations

import math
import random
import shutil
from dataclasses import replace

import pytest
from fmpy.fmi1 import FMICallException

from auvsync_core.current import CurrentModel
from auvsync_core.vehicle_model import REMUS100_PRESTERO2001, ActuatorLimits
from auvsync_orchestrator.fmus import build
from auvsync_orchestrator.fmus.cfmu import package
from auvsync_vehicle_fmu.slave import VARIABLES
from tests.test_c_controller_fmu import Driven

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")

OUTPUTS = tuple(v.name for v in VARIABLES if v.causality == "output")
REMUS = {"actuator_limits": 1, "F_min": 0.0, "F_max": 8.6, "Gamma_max": 3.6, "tau_F": 1.0, "tau_Gamma": 0.1}
CASES = {
    "still": {},
    "constant_shear_remus": {"current_model": 1, "current_speed": 0.3, "current_direction": 2.0, "current_shear": 0.004,
                             "current_shear_direction": -0.6, **REMUS},
    "gauss_markov_fast_lags": {"current_model": 2, "current_speed": 0.25, "current_direction": -1.0, "current_mu": 0.2,
                               "current_sigma": 0.15, "current_speed_min": 0.05, "current_speed_max": 0.5,
                               "current_seed": 977, "current_dt": 0.15, "actuator_limits": 1, "F_min": -1.0,
                               "F_max": 6.0, "Gamma_max": 1.0, "tau_F": 0.002, "tau_Gamma": 0.0005, "max_substep": 0.02},
    "saturation_only": {"actuator_limits": 1, "F_min": -2.0, "F_max": 5.0, "Gamma_max": 0.5},
}


START = {"x0": 3.0, "y0": -2.0, "psi0": 0.4, "u0": 1.2, "v0": 0.05, "r0": -0.02}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """{fmi: (python fmu, c fmu)} built into one temporary folder."""
    out = tmp_path_factory.mktemp("vehicle_fmus")
    built = {}
    for fmi in (2, 3):
        spec = build.specs(fmi)["vehicle"]
        built[fmi] = (build.build_fmu(spec, out), package.build_c_fmu(spec, out, platforms=["x86_64-linux"])[0])
    return built


def _inputs(rng, t, case):
    ramp = rng.random() < 0.5
    moving_current = case == "current_inputs" or rng.random() < 0.2
    return {"F": 8.0 + 8.0 * math.sin(0.4 * t) + rng.gauss(0, 1.0), "Gamma": 5.0 * math.sin(1.3 * t) + rng.gauss(0, 0.5),
            "F_dot": rng.gauss(0, 5.0) if ramp else 0.0, "Gamma_dot": rng.gauss(0, 3.0) if ramp else 0.0,
            "current_x": rng.gauss(0.05, 0.05) if moving_current else 0.0, "current_y": -0.03 if moving_current else 0.0}


def _pair(fmus_, fmi, parameters):
    python_path, c_path = fmus_[fmi]
    pair = (Driven(python_path, fmi, "py"), Driven(c_path, fmi, "c"))
    for f in pair:
        f.initialize({**START, **parameters})
    return pair


def _steps(pair, rng, case, t, n, rows):
    for _ in range(n):
        inputs = _inputs(rng, t, case)
        row = []
        for f in pair:
            f.set(**inputs)
            row.append(f.get(OUTPUTS))
        rows.append(row)
        h = rng.choice((0.05, 0.1, 0.1, 0.013, 0.2))
        for f in pair:
            f.step(t, h)
        t += h
    return t


def _assert_equal(rows, where):
    for k, (a, b) in enumerate(rows):
        for n, x, y in zip(OUTPUTS, a, b):
            assert x == y, f"{where}, step {k}: {n}: Python {x!r}, C {y!r}"


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("case", [*CASES, "current_inputs"])
def test_c_vehicle_equals_python_vehicle_step_by_step(fmus, fmi, case, capsys):
    pair = _pair(fmus, fmi, CASES.get(case, {}))
    rows = []
    try:
        _steps(pair, random.Random(case), case, 0.0, 150, rows)
        rows.append([f.get(OUTPUTS) for f in pair])
    finally:
        for f in pair:
            f.close()
    _assert_equal(rows, f"FMI {fmi} {case}")
    out = dict(zip(OUTPUTS, rows[-1][1]))
    assert math.hypot(out["x"] - START["x0"], out["y"] - START["y0"]) > 5.0  # it went somewhere
    if case != "still" and case != "saturation_only":  # a current acts
        assert out["Vc_x"] != 0.0 and out["u"] != out["u_r"]
    if "actuator_limits" in CASES.get(case, {}):
        lim = CASES[case]
        applied = [dict(zip(OUTPUTS, row[1])) for row in rows]
        assert all(lim["F_min"] <= a["F_applied"] <= lim["F_max"] and abs(a["Gamma_applied"]) <= lim["Gamma_max"] for a in applied)
        # the bounds were reached (through the lags, to within 2 %)
        assert min(a["Gamma_applied"] for a in applied) < -0.98 * lim["Gamma_max"]
        assert max(a["F_applied"] for a in applied) > 0.98 * lim["F_max"]
    printed = capsys.readouterr().out  # fmpy's logger: neither FMU warned or failed
    assert "[ERROR]" not in printed and "[WARNING]" not in printed, printed


@pytest.mark.parametrize("fmi", (2, 3))
def test_a_restored_fmu_state_continues_as_the_python_one(fmus, fmi):
    pair = _pair(fmus, fmi, CASES["gauss_markov_fast_lags"])
    rows = []
    try:
        rng = random.Random(4)
        t = _steps(pair, rng, "gm", 0.0, 40, rows)
        saved = [f.fmu.getFMUstate() if fmi == 2 else f.fmu.getFMUState() for f in pair]
        _steps(pair, random.Random(5), "gm", t, 30, rows)  # the grid cache moves on
        for f, s in zip(pair, saved):
            f.fmu.setFMUstate(s) if fmi == 2 else f.fmu.setFMUState(s)
        first = [f.get(OUTPUTS) for f in pair]
        rows.append(first)
        _steps(pair, random.Random(6), "gm", t, 30, rows)
        rows.append([f.get(OUTPUTS) for f in pair])
    finally:
        for f in pair:
            f.close()
    _assert_equal(rows, f"FMI {fmi} restored")
    # the restored state is the saved one (rows[40] was read just after the save), not the one 30 steps on
    state = [OUTPUTS.index(n) for n in ("x", "y", "psi", "u_r", "v_r", "r")]
    assert [first[1][i] for i in state] == [rows[40][1][i] for i in state]
    assert first[1][state[0]] != rows[69][1][state[0]]


def _refusal(fmus_, fmi, parameters, capsys):
    """The lines fmpy's logger printed while the C FMU refused to initialise."""
    f = Driven(fmus_[fmi][1], fmi, "c")
    capsys.readouterr()
    try:
        with pytest.raises(FMICallException):
            f.initialize({**START, **parameters})
    finally:
        f.fmu.freeInstance()
    return capsys.readouterr().out.splitlines()


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("parameters, python", [
    ({"actuator_limits": 1, "F_min": 5.0, "F_max": 2.0}, lambda: ActuatorLimits(F_min=5.0, F_max=2.0)),
    ({"current_model": 2, "current_speed": 0.5, "current_speed_max": 0.4},
     lambda: CurrentModel(model="gauss_markov", speed=0.5, speed_max=0.4)),
    ({"Y_ur": -40.0}, lambda: replace(REMUS100_PRESTERO2001, Y_ur=-40.0)),
    ({"N_rdot": 3.45}, lambda: replace(REMUS100_PRESTERO2001, N_rdot=3.45)),
])
def test_bad_parameters_are_refused_with_the_pythons_message(fmus, fmi, parameters, python, capsys):
    messages = _refusal(fmus, fmi, parameters, capsys)
    with pytest.raises(ValueError) as err:
        python()
    expected = str(err.value)
    assert any(m.endswith(expected) for m in messages), (expected, messages)


@pytest.mark.parametrize("fmi", (2, 3))
def test_a_diverging_step_names_the_state_as_the_python_does(fmus, fmi, capsys):
    failed, printed = [], []
    for path in fmus[fmi]:  # Python, then C
        f = Driven(path, fmi, "auv")
        capsys.readouterr()
        try:
            f.initialize({**START, "r0": 1e200})
            with pytest.raises(FMICallException):  # fmpy raises on an Error status
                f.step(0.0, 0.1)
            failed.append(f)
        finally:
            f.fmu.freeInstance()
        printed.append(capsys.readouterr().out)
    assert len(failed) == 2
    c_text = [m for m in printed[1].splitlines() if "integrating the state" in m]
    assert c_text, printed
    text = c_text[0][c_text[0].index("auv: "):]
    assert text.startswith("auv: integrating the state over [0, 0.1] s at t = 0 s failed; largest: r = 1e+200")
    assert text.endswith("(ValueError: math domain error); the run has probably diverged: the step size may be too large for these gains")
    assert text in printed[0], (text, printed[0])
