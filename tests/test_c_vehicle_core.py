"""The C twin of the vehicle plant and the current (src/auvsync_c/core: vehicle_model, current) against the Python core.

The C files are compiled into a shared library with the house flags (C99, -Wall -Wextra -Werror,
-ffp-contract=off, -O2) and called through ctypes.  Both sides use only + - * / and the machine's libm
(CPython's math module calls the same glibc sin, cos, exp, expm1, log, sqrt), in the same order of
operations, so every comparison here is exact: ``==`` on every number, on seeded random inputs, and the
same message where the Python refuses a parameter.
"""

from __future__ import annotations

import ctypes as C
import math
import random
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import pytest

from auvsync_core import vehicle_model as vm
from auvsync_core.current import CurrentField, CurrentModel, body_components, normal_draw

CORE = Path(__file__).resolve().parents[1] / "src" / "auvsync_c" / "core"
FLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off", "-fPIC", "-shared"]

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")

P = vm.REMUS100_PRESTERO2001
COEFFICIENTS = tuple(P.coefficients())

# integrate_plant in a CurrentField, for the test: the field's velocity is the callback
_EXPORTS = r"""
#include "current.h"
#include "vehicle_model.h"
static void field_velocity(void *ctx, double t, double x, double y, double *V_cx, double *V_cy) {
    current_velocity((CurrentField *)ctx, t, x, y, V_cx, V_cy);
}
int test_integrate_plant_in_field(double z[8], double t0, double F, double F_dot, double Gamma, double Gamma_dot,
                                   const VehicleParameters *p, double h, double max_substep,
                                   const ActuatorLimits *limits, CurrentField *field) {
    return integrate_plant(z, t0, F, F_dot, Gamma, Gamma_dot, p, h, max_substep, limits, field ? field_velocity : 0, field);
}
"""


class Params(C.Structure):
    _fields_ = [(n, C.c_double) for n in COEFFICIENTS]


class Limits(C.Structure):
    _fields_ = [(n, C.c_double) for n in ("F_min", "F_max", "Gamma_max", "tau_F", "tau_Gamma")] + [("ideal", C.c_int)]


class Model(C.Structure):
    _fields_ = [(n, C.c_double) for n in ("speed", "direction")] + [("model", C.c_int)] + [
        (n, C.c_double) for n in ("mu", "sigma", "speed_min", "speed_max")] + [("seed", C.c_int64)] + [
        (n, C.c_double) for n in ("dt", "shear", "shear_direction")]


class Field(C.Structure):
    _fields_ = [("model", Model)] + [(n, C.c_double) for n in ("a", "b", "cos_", "sin_", "cg", "sg")] + [
        ("top", C.c_int64), ("v_top", C.c_double), ("v_below", C.c_double), ("has_below", C.c_int)]


D = C.c_double
PD = C.POINTER(C.c_double)
SIGNATURES = {
    "surge_damping": (D, D, D, C.POINTER(Params)),
    "sway_damping": (D, D, D, C.POINTER(Params)),
    "yaw_damping": (D, D, D, D, C.POINTER(Params)),
    "accelerations": (None, D, D, D, D, D, C.POINTER(Params), PD),
    "state_derivative": (C.c_int, PD, D, D, C.POINTER(Params), PD),
    "relative_state_derivative": (C.c_int, PD, D, D, C.POINTER(Params), D, D, PD),
    "integrate_held_inputs": (C.c_int, PD, D, D, C.POINTER(Params), D, D),
    "integrate_linear_inputs": (C.c_int, PD, D, D, D, D, C.POINTER(Params), D, D),
    "test_integrate_plant_in_field": (C.c_int, PD, D, D, D, D, D, C.POINTER(Params), D, D, C.POINTER(Limits), C.POINTER(Field)),
    "saturate": (None, C.POINTER(Limits), D, D, PD),
    "applied_forces": (None, D, D, D, D, C.POINTER(Limits), PD),
    "lag_response": (D, D, D, D, D, D),
    "vehicle_error_text": (C.c_char_p, C.c_int),
    "vehicle_parameters_check": (C.c_int, C.POINTER(Params), C.c_char_p, C.c_size_t),
    "actuator_limits_check": (C.c_int, C.POINTER(Limits), C.c_char_p, C.c_size_t),
    "current_model_check": (C.c_int, C.POINTER(Model), C.c_char_p, C.c_size_t),
    "normal_draw": (D, C.c_int64, C.c_int64),
    "current_field_init": (None, C.POINTER(Field), C.POINTER(Model)),
    "grid_value": (D, C.POINTER(Field), C.c_int64),
    "speed_at": (D, C.POINTER(Field), D),
    "current_velocity": (None, C.POINTER(Field), D, D, D, PD, PD),
    "current_field_set_state": (None, C.POINTER(Field), C.c_int64, D),
    "body_components": (None, D, D, D, PD, PD),
}


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    out = tmp_path_factory.mktemp("cvehicle")
    (out / "exports.c").write_text(_EXPORTS)
    so = out / "libvehicle.so"
    sources = [CORE / "vehicle_model.c", CORE / "current.c", out / "exports.c"]
    subprocess.run(["cc", *FLAGS, "-I", str(CORE), "-o", str(so), *map(str, sources), "-lm"], check=True)
    lib = C.CDLL(str(so))
    for name, (restype, *argtypes) in SIGNATURES.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = restype, argtypes
    return lib


