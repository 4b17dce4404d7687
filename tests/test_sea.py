"""Issue 8: ocean current, compensation, actuator limits, heterogeneous fleets.

Golden files (tests/data/golden_*.csv) were written by tests/data/make_golden.py
with the still-water, unlimited code before any of this existed.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from auvsync_core.control import Gains, control_law, current_estimator_rates
from auvsync_core.current import CurrentField, CurrentModel, body_components
from auvsync_core.paths import Line
from auvsync_core.vehicle_model import (
    NO_LIMITS,
    REMUS100_LIMITS,
    REMUS100_PRESTERO2001,
    ActuatorLimits,
    integrate_linear_inputs,
    integrate_plant,
)
from auvsync_orchestrator.cli import main
from auvsync_orchestrator.reference.engine import simulate
from auvsync_orchestrator.results.summary import sync_errors
from auvsync_orchestrator.run import run_cosim
from auvsync_orchestrator.scenario import builtin_names, parse_scenario

DATA = Path(__file__).parent / "data"
CROSS = 0.5 * math.pi  # a current towards +y: across the line along x
P = REMUS100_PRESTERO2001


def builtin(name: str) -> dict:
    return tomllib.loads((resources.files("auvsync_orchestrator.scenario") / "builtin" / f"{name}.toml").read_text())


def with_current(name, compensation, speed=0.2, direction=CROSS, stop=None, **current):
    d = builtin(name)
    d["environment"] = {"current": {"speed": speed, "direction": direction, **current}}
    d.setdefault("controller", {})["current_compensation"] = compensation
    if stop is not None:
        d["experiment"]["stop_time"] = stop
    return parse_scenario(d, name)


def golden(name, engine):
    path = DATA / f"golden_{name}_{engine}.csv"
    header = path.read_text().split("\n", 1)[0].split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1)


def scaled_gap(results, other, header, values):
    """max over columns and samples of |results - other| / (1 + max |golden column|): each column on its own scale."""
    scale = 1.0 + np.max(np.abs(values[:, 1:]), axis=0)
    gap = [np.max(np.abs(results.column(h)[::10] - (values[:, k] if other is None else other.column(h)[::10]))) for k, h in enumerate(header) if k > 0]
    return float(np.max(np.array(gap) / scale))


# --- still water and ideal actuators: exactly as before ------------------------------
#
# The golden files come from another machine, and two things in a run depend on the CPU:
# glibc picks FMA or plain variants of sin, cos, atan2, exp ... at load time (each within
# 1 ulp of the true value, so two variants differ by at most 2 ulp = 4.4e-16 of the result),
# and numpy's OpenBLAS picks a dot kernel (Haswell, SkylakeX, ...) whose summation order
# moves the last bits of the norm DOP853 controls its steps with (this AVX-512 machine
# reproduces the reference goldens bit for bit with OPENBLAS_CORETYPE=Haswell, and misses
# them by up to 3.8e-7 with its own SkylakeX kernels).  `make test-portable`
# runs these tests again with both switched to other variants.
#
# The co-simulation is fixed-step IEEE arithmetic: only libm's last bits can move it.  Its
# 200 steps of 0.01 s make about 10 libm calls per vehicle and step; in this exponentially
# stable closed loop a perturbation does not grow, so at most 200 x 10 x 4.4e-16 = 9e-13 of
# a variable's scale accumulates: COSIM_LIBM_BOUND.  Measured with the other libm variant:
# 3.4e-14 (case1).
COSIM_LIBM_BOUND = 1e-12
#
# The reference engine is adaptive: a last-bit change can accept a step one machine rejects,
# and from there the two runs take other steps.  Each still lies within DOP853's global error
# of the exact trajectory, and nothing bounds them closer.  So the golden run is held to that:
# its distance from this code's (nearly) exact trajectory, a run 1000 times tighter, must be
# of the size of the global error of a run at the default tolerances here.  Measured, the
# global errors of the same scenario on two machines differ by up to 4.3 times (case1_acoustic:
# 44.7 units of rtol on the golden's machine, 10.4 to 19.9 here with either libm and BLAS): factor 10.
# Both bounds still catch a change of the law: k1 changed by one part in 10^8 moves case1 by 5e-8
# (co-simulation) and 4e-8 (reference, against a bound of 2.2e-8) of the columns' scales.
REFERENCE_ERROR_FACTOR = 10.0


@pytest.mark.golden
@pytest.mark.parametrize("name", builtin_names())
def test_still_water_and_no_limits_are_identical_to_before(name, fmu_dir):
    """Every built-in scenario, both engines, as written and with an explicit zero current fed forward."""
    plain = parse_scenario(builtin(name), name)
    zero = with_current(name, "feedforward", speed=0.0)
    header, values = golden(name, "cosim")
    cosim = run_cosim(plain, fmu_dir, "gauss-seidel", 2.0, 0.01)
    assert np.allclose(cosim.time[::10], values[:, 0], atol=1e-12, rtol=0)
    assert scaled_gap(cosim, None, header, values) <= COSIM_LIBM_BOUND
    header, values = golden(name, "reference")
    ref = simulate(plain, 2.0, 0.01)
    exact = simulate(plain, 2.0, 0.01, rtol=1e-13, atol=1e-13)
    assert scaled_gap(exact, None, header, values) <= REFERENCE_ERROR_FACTOR * scaled_gap(ref, exact, header, values)
    # a zero current fed forward is the still-water code exactly: the same operations on the same
    # numbers in this process, bit for bit whatever the CPU
    for engine, run in (("cosim", cosim), ("reference", ref)):
        again = run_cosim(zero, fmu_dir, "gauss-seidel", 2.0, 0.01) if engine == "cosim" else simulate(zero, 2.0, 0.01)
        assert again.names == run.names and np.array_equal(again.values, run.values), engine


@pytest.mark.golden
def test_plant_integrator_in_still_water_is_eq3_exactly():
    state = (1.0, -2.0, 0.3, 1.2, 0.1, 0.05)
    old = integrate_linear_inputs(state, 5.0, 3.0, 0.4, -2.0, P, 0.01, 0.0025)
    zero = integrate_plant(state + (0.0, 0.0), 0.0, 5.0, 3.0, 0.4, -2.0, P, 0.01, 0.0025, NO_LIMITS, lambda t, x, y: (0.0, 0.0))
    assert max(abs(a - b) for a, b in zip(old, zero)) <= 1e-12
    # and a current does move the vehicle: by V_c h
    moved = integrate_plant(state + (0.0, 0.0), 0.0, 5.0, 3.0, 0.4, -2.0, P, 0.01, 0.0025, NO_LIMITS, lambda t, x, y: (0.0, 0.3))
    assert moved[1] - old[1] == pytest.approx(0.003, rel=1e-9)
    assert moved[3:6] == pytest.approx(old[3:6], abs=1e-15)  # the water-relative dynamics do not see a uniform current


# --- the law in a current -----------------------------------------------------------


@pytest.mark.golden
def test_feedforward_law_makes_the_model_exact_in_a_constant_current():
    """With the known current the law's predicted ground accelerations equal the plant's."""
    V = (0.15, -0.2)
    x, y, psi, u, v, r = 1.0, 2.0, 0.4, 1.3, 0.12, 0.07
    out = control_law(x, y, psi, u, v, r, Line(0.0, 0.0, 0.0).at(3.0), 1.5, 0.0, 0.0, P, Gains(), current=V)
    u_c, v_c = body_components(V[0], V[1], psi)
    from auvsync_core.vehicle_model import accelerations

    u_r_dot, v_r_dot, r_dot = accelerations(u - u_c, v - v_c, r, out.F, out.Gamma, P)
    # ground rates: u' = u_r' + r v_c, v' = v_r' - r u_c; the law imposes u' = -k4 (u - u_d)
    assert u_r_dot + r * v_c == pytest.approx(-1.0 * (u - 1.5), abs=1e-12)
    still = control_law(x, y, psi, u, v, r, Line(0.0, 0.0, 0.0).at(3.0), 1.5, 0.0, 0.0, P, Gains())
    assert abs(still.F - out.F) > 0.1 and abs(still.Gamma - out.Gamma) > 0.01


def test_current_estimator_converges_to_a_constant_current():
    V = (0.1, 0.25)
    x = y = 0.0
    est = [0.0, 0.0, 0.0, 0.0]
    h = 0.01
    for k in range(int(200 / h)):
        psi = 0.3 + 0.5 * math.sin(0.05 * k * h)
        u_r, v_r = 1.2, 0.05
        rates = current_estimator_rates(x, y, psi, u_r, v_r, *est, 0.4, 0.04)
        x += h * (u_r * math.cos(psi) - v_r * math.sin(psi) + V[0])
        y += h * (u_r * math.sin(psi) + v_r * math.cos(psi) + V[1])
        est = [e + h * d for e, d in zip(est, rates)]
    assert abs(est[2] - V[0]) < 1e-6 and abs(est[3] - V[1]) < 1e-6


def steady_cross_track(results, tail):
    m = results.time >= results.time[-1] - tail
    return float(np.max(np.abs(results.column("auv1_ctrl.y_e")[m])))


@pytest.mark.parametrize("name,stop,tail", [("line", 80.0, 20.0), ("circle", 200.0, 70.0)])
def test_cross_current_with_compensation(name, stop, tail, fmu_dir):
    """0.2 m/s across the line (towards +y; on the circle it turns through every relative angle)."""
    none = run_cosim(with_current(name, "none", stop=stop), fmu_dir, "gauss-seidel", stop, 0.01)
    # the paper's law leaves an error of order a metre (measured: line 1.36 m; circle 0.1-3.6 m, no steady state)
    assert steady_cross_track(none, tail) > 0.3
    for compensation in ("feedforward", "estimate"):
        res = run_cosim(with_current(name, compensation, stop=stop), fmu_dir, "gauss-seidel", stop, 0.01)
        assert steady_cross_track(res, tail) < 0.01, compensation
        # the current the law compensates is the true one (estimated or known)
        assert res.column("auv1_ctrl.Vc_hat_y")[-1] == pytest.approx(0.2, abs=1e-3)
        assert abs(res.column("auv1_ctrl.Vc_hat_x")[-1]) < 1e-3
        # the vehicle does drift: over ground it differs from through the water
        assert np.max(np.abs(res.column("auv1.v") - res.column("auv1.v_r"))) > 0.1


@pytest.mark.golden
def test_cosimulation_in_a_current_matches_the_reference(fmu_dir):
    sc = with_current("line", "estimate", stop=40.0, direction=2.0)
    ref = simulate(sc, 40.0, 0.01)
    cos = run_cosim(sc, fmu_dir, "gauss-seidel", 40.0, 0.01)
    d = np.hypot(ref.column("auv1.x") - cos.column("auv1.x"), ref.column("auv1.y") - cos.column("auv1.y"))
    assert d.max() < 0.05
    assert np.max(np.abs(ref.column("auv1_ctrl.Vc_hat_x") - cos.column("auv1_ctrl.Vc_hat_x"))) < 5e-3
    assert np.max(np.abs(ref.column("auv1.Vc_y") - cos.column("auv1.Vc_y"))) <= 1e-12


# --- Gauss-Markov current ------------------------------------------------------------

GM = dict(model="gauss_markov", mu=0.05, sigma=0.05, speed_min=0.1, speed_max=0.3, seed=7, dt=0.5)


@pytest.mark.golden
def test_gauss_markov_is_deterministic_bounded_and_mean_reverting():
    m = CurrentModel(speed=0.2, direction=1.0, **GM)
    a, b = CurrentField(m), CurrentField(m)
    times = np.arange(0.0, 4000.0, 0.25)
    va = np.array([a.speed_at(t) for t in times])
    vb = np.array([b.speed_at(t) for t in reversed(times)])[::-1]  # another order of evaluation
    assert np.array_equal(va, vb)
    assert va.min() >= 0.1 and va.max() <= 0.3
    assert va.max() - va.min() > 0.1  # it does vary, over most of its band
    assert abs(va.mean() - 0.2) < 0.02  # about its mean, not decaying towards 0
    other = CurrentField(CurrentModel(speed=0.2, direction=1.0, **{**GM, "seed": 8}))
    assert np.max(np.abs(va - np.array([other.speed_at(t) for t in times]))) > 0.05
    # the cache state restores exactly
    c = CurrentField(m)
    c.set_state(a.state())
    assert c.speed_at(3999.0) == a.speed_at(3999.0)


@pytest.mark.golden
def test_gauss_markov_run_same_seed_identical_and_within_bounds(fmu_dir):
    sc = with_current("line", "estimate", stop=40.0, **GM)
    first = run_cosim(sc, fmu_dir, "gauss-seidel", 40.0, 0.01)
    again = run_cosim(sc, fmu_dir, "gauss-seidel", 40.0, 0.01)
    assert np.array_equal(first.values, again.values)
    speed = np.hypot(first.column("auv1.Vc_x"), first.column("auv1.Vc_y"))
    assert speed.min() >= 0.1 - 1e-15 and speed.max() <= 0.3 + 1e-15
    assert speed.max() - speed.min() > 0.02
    ref = simulate(sc, 40.0, 0.01)
    assert np.max(np.abs(ref.column("auv1.Vc_y") - first.column("auv1.Vc_y"))) <= 1e-12
    d = np.hypot(ref.column("auv1.x") - first.column("auv1.x"), ref.column("auv1.y") - first.column("auv1.y"))
    assert d.max() < 0.05


# --- actuator limits ----------------------------------------------------------------


def test_limits_saturate_and_lag():
    lim = ActuatorLimits(F_min=-1.0, F_max=5.0, Gamma_max=2.0, tau_F=1.0, tau_Gamma=0.1)
    state = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    z = integrate_plant(state, 0.0, 100.0, 0.0, -100.0, 0.0, P, 1.0, 0.01, lim)
    # a step of a saturated command through a first-order lag: 5 (1 - e^-1) after tau_F
    assert z[6] == pytest.approx(5.0 * (1.0 - math.exp(-1.0)), rel=1e-8)
    assert z[7] == pytest.approx(-2.0, rel=1e-4)
    ideal = integrate_plant(state, 0.0, 100.0, 0.0, -100.0, 0.0, P, 1.0, 0.01)
    assert ideal[3] - z[3] > 1.0  # the saturated vehicle accelerates far less


def test_case1_with_remus100_limits_respects_them_on_every_sample(fmu_dir):
    d = builtin("case1")
    d["vehicle_model"]["limits"] = {"preset": "REMUS100"}
    sc = parse_scenario(d, "case1")
    res = run_cosim(sc, fmu_dir, "gauss-seidel", 60.0, 0.01)
    lim = REMUS100_LIMITS
    for v in sc.vehicles:
        F = res.column(f"{v.name}.F_applied")
        G = res.column(f"{v.name}.Gamma_applied")
        assert F.min() >= lim.F_min and F.max() <= lim.F_max
        assert np.abs(G).max() <= lim.Gamma_max
        # the law asks for far more than the limits: the saturation was active
        assert np.abs(res.column(f"{v.name}_ctrl.Gamma")).max() > 10 * lim.Gamma_max
    # the two outer vehicles cannot reach their 3 and 4 m/s: top speed sqrt(8.6 / 1.62) = 2.30 m/s
    u_top = math.sqrt(lim.F_max / -P.X_uabsu)
    assert res.column("auv4.u_r").max() <= u_top + 1e-6


# --- heterogeneous fleet ------------------------------------------------------------


def test_case1_with_one_vehicle_30_percent_heavier_converges(fmu_dir):
    d = builtin("case1")
    d["vehicles"][1]["model"] = {"coefficients": {"m": 1.3 * P.m, "I_z": 1.3 * P.I_z}}
    sc = parse_scenario(d, "case1")
    assert sc.speed_reference == "total"
    assert sc.vehicles[1].model.m == pytest.approx(1.3 * P.m) and sc.vehicles[0].model is None
    res = run_cosim(sc, fmu_dir, "gauss-seidel", 300.0, 0.01)
    assert sync_errors(res, sc)[-1] < 1e-2
    # the heavier vehicle really is heavier: it needs another force at the same speed
    ref = simulate(sc, 20.0, 0.01)
    plain = simulate(parse_scenario(builtin("case1"), "case1"), 20.0, 0.01)
    assert np.max(np.abs(ref.column("auv2_ctrl.Gamma") - plain.column("auv2_ctrl.Gamma"))) > 1.0  # measured 8.3 N m
    assert np.max(np.abs(ref.column("auv2_ctrl.F") - plain.column("auv2_ctrl.F"))) > 0.1  # measured 0.44 N
    # auv1 is the same vehicle: it differs only through the consensus (and the integrator tolerance)
    assert np.max(np.abs(ref.column("auv1_ctrl.Gamma") - plain.column("auv1_ctrl.Gamma"))) < 1e-3
    n = len(ref.time)
    assert np.max(np.abs(ref.column("auv2.x")[: n] - res.column("auv2.x")[: n])) < 0.05


# --- bad input ----------------------------------------------------------------------

BAD = [
    ("[vehicle_model.limits]\nGamma_max = -1.0", "vehicle_model.limits.Gamma_max: must be > 0"),
    ("[vehicle_model.limits]\ntau_F = -0.5", "vehicle_model.limits.tau_F: must be >= 0"),
    ("[vehicle_model.limits]\nF_min = 5.0\nF_max = 2.0", "vehicle_model.limits.F_min: must be < F_max"),
    ('[vehicle_model.limits]\npreset = "REMUS600"', "vehicle_model.limits.preset: unknown value"),
    ("[vehicle_model.limits]\nGamma_mx = 3.0", "vehicle_model.limits: give a preset"),
    ('[vehicle_model.limits]\npreset = "REMUS100"\nGamma_mx = 3.0', "vehicle_model.limits.Gamma_mx: unknown field (did you mean 'Gamma_max'?)"),
    ("[vehicles.model.limits]\nF_max = -8.0", "vehicles[0].model.limits.F_max: must be > 0"),
    ("[vehicles.model.coefficients]\nmass = 30.0", "vehicles[0].model.coefficients.mass: unknown coefficient"),
    ("[vehicles.model.coefficients]\nm = -30.0", "vehicles[0].model.coefficients: vehicle parameter m must be > 0"),
    ("[environment.current]\nspeed = -0.2", "environment.current.speed: must be >= 0"),
    ("[environment.current]\nspeed = 0.2\nmu = 0.1", "environment.current.mu: only used with model"),
    ('[environment.current]\nspeed = 0.2\nmodel = "gauss_markov"\nmu = 0.1\nsigma = 0.1\nspeed_max = 0.1',
     "environment.current.speed_max: must be >= speed"),
    ('[environment.current]\nspeed = 0.2\nmodel = "gauss_markov"\nmu = 0.0\nsigma = 0.1\nspeed_max = 0.5',
     "environment.current.mu: must be > 0"),
    ('[environment.current]\nspeed = 0.2\nmodel = "gauss_markov"\nmu = 0.1\nsigma = 0.1\nspeed_max = 0.5\nseed = 1.5',
     "environment.current.seed: must be an integer"),
    ("[environment.curent]\nspeed = 0.2", "environment.curent: unknown field (did you mean 'current'?)"),
    ('[controller]\ncurrent_compensation = "integral"', "controller.current_compensation: unknown value"),
    ("[controller]\nestimator_k_c = 0.0", "controller.estimator_k_c: must be > 0"),
]


@pytest.mark.parametrize("extra,message", BAD)
def test_bad_sea_input_exits_2_naming_the_field(extra, message, tmp_path, capsys):
    text = (resources.files("auvsync_orchestrator.scenario") / "builtin" / "circle.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text + "\n" + extra + "\n")
    code = main(["run", str(bad), "--out", str(tmp_path / "out"), "--engine", "reference"])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_sea_tables_parse(tmp_path, capsys):
    text = (resources.files("auvsync_orchestrator.scenario") / "builtin" / "circle.toml").read_text()
    good = tmp_path / "good.toml"
    good.write_text(text + """
