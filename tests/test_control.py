"""The control law: stable quotient, analytic r_d' and V_2 of eq. (12)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auvsync_core.control import Gains, _sinc_and_derivative, control_law, lyapunov_V2, lyapunov_V2_rate
from auvsync_core.ops import SCALAR
from auvsync_core.paths import Circle, Line, Offset, Polynomial
from auvsync_core.vehicle_model import REMUS100_PRESTERO2001 as P
from auvsync_core.vehicle_model import VehicleParameters, state_derivative

G = Gains()
CASE2 = Polynomial()


def closed_loop(path, u_d, total=False):
    def rhs(t, z):
        x, y, psi, u, v, r, lam = z
        o = control_law(x, y, psi, u, v, r, path.at(lam), u_d, 0.0, 0.0, P, G, track_total_speed=total)
        return list(state_derivative((x, y, psi, u, v, r), o.F, o.Gamma, P)) + [o.lam_dot]

    return rhs


@pytest.mark.golden
@pytest.mark.parametrize("a", [0.0, 0.3, -2.0, 1e-9])
def test_quotient_is_finite_and_correct_at_and_near_equal_angles(a):
    from auvsync_core.control import ControlOutput  # noqa: F401  (module imports)

    for b in (a, a + 1e-7, a + 0.5):
        sinc, _ = _sinc_and_derivative(0.5 * (a - b), SCALAR)
        S = math.cos(0.5 * (a + b)) * sinc
        exact = math.cos(a) if a == b else (math.sin(a) - math.sin(b)) / (a - b)
        assert S == pytest.approx(exact, rel=1e-9, abs=1e-12)


def test_sinc_derivative_series_matches_exact_across_switch():
    for h in (9.9e-5, 1.01e-4, 1e-3):
        _, d = _sinc_and_derivative(h, SCALAR)
        exact = (h * math.cos(h) - math.sin(h)) / h**2
        assert d == pytest.approx(exact, rel=1e-6)


PATHS = {
    "line": (Line(), [0.0, 5.0, math.pi / 2, 1.0, 0.0, 0.0, -5.0]),
    "circle": (Circle(0.0, 10.0, 10.0, 1, -math.pi / 2), [0.0, -5.0, math.pi / 2, 1.0, 0.0, 0.0, -5.0]),
    "polynomial": (CASE2, [2.0, 8.0, math.radians(100), 1.0, 0.1, 0.05, 10.0]),
    "offset_cw_circle": (Offset(Circle(0.0, 0.0, 12.0, -1, 0.0), 3.0), [16.0, 2.0, 0.0, 1.2, 0.0, 0.0, 0.0]),
}


@pytest.mark.parametrize("total", [False, True], ids=["surge", "total-speed"])
@pytest.mark.parametrize("name", list(PATHS))
def test_r_d_dot_and_V2_rate_match_derivatives_along_the_trajectory(name, total):
    """r_d' is analytic; a sign or chain-rule slip would show against central differences."""
    path, z0 = PATHS[name]
    sol = solve_ivp(closed_loop(path, 1.5, total), (0, 15), z0, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)

    def at(t):
        z = sol.sol(t)
        return control_law(*z[:6], path.at(z[6]), 1.5, 0.0, 0.0, P, G, track_total_speed=total), z[5]

    h = 1e-4
    for t in np.linspace(0.3, 14.7, 25):
        o, r = at(t)
        op, rp = at(t + h)
        om, rm = at(t - h)
        rd_fd = (op.r_d - om.r_d) / (2 * h)
        assert o.r_d_dot == pytest.approx(rd_fd, rel=1e-5, abs=1e-6)
        v_fd = (lyapunov_V2(op, rp) - lyapunov_V2(om, rm)) / (2 * h)
        assert lyapunov_V2_rate(o, r, G) == pytest.approx(v_fd, rel=1e-5, abs=1e-6)
        assert lyapunov_V2_rate(o, r, G) <= 0.0
    if total:  # the total speed, not the surge speed, reaches u_d
        z = sol.sol(15.0)
        assert math.hypot(z[3], z[4]) == pytest.approx(1.5, abs=1e-3)