def c_params(p):
    return Params(*(getattr(p, n) for n in COEFFICIENTS))


def c_limits(lim):
    return Limits(lim.F_min, lim.F_max, lim.Gamma_max, lim.tau_F, lim.tau_Gamma, 1 if lim is vm.NO_LIMITS else 0)


def c_model(m):
    return Model(m.speed, m.direction, {"constant": 0, "gauss_markov": 1}[m.model], m.mu, m.sigma, m.speed_min,
                 m.speed_max, m.seed, m.dt, m.shear, m.shear_direction)


def c_field(lib, m):
    f = Field()
    lib.current_field_init(C.byref(f), C.byref(c_model(m)))
    return f


def arr(values):
    return (C.c_double * len(values))(*values)


def random_params(rng):
    """REMUS with every coefficient moved by up to 30 % (X_vv made non-zero), still a valid vehicle."""
    values = {n: v * rng.uniform(0.7, 1.3) for n, v in P.coefficients().items()}
    values["X_vv"] = rng.uniform(-5.0, 0.0)
    return vm.VehicleParameters(name="random", **values)


def random_state(rng, n=6):
    z = [rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-7, 7), rng.uniform(-0.5, 2.5), rng.uniform(-0.5, 0.5),
         rng.uniform(-0.8, 0.8)]
    return z + [rng.uniform(-3, 10), rng.uniform(-4, 4)][: n - 6]


def test_damping_accelerations_and_derivatives_equal_python(lib):
    rng = random.Random(20261223)
    out = arr([0.0] * 6)
    for _ in range(400):
        p = random_params(rng)
        cp = c_params(p)
        z = random_state(rng)
        F, G, Vx, Vy = rng.uniform(-20, 20), rng.uniform(-5, 5), rng.uniform(-1, 1), rng.uniform(-1, 1)
        u, v, r = z[3], z[4], z[5]
        assert lib.surge_damping(u, v, cp) == vm.surge_damping(u, v, p)
        assert lib.sway_damping(u, v, cp) == vm.sway_damping(u, v, p)
        assert lib.yaw_damping(u, v, r, cp) == vm.yaw_damping(u, v, r, p)
        lib.accelerations(u, v, r, F, G, cp, out)
        assert tuple(out[:3]) == vm.accelerations(u, v, r, F, G, p)
        lib.state_derivative(arr(z), F, G, cp, out)
        assert tuple(out) == vm.state_derivative(z, F, G, p)
        lib.relative_state_derivative(arr(z), F, G, cp, Vx, Vy, out)
        assert tuple(out) == vm.relative_state_derivative(z, F, G, p, Vx, Vy)