[vehicle_model.limits]
preset = "REMUS100"
Gamma_max = 5.0
[controller]
current_compensation = "estimate"
[environment.current]
speed = 0.2
model = "gauss_markov"
mu = 0.02
sigma = 0.01
speed_max = 0.4
seed = 3
[vehicles.model.coefficients]
m = 35.0
""")
    sc = parse_scenario(tomllib.loads(good.read_text()), "good")
    assert sc.limits.Gamma_max == 5.0 and sc.limits.F_max == REMUS100_LIMITS.F_max
    assert sc.current.seed == 3 and sc.current_compensation == "estimate" and sc.vehicles[0].model.m == 35.0


# --- FMU state with the new states --------------------------------------------------


@pytest.mark.golden
@pytest.mark.parametrize("serialize", [False, True])
def test_state_round_trip_with_current_lags_and_estimator(fmu_dir, serialize):
    """Save vehicle and controller mid-run (Gauss-Markov current, lagged limited actuators,
    current estimator), continue, restore, continue again: the same numbers."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from auvsync_orchestrator.fmus.system import controller_parameters, vehicle_parameters

    d = builtin("line")
    d["environment"] = {"current": {"speed": 0.2, "direction": CROSS, **GM}}
    d["controller"] = {"current_compensation": "estimate"}
    d["vehicle_model"]["limits"] = {"preset": "REMUS100"}
    sc = parse_scenario(d, "line")
    spec = sc.vehicles[0]

    def open_(path, name, params):
        md = read_model_description(str(path))
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=name)
        fmu.instantiate()
        var = {v.name: v for v in md.modelVariables}
        for k, value in params.items():
            (fmu.setInteger if var[k].type in ("Integer", "Enumeration") else fmu.setReal)([var[k].valueReference], [value])
        return fmu, {v.name: v.valueReference for v in md.modelVariables}

    ctrl, cvr = open_(fmu_dir / "AuvsyncController.fmu", "c", controller_parameters(sc, spec))
    veh, vvr = open_(fmu_dir / "AuvsyncVehicle.fmu", "v", vehicle_parameters(sc, spec))
    for fmu in (ctrl, veh):
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    out = ["x", "y", "psi", "u", "v", "r", "u_r", "v_r", "Vc_x", "Vc_y"]
    inp = ["x", "y", "psi", "u", "v", "r", "u_r", "v_r", "current_x", "current_y"]
    ctrl.setReal([cvr["u_d"], cvr["u_d_dot"]], [1.5, 0.0])
    veh.setReal([vvr["current_x"], vvr["current_y"]], [0.0, 0.0])
    ctrl.setReal([cvr[n] for n in inp], veh.getReal([vvr[n] for n in out]))
    ctrl.exitInitializationMode()
    veh.exitInitializationMode()
    h = 0.02
    cmd = ["F", "Gamma", "F_dot", "Gamma_dot"]

    def step(k):
        ctrl.setReal([cvr[n] for n in inp], veh.getReal([vvr[n] for n in out]))
        veh.setReal([vvr[n] for n in cmd], ctrl.getReal([cvr[n] for n in cmd]))
        ctrl.doStep(k * h, h)
        veh.doStep(k * h, h)
        return (veh.getReal([vvr[n] for n in out + ["F_applied", "Gamma_applied"]])
                + ctrl.getReal([cvr[n] for n in ("lam", "Vc_hat_x", "Vc_hat_y")]))

    for k in range(500):
        step(k)
    saved = [f.getFMUstate() for f in (ctrl, veh)]
    if serialize:
        blobs = [f.serializeFMUstate(s) for f, s in zip((ctrl, veh), saved)]
    first = [step(k) for k in range(500, 900)]
    if serialize:
        saved = [f.deSerializeFMUstate(b) for f, b in zip((ctrl, veh), blobs)]
    for f, s in zip((ctrl, veh), saved):
        f.setFMUstate(s)
    second = [step(k) for k in range(500, 900)]
    assert max(abs(a - b) for ra, rb in zip(first, second) for a, b in zip(ra, rb)) <= 1e-12
    # the new states moved between save and end: current speed, actuator lags, estimate
    speed = [math.hypot(row[8], row[9]) for row in first]
    assert max(speed) - min(speed) > 1e-3
    assert max(abs(row[10] - first[0][10]) for row in first) > 1e-3
    assert max(abs(row[14] - first[0][14]) for row in first) > 1e-3
    for f in (ctrl, veh):
        f.terminate()
        f.fmi2FreeInstance(f.component)


