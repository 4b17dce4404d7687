"""The plant: RK4 against a tight reference integration, and parameter checks."""

import math

import pytest
from scipy.integrate import solve_ivp

from auvsync_core.vehicle_model import REMUS100_PRESTERO2001 as P
from auvsync_core.vehicle_model import VehicleParameters, accelerations, integrate_held_inputs, state_derivative

X0 = (0.0, 0.0, 0.3, 1.2, 0.1, 0.2)


def reference(F, Gamma, T):
    sol = solve_ivp(lambda t, z: state_derivative(z, F, Gamma, P), (0, T), X0, method="DOP853", rtol=1e-13, atol=1e-13)
    return sol.y[:, -1]


def test_rk4_is_fourth_order():
    ref = reference(20.0, 3.0, 2.0)
    errors = []
    for sub in (0.05, 0.025, 0.0125):
        z = integrate_held_inputs(X0, 20.0, 3.0, P, 2.0, sub)
        errors.append(max(abs(a - b) for a, b in zip(z, ref)))
    # halving the sub-step divides the error by about 2^4 (a first- or second-order scheme gives 2 or 4)
    assert errors[0] / errors[1] == pytest.approx(16, rel=0.25)
    assert errors[1] / errors[2] == pytest.approx(16, rel=0.25)
    assert errors[2] < 1e-8


@pytest.mark.golden
def test_substeps_cover_a_large_step_exactly():
    z_one = integrate_held_inputs(X0, 5.0, 0.5, P, 0.3, 0.01)  # 30 sub-steps
    z_many = X0
    for _ in range(30):
        z_many = integrate_held_inputs(z_many, 5.0, 0.5, P, 0.01, 0.01)
    assert z_one == pytest.approx(z_many, rel=1e-13, abs=1e-15)


def test_equilibrium_surge_speed_balances_drag():
    # m_u u' = F + X_u|u| u|u| = 0 at u = sqrt(F / -X_u|u|)
    u_eq = math.sqrt(10.0 / -P.X_uabsu)
    assert accelerations(u_eq, 0.0, 0.0, 10.0, 0.0, P)[0] == pytest.approx(0.0, abs=1e-12)
    assert P.m_u == pytest.approx(30.51 + 0.93)
    assert P.m_ur == pytest.approx(30.51 - 5.22)


def test_sway_is_driven_only_by_the_turn():
    # no sway actuator: v' = -(m_ur u r + d_v)/m_v; with v = 0 a turn to the left makes the vehicle slip right
    _, v_dot, _ = accelerations(1.5, 0.0, 0.3, 0.0, 0.0, P)
    assert v_dot == pytest.approx(-P.m_ur * 1.5 * 0.3 / P.m_v)
    assert v_dot < 0


@pytest.mark.parametrize("field, value, match", [
    ("m", -1.0, "m must be > 0"),
    ("I_z", float("inf"), "I_z must be finite"),
    ("X_udot", 40.0, "m_u"),
])
def test_invalid_parameters(field, value, match):
    with pytest.raises(ValueError, match=match):
        VehicleParameters(**{**P.coefficients(), "name": "bad", field: value})