def test_rk4_steps_with_held_and_ramped_inputs_equal_python(lib):
    rng = random.Random(7)
    for _ in range(150):
        p = random_params(rng)
        z = random_state(rng)
        h = rng.choice([0.0, -0.1, 0.01, 0.05, 0.1, 0.3, rng.uniform(0.001, 1.0)])
        sub = rng.choice([h / 3 if h > 0 else 0.01, 0.01, 0.004, rng.uniform(0.001, 0.5)])
        F, F_dot, G, G_dot = rng.uniform(-20, 20), rng.uniform(-50, 50), rng.uniform(-5, 5), rng.uniform(-20, 20)
        c = arr(z)
        assert lib.integrate_linear_inputs(c, F, F_dot, G, G_dot, c_params(p), h, sub) == 0
        assert tuple(c) == vm.integrate_linear_inputs(z, F, F_dot, G, G_dot, p, h, sub)
        c = arr(z)
        assert lib.integrate_held_inputs(c, F, G, c_params(p), h, sub) == 0
        assert tuple(c) == vm.integrate_held_inputs(z, F, G, p, h, sub)


def random_limits(rng):
    kind = rng.randrange(4)
    if kind == 0:
        return vm.NO_LIMITS
    F_max = rng.uniform(0.5, 15.0)
    tau = [0.0, 0.0]
    if kind >= 2:  # lags, from far shorter than the sub-step to far longer
        tau = [rng.choice([0.0, 10 ** rng.uniform(-4, 1)]), 10 ** rng.uniform(-4, 1)]
    return vm.ActuatorLimits(F_min=rng.choice([-math.inf, 0.0, -2.0]), F_max=F_max, Gamma_max=rng.uniform(0.2, 5.0),
                             tau_F=tau[0], tau_Gamma=tau[1], name="random")


def random_current(rng):
    kind = rng.randrange(4)
    if kind == 0:
        return None
    shear = rng.uniform(-0.01, 0.01) if kind == 3 else 0.0
    if kind == 1:
        return CurrentModel(speed=rng.uniform(0, 1), direction=rng.uniform(-4, 4), shear=shear, shear_direction=rng.uniform(-4, 4))
    return CurrentModel(speed=0.3, direction=rng.uniform(-4, 4), model="gauss_markov", mu=rng.uniform(0.01, 0.5),
                        sigma=rng.uniform(0.0, 0.3), speed_min=0.1, speed_max=rng.uniform(0.3, 1.0), seed=rng.randrange(2**31),
                        dt=rng.choice([0.05, 0.5, 2.0]), shear=shear, shear_direction=rng.uniform(-4, 4))


def test_the_plant_with_limits_lags_and_a_current_equals_python_step_after_step(lib):
    rng = random.Random(11)
    for case in range(40):
        p, lim, m = random_params(rng), random_limits(rng), random_current(rng)
        py_field = None if m is None else CurrentField(m)
        c_fld = None if m is None else c_field(lib, m)
        z = random_state(rng, 8)
        z[6], z[7] = lim.saturate(z[6], z[7])
        c = arr(z)
        t, h, sub = rng.uniform(0, 100), rng.choice([0.01, 0.05, 0.1]), rng.choice([0.01, 0.004, 0.03])
        for k in range(25):
            F, F_dot, G, G_dot = rng.uniform(-20, 20), rng.choice([0.0, rng.uniform(-80, 80)]), rng.uniform(-6, 6), rng.uniform(-30, 30)
            z = vm.integrate_plant(tuple(z), t, F, F_dot, G, G_dot, p, h, sub, lim,
                                   None if py_field is None else py_field.velocity)
            assert lib.test_integrate_plant_in_field(c, t, F, F_dot, G, G_dot, c_params(p), h, sub, c_limits(lim),
                                                     None if c_fld is None else C.byref(c_fld)) == 0
            assert tuple(c) == z, (case, k, lim, m)
            out = arr([0.0, 0.0])
            lib.applied_forces(z[6], z[7], F, G, c_limits(lim), out)
            assert tuple(out) == vm.applied_forces(z[6], z[7], F, G, lim)
            lib.saturate(c_limits(lim), F, G, out)
            assert tuple(out) == lim.saturate(F, G)
            t = t + h
        if lim.tau_F > 0.0 or lim.tau_Gamma > 0.0:
            assert lim.F_min <= z[6] <= lim.F_max and abs(z[7]) <= lim.Gamma_max