# --- summary and figure -------------------------------------------------------------


def test_summary_and_trajectory_figure_show_the_sea(fmu_dir, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.quiver import Quiver

    from auvsync_orchestrator.results.figures import sea
    from auvsync_orchestrator.results.figures.fleet import plot_run
    from auvsync_orchestrator.run import RunSettings, run_scenario

    d = builtin("line")
    d["environment"] = {"current": {"speed": 0.2, "direction": CROSS}}
    d["vehicle_model"]["limits"] = {"preset": "REMUS100"}
    sc = parse_scenario(d, "line")
    res, summary = run_scenario(sc, RunSettings(stop_time=10.0), tmp_path / "out", fmu_dir)
    s = summary["sea"]
    assert s["current_speed_min"] == pytest.approx(0.2, abs=1e-12) and s["current_speed_max"] == pytest.approx(0.2, abs=1e-12)
    act = s["actuators"][0]
    assert act["limits"] == "REMUS100" and 0.0 <= act["F_applied_min"] and act["F_applied_max"] <= 8.6
    assert act["Gamma_applied_abs_max"] <= 3.6 and act["command_beyond_limits_fraction"] > 0.05
    assert (tmp_path / "out" / "summary.json").exists()
    assert any(p.name == "trajectories.png" for p in plot_run(res, sc, tmp_path / "fig"))
    fig, ax = plt.subplots()
    sea.draw_current(ax, res, sc)
    quivers = [c for c in ax.collections if isinstance(c, Quiver)]
    assert len(quivers) == 1 and np.allclose(quivers[0].V, 0.2) and np.allclose(quivers[0].U, 0.0, atol=1e-12)
    plt.close(fig)
    # still water: no arrows, no sea block
    still = parse_scenario(builtin("line"), "line")
    res2, summary2 = run_scenario(still, RunSettings(stop_time=2.0), tmp_path / "out2", fmu_dir)
    assert "sea" not in summary2
    fig, ax = plt.subplots()
    sea.draw_current(ax, res2, still)
    assert not ax.collections
    plt.close(fig)


@pytest.mark.golden
def test_cosimulation_with_limits_and_a_current_matches_the_reference(fmu_dir):
    """Saturation, lags and a fed-forward current in both engines (measured: 2.6e-5 m over 40 s)."""
    d = builtin("line")
    d["vehicle_model"]["limits"] = {"preset": "REMUS100"}
    d["environment"] = {"current": {"speed": 0.2, "direction": CROSS}}
    d["controller"] = {"current_compensation": "feedforward"}
    d["vehicles"][0]["u_d"] = 1.0
    sc = parse_scenario(d, "line")
    ref = simulate(sc, 30.0, 0.01)
    cos = run_cosim(sc, fmu_dir, "gauss-seidel", 30.0, 0.01)
    assert np.max(np.hypot(ref.column("auv1.x") - cos.column("auv1.x"), ref.column("auv1.y") - cos.column("auv1.y"))) < 1e-3
    assert np.max(np.abs(ref.column("auv1.Gamma_applied") - cos.column("auv1.Gamma_applied"))) < 0.05
    assert np.mean(np.abs(cos.column("auv1_ctrl.Gamma")) > 3.6) > 0.3  # the torque limit was active for long


def test_a_diverging_loop_is_an_error_not_nan(fmu_dir):
    """The paper's law in a 0.5 m/s cross-current goes unstable (measured: at 8.7 s); the vehicle says so."""
    from auvsync_orchestrator.common.errors import CoSimulationError

    # the master's divergence check names the first output to blow up (auv1_ctrl's torque, at 8.71 s)
    with pytest.raises(CoSimulationError, match=r"auv1(_ctrl)?: \w+ (reached|became non-finite).* at t = 8\.\d+ s") as err:
        run_cosim(with_current("line", "none", speed=0.5, stop=80.0), fmu_dir, "gauss-seidel", 80.0, 0.01)
    assert 1.0 < err.value.partial.time[-1] < 80.0


def test_per_vehicle_limits_apply_to_that_vehicle_only(fmu_dir):
    d = builtin("case1")
    d["vehicles"][0]["model"] = {"limits": {"Gamma_max": 3.6, "tau_Gamma": 0.1}}
    sc = parse_scenario(d, "case1")
    cos = run_cosim(sc, fmu_dir, "gauss-seidel", 5.0, 0.01)
    ref = simulate(sc, 5.0, 0.01)
    for res in (cos, ref):
        assert np.abs(res.column("auv1.Gamma_applied")).max() <= 3.6
        assert np.abs(res.column("auv2.Gamma_applied")).max() > 30.0  # unlimited
        assert np.array_equal(res.column("auv2.Gamma_applied"), res.column("auv2_ctrl.Gamma"))
    d = np.hypot(ref.column("auv1.x") - cos.column("auv1.x"), ref.column("auv1.y") - cos.column("auv1.y"))
    assert d.max() < 1e-3


def test_linear_shear_in_both_engines(fmu_dir):
    f = CurrentField(CurrentModel(speed=0.2, direction=0.0, shear=0.01, shear_direction=CROSS))
    assert f.velocity(0.0, 3.0, 10.0) == pytest.approx((0.3, 0.0), abs=1e-15)  # 0.2 + 0.01 * 10 m along +y
    assert f.velocity(5.0, -7.0, -5.0) == pytest.approx((0.15, 0.0), abs=1e-15)
    sc = with_current("line", "feedforward", speed=0.2, direction=0.0, stop=20.0, shear=0.01, shear_direction=CROSS)
    cos = run_cosim(sc, fmu_dir, "gauss-seidel", 20.0, 0.01)
    ref = simulate(sc, 20.0, 0.01)
    # the current follows the vehicle's y: 0.2 + 0.01 y along x
    assert np.allclose(cos.column("auv1.Vc_x"), 0.2 + 0.01 * cos.column("auv1.y"), atol=1e-12, rtol=0)
    assert np.ptp(cos.column("auv1.Vc_x")) > 0.03
    d = np.hypot(ref.column("auv1.x") - cos.column("auv1.x"), ref.column("auv1.y") - cos.column("auv1.y"))
    assert d.max() < 0.05