@pytest.mark.golden
def test_yaw_acceleration_solves_the_backstepping_equation():
    """Gamma makes r' = r_d' - k3 (r - r_d) - (psi_e - delta), eq. (13), on the model."""
    path = CASE2
    x, y, psi, u, v, r, lam = 3.0, 9.0, 0.2, 0.8, 0.05, -0.1, 10.0
    o = control_law(x, y, psi, u, v, r, path.at(lam), 1.0, 0.1, 0.0, P, G)
    r_dot = state_derivative((x, y, psi, u, v, r), o.F, o.Gamma, P)[5]
    u_dot = state_derivative((x, y, psi, u, v, r), o.F, o.Gamma, P)[3]
    assert r_dot == pytest.approx(o.r_d_dot - G.k3 * (r - o.r_d) - (o.psi_e - o.delta), rel=1e-12)
    assert u_dot == pytest.approx(0.1 - G.k4 * (u - 1.0), rel=1e-12)


def test_helmsman_look_ahead():
    """Delta = 2l on a line, shorter on a curve, never below l (eq. (5))."""
    l = P.length
    on_line = control_law(0, 1, 0, 1, 0, 0, Line().at(0.0), 1, 0, 0, P, G)
    assert on_line.Delta == pytest.approx(2 * l)
    assert on_line.delta == pytest.approx(math.atan(-1 / (2 * l)))
    tight = control_law(0, 1, 0, 1, 0, 0, Circle(R=1.0).at(0.0), 1, 0, 0, P, Gains(k0=5.0))
    assert tight.Delta == pytest.approx(l)
    on_circle = control_law(0, 1, 0, 1, 0, 0, Circle(R=10.0).at(0.0), 1, 0, 0, P, G)
    assert on_circle.Delta == pytest.approx(2 * l - l * G.k0 / 10.0)


@pytest.mark.golden
def test_signs_of_the_frenet_errors():
    """Left of the path is y_e > 0; ahead of the target is s_e > 0; psi_e wraps."""
    o = control_law(2.0, 3.0, math.pi - 0.1, 1.0, 0.0, 0.0, Line().at(0.0), 1, 0, 0, P, G)
    assert (o.s_e, o.y_e) == pytest.approx((2.0, 3.0))
    assert o.psi_e == pytest.approx(math.pi - 0.1)
    o = control_law(0.0, 0.0, 3 * math.pi, 1.0, 0.0, 0.0, Line().at(0.0), 1, 0, 0, P, G)
    assert abs(abs(o.psi_e) - math.pi) < 1e-12


@pytest.mark.parametrize("field", ["k0", "k1", "k2", "k3", "k4"])
def test_gains_must_be_positive(field):
    with pytest.raises(ValueError, match=f"gain {field} must be > 0"):
        Gains(**{field: -1.0})


def test_bow_dominant_vehicle_is_rejected():
    with pytest.raises(ValueError, match="bow-dominant"):
        VehicleParameters(**{**P.coefficients(), "name": "bad", "Y_ur": -50.0})


@pytest.mark.golden
def test_array_and_scalar_laws_agree():
    from auvsync_core.ops import array_ops

    A = array_ops()
    xs = np.array([0.0, 3.0, -2.0])
    lam = np.array([0.0, 10.0, 30.0])
    arr = control_law(xs, xs + 5, xs * 0.1, xs * 0 + 1.0, xs * 0.01, xs * 0.02, CASE2.at(lam, A), 1.0, 0.0, 0.0, P, G, A)
    for i in range(3):
        s = control_law(xs[i], xs[i] + 5, xs[i] * 0.1, 1.0, xs[i] * 0.01, xs[i] * 0.02, CASE2.at(lam[i]), 1.0, 0.0, 0.0, P, G)
        assert np.allclose([f[i] for f in arr], list(s), rtol=1e-12, atol=1e-14)