def test_a_diverging_step_fails_where_the_python_raises(lib):
    # r = 1e200: r|r| overflows to inf in the first stage, psi becomes inf in the third, and math.cos(inf)
    # raises "math domain error"; the C returns -1 at the same stage.  r = 1e10 grows to 1e157, finite on both sides.
    for r, fails in ((1e200, True), (1e10, False)):
        z = [0.0, 0.0, 0.0, 1.0, 0.0, r]
        for name, call, c_call in (
            ("held", lambda z=z: vm.integrate_linear_inputs(z, 1.0, 0.0, 0.0, 0.0, P, 0.1, 0.1),
             lambda c: lib.integrate_linear_inputs(c, 1.0, 0.0, 0.0, 0.0, c_params(P), 0.1, 0.1)),
            ("plant", lambda z=z: vm.integrate_plant(z + [0.0, 0.0], 0.0, 1.0, 0.0, 0.0, 0.0, P, 0.1, 0.1),
             lambda c: lib.test_integrate_plant_in_field(c, 0.0, 1.0, 0.0, 0.0, 0.0, c_params(P), 0.1, 0.1,
                                                         c_limits(vm.NO_LIMITS), None)),
        ):
            c = arr(z + [0.0, 0.0])
            if fails:
                with pytest.raises(ValueError, match="math domain error"):
                    call()
                assert c_call(c) == -1, name
            else:
                assert c_call(c) == 0 and tuple(c)[:6] == tuple(call())[:6], name


@pytest.mark.parametrize("h, max_substep, error, code", [
    (1.0, 5e-324, OverflowError, -2),  # math.ceil(inf): "cannot convert float infinity to integer"
    (math.nan, 0.01, ValueError, -3),  # math.ceil(nan): "cannot convert float NaN to integer"
])
def test_a_substep_count_python_cannot_take_is_refused(lib, h, max_substep, error, code):
    z = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]
    with pytest.raises(error) as err:
        vm.integrate_plant(z, 0.0, 1.0, 0.0, 0.0, 0.0, P, h, max_substep)
    with pytest.raises(error):
        vm.integrate_linear_inputs(z[:6], 1.0, 0.0, 0.0, 0.0, P, h, max_substep)
    c = arr(z)
    assert lib.integrate_linear_inputs(c, 1.0, 0.0, 0.0, 0.0, c_params(P), h, max_substep) == code
    assert lib.test_integrate_plant_in_field(c, 0.0, 1.0, 0.0, 0.0, 0.0, c_params(P), h, max_substep,
                                             c_limits(vm.NO_LIMITS), None) == code
    assert lib.vehicle_error_text(code).decode() == f"{error.__name__}: {err.value}"
    assert tuple(c) == tuple(z)  # nothing moved


def test_lag_response_equals_python_over_many_time_constants(lib):
    rng = random.Random(3)
    for _ in range(2000):
        args = (rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(-1e3, 1e3), 10 ** rng.uniform(-9, 4), rng.uniform(0, 0.5))
        assert lib.lag_response(*args) == vm.lag_response(*args)


def test_normal_draws_and_the_gauss_markov_field_equal_python_for_several_seeds(lib):
    rng = random.Random(5)
    for seed in (0, 1, 42, 2**31 - 1):
        for k in list(range(50)) + [rng.randrange(2**32) for _ in range(50)]:
            assert lib.normal_draw(seed, k) == normal_draw(seed, k)
        m = CurrentModel(speed=0.25, direction=0.7, model="gauss_markov", mu=0.05, sigma=0.08, speed_min=0.05,
                         speed_max=0.6, seed=seed, dt=0.5, shear=0.002, shear_direction=-1.1)
        py, c = CurrentField(m), c_field(lib, m)
        vx, vy = D(), D()
        times = sorted(rng.uniform(-1, 200) for _ in range(300)) + [rng.uniform(0, 200) for _ in range(50)]  # then backwards
        for t in times:
            x, y = rng.uniform(-500, 500), rng.uniform(-500, 500)
            assert lib.speed_at(C.byref(c), t) == py.speed_at(t), (seed, t)
            lib.current_velocity(C.byref(c), t, x, y, C.byref(vx), C.byref(vy))
            assert (vx.value, vy.value) == py.velocity(t, x, y)
        assert [lib.grid_value(C.byref(c), k) for k in range(0, 400, 7)] == [py.grid_value(k) for k in range(0, 400, 7)]
        # a restored cache state: the values stay functions of the seed and the time
        k, v_k = py.state()
        fresh_py, fresh_c = CurrentField(m), c_field(lib, m)
        fresh_py.set_state([k, v_k])
        lib.current_field_set_state(C.byref(fresh_c), k, v_k)
        for t in (k * 0.5 + 0.3, 10.0, (k - 1) * 0.5 + 0.1):
            assert lib.speed_at(C.byref(fresh_c), t) == fresh_py.speed_at(t) == py.speed_at(t)


def test_constant_current_and_body_components_equal_python(lib):
    rng = random.Random(9)
    uc, vc, vx, vy = D(), D(), D(), D()
    for _ in range(300):
        m = CurrentModel(speed=rng.uniform(0, 2), direction=rng.uniform(-7, 7), shear=rng.choice([0.0, rng.uniform(-0.1, 0.1)]),
                         shear_direction=rng.uniform(-7, 7))
        t, x, y, psi = rng.uniform(0, 1e4), rng.uniform(-1e3, 1e3), rng.uniform(-1e3, 1e3), rng.uniform(-10, 10)
        lib.current_velocity(C.byref(c_field(lib, m)), t, x, y, C.byref(vx), C.byref(vy))
        assert (vx.value, vy.value) == CurrentField(m).velocity(t, x, y)
        lib.body_components(vx.value, vy.value, psi, C.byref(uc), C.byref(vc))
        assert (uc.value, vc.value) == body_components(vx.value, vy.value, psi)


def py_message(build):
    with pytest.raises(ValueError) as err:
        build()
    return str(err.value)


def c_message(fn, struct):
    buf = C.create_string_buffer(512)
    assert fn(C.byref(struct), buf, 512) == -1
    return buf.value.decode()


@pytest.mark.parametrize("change", [
    {"m": math.inf}, {"N_rabsr": math.nan}, {"m": -1.0}, {"I_z": 0.0}, {"length": -0.5}, {"X_udot": 31.0},
    {"Y_vdot": 40.0}, {"N_rdot": 3.45}, {"Y_ur": -40.0},
])
def test_bad_vehicle_parameters_give_pythons_message(lib, change):
    values = {**P.coefficients(), **change}
    assert c_message(lib.vehicle_parameters_check, Params(*(values[n] for n in COEFFICIENTS))) == py_message(
        lambda: vm.VehicleParameters(name="x", **values))


@pytest.mark.parametrize("change", [
    {"F_min": math.nan}, {"tau_Gamma": math.nan}, {"F_min": 3.0, "F_max": 2.0}, {"F_min": -5.0, "F_max": 0.0},
    {"Gamma_max": 0.0}, {"Gamma_max": -1e-300}, {"tau_F": -0.1}, {"tau_Gamma": math.inf},
])
def test_bad_limits_give_pythons_message(lib, change):
    values = {"F_min": 0.0, "F_max": 8.6, "Gamma_max": 3.6, "tau_F": 1.0, "tau_Gamma": 0.1, **change}
    limits = Limits(*(values[n] for n in ("F_min", "F_max", "Gamma_max", "tau_F", "tau_Gamma")), 0)
    assert c_message(lib.actuator_limits_check, limits) == py_message(lambda: vm.ActuatorLimits(**values))


@pytest.mark.parametrize("change", [
    {"speed": math.inf}, {"shear_direction": math.nan}, {"seed": -1}, {"seed": 2**31},
    {"model": "gauss_markov", "mu": 0.0}, {"model": "gauss_markov", "sigma": -0.1}, {"model": "gauss_markov", "dt": 0.0},
    {"model": "gauss_markov", "speed": 0.2, "speed_max": 0.1}, {"model": "gauss_markov", "speed": 0.2, "speed_min": 0.3},
])
def test_bad_current_parameters_give_pythons_message(lib, change):
    values = {"speed": 0.0, "direction": 0.0, "model": "constant", "mu": 0.02, "sigma": 0.0, "speed_min": 0.0,
              "speed_max": 1.0, "seed": 0, "dt": 1.0, "shear": 0.0, "shear_direction": 0.0, **change}
    struct = Model(*(({"constant": 0, "gauss_markov": 1}[v] if n == "model" else v) for n, v in values.items()))
    assert c_message(lib.current_model_check, struct) == py_message(lambda: CurrentModel(**values))


def test_valid_parameters_pass_the_checks(lib):
    buf = C.create_string_buffer(512)
    assert lib.vehicle_parameters_check(C.byref(c_params(replace(P, X_vv=-2.0))), buf, 512) == 0
    assert lib.actuator_limits_check(C.byref(c_limits(vm.REMUS100_LIMITS)), buf, 512) == 0
    assert lib.actuator_limits_check(C.byref(c_limits(vm.NO_LIMITS)), buf, 512) == 0
    gm = CurrentModel(speed=0.2, model="gauss_markov", sigma=0.1, speed_max=0.5, seed=2**31 - 1)
    assert lib.current_model_check(C.byref(c_model(gm)), buf, 512) == 0


# a whole run of the plant in a Gauss-Markov current with lags, as a program built with the sanitizers
_SANITIZED_MAIN = r"""
#include <stdio.h>
#include "current.h"
#include "vehicle_model.h"
static void field_velocity(void *ctx, double t, double x, double y, double *V_cx, double *V_cy) {
    current_velocity((CurrentField *)ctx, t, x, y, V_cx, V_cy);
}
int main(void) {
    VehicleParameters p = {30.51, 3.45, -0.93, -35.5, -4.88, -1.62, 0.0, -28.6, -1310.0, 5.22, -24.0, -3.18, -2.0, -94.0, 1.33};
    ActuatorLimits lim = {0.0, 8.6, 3.6, 1.0, 0.0005, 0};
    CurrentModel m = {0.25, 0.7, CURRENT_GAUSS_MARKOV, 0.05, 0.08, 0.05, 0.6, 12345, 0.5, 0.002, -1.1};
    CurrentField f;
    double z[8] = {0.0, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0, 0.0};
    char msg[256];
    int k, j;
    if (vehicle_parameters_check(&p, msg, sizeof msg) || actuator_limits_check(&lim, msg, sizeof msg) ||
        current_model_check(&m, msg, sizeof msg)) return 2;
    current_field_init(&f, &m);
    for (k = 0; k < 400; k++) {
        if (integrate_plant(z, 0.05 * k, 10.0, -2.0, (k / 50) % 2 ? 3.0 : -5.0, 0.0, &p, 0.05, 0.01, &lim, field_velocity, &f))
            return 3;
    }
    for (j = 0; j < 8; j++) printf("%.17g\n", z[j]);
    return 0;
}
"""


def test_a_run_under_the_address_and_undefined_behaviour_sanitizers_equals_python(tmp_path):
    (tmp_path / "main.c").write_text(_SANITIZED_MAIN)
    exe = tmp_path / "plant"
    sanitize = ["-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-fno-sanitize-recover=all"]
    flags = [f for f in FLAGS if f not in ("-fPIC", "-shared")]
    subprocess.run(["cc", *flags, *sanitize, "-I", str(CORE), "-o", str(exe), str(tmp_path / "main.c"),
                    str(CORE / "vehicle_model.c"), str(CORE / "current.c"), "-lm"], check=True)
    done = subprocess.run([str(exe)], capture_output=True, text=True, check=True)
    assert done.stderr == ""
    lim = vm.ActuatorLimits(F_min=0.0, F_max=8.6, Gamma_max=3.6, tau_F=1.0, tau_Gamma=0.0005)
    field = CurrentField(CurrentModel(speed=0.25, direction=0.7, model="gauss_markov", mu=0.05, sigma=0.08, speed_min=0.05,
                                      speed_max=0.6, seed=12345, dt=0.5, shear=0.002, shear_direction=-1.1))
    z = (0.0, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(400):
        z = vm.integrate_plant(z, 0.05 * k, 10.0, -2.0, 3.0 if (k // 50) % 2 else -5.0, 0.0, P, 0.05, 0.01, lim, field.velocity)
    assert [float(line) for line in done.stdout.split()] == list(z)
    assert z[7] == pytest.approx(3.0, abs=1e-12) and z[6] == pytest.approx(8.6, abs=1e-3)  # the lags at their commands
