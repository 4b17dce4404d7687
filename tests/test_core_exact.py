"""Exact values and messages of auvsync_core's small functions (issue 20: survivors of `make mutation`).

Each test pins a number or a message that a plausible wrong implementation would change: hand-computed
values, closed forms that RK4 integrates exactly (polynomials of degree <= 3 in time), and the whole text
of each error (the project's errors name what is wrong and where).
"""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest

from auvsync_core.consensus import Graph, GraphError, SpeedBand, linear_gain
from auvsync_core.control import Gains, guidance, virtual_target_speed
from auvsync_core.current import CurrentField, CurrentModel, body_components
from auvsync_core.formation import Phase, check_schedule, offsets_at
from auvsync_core.network import Link, Loss, Network, NetworkConfig, NetworkError, Trigger, event_log_lines
from auvsync_core.ops import array_ops
from auvsync_core.paths import Circle, Line, Offset, Polynomial
from auvsync_core.survey_paths import Lissajous, Spline, Waypoints, lawnmower, lawnmower_points, points_from_text
from auvsync_core.vehicle_model import (
    NO_LIMITS,
    REMUS100_PRESTERO2001,
    ActuatorLimits,
    integrate_plant,
    state_derivative,
)

P = REMUS100_PRESTERO2001


def raises(exc, text):
    return pytest.raises(exc, match="^" + re.escape(text) + "$")


# --- vehicle_model ----------------------------------------------------------------------------------------------

def test_coefficients_are_every_numeric_field():
    c = P.coefficients()
    assert "name" not in c and len(c) == 15
    assert c["m"] == 30.51 and c["N_rabsr"] == -94.0 and c["length"] == 1.33 and c["X_vv"] == 0.0


@pytest.mark.parametrize("F, G, want", [
    (10.0, 0.5, (6.0, 0.5)), (-3.0, -2.0, (-1.0, -1.5)), (0.0, 3.0, (0.0, 1.5)), (2.5, 1.5, (2.5, 1.5)), (-1.0, 0.0, (-1.0, 0.0)), (0.3, -1.49, (0.3, -1.49)),
])
def test_saturate(F, G, want):
    assert ActuatorLimits(F_min=-1.0, F_max=6.0, Gamma_max=1.5, name="t").saturate(F, G) == want


def _rk4(f, z, h):
    k1 = f(z)
    k2 = f([a + 0.5 * h * b for a, b in zip(z, k1)])
    k3 = f([a + 0.5 * h * b for a, b in zip(z, k2)])
    k4 = f([a + h * b for a, b in zip(z, k3)])
    return [a + h / 6.0 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(z, k1, k2, k3, k4)]


def test_a_step_shorter_than_the_sub_step_is_one_rk4_step():
    z = (1.0, 2.0, 0.4, 1.3, 0.05, 0.1, 0.0, 0.0)
    want = _rk4(lambda s: state_derivative(s, 5.0, 0.3, P), list(z[:6]), 0.3)
    got = integrate_plant(z, 0.0, 5.0, 0.0, 0.3, 0.0, P, 0.3, 0.3)
    assert got[:6] == pytest.approx(want, rel=1e-15, abs=1e-15)
    assert integrate_plant(z, 7.0, 5.0, 0.0, 0.3, 0.0, P, 0.0, 0.1) == z  # h = 0: nothing moves


def test_a_time_varying_current_is_integrated_at_the_stage_times():
    """At rest in the water, the vehicle drifts with V_c(t) = (a t + b t^2, c t^3): RK4 is exact for cubics."""
    a, b, c = 0.3, -0.02, 0.001
    z = (1.0, -1.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0)
    t0, h = 3.0, 2.0
    got = integrate_plant(z, t0, 0.0, 0.0, 0.0, 0.0, P, h, h / 4, current=lambda t, x, y: (a * t + b * t * t, c * t ** 3))
    t1 = t0 + h
    assert got[0] == pytest.approx(1.0 + a * (t1 ** 2 - t0 ** 2) / 2 + b * (t1 ** 3 - t0 ** 3) / 3, rel=1e-14)
    # the quartic: RK4 with 4 sub-steps of 0.5 s errs by c h^5 / 2880 per sub-step in y
    assert got[1] == pytest.approx(-1.0 + c * (t1 ** 4 - t0 ** 4) / 4, abs=1e-7)
    assert got[2:] == z[2:]


def test_a_current_that_depends_on_position_is_evaluated_where_the_vehicle_is():
    """V_c = k (-y, x) turns a vehicle at rest in the water about the origin at rate k."""
    k = 0.05
    z = (10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for i in range(100):
        z = integrate_plant(z, 0.1 * i, 0.0, 0.0, 0.0, 0.0, P, 0.1, 0.1, current=lambda t, x, y: (-k * y, k * x))
    assert (z[0], z[1]) == pytest.approx((10.0 * math.cos(0.5), 10.0 * math.sin(0.5)), abs=1e-9)


def test_lag_states_stay_in_their_bounds_and_are_left_alone_without_a_lag():
    # a lag much faster than the sub-step (h / tau = 10), where RK4 on the lag would be unstable: the exact lag
    # and the clip after every sub-step keep the lag states inside the limits
    for tau_F, tau_G in ((0.001, 0.0), (0.0, 0.001), (0.001, 0.001)):
        fast = ActuatorLimits(F_min=0.0, F_max=6.0, Gamma_max=1.0, tau_F=tau_F, tau_Gamma=tau_G, name="fast")
        z = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)
        for i in range(5):
            z = integrate_plant(z, 0.01 * i, 10.0, 0.0, -5.0, 0.0, P, 0.01, 0.01, limits=fast)
            assert 0.0 <= z[6] <= 6.0 and -1.0 <= z[7] <= 1.0, (tau_F, tau_G, i, z[6:])
        assert z[6] == 0.0 if tau_F == 0.0 else True
        assert z[7] == 0.0 if tau_G == 0.0 else True  # a channel without a lag keeps its (unused) lag state
    # no lag: the lag states are not integrated, not clipped
    nolag = ActuatorLimits(F_min=0.0, F_max=6.0, Gamma_max=1.0, name="nolag")
    z = integrate_plant((0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 99.0, -99.0), 0.0, 3.0, 0.0, 0.5, 0.0, P, 0.1, 0.05, limits=nolag)
    assert z[6:] == (99.0, -99.0)
    ref = integrate_plant((0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0), 0.0, 3.0, 0.0, 0.5, 0.0, P, 0.1, 0.05, limits=NO_LIMITS)
    assert z[:6] == ref[:6]  # and the commands act unchanged (inside the limits)


def test_a_lag_shorter_than_the_substep_follows_the_command_to_its_own_bound():
    # tau_Gamma = 1 ms against 10 ms sub-steps: RK4 on the lag amplifies by 291 per sub-step and the clip
    # then pinned the torque at +Gamma_max while -Gamma_max was commanded; the exact lag reaches -1 + e^-10
    fast = ActuatorLimits(F_min=0.0, F_max=6.0, Gamma_max=1.0, tau_F=0.001, tau_Gamma=0.001, name="fast")
    z = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    z = integrate_plant(z, 0.0, 10.0, 0.0, -5.0, 0.0, P, 0.01, 0.01, limits=fast)
    assert z[6] == pytest.approx(6.0 * -math.expm1(-10.0), rel=1e-14)
    assert z[7] == pytest.approx(math.expm1(-10.0), rel=1e-14)
    assert z[5] < 0.0  # the vehicle turns the way it was told
    # as tau -> 0 the lagged plant tends to the saturated plant without lags (lag states at the saturated
    # commands: RK4's first stage samples the force at the sub-step's start, where a lag still holds its old value)
    tiny = ActuatorLimits(F_min=0.0, F_max=6.0, Gamma_max=1.0, tau_F=1e-6, tau_Gamma=1e-6, name="tiny")
    sat = ActuatorLimits(F_min=0.0, F_max=6.0, Gamma_max=1.0, name="sat")
    a = b = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 6.0, -1.0)
    for k in range(20):
        a = integrate_plant(a, 0.1 * k, 10.0, 0.0, -5.0, 0.0, P, 0.1, 0.1, limits=tiny)
        b = integrate_plant(b, 0.1 * k, 10.0, 0.0, -5.0, 0.0, P, 0.1, 0.1, limits=sat)
    assert max(abs(x - y) for x, y in zip(a[:6], b[:6])) < 1e-5 and a[6:] == pytest.approx((6.0, -1.0), abs=1e-12)


def test_a_held_command_moves_the_lag_exactly_whatever_the_substep():
    lim = ActuatorLimits(F_min=0.0, F_max=6.0, Gamma_max=1.0, tau_F=0.7, tau_Gamma=0.05, name="t")
    z = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.5)
    one = integrate_plant(z, 0.0, 4.0, 0.0, -0.25, 0.0, P, 0.3, 0.3, limits=lim)
    many = integrate_plant(z, 0.0, 4.0, 0.0, -0.25, 0.0, P, 0.3, 0.001, limits=lim)
    # tau x' = c - x: x(h) = c + (x0 - c) e^(-h / tau)
    assert one[6] == pytest.approx(4.0 - 3.0 * math.exp(-0.3 / 0.7), rel=1e-15)
    assert one[7] == pytest.approx(-0.25 + 0.75 * math.exp(-0.3 / 0.05), rel=1e-13)
    assert many[6:] == pytest.approx(one[6:], rel=1e-13)


# --- formation -------------------------------------------------------------------------------------------------

def test_schedule_messages():
    with raises(ValueError, "a formation schedule needs at least one phase"):
        check_schedule((), 2)
    with raises(ValueError, "formation phase 2: 3 offsets for 2 vehicles"):
        check_schedule((Phase(0.0, (0.0, 1.0)), Phase(5.0, (0.0, 1.0, 2.0))), 2)
    with raises(ValueError, "formation phase 2: transition must be >= 0, got -1.0"):
        check_schedule((Phase(0.0, (0.0, 1.0)), Phase(5.0, (0.0, 1.0), -1.0)), 2)
    with raises(ValueError, "formation phase 2: t_start 0.0 must be after phase 1's 0.0"):
        check_schedule((Phase(0.0, (0.0, 1.0)), Phase(0.0, (1.0, 1.0))), 2)
    with raises(ValueError, "formation phase 3: t_start 5.0 must be after phase 2's 5.0"):
        check_schedule((Phase(0.0, (0.0, 1.0)), Phase(5.0, (0.0, 1.0)), Phase(5.0, (1.0, 1.0))), 2)
    with raises(ValueError, "formation phase 2: its transition of 6.0 s overlaps the next phase"):
        check_schedule((Phase(0.0, (0.0, 1.0)), Phase(5.0, (0.0, 1.0), 6.0), Phase(10.0, (1.0, 1.0))), 2)
    # a transition that ends where the next phase starts is allowed; so is one on the first phase
    check_schedule((Phase(0.0, (0.0, 1.0), 3.0), Phase(5.0, (0.0, 1.0), 5.0), Phase(10.0, (1.0, 1.0))), 2)


def test_offsets_follow_the_phases_and_their_smooth_transitions():
    # (0.7 -> 0.1: 0.7 + (0.1 - 0.7) is not 0.1 in binary, so "the targets exactly" below is a real check)
    phases = (Phase(0.0, (0.7, 0.2), 4.0), Phase(10.0, (0.1, 0.7), 0.5), Phase(20.0, (1.0, -1.0), 0.0), Phase(30.0, (2.0, 2.0), 4.0))
    check_schedule(phases, 2)
    assert offsets_at(1.0, phases) == ([0.7, 0.2], [0.0, 0.0])  # the first phase's transition has nothing to blend from
    # halfway through phase 2's 0.5 s transition: the quintic blend is 1/2, its rate 30/16 / 0.5
    off, rate = offsets_at(10.25, phases)
    assert off == pytest.approx([0.4, 0.45], abs=1e-15) and rate == pytest.approx([-0.6 * 3.75, 0.5 * 3.75], rel=1e-14)
    assert offsets_at(10.5, phases) == ([0.1, 0.7], [0.0, 0.0])  # the end of the transition: the targets exactly
    assert offsets_at(20.0, phases) == ([1.0, -1.0], [0.0, 0.0])  # a jump takes effect at its start
    assert offsets_at(19.99, phases) == ([0.1, 0.7], [0.0, 0.0])
    off, rate = offsets_at(31.0, phases)  # phase 4 blends from phase 3, not from an earlier one
    tau = 0.25
    blend = tau ** 3 * (10 - 15 * tau + 6 * tau * tau)
    assert off == pytest.approx([1.0 + 1.0 * blend, -1.0 + 3.0 * blend], abs=1e-15)
    assert rate == pytest.approx([1.0 * 30 * tau ** 2 * (1 - tau) ** 2 / 4, 3.0 * 30 * tau ** 2 * (1 - tau) ** 2 / 4], rel=1e-14)
    assert offsets_at(40.0, phases) == ([2.0, 2.0], [0.0, 0.0])


# --- current ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("psi", [0.0, 0.7, -2.0])
def test_body_components_rotate_the_current_into_the_body_frame(psi):
    Vx, Vy = 0.3, -0.2
    u_c, v_c = body_components(Vx, Vy, psi)
    # back to the inertial frame: R(psi) (u_c, v_c)
    assert (u_c * math.cos(psi) - v_c * math.sin(psi), u_c * math.sin(psi) + v_c * math.cos(psi)) == pytest.approx((Vx, Vy), abs=1e-15)
    assert u_c == pytest.approx(Vx * math.cos(psi) + Vy * math.sin(psi), abs=1e-16)
    arr = body_components(np.array([Vx, Vx]), np.array([Vy, Vy]), np.array([psi, psi + 1.0]), ops=array_ops())
    assert arr[0][0] == pytest.approx(u_c, abs=1e-15) and arr[1][0] == pytest.approx(v_c, abs=1e-15)
    assert arr[0][1] == pytest.approx(body_components(Vx, Vy, psi + 1.0)[0], abs=1e-15)


def test_a_sheared_current_grows_along_its_shear_direction():
    f = CurrentField(CurrentModel(speed=0.2, direction=0.5, shear=0.01, shear_direction=1.2))
    for x, y in ((0.0, 0.0), (10.0, 0.0), (3.0, -40.0)):
        v = 0.2 + 0.01 * (x * math.cos(1.2) + y * math.sin(1.2))
        assert f.velocity(5.0, x, y) == pytest.approx((v * math.cos(0.5), v * math.sin(0.5)), abs=1e-15)
    assert f.velocity(5.0) == f.velocity(5.0, 0.0, 0.0) == pytest.approx((0.2 * math.cos(0.5), 0.2 * math.sin(0.5)), abs=1e-16)
    still_shear = CurrentField(CurrentModel(speed=0.2, direction=0.5))
    assert still_shear.velocity(1.0, 100.0, 100.0) == still_shear.velocity(1.0)


# --- consensus -------------------------------------------------------------------------------------------------

def test_adjacency_messages_and_weights():
    with raises(GraphError, "adjacency row 2 has 1 entries, expected 2 (the matrix must be square)"):
        Graph.from_adjacency([[0, 1], [1]])
    with raises(GraphError, "adjacency[2][2] = 3: the diagonal must be zero (no self-loops)"):
        Graph.from_adjacency([[0, 1], [1, 3]])
    with raises(GraphError, "adjacency is not symmetric: a[2][3] = 1 but a[3][2] = 2 (links must be bidirectional)"):
        Graph.from_adjacency([[0, 1, 0], [1, 0, 1], [0, 2, 0]])
    with raises(GraphError, "adjacency[1][3] = -1 is negative"):
        Graph.from_adjacency([[0, 1, -1], [1, 0, 1], [-1, 1, 0]])
    g = Graph.from_adjacency([[0, 2, 0, 0.5], [2, 0, 1, 0], [0, 1, 0, 0], [0.5, 0, 0, 0]])
    assert g.weights == ((0, 1, 2.0), (0, 3, 0.5), (1, 2, 1.0))


def test_rings():
    assert Graph.ring(1) == Graph(1, ())
    assert Graph.ring(2) == Graph(2, ((0, 1, 1.0),))
    assert Graph.ring(3).weights == ((0, 1, 1.0), (0, 2, 1.0), (1, 2, 1.0))
    assert Graph.ring(5).weights == ((0, 1, 1.0), (0, 4, 1.0), (1, 2, 1.0), (2, 3, 1.0), (3, 4, 1.0))


def test_linear_gain_is_the_widest_band_over_2_pi():
    bands = [SpeedBand(0.15, 0.25), SpeedBand(0.1, 0.5), SpeedBand(0.2, 0.3)]
    assert linear_gain(bands) == pytest.approx(0.4 / (2 * math.pi), rel=1e-15)


# --- network ---------------------------------------------------------------------------------------------------

def test_next_event_age_and_the_event_log():
    links = (Link(0, 1), Link(1, 2), Link(0, 2, 1.0, 0.0, 6.0))
    cfg = NetworkConfig(mac="periodic", period=4.0, payload_bytes=8, estimator="hold", links=links)
    net = Network(cfg, 3, [1.0, 1.0, 1.0])
    # staggered phases (i - 1) period / N: 0, 4/3, 8/3; and the switch of link 1-3 at 6
    assert net.next_event(0.0) == pytest.approx(4.0 / 3.0, abs=1e-15)
    assert net.age(2.0) == [2.0, 2.0, 2.0]  # nothing heard yet: the age is the time since the start
    x, y = [0.0, 150.0, 300.0], [0.0, 0.0, 0.0]
    net.transmit(0.0, [1.0, 2.0, 3.0], [0.1, 0.1, 0.1], x, y)
    # vehicle 1's packet: 0.8 s on air, then 0.1 s (150 m) to vehicle 2 and 0.2 s (300 m) to vehicle 3
    assert net.next_event(0.0) == pytest.approx(0.9, abs=1e-12)
    assert net.next_event(0.95) == pytest.approx(1.0, abs=1e-12)
    net.deliver(1.0)
    assert net.age(1.2) == pytest.approx([1.2, 1.2, 1.2])  # each still misses one neighbour
    net.transmit(4.0 / 3.0, [1.0, 2.0, 3.0], [0.1, 0.1, 0.1], x, y)
    net.deliver(2.5)
    assert net.next_event(2.5) == pytest.approx(8.0 / 3.0, abs=1e-12)
    net.transmit(8.0 / 3.0, [1.0, 2.0, 3.0], [0.1, 0.1, 0.1], x, y)
    net.deliver(4.0)
    # the oldest neighbour information: vehicle 1 heard 2 at 4/3 and 3 at 8/3; 2 and 3 heard 1 at 0
    assert net.age(4.0) == pytest.approx([4.0 - 4.0 / 3.0, 4.0, 4.0], abs=1e-12)
    assert net.next_event(4.0) == pytest.approx(16.0 / 3.0, abs=1e-12)  # vehicle 1's next is at 4 itself: then 2's, at 16/3
    lines = list(event_log_lines(net.drain()))
    assert lines[0] == "0.0,sent,1,,0.0\n"
    assert lines[1] == f"{0.8 + 150.0 / 1500.0!r},delivered,1,2,0.0\n"
    assert sum(1 for s in lines if ",delivered," in s) == 6
    # an ideal network: no ages, and only the topology's switches are events
    ideal = Network(NetworkConfig(mac="ideal", links=links), 3, [1.0, 1.0, 1.0])
    assert ideal.age(3.0) == [0.0, 0.0, 0.0]
    assert ideal.next_event(1.0) == 6.0 and ideal.next_event(6.0) == 1e30


def test_next_event_of_a_repeating_topology():
    links = (Link(0, 1), Link(1, 2, 1.0, 2.0, 7.0))
    net = Network(NetworkConfig(mac="ideal", links=links, topology_period=10.0), 3, [1.0, 1.0, 1.0])
    assert [net.next_event(t) for t in (0.0, 2.0, 5.0, 7.0, 12.5, 18.0)] == [2.0, 7.0, 7.0, 10.0, 17.0, 20.0]
    assert [len(n) for n in net.neighbours(13.0)] == [1, 2, 1] and [len(n) for n in net.neighbours(18.0)] == [1, 1, 0]


@pytest.mark.parametrize("t0", [0.0, 3.0, -4.5, 12.25])
def test_next_event_is_where_the_graph_switches_whatever_the_start(t0):
    """next_event and neighbours read the link windows on one clock (absolute time), from any start time."""
    links = (Link(0, 1), Link(1, 2, 1.0, 2.0, 7.0), Link(0, 2, 1.0, 8.5, 9.0))
    net = Network(NetworkConfig(mac="ideal", links=links, topology_period=10.0), 3, [1.0, 1.0, 1.0], t0=t0)

    def graph(t):
        return [sorted(n) for n in net.neighbours(t)]

    if t0 == 3.0:  # link 2-3 is on from 2 s to 7 s: the next switch is at 7 s, not t0 + 2 s
        assert net.next_event(3.0) == 7.0
    t, switches = t0, []
    while t < t0 + 30.0:
        t_next = net.next_event(t)
        assert t_next > t
        for tau in np.linspace(t, t_next, 7)[1:-1]:  # the graph holds between two events
            assert graph(tau) == graph(t + 1e-6), (t, tau, t_next)
        switches.append(t_next)
        t = t_next
    assert sorted({round(s % 10.0, 9) for s in switches}) == [0.0, 2.0, 7.0, 8.5, 9.0]  # every window's ends, on the absolute clock


# --- control ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("path", [Line(1.0, -2.0, 0.3), Circle(0.0, 10.0, 15.0, 1, 0.0)], ids=["line", "circle"])
def test_virtual_target_speed_is_eq_10(path):
    gains = Gains(k1=0.7)
    x, y, psi, u, v = 3.0, 1.0, 0.5, 1.4, 0.1
    point = path.at(2.5)
    s_dot = virtual_target_speed(x, y, psi, u, v, point, gains)
    assert s_dot == pytest.approx(guidance(x, y, psi, u, v, point, P, gains).s_dot, rel=1e-14)
    if isinstance(path, Line):
        # along-track error and heading error by hand: s_e = (p - p_F) . t, psi_e = psi + beta - chi
        t = (math.cos(0.3), math.sin(0.3))
        s_e = (x - point.x) * t[0] + (y - point.y) * t[1]
        assert s_dot == pytest.approx(0.7 * s_e + math.hypot(u, v) * math.cos(psi + math.atan2(v, u) - 0.3), rel=1e-14)


# --- survey paths ----------------------------------------------------------------------------------------------

def test_lawnmower_corners():
    c, s = math.cos(0.3), math.sin(0.3)
    pts = lawnmower_points(1.0, 2.0, 0.3, 3, 20.0, 100.0, side=1)
    n = (-s, c)
    want = [(1.0, 2.0), (1.0 + 100 * c, 2.0 + 100 * s),
            (1.0 + 20 * n[0] + 100 * c, 2.0 + 20 * n[1] + 100 * s), (1.0 + 20 * n[0], 2.0 + 20 * n[1]),
            (1.0 + 40 * n[0], 2.0 + 40 * n[1]), (1.0 + 40 * n[0] + 100 * c, 2.0 + 40 * n[1] + 100 * s)]
    assert np.allclose(pts, want, atol=1e-12, rtol=0)
    right = lawnmower_points(1.0, 2.0, 0.3, 2, 20.0, 100.0, side=-1)
    assert np.allclose(right[2], (1.0 + 20 * s + 100 * c, 2.0 - 20 * c + 100 * s), atol=1e-12, rtol=0)
    path = lawnmower(1.0, 2.0, 0.3, 3, 20.0, 100.0, 3.0, 1)
    assert path.points == pts and path.turn_radius == 3.0
    assert lawnmower_points(1.0, 2.0, 0.3, 3, 20.0, 100.0) == pts  # side 1 by default
    d = lawnmower()
    assert d.points == lawnmower_points(0.0, 0.0, 0.0, 4, 20.0, 100.0, 1) and d.turn_radius == 5.0
    assert len(lawnmower(lanes=1).points) == 2 and lawnmower(side=-1).points[2] == pytest.approx((100.0, -20.0))


@pytest.mark.parametrize("kwargs, message", [
    ({"x0": math.nan}, "lawnmower path: x0 must be a finite number, got nan"),
    ({"y0": math.inf}, "lawnmower path: y0 must be a finite number, got inf"),
    ({"heading": math.nan}, "lawnmower path: heading must be a finite number, got nan"),
    ({"lane_spacing": math.nan}, "lawnmower path: lane_spacing must be a finite number, got nan"),
    ({"lane_length": math.inf}, "lawnmower path: lane_length must be a finite number, got inf"),
    ({"turn_radius": math.nan}, "lawnmower path: turn_radius must be a finite number, got nan"),
    ({"lanes": 0}, "lawnmower path: lanes must be an integer >= 1, got 0"),
    ({"lanes": True}, "lawnmower path: lanes must be an integer >= 1, got True"),
    ({"lanes": 2.0}, "lawnmower path: lanes must be an integer >= 1, got 2.0"),
    ({"side": 0}, "lawnmower path: side must be 1 (next lane to the left) or -1 (to the right), got 0"),
    ({"side": -2}, "lawnmower path: side must be 1 (next lane to the left) or -1 (to the right), got -2"),
    ({"lane_spacing": 0.0}, "lawnmower path: lane_spacing must be > 0, got 0.0"),
    ({"lane_length": 0.0}, "lawnmower path: lane_length must be > 0, got 0.0"),
    ({"turn_radius": 0.0}, "lawnmower path: turn_radius must be > 0, got 0.0"),
    ({"lanes": 2, "lane_spacing": 9.0}, "lawnmower path: turn_radius = 5.0 m needs lane_spacing >= 2 turn_radius = 10.0 m (got lane_spacing = 9.0 m)"),
    ({"lanes": 3, "lane_length": 9.0}, "lawnmower path: turn_radius = 5.0 m needs lane_length >= 2 turn_radius = 10.0 m (got lane_length = 9.0 m)"),
])
def test_lawnmower_messages(kwargs, message):
    with raises(ValueError, message):
        lawnmower(**kwargs)


def test_lawnmower_limits_that_hold():
    lawnmower(lanes=1, lane_spacing=1.0)  # one lane turns nowhere: any spacing
    lawnmower(lanes=2, lane_length=5.0, turn_radius=5.0, lane_spacing=10.0)  # two lanes: a lane holds one arc, not two
    lawnmower(lanes=3, lane_length=10.0, turn_radius=5.0, lane_spacing=10.0)  # exactly 2 turn radii
    lawnmower(lane_spacing=0.5, lanes=1, lane_length=0.5, turn_radius=0.5)


def test_points_text_messages():
    with raises(ValueError, "path_points: must be text 'x0 y0; x1 y1; ...', got 3"):
        points_from_text(3)
    with raises(ValueError, "path_points: point 1 must be two numbers 'x y', got '1'"):
        points_from_text("0 0; 1")


def test_waypoint_offset_message_and_the_point_at_a_joint():
    w = Waypoints(((0.0, 0.0), (50.0, 0.0), (50.0, 50.0)), 5.0)
    w.check_offset(4.9)
    w.check_offset(-100.0)  # outside the turn: any distance
    with raises(ValueError, "offset path: lateral offset d = 5.0 m reaches the centre of a turn of radius 5.0 m (needs |d| < turn_radius)"):
        w.check_offset(5.0)
    p = w.at(44.0)  # on the first leg (it ends at 45, where the arc of 5 m takes over): straight
    assert (p.x, p.y, p.psi_F, p.c_c) == (44.0, 0.0, 0.0, 0.0)
    assert p.sigma == 1.0 and p.ratio == 1.0 and p.g_c == 0.0 and p.ratio_rate == 0.0
    q = w.at(45.0 + 5.0 * math.pi / 4)  # halfway round the quarter circle about (45, 5)
    assert (q.x, q.y, q.psi_F, q.c_c) == pytest.approx((45.0 + 5.0 * math.sin(math.pi / 4), 5.0 - 5.0 * math.cos(math.pi / 4), math.pi / 4, 0.2),
                                                      abs=1e-12)


def test_guidance_look_ahead_saturates_and_rates_go_to_the_base_curve():
    gains = Gains(k0=2.0)
    # a tight circle (k0 |c_c| = 2 > 1): the look-ahead Delta = 2 l - l sat(k0 |c_c|) bottoms out at l
    tight = Circle(0.0, 0.0, 1.0, 1, 0.0)
    point = tight.at(0.3)
    g = guidance(1.5 * math.cos(0.3), 1.5 * math.sin(0.3), 0.3 + math.pi / 2, 1.0, 0.0, point, P, gains)
    assert g.y_e == pytest.approx(-0.5, abs=1e-12)  # outside a counter-clockwise circle: to the right of the path
    assert g.delta == pytest.approx(math.atan(0.5 / P.length), rel=1e-12)
    # an offset 2 m inside a circle of 10 m: ds/dxi = 1 - d c_c = 0.8, so the base coordinate runs 1 / 0.8 faster
    inner = Offset(Circle(0.0, 0.0, 10.0, 1, 0.0), 2.0)
    q = inner.at(4.0)
    assert q.ratio == pytest.approx(0.8, rel=1e-14)
    g = guidance(8.5 * math.cos(0.4), 8.5 * math.sin(0.4), 0.4 + math.pi / 2, 1.2, 0.05, q, P, gains)
    assert g.xi_dot == pytest.approx(g.s_dot / 0.8, rel=1e-14) and g.ratio_dot == 0.0
    # on an offset of a curve of varying curvature the ratio changes: its rate follows s'
    wavy = Offset(Polynomial(), 3.0)
    r = wavy.at(10.0)
    assert r.ratio_rate != 0.0 and r.ratio != 1.0
    g = guidance(9.0, 6.0, 0.5, 1.0, 0.0, r, P, gains)
    assert g.xi_dot == pytest.approx(g.s_dot / r.ratio, rel=1e-14)
    assert g.ratio_dot == pytest.approx(r.ratio_rate * g.s_dot / r.ratio, rel=1e-14)


def test_guidance_on_arrays_is_the_scalar_guidance_per_vehicle():
    ops = array_ops()
    path = Circle(0.0, 10.0, 15.0, 1, 0.0)
    lam = np.array([1.0, 7.0])
    xs, ys, psis, us, vs = (np.array(a) for a in ([3.0, -2.0], [-4.0, 1.0], [0.3, 1.2], [1.0, 1.5], [0.02, -0.03]))
    g = guidance(xs, ys, psis, us, vs, path.at(lam, ops), P, Gains(), ops)
    for k in range(2):
        one = guidance(xs[k], ys[k], psis[k], us[k], vs[k], path.at(lam[k]), P, Gains())
        assert [float(np.asarray(f)[k]) for f in g] == pytest.approx(list(one), rel=1e-13, abs=1e-13)


# --- the messages of the constructors (each names the setting and the value) -------------------------------------

BAD = [
    (lambda: ActuatorLimits(F_max=True), "limit F_max must be a number, got True"),
    (lambda: ActuatorLimits(tau_F=math.nan), "limit tau_F must be a number, got nan"),
    (lambda: ActuatorLimits(F_min=2.0, F_max=2.0), "limits need F_min < F_max, got F_min = 2.0, F_max = 2.0"),
    (lambda: ActuatorLimits(F_min=-2.0, F_max=0.0), "limit F_max must be > 0 (the vehicle must be able to move forward), got 0.0"),
    (lambda: ActuatorLimits(F_min=-2.0, F_max=0.5, Gamma_max=0.5, tau_F=0.0), None),
    (lambda: ActuatorLimits(Gamma_max=0.0), "limit Gamma_max must be > 0, got 0.0"),
    (lambda: ActuatorLimits(tau_F=-0.1), "limit tau_F must be >= 0 and finite, got -0.1"),
    (lambda: ActuatorLimits(tau_Gamma=math.inf), "limit tau_Gamma must be >= 0 and finite, got inf"),
    (lambda: replace(P, m="x"), "vehicle parameter m must be a number, got 'x'"),
    (lambda: replace(P, m=True), "vehicle parameter m must be a number, got True"),
    (lambda: replace(P, length=0.0), "vehicle parameter length must be > 0, got 0.0"),
    (lambda: replace(P, length=0.5, m=0.9, I_z=0.5, X_udot=-0.05, Y_vdot=-0.05, N_rdot=-0.05, Y_ur=0.5), None),
    (lambda: replace(P, X_udot=30.51), "vehicle parameters give m_u = 0.0 <= 0 (check m/I_z and the added mass)"),
    (lambda: replace(P, Y_vdot=30.51), "vehicle parameters give m_v = 0.0 <= 0 (check m/I_z and the added mass)"),
    (lambda: replace(P, N_rdot=3.45), "vehicle parameters give m_r = 0.0 <= 0 (check m/I_z and the added mass)"),
    (lambda: replace(P, Y_ur=-35.5), "vehicle parameters give m_ur = m - Y_ur = 66.01 >= m_v = m - Y_vdot = 66.01: "
                                     "a bow-dominant vehicle is not supported by the torque law"),
    (lambda: Line(x0=math.nan), "line path: x0 must be a finite number, got nan"),
    (lambda: Line(y0=math.inf), "line path: y0 must be a finite number, got inf"),
    (lambda: Line(chi=True), "line path: chi must be a finite number, got True"),
    (lambda: Offset(Line(), math.nan), "offset path: d must be a finite number, got nan"),
    (lambda: Offset(Circle(0.0, 0.0, 10.0, -1, 0.0), -10.0),
     "offset path: lateral offset d = -10.0 m puts the curve through or past the circle's centre (R = 10.0 m)"),
    (lambda: Offset(Circle(0.0, 0.0, 10.0, -1, 0.0), 9.0), None),
    (lambda: Polynomial(a=(), b=(1.0,)), "polynomial path: a and b need at least one coefficient each"),
    (lambda: Polynomial(a=(1.0,), b=()), "polynomial path: a and b need at least one coefficient each"),
    (lambda: Polynomial(a=(0.0, math.nan), b=(0.0, 1.0)), "polynomial path: a[1] must be a finite number, got nan"),
    (lambda: Polynomial(a=(0.0, 1.0), b=(0.0, math.inf)), "polynomial path: b[1] must be a finite number, got inf"),
    (lambda: Polynomial(a=(1.0, 0.0), b=(2.0, 0.0)), "polynomial path: a and b are constant, the curve is a single point"),
    (lambda: Polynomial(a=(1.0, 0.0), b=(2.0, 1.0)), None),
    (lambda: Polynomial(a=(1.0, 1.0), b=(2.0, 0.0)), None),
    (lambda: Polynomial(a=(1.0, 0.0, 1.0), b=(2.0, 0.0, 0.5)), None),
    (lambda: Lissajous(x_c=math.nan), "lissajous path: x_c must be a finite number, got nan"),
    (lambda: Lissajous(A=math.inf), "lissajous path: A must be a finite number, got inf"),
    (lambda: Lissajous(B=math.inf), "lissajous path: B must be a finite number, got inf"),
    (lambda: Lissajous(A=0.0), "lissajous path: A must be > 0, got 0.0"),
    (lambda: Lissajous(B=-1.0), "lissajous path: B must be > 0, got -1.0"),
    (lambda: Lissajous(A=0.5, B=0.5), None),
    (lambda: Lissajous(a=True), "lissajous path: a must be an integer >= 1 (a closed figure), got True"),
    (lambda: Lissajous(b=1.0), "lissajous path: b must be an integer >= 1 (a closed figure), got 1.0"),
    (lambda: Spline(((0.0, 0.0), (1.0, math.nan), (2.0, 0.0))), "spline path: points[1][1] must be a finite number, got nan"),
    (lambda: Spline(((0.0, 0.0), (1.0, 0.0))), "spline path: points needs at least 3 points, got 2"),
    (lambda: Waypoints(((0.0, 0.0), (math.nan, 1.0))), "waypoints path: points[1][0] must be a finite number, got nan"),
    (lambda: Waypoints(((0.0, 0.0), (10.0, 0.0)), math.nan), "waypoints path: turn_radius must be a finite number, got nan"),
    (lambda: Waypoints(((0.0, 0.0), (10.0, 0.0)), 0.0), "waypoints path: turn_radius must be > 0, got 0.0"),
    (lambda: Waypoints(((0.0, 0.0), (10.0, 0.0), (0.0, 0.0)), 1.0),
     "waypoints path: points[1] reverses the direction (a 180 degree turn); no arc of turn_radius can join the legs"),
    (lambda: Waypoints(((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (20.0, 10.0)), 6.0),
     "waypoints path: turn_radius = 6.0 m is too large for the leg from points[1] to points[2]: it is 10 m long and its arcs need 12 m "
     "(largest radius it holds: 5 m)"),
    (lambda: Waypoints(((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (20.0, 10.0)), 5.0), None),
    (lambda: Trigger(c0=-1.0, c1=1.0).check(), "trigger.c0: must be finite and >= 0, got -1.0"),
    (lambda: Trigger(c0=1.0, c1=math.inf).check(), "trigger.c1: must be finite and >= 0, got inf"),
    (lambda: Trigger(c0=1.0, alpha=math.nan).check(), "trigger.alpha: must be finite and >= 0, got nan"),
    (lambda: Trigger().check(), "trigger: c0 + c1 must be > 0 (a zero threshold sends at every opportunity; leave the trigger out instead)"),
    (lambda: Trigger(c0=0.0, c1=0.2).check(), None),
]


@pytest.mark.parametrize("make, message", BAD)
def test_constructor_messages(make, message):
    if message is None:
        make()  # the edge that is still valid
        return
    with raises((ValueError, NetworkError), message):
        make()


def test_trigger_threshold_decays_from_c0_plus_c1_to_c0():
    tr = Trigger(0.1, 0.5, 0.3)
    assert tr.threshold(0.0) == pytest.approx(0.6, rel=1e-15)
    assert tr.threshold(2.0) == pytest.approx(0.1 + 0.5 * math.exp(-0.6), rel=1e-15)


@pytest.mark.parametrize("lam", [0.3, 1.7, 4.0])
def test_lissajous_geometry_against_its_closed_form(lam):
    liss = Lissajous(x_c=1.0, y_c=-2.0, A=40.0, B=20.0, a=3, b=2, phase=0.4)

    def pos(t):
        return 1.0 + 40.0 * math.sin(3 * t + 0.4), -2.0 + 20.0 * math.sin(2 * t)

    def curvature(t):
        x1, y1 = 120.0 * math.cos(3 * t + 0.4), 40.0 * math.cos(2 * t)
        x2, y2 = -360.0 * math.sin(3 * t + 0.4), -80.0 * math.sin(2 * t)
        return (x1 * y2 - y1 * x2) / math.hypot(x1, y1) ** 3, math.hypot(x1, y1)

    p = liss.at(lam)
    c, sigma = curvature(lam)
    assert (p.x, p.y) == pytest.approx(pos(lam), abs=1e-12)
    assert p.psi_F == pytest.approx(math.atan2(40.0 * math.cos(2 * lam), 120.0 * math.cos(3 * lam + 0.4)), abs=1e-14)
    assert p.sigma == pytest.approx(sigma, rel=1e-14) and p.c_c == pytest.approx(c, rel=1e-12)
    assert liss.velocity(lam) == pytest.approx((120.0 * math.cos(3 * lam + 0.4), 40.0 * math.cos(2 * lam)), rel=1e-14)
    # g_c = dc/ds and h_c = d2c/ds2 by central differences of the closed-form curvature (error ~ 1e-10 at this step)
    d = 1e-5
    (cm, _), (cp, _) = curvature(lam - d), curvature(lam + d)
    assert p.g_c == pytest.approx((cp - cm) / (2 * d) / sigma, rel=1e-6, abs=1e-12)
    g = [liss.at(lam + k * d).g_c for k in (-1, 1)]
    assert p.h_c == pytest.approx((g[1] - g[0]) / (2 * d) / sigma, rel=1e-6, abs=1e-12)


def test_spline_velocity_is_the_derivative_of_its_points():
    sp = Spline(((0.0, 0.0), (20.0, 5.0), (40.0, -3.0), (60.0, 10.0)))
    for lam in (3.0, 25.0, sp.knots[-1] - 2.0):
        d = 1e-4
        a, b = sp.at(lam - d), sp.at(lam + d)
        assert sp.velocity(lam) == pytest.approx(((b.x - a.x) / (2 * d), (b.y - a.y) / (2 * d)), rel=1e-7, abs=1e-9)
    assert sp.points == ((0.0, 0.0), (20.0, 5.0), (40.0, -3.0), (60.0, 10.0))
    for k, point in zip(sp.knots, sp.points):
        q = sp.at(k)
        assert (q.x, q.y) == pytest.approx(point, abs=1e-9)


def test_waypoints_put_arcs_only_where_the_direction_turns():
    w = Waypoints(((0.0, 0.0), (20.0, 0.0), (40.0, 0.0), (40.0, 30.0)), 5.0)  # a straight joint, then a left turn
    assert w.points == ((0.0, 0.0), (20.0, 0.0), (40.0, 0.0), (40.0, 30.0))
    assert w.at(20.0).c_c == 0.0 and w.at(30.0).c_c == 0.0 and w.at(36.0).c_c == pytest.approx(0.2)
    end = w.length
    assert end == pytest.approx(35.0 + 5.0 * math.pi / 2 + 25.0, rel=1e-14)
    beyond = w.at(end + 10.0)  # past the last point the last leg goes on, straight
    assert beyond.c_c == 0.0 and (beyond.x, beyond.y) == pytest.approx((40.0, 40.0), abs=1e-12)


def test_banded_solver_against_numpy():
    from auvsync_core.survey_paths import _solve_banded

    # band 2 with entries at the full band, a zero pivot that needs a row exchange, and a factor of exactly 1
    A = np.array([[0.0, 2.0, 1.0, 0.0, 0.0],
                  [1.0, 1.0, 0.0, 3.0, 0.0],
                  [1.0, 0.5, 4.0, 1.0, 2.0],
                  [0.0, 1.0, 1.0, 5.0, 1.0],
                  [0.0, 0.0, 2.0, 1.0, 3.0]])
    b = np.array([1.0, -2.0, 0.5, 3.0, 1.0])
    rows = [{j: A[i, j] for j in range(5) if A[i, j] != 0.0} for i in range(5)]
    assert _solve_banded(rows, list(b), band=2) == pytest.approx(list(np.linalg.solve(A, b)), rel=1e-13, abs=1e-14)
    # rows whose leading entries are equal: the elimination factor is exactly 1
    B = np.array([[1.0, 1.0, 0.0], [1.0, 2.0, 1.0], [0.0, 1.0, 3.0]])
    rows = [{j: B[i, j] for j in range(3) if B[i, j] != 0.0} for i in range(3)]
    assert _solve_banded(rows, [1.0, 2.0, 3.0], band=1) == pytest.approx(list(np.linalg.solve(B, [1.0, 2.0, 3.0])), rel=1e-14)
    with raises(ValueError, "spline path: the interpolation system is singular (points too few or degenerate)"):
        _solve_banded([{0: 1.0}, {0: 2.0}], [1.0, 1.0], band=1)  # column 1 empty


def test_paths_keep_their_points_and_coefficients_as_tuples_of_floats():
    poly = Polynomial(a=[0.0, 1.0], b=[0, 0.5])
    assert poly.a == (0.0, 1.0) and poly.b == (0, 0.5) and isinstance(poly.a, tuple) and isinstance(poly.b, tuple)
    w = Waypoints([[0, 0], [10, 0]])
    assert w.points == ((0.0, 0.0), (10.0, 0.0))
    sp = Spline([[0, 0], [10, 2], [20, 0]])
    assert sp.points == ((0.0, 0.0), (10.0, 2.0), (20.0, 0.0))
    hash(poly), hash(w), hash(sp)  # frozen dataclasses of tuples: usable as keys


def test_a_lissajous_figure_with_a_cusp_is_refused():
    # a = b = 1, phase 0: x' = A cos(lambda) and y' = B cos(lambda) vanish together at pi/2
    with raises(ValueError, "lissajous path: the curve has a cusp (p'(lambda) = 0) near lambda = 1.5708; the law needs a regular path"):
        Lissajous(a=1, b=1, phase=0.0)


# --- network internals ---------------------------------------------------------------------------------------------

def test_splitmix_is_the_published_generator():
    """SplitMix64 from state 0 (Steele, Lea, Flood 2014; Vigna's splitmix64.c): 0xe220a8397b1dcdaf, 0x6e789e6aa1b965f4, ..."""
    from auvsync_core.network import _splitmix

    state, outs = 0, []
    for _ in range(3):
        state, u = _splitmix(state)
        outs.append(u)
    assert outs == [(w >> 11) / 2.0 ** 53 for w in (0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F)]
    assert state == (3 * 0x9E3779B97F4A7C15) & ((1 << 64) - 1)


#: the link seeds of seed 7, as the implementation gives them (pinned: changing them changes every recorded loss pattern)
LINK_SEEDS = [88337014385061206, 14288749178387790271, 6707785698384590819]


def test_link_seeds_are_pinned():
    """The loss draws of a seed must not change between versions (a campaign's recorded seeds reproduce its runs)."""
    from auvsync_core.network import _link_seed

    assert [_link_seed(7, s, r) for s, r in ((0, 1), (1, 0), (2, 3))] == LINK_SEEDS
    assert _link_seed(0, 0, 1) != _link_seed(1, 0, 1)


@pytest.mark.parametrize("t0", [-5.0, -1.5, 0.0])
def test_no_half_duplex_loss_before_the_first_transmission(t0):
    """A vehicle that never sent cannot lose a reception to its own sending, whatever the start time."""
    # 48 B at 80 bit/s: 4.8 s on the air, so a packet sent at t0 < -1 s is on the air across t = -1 s
    cfg = NetworkConfig(mac="tdma", slot=6.0, guard=1.0, payload_bytes=48, links=(Link(0, 1, 1.0, -10.0),))
    net = Network(cfg, 2, [1.0, 1.0], t0=t0)
    net.transmit(t0, [0.0, 0.0], [1.0, 1.0], [0.0, 15.0], [0.0, 0.0])  # vehicle 1 sends, 2 listens
    net.deliver(t0 + 5.0)
    kinds = [kind for _, kind, _, _, _ in net.drain()]
    assert kinds == ["sent", "delivered"] and net.rx == [0, 1] and net.lost == [0, 0]


@pytest.mark.parametrize("seed", [0, 7, 2**31 - 1])
def test_link_seeds_are_mixed_over_all_64_bits(seed):
    """Two links of one seed start streams that differ in about half of their 64 bits, high bits too."""
    from auvsync_core.network import _link_seed

    seeds = [_link_seed(seed, i, j) for i in range(8) for j in range(8) if i != j]
    assert len(set(seeds)) == len(seeds)
    pairs = [(a, b) for k, a in enumerate(seeds) for b in seeds[k + 1:]]
    mean = sum(bin(a ^ b).count("1") for a, b in pairs) / len(pairs)
    assert 30.0 < mean < 34.0, mean  # 1540 pairs: the mean of 64 fair bits is 32 +- 0.1
    high = sum(bin((a ^ b) >> 48).count("1") for a, b in pairs) / len(pairs)
    assert 7.0 < high < 9.0, high  # the top 16 bits alone: 8 of them differ


def test_quantise():
    from auvsync_core.network import _quantise

    assert _quantise(1.23456, 8.0, 4) == 1.0  # step 2 * 8 / 16 = 1
    assert _quantise(1.6, 8.0, 4) == 2.0 and _quantise(-2.4, 8.0, 4) == -2.0
    assert _quantise(100.0, 8.0, 4) == 8.0 and _quantise(-100.0, 8.0, 4) == -8.0
    assert _quantise(0.3, 1.0, 3) == 0.25 and _quantise(0.3, 1.0, 0) == 0.3


def _net3(**kw):
    kw.setdefault("links", (Link(0, 1), Link(1, 2)))
    kw.setdefault("estimator", "hold")
    return Network(NetworkConfig(mac="periodic", period=4.0, payload_bytes=8, **kw), 3, [1.0, 1.0, 1.0])


def test_arrivals_propagation_and_delivery_times():
    net = _net3(phases=(0.0, 2.0, 3.0), extra_delay=0.25)
    x, y = [35.0, 5.0, -55.0], [47.0, 7.0, 87.0]  # 50 m and 100 m from vehicle 2
    net.transmit(0.0, [1.0, 2.0, 3.0], [0.0] * 3, x, y)
    t_arr = 0.8 + 50.0 / 1500.0 + 0.25
    assert [p[0] for p in net.flight] == [pytest.approx(t_arr, abs=1e-15)]
    net.deliver(t_arr - 0.6)  # the reception has started, the packet has not arrived
    assert net.rx == [0, 0, 0] and len(net.flight) == 1
    net.deliver(t_arr - 0.5e-9)  # within EPS of the arrival: it counts as arrived
    assert net.rx == [0, 1, 0] and net.flight == []
    net.deliver(t_arr + 1.0)
    assert net.rx == [0, 1, 0]  # delivered once
    assert net.known[1] == {0: [0.0, 1.0, 0.0]}


def test_half_duplex_collisions_and_channel_losses():
    # vehicle 2 starts sending at 0.5 s while vehicle 1's packet (0 to 0.8 s on air, 50 m) reaches it: lost;
    # and vehicle 2's own packet reaches vehicle 1 from 0.53 s, while vehicle 1 is still sending: lost too
    net = _net3(phases=(0.0, 0.5, 3.0))
    x, y = [50.0, 0.0, 1000.0], [0.0, 0.0, 0.0]
    net.transmit(0.0, [1.0, 2.0, 3.0], [0.0] * 3, x, y)
    net.transmit(0.5, [1.0, 2.0, 3.0], [0.0] * 3, x, y)
    net.deliver(3.0)
    kinds = sorted((e[1], e[2], e[3]) for e in net.drain() if e[1] != "sent")
    assert kinds == [("delivered", 1, 2), ("lost_half_duplex", 0, 1), ("lost_half_duplex", 1, 0)]
    # a far sender's packet still on its way does not collide with a near one that arrives before it starts
    far = _net3(phases=(0.0, 2.0, 0.1), links=(Link(0, 1), Link(1, 2)))
    x, y = [1500.0, 0.0, 15.0], [0.0, 0.0, 0.0]
    far.transmit(0.0, [1.0, 2.0, 3.0], [0.0] * 3, x, y)  # reaches vehicle 2 from 1.0 to 1.8 s
    far.transmit(0.1, [1.0, 2.0, 3.0], [0.0] * 3, x, y)  # vehicle 3's: from 0.11 to 0.91 s
    far.deliver(2.0)
    assert far.rx == [0, 2, 0] and far.lost == [0, 0, 0]
    # the channel: Bernoulli p = 1 loses everything; the range model by distance
    lossy = _net3(loss=Loss("bernoulli", p=1.0))
    lossy.transmit(0.0, [1.0, 2.0, 3.0], [0.0] * 3, [0.0, 10.0, 20.0], [0.0] * 3)
    lossy.deliver(2.0)
    assert lossy.rx == [0, 0, 0] and lossy.lost == [0, 1, 0]
    assert lossy.drain() == [(0.0, "sent", 0, -1, 0.0), (0.8 + 10.0 / 1500.0, "lost_channel", 0, 1, 0.0)]
    lossy.transmit(4.0, [1.0, 2.0, 3.0], [0.0] * 3, [0.0, 10.0, 20.0], [0.0] * 3)
    lossy.deliver(6.0)
    assert lossy.lost == [1, 3, 1]
    ranged = _net3(loss=Loss("range", range_max=100.0, p_at_range_max=0.0), phases=(0.0, 1.0, 2.0))
    x = [0.0, 50.0, 200.0]  # 1 -> 2 within range, 2 -> 3 beyond
    for t in (0.0, 1.0):
        ranged.transmit(t, [1.0, 2.0, 3.0], [0.0] * 3, x, [0.0] * 3)
    ranged.deliver(3.0)
    assert ranged.rx == [1, 1, 0] and ranged.lost == [0, 0, 1]


def test_repeating_topology_windows_and_the_graph_cache():
    links = (Link(0, 1), Link(1, 2, 1.0, 2.0, 7.0), Link(0, 2, 1.0, 0.0, 1.0))
    net = Network(NetworkConfig(mac="ideal", links=links, topology_period=10.0), 3, [1.0, 1.0, 1.0])
    sizes = [[len(n) for n in net.neighbours(t)] for t in (1.5, 2.0, 10.5, 13.0, 17.5)]
    assert sizes == [[1, 1, 0], [1, 2, 1], [2, 1, 1], [1, 2, 1], [1, 1, 0]]
    short = Network(NetworkConfig(mac="ideal", links=(Link(0, 1), Link(1, 2, 1.0, 0.0, 0.4)), topology_period=0.8), 3, [1.0] * 3)
    assert [len(n[2]) for n in (short.neighbours(t) for t in (0.1, 0.5, 0.9, 1.3))] == [1, 0, 1, 0]


def test_event_trigger_compares_normalised_errors_with_the_decaying_threshold():
    # rho = 10 m: an estimate 0.3 m off is 0.03 in normalised units, below c0 = 0.05: no packet
    cfg = NetworkConfig(mac="periodic", period=2.0, payload_bytes=8, estimator="predict", trigger=Trigger(0.05, 0.5, 1.0),
                        links=(Link(0, 1),), phases=(0.0, 0.0))
    net = Network(cfg, 2, [10.0, 10.0], t0=5.0)
    x, y = [0.0, 10.0], [0.0, 0.0]
    net.transmit(5.0, [0.0, 0.0], [1.0, 1.0], x, y)  # the first opportunity always sends
    assert net.tx == [1, 1]
    # at t = 7 the threshold is 0.05 + 0.5 e^-2 = 0.118 (time since t0); vehicle 1 is 1.0 m off (0.1), vehicle 2 1.5 m off
    net.transmit(7.0, [3.0, 3.5], [1.0, 1.0], x, y)
    assert net.tx == [1, 2]
    net.transmit(9.0, [4.0 + 1.0, 5.5], [1.0, 1.0], x, y)  # at t = 9: 0.0683; vehicle 1 now 1.0 m off (0.1), vehicle 2 0
    assert net.tx == [2, 2]


def test_network_state_restores_into_a_fresh_network():
    import json

    def run(net, t0, t1):
        x, y = [0.0, 100.0, 250.0], [0.0, 30.0, 0.0]
        out = []
        for k in range(int(round((t1 - t0) / 0.1))):
            t = t0 + 0.1 * k
            net.deliver(t)
            net.transmit(t, [0.5 * t, 0.4 * t + 1.0, 0.45 * t - 1.0], [0.5, 0.4, 0.45], x, y)
            out.append(tuple(net.coupling(t, [0.5 * t, 0.4 * t + 1.0, 0.45 * t - 1.0], [0.5, 0.4, 0.45], [0.0, 0.1, 0.2], [0.0] * 3)[0]))
        return out, net.drain()

    a = _net3(loss=Loss("gilbert_elliott", p_gb=0.3, p_bg=0.4, loss_good=0.1, loss_bad=0.7), seed=9, estimator="predict")
    run(a, 0.0, 8.45)
    assert a.flight and a.known[1]  # packets on their way and packets known are part of the state
    state = json.loads(json.dumps(a.get_state()))
    b = _net3(loss=Loss("gilbert_elliott", p_gb=0.3, p_bg=0.4, loss_good=0.1, loss_bad=0.7), seed=9, estimator="predict")
    b.set_state(state)
    assert (b.known, b.sent, b.flight, b.rng, b.bad, b.next_tx) == (a.known, a.sent, a.flight, a.rng, a.bad, a.next_tx)
    assert run(a, 8.5, 20.0) == run(b, 8.5, 20.0)
    fresh = _net3()
    assert fresh.get_state()["sent"] == [None, None, None]
    c = _net3()
    c.set_state(json.loads(json.dumps(fresh.get_state())))
    assert c.sent == [None, None, None]


# --- ops, consensus, plant odds and ends -----------------------------------------------------------------------------

def test_array_ops_match_the_scalar_ones():
    ops = array_ops()
    assert ops.pi == math.pi
    breaks = [0.0, 1.0, 5.0]
    assert list(ops.segment(breaks, np.array([-1.0, 0.0, 0.5, 1.0, 7.0]))) == [0, 0, 0, 1, 2]
    taken = ops.take([1, 2, 3], np.array([2, 0]))
    assert list(taken) == [3.0, 1.0] and taken.dtype == np.float64


def test_lyapunov_VS_and_the_speed_command_on_arrays():
    from auvsync_core.consensus import laplacian_apply, lyapunov_VS, speed_command

    g = Graph.from_edges(3, [(1, 2, 2.0), (2, 3)])
    e = [0.1, 0.4, -0.2]
    L = np.array([[2.0, -2.0, 0.0], [-2.0, 3.0, -1.0], [0.0, -1.0, 1.0]])
    assert lyapunov_VS(e, g) == pytest.approx(0.5 * np.array(e) @ L @ np.array(e), rel=1e-14)
    bands = [SpeedBand(0.15, 0.25)] * 3
    nb = g.neighbours()
    xi = [np.array([1.0, 2.0]), np.array([3.0, 1.0]), np.array([0.5, 0.7])]
    args = ([np.array([0.2, 0.3])] * 3, [1.0] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 3, [5.0, 10.0, 15.0], bands)
    u_d, u_d_dot, _ = speed_command(xi, *args, lambda v: laplacian_apply(nb, v), atan=np.arctan)
    for m in range(2):
        one, one_dot, _ = speed_command([x[m] for x in xi], [0.2 + 0.1 * m] * 3, *args[1:], lambda v: laplacian_apply(nb, v))
        assert [float(u[m]) for u in u_d] == pytest.approx(one, rel=1e-14)


def test_held_inputs_over_a_zero_step():
    from auvsync_core.vehicle_model import integrate_held_inputs, integrate_linear_inputs

    z = (1.0, 2.0, 0.3, 1.0, 0.1, 0.2)
    assert integrate_linear_inputs(z, 5.0, 1.0, 0.3, 0.1, P, 0.0, 0.1) == z
    assert integrate_held_inputs(list(z), 5.0, 0.3, P, 0.0, 0.1) == z


def test_more_path_input_messages():
    with raises(ValueError, "waypoints path: turn_radius must be a finite number, got True"):
        Waypoints(((0.0, 0.0), (10.0, 0.0)), True)
    with raises(ValueError, "lissajous path: x_c must be a finite number, got 'a'"):
        Lissajous(x_c="a")
    with raises(ValueError, "waypoints path: points must be a list of [x, y] pairs, got 5"):
        Waypoints(5)
    with raises(ValueError, "waypoints path: points[0] must be an [x, y] pair, got (0, 0, 0)"):
        Waypoints(((0, 0, 0), (10.0, 0.0)))
    with raises(ValueError, "waypoints path: points[2] repeats points[1] ([10.0, 5.0])"):
        Waypoints(((0.0, 0.0), (10.0, 5.0), (10.0, 5.0), (20.0, 0.0)))
    with raises(ValueError, "path_points: must be text 'x0 y0; x1 y1; ...', got None"):
        points_from_text(None)


# --- second round: what the first rerun left --------------------------------------------------------------------------

def test_speed_band_messages():
    from auvsync_core.consensus import check_bands

    for bands, message in (
        ([SpeedBand(0.1, 0.3), SpeedBand(0.1, math.inf)], "vehicle 2: speed band [0.1, inf] must be finite"),
        ([SpeedBand(0.1, 0.3), SpeedBand(math.nan, 0.3)], "vehicle 2: speed band [nan, 0.3] must be finite"),
        ([SpeedBand(0.1, 0.3), SpeedBand(0.2, 0.2)], "vehicle 2: speed band needs u_min < u_max, got [0.2, 0.2]"),
        ([SpeedBand(0.1, 0.3), SpeedBand(0.0, 0.4)], "vehicle 2: speed band needs u_min > 0 (the controller needs a moving vehicle), got 0.0"),
        ([SpeedBand(0.1, 0.3), SpeedBand(0.15, 0.3)],
         "speed bands break eq. (20): their midpoints (u_min + u_max)/2 must be equal, got vehicle 1: 0.2, vehicle 2: 0.225"),
    ):
        with raises(ValueError, message):
            check_bands(bands)
    check_bands([SpeedBand(0.1, 0.3), SpeedBand(0.15, 0.25 + 1e-12)])  # within the relative tolerance 1e-9
    with pytest.raises(ValueError, match="midpoints"):
        check_bands([SpeedBand(100.0, 300.0), SpeedBand(150.0, 250.0 + 1e-5)])  # 5e-6 apart: above 1e-9 of 200


def test_a_graph_in_two_parts_is_not_connected():
    with raises(GraphError, "the communication graph is not connected; its components are [[1, 2], [3, 4]]"):
        Graph.from_edges(4, [(1, 2), (3, 4)]).check_connected()
    Graph.from_edges(3, [(1, 2), (2, 3)]).check_connected()


def _documented_normal(seed, k):
    """n_k of the current module's docstring, written again with numpy's wrapping uint64 arithmetic."""
    with np.errstate(over="ignore"):
        state = np.uint64(seed) * np.uint64(2**32) + np.uint64(k)
        u = []
        for _ in range(2):
            state = state + np.uint64(0x9E3779B97F4A7C15)
            z = state
            z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
            z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
            z = z ^ (z >> np.uint64(31))
            u.append(int(z >> np.uint64(11)) / 2.0**53)
    return math.sqrt(-2.0 * math.log(1.0 - u[0])) * math.cos(2.0 * math.pi * u[1])


def test_gauss_markov_noise_is_the_documented_portable_stream():
    from auvsync_core.current import normal_draw

    for seed, k in ((0, 0), (5, 3), (2**31 - 1, 2**32 - 1), (123, 4567)):
        assert normal_draw(seed, k) == _documented_normal(seed, k)
    draws = np.array([normal_draw(s, k) for s in (0, 1, 2**31 - 1) for k in range(4000)])
    # standard normal: mean 0 +- 4 sigma/sqrt(12000), variance 1 +- 4 sqrt(2/12000), no neighbour correlation
    assert abs(draws.mean()) < 0.037 and abs(draws.var() - 1.0) < 0.052
    assert abs(np.corrcoef(draws[:-1], draws[1:])[0, 1]) < 0.037
    assert np.abs(draws).max() < 8.58 and np.mean(np.abs(draws) < 1.0) == pytest.approx(0.6827, abs=0.02)
    assert normal_draw(1, 0) != normal_draw(0, 0) and normal_draw(0, 1) != normal_draw(0, 0)


def test_gauss_markov_current_is_the_documented_recursion():
    m = CurrentModel(speed=0.3, direction=0.2, model="gauss_markov", mu=0.05, sigma=0.04, speed_min=0.0, speed_max=1.0, seed=5, dt=2.0)
    f = CurrentField(m)
    a = math.exp(-0.05 * 2.0)
    b = 0.04 * math.sqrt((1 - a * a) / (2 * 0.05))
    v = [0.3]
    for k in range(6):
        n_k = _documented_normal(5, k)
        v.append(min(max(0.3 + a * (v[-1] - 0.3) + b * n_k, 0.0), 1.0))
    assert [f.grid_value(k) for k in range(7)] == v
    # linear in between: V(t) at t = 1 (half of the first interval), 5 (2.5 intervals), 0
    assert f.speed_at(1.0) == pytest.approx(0.5 * (v[0] + v[1]), rel=1e-15)
    assert f.speed_at(5.0) == pytest.approx(v[2] + 0.5 * (v[3] - v[2]), rel=1e-15)
    assert f.speed_at(0.0) == v[0] and f.speed_at(-3.0) == v[0]
    vx, vy = f.velocity(5.0)
    assert (vx, vy) == pytest.approx((f.speed_at(5.0) * math.cos(0.2), f.speed_at(5.0) * math.sin(0.2)), rel=1e-15)
    # a state restored below the memo replays from 0 and gives the same values
    g = CurrentField(m)
    g.set_state(f.state())
    assert g.grid_value(6) == v[6] and g.grid_value(2) == pytest.approx(v[2], rel=1e-15)
    # a shear of exactly 1/s is applied too
    sh = CurrentField(CurrentModel(speed=0.2, direction=0.0, shear=1.0, shear_direction=0.0))
    assert sh.velocity(0.0, 0.5, 0.0) == pytest.approx((0.7, 0.0), abs=1e-15)


def test_event_log_numbers_vehicles_from_one_and_links_from_edges():
    lines = list(event_log_lines([(1.5, "delivered", 1, 0, 0.5), (2.0, "sent", 0, -1, 2.0), (3.0, "lost_channel", 2, 1, 2.0)]))
    assert lines == ["1.5,delivered,2,1,0.5\n", "2.0,sent,1,,2.0\n", "3.0,lost_channel,3,2,2.0\n"]
    from auvsync_core.network import links_from_edges

    assert links_from_edges([(1, 2), (2, 3, 0.5), [4, 1, 2]]) == (Link(0, 1, 1.0), Link(1, 2, 0.5), Link(3, 0, 2.0))


def test_age_counts_from_the_start_time_and_is_0_without_neighbours():
    links = (Link(0, 1), Link(1, 2, 1.0, 0.0, 5.0), Link(1, 2, 1.0, 8.0))
    net = Network(NetworkConfig(mac="periodic", period=4.0, payload_bytes=8, links=links), 3, [1.0] * 3, t0=2.0)
    assert net.age(3.5) == [1.5, 1.5, 1.5]
    assert net.age(6.0) == [4.0, 4.0, 0.0]  # vehicle 3 has no usable link at 6 s


def test_packets_from_one_sender_keep_the_newest_and_in_flight_ones_stay():
    # vehicle 1 far away sends at 0 (4500 m: 3 s on the way), then, moved next to vehicle 2, at 2 s: the newer arrives first
    net = Network(NetworkConfig(mac="periodic", period=2.0, payload_bytes=1, estimator="hold", links=(Link(0, 1),), phases=(0.0, 0.5)),
                  2, [1.0, 1.0])
    net.transmit(0.0, [1.0, 0.0], [0.0, 0.0], [4500.0, 0.0], [0.0, 0.0])
    net.transmit(0.5, [1.0, 0.0], [0.0, 0.0], [4500.0, 0.0], [0.0, 0.0])
    net.deliver(1.0)
    net.transmit(2.0, [2.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    net.deliver(3.5)
    assert net.rx[1] == 2 and net.known[1][0] == [2.0, 2.0, 0.0]
    # one packet due, another whose reception has begun: the second stays in flight
    two = _net3(phases=(0.0, 1.0, 2.0))
    two.transmit(0.0, [1.0, 2.0, 3.0], [0.0] * 3, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])  # 1 -> 2 at 0.8 s
    two.transmit(1.0, [1.0, 2.0, 3.0], [0.0] * 3, [0.0, 0.0, 300.0], [0.0, 0.0, 0.0])  # 2 -> 1 at 1.8, 2 -> 3 at 2.0 s
    two.deliver(1.9)
    assert two.rx == [1, 1, 0] and [p[3] for p in two.flight] == [2]
    two.deliver(2.0)
    assert two.rx == [1, 1, 1]


def test_repeating_topology_at_negative_times_and_period_starts():
    links = (Link(0, 1), Link(1, 2, 1.0, 0.0, 1.0), Link(0, 2, 1.0, 6.0, 9.0))
    net = Network(NetworkConfig(mac="ideal", links=links, topology_period=10.0), 3, [1.0] * 3)
    assert [len(n[2]) for n in (net.neighbours(t) for t in (10.0, 20.5, -3.0, -9.5, -4.5, 5.0))] == [1, 1, 1, 1, 0, 0]
    short = Network(NetworkConfig(mac="ideal", links=(Link(0, 1), Link(1, 2, 1.0, 0.2, 0.5)), topology_period=0.8), 3, [1.0] * 3)
    assert [len(short.neighbours(t)[2]) for t in (-0.4, -0.2)] == [1, 0]


def test_circle_messages():
    for make, message in (
        (lambda: Circle(x_c=math.nan), "circle path: x_c must be a finite number, got nan"),
        (lambda: Circle(y_c=math.inf), "circle path: y_c must be a finite number, got inf"),
        (lambda: Circle(R=math.inf), "circle path: R must be a finite number, got inf"),
        (lambda: Circle(theta0=math.nan), "circle path: theta0 must be a finite number, got nan"),
        (lambda: Circle(R=0.0), "circle path: R must be > 0, got 0.0"),
        (lambda: Circle(direction=0), "circle path: direction must be 1 (counter-clockwise) or -1 (clockwise), got 0"),
    ):
        with raises(ValueError, message):
            make()


def test_offsets_past_the_centre_of_curvature_are_refused_by_the_sampled_check():
    sp = Spline(((0.0, 0.0), (20.0, 10.0), (40.0, 0.0), (60.0, 10.0)))
    c_max = max(abs(sp.at(lam).c_c) for lam in np.linspace(sp.knots[0], sp.knots[-1], 2001))
    d = 1.5 / c_max  # d c_c = 1.5: between 1 and 2
    side = 1.0 if max(sp.at(lam).c_c for lam in np.linspace(0, sp.knots[-1], 2001)) == c_max else -1.0
    with pytest.raises(ValueError, match=r"^offset path: lateral offset d = .* m crosses the spline's centre of curvature \(largest d c_c = 1\.[45]"):
        sp.check_offset(side * d)
    sp.check_offset(side * 0.5 / c_max)
    # a near-cusp far below the tolerance 1e-6 |p'(0)|: |p'| = 4e-6 at lambda = pi/2 (|p'(0)| = 44.7)
    with pytest.raises(ValueError, match="cusp"):
        Lissajous(A=40.0, B=20.0, a=1, b=1, phase=1e-7)


def test_spline_ends_continue_as_quadratics_and_its_length_is_the_chord_length():
    pts = ((0.0, 0.0), (30.0, 40.0), (60.0, 0.0))
    sp = Spline(pts)
    assert sp.length_parameter == sp.knots[-1] == 100.0 and sp.knots == (0.0, 50.0, 100.0)
    for lam_end, step in ((0.0, -1.0), (100.0, 1.0)):
        inside = sp.at(lam_end)
        assert (sp.at(lam_end + 1e-9 * step).x, sp.at(lam_end + 1e-9 * step).y) == pytest.approx((inside.x, inside.y), abs=1e-7)
        # beyond the end: quadratic (third differences vanish), tangent to the curve at the end
        xs = [sp.at(lam_end + step * k).x for k in range(1, 5)]
        assert xs[3] - 3 * xs[2] + 3 * xs[1] - xs[0] == pytest.approx(0.0, abs=1e-9)
        assert sp.at(lam_end + 0.5 * step).psi_F == pytest.approx(inside.psi_F, abs=0.05)
        assert sp.at(lam_end + 0.5 * step).c_c == pytest.approx(inside.c_c, rel=0.05, abs=1e-6)


def test_waypoints_turn_of_one_radian_and_the_offset_limit_of_a_unit_turn():
    # (the joint at the origin keeps the legs' directions exact: atan2 gives 0 and exactly 1 rad)
    w = Waypoints(((-50.0, 0.0), (0.0, 0.0), (50.0 * math.cos(1.0), 50.0 * math.sin(1.0))), 5.0)
    assert w._tables[4] == (0.0, 0.2, 0.0)
    tangent = 5.0 * math.tan(0.5)
    assert w.at(50.0 - tangent + 2.0).c_c == pytest.approx(0.2) and w.length == pytest.approx(100.0 - 2 * tangent + 5.0, rel=1e-14)
    unit = Waypoints(((0.0, 0.0), (10.0, 0.0), (10.0, 10.0)), 1.0)  # a left turn of radius 1: c = 1 exactly
    with raises(ValueError, "offset path: lateral offset d = 1.0 m reaches the centre of a turn of radius 1.0 m (needs |d| < turn_radius)"):
        unit.check_offset(1.0)


def test_thrust_and_torque_lags_with_different_states_against_an_independent_integration():
    from scipy.integrate import solve_ivp

    lim = ActuatorLimits(F_min=0.0, F_max=6.0, Gamma_max=1.0, tau_F=0.8, tau_Gamma=0.2, name="t")
    z = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0)  # thrust lag at 2 N, torque lag at 0
    for k in range(40):
        z = integrate_plant(z, 0.05 * k, 10.0, 0.0, 0.0, 0.0, P, 0.05, 0.005, limits=lim)

    def rhs(t, s):  # surge with the lagged thrust F_a' = (6 - F_a) / 0.8, no torque
        u, F_a = s
        return [(F_a + P.X_uabsu * u * abs(u)) / P.m_u, (6.0 - F_a) / 0.8]

    ref = solve_ivp(rhs, (0.0, 2.0), [1.0, 2.0], method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
    assert z[3] == pytest.approx(ref[0], abs=1e-9) and z[6] == pytest.approx(ref[1], abs=1e-9)
    assert z[5] == 0.0 and z[7] == 0.0


# --- third round: the validation of the network, graph, current and gains -------------------------------------------

L3 = (Link(0, 1), Link(1, 2))
BAD_SETTINGS = [
    (lambda: Loss("x").check(), "loss.model: must be one of ['none', 'bernoulli', 'gilbert_elliott', 'range'], got 'x'"),
    (lambda: Loss(p=1.5).check(), 'loss.p: a probability must lie in [0, 1], got 1.5'),
    (lambda: Loss(range_max=0.0).check(), 'loss.range_max: must be a finite distance > 0 m, got 0.0'),
    (lambda: Loss(range_max=math.inf).check(), 'loss.range_max: must be a finite distance > 0 m, got inf'),
    (lambda: NetworkConfig(mac="x", links=L3).check(3), "mac: must be one of ['ideal', 'periodic', 'tdma'], got 'x'"),
    (lambda: NetworkConfig(estimator="x", links=L3).check(3), "estimator: must be one of ['hold', 'predict'], got 'x'"),
    (lambda: NetworkConfig(period=0.0, links=L3).check(3), 'period: must be finite and > 0, got 0.0'),
    (lambda: NetworkConfig(period=math.inf, links=L3).check(3), 'period: must be finite and > 0, got inf'),
    (lambda: NetworkConfig(guard=-1.0, links=L3).check(3), 'guard: must be finite and >= 0, got -1.0'),
    (lambda: NetworkConfig(extra_delay=math.inf, links=L3).check(3), 'extra_delay: must be finite and >= 0, got inf'),
    (lambda: NetworkConfig(payload_bytes=0, links=L3).check(3), 'payload_bytes: must be an integer in 1..2147483647 (a 32-bit FMI Integer), got 0'),
    (lambda: NetworkConfig(payload_bytes=1.5, links=L3).check(3), 'payload_bytes: must be an integer in 1..2147483647 (a 32-bit FMI Integer), got 1.5'),
    (lambda: NetworkConfig(bits=53, links=L3).check(3), 'bits: must be an integer in 0..52 (0: no quantisation), got 53'),
    (lambda: NetworkConfig(bits=2.0, links=L3).check(3), 'bits: must be an integer in 0..52 (0: no quantisation), got 2.0'),
    (lambda: NetworkConfig(seed=-1, links=L3).check(3), 'seed: must be an integer in 0..2147483647 (the sync FMU holds it in a 32-bit FMI Integer), got -1'),
    (lambda: NetworkConfig(seed=1.0, links=L3).check(3), 'seed: must be an integer in 0..2147483647 (the sync FMU holds it in a 32-bit FMI Integer), got 1.0'),
    (lambda: NetworkConfig(mac="periodic", period=0.7, payload_bytes=8, links=L3).check(3), 'period: 0.7 s is shorter than one packet (8 B at 80 bit/s take 0.8 s)'),
    (lambda: NetworkConfig(mac="tdma", slot=1.0, guard=0.3, payload_bytes=8, links=L3).check(3),
     'slot: 1 s cannot hold one packet (8 B at 80 bit/s take 0.8 s) plus the guard of 0.3 s'),
    (lambda: NetworkConfig(mac="periodic", phases=(0.0, 1.0), links=L3).check(3), 'phases: one phase per vehicle, got 2 for 3 vehicles'),
    (lambda: NetworkConfig(mac="periodic", period=5.0, phases=(0.0, 1.0, 5.0), links=L3).check(3), 'phases[2]: must lie in [0, period = 5) s, got 5.0'),
    (lambda: NetworkConfig(links=(Link(0, 1), Link(1, 3))).check(3), 'links[1]: vehicles 2 and 4 must be two different vehicles of 1..3'),
    (lambda: NetworkConfig(links=(Link(0, 1), Link(1, -1))).check(3), 'links[1]: vehicles 2 and 0 must be two different vehicles of 1..3'),
    (lambda: NetworkConfig(links=(Link(0, 1), Link(3, 1))).check(3), 'links[1]: vehicles 4 and 2 must be two different vehicles of 1..3'),
    (lambda: NetworkConfig(links=(Link(0, 1), Link(2, 2))).check(3), 'links[1]: vehicles 3 and 3 must be two different vehicles of 1..3'),
    (lambda: NetworkConfig(links=(Link(0, 1), Link(1, 2, 0.0))).check(3), 'links[1]: weight must be finite and > 0, got 0.0'),
    (lambda: NetworkConfig(links=(Link(0, 1), Link(1, 2, math.inf))).check(3), 'links[1]: weight must be finite and > 0, got inf'),
    (lambda: NetworkConfig(links=(Link(0, 1), Link(1, 2, 1.0, 3.0, 3.0))).check(3), 'links[1]: t_off (3.0) must be after t_on (3.0)'),
    (lambda: NetworkConfig(links=(Link(0, 1), Link(1, 2, 1.0, 0.0, 0.5))).check(3),
     'topology: the graph from the last switch (t = 0.5 s) on is not connected; its components are [[1, 2], [3]]'),
    (lambda: NetworkConfig(links=(Link(0, 1), Link(1, 2, 1.0, 0.0, 5.0))).check(3),
     'topology: the graph from the last switch (t = 5 s) on is not connected; its components are [[1, 2], [3]]'),
    (lambda: NetworkConfig(links=(Link(0, 1), Link(1, 2, 1.0, 10.0)), topology_period=10.0).check(3),
     'topology: the union of the graphs over one topology period (10 s) is not connected; its components are [[1, 2], [3]]'),
    (lambda: Graph.from_edges(0, []), 'the graph needs at least one vertex, got n = 0'),
    (lambda: Graph.from_edges(2.0, []), 'the graph needs at least one vertex, got n = 2.0'),
    (lambda: Graph.from_edges(3, [(1, 2), (1, 2, 3, 4)]), 'edge 2 ((1, 2, 3, 4)) must be [i, j] or [i, j, weight]'),
    (lambda: Graph.from_edges(3, [(1, 2), (2, 4)]), 'edge 2 (2, 4) names vertex 4, but vertices are 1..3'),
    (lambda: Graph.from_edges(3, [(1, 2), (3, 3)]), 'edge 2 (3, 3) is a self-loop'),
    (lambda: Graph.from_edges(3, [(1, 2), (2, 3, 0.0)]), 'edge 2 (2, 3) has weight 0.0; weights must be finite and > 0'),
    (lambda: Graph.from_edges(3, [(1, 2), (2, 3, math.inf)]), 'edge 2 (2, 3) has weight inf; weights must be finite and > 0'),
    (lambda: Graph.from_edges(3, [(1, 2), (2, 3), (3, 2)]), 'edge (2, 3) is given twice'),
    (lambda: CurrentModel(speed=math.nan), 'current speed must be a finite number, got nan'),
    (lambda: CurrentModel(direction=True), 'current direction must be a finite number, got True'),
    (lambda: CurrentModel(model="x"), "current model must be one of ['constant', 'gauss_markov'], got 'x'"),
    (lambda: CurrentModel(seed=1.5), 'current seed must be an integer in 0..2147483647 (the vehicle FMU holds it in a 32-bit FMI Integer), got 1.5'),
    (lambda: CurrentModel(seed=True), 'current seed must be an integer in 0..2147483647 (the vehicle FMU holds it in a 32-bit FMI Integer), got True'),
    (lambda: CurrentModel(model="gauss_markov", mu=0.0), 'current mu must be > 0, got 0.0'),
    (lambda: CurrentModel(model="gauss_markov", sigma=-0.1), 'current sigma must be >= 0, got -0.1'),
    (lambda: CurrentModel(model="gauss_markov", dt=0.0), 'current dt must be > 0, got 0.0'),
    (lambda: CurrentModel(model="gauss_markov", speed=0.5, speed_min=0.6), 'current needs 0 <= speed_min <= speed <= speed_max, got 0.6, 0.5, 1.0'),
    (lambda: Gains(k1=math.nan), 'gain k1 must be a finite number, got nan'),
    (lambda: Gains(k2=True), 'gain k2 must be a finite number, got True'),
    (lambda: Gains(k3=0.0), 'gain k3 must be > 0, got 0.0'),
]
VALID_EDGES = [
    lambda: Loss(range_max=0.5).check(),
    lambda: NetworkConfig(mac="periodic", period=0.8, payload_bytes=8, links=L3).check(3),
    lambda: NetworkConfig(mac="tdma", slot=1.1, guard=0.3, payload_bytes=8, links=L3).check(3),
    lambda: NetworkConfig(payload_bytes=1, bits=52, seed=0, links=(Link(0, 1), Link(2, 0, 1e-9))).check(3),
    lambda: NetworkConfig(mac="periodic", period=5.0, phases=(0.0, 2.5, 4.999), links=L3).check(3),
    lambda: NetworkConfig(links=(Link(0, 1), Link(1, 2, 1.0, 3.0, 3.5), Link(1, 2, 1.0, 4.0))).check(3),
    lambda: NetworkConfig(links=(Link(0, 1), Link(1, 2, 1.0, 0.0, 9.999)), topology_period=10.0).check(3),
    lambda: Graph.from_edges(1, []),
    lambda: CurrentModel(model="gauss_markov", speed=0.5, speed_min=0.5, speed_max=0.5, sigma=0.0, mu=1e-9, dt=1e-9),
    lambda: CurrentModel(mu=0.0, sigma=-1.0, dt=0.0),  # the Gauss-Markov settings are not checked for a constant current
    lambda: Gains(k3=1e-9),
]


@pytest.mark.parametrize("make, message", BAD_SETTINGS)
def test_setting_messages(make, message):
    with raises((ValueError, NetworkError, GraphError), message):
        make()


@pytest.mark.parametrize("make", VALID_EDGES)
def test_valid_edges_of_the_settings(make):
    make()


def test_gilbert_elliott_starts_good_and_the_range_law_is_a_fourth_power():
    def fly(net, t_end, x):
        for k in range(int(round(t_end / 0.05))):
            t = 0.05 * k
            net.deliver(t)
            net.transmit(t, [1.0, 2.0, 3.0], [0.0] * 3, x, [0.0] * 3)

    def short(**kw):  # 1 B packets (0.1 s) every second, staggered by 1/3 s: nothing overlaps
        return Network(NetworkConfig(mac="periodic", period=1.0, payload_bytes=1, links=(Link(0, 1), Link(1, 2)), **kw), 3, [1.0] * 3)

    # never leaving the good state (p_gb = 0) with no loss there: every packet arrives, and the chain's state stays 0
    ge = short(loss=Loss("gilbert_elliott", p_gb=0.0, p_bg=0.0, loss_good=0.0, loss_bad=1.0))
    fly(ge, 20.0, [0.0, 10.0, 20.0])
    assert ge.lost == [0, 0, 0] and sum(ge.rx) > 70 and set(ge.get_state()["bad"].values()) == {0}
    # p(d) = (d / range_max)^4 at p_at_range_max = 1: at half the range 1/16 of about 4000 packets are lost (250 +- 16)
    rng = short(loss=Loss("range", range_max=100.0, p_at_range_max=1.0), seed=3)
    fly(rng, 2000.0, [0.0, 50.0, 100.0])
    assert 3900 < rng.rx[1] + rng.lost[1] < 4100 and 200 < rng.lost[1] < 300


def test_sign():
    from auvsync_core.ops import SCALAR

    assert [SCALAR.sign(v) for v in (2.5, -0.1, 0.0, -0.0, 1e-300)] == [1.0, -1.0, 0.0, 0.0, 1.0]
    assert list(array_ops().sign(np.array([2.5, -0.1, 0.0]))) == [1.0, -1.0, 0.0]


def test_nested_offsets_compose_their_ratios():
    # 2 m then 1 m inside a circle of 10 m: the curve of radius 7, ds/dxi = 0.7 against the base circle
    nested = Offset(Offset(Circle(0.0, 0.0, 10.0, 1, 0.0), 2.0), 1.0)
    p = nested.at(3.0)
    assert p.ratio == pytest.approx(0.7, rel=1e-14) and p.ratio_rate == 0.0 and p.c_c == pytest.approx(1.0 / 7.0, rel=1e-14)
    # on a curve of varying curvature: ratio_rate = d(ratio)/dxi, xi the base curve's arc length
    wavy = Offset(Offset(Polynomial(), 2.0), 1.5)
    base = Polynomial()
    for lam in (5.0, 20.0):
        h = 1e-4
        dr = (wavy.at(lam + h).ratio - wavy.at(lam - h).ratio) / (2 * h)
        assert wavy.at(lam).ratio_rate == pytest.approx(dr / base.at(lam).sigma, rel=1e-6)
    # a straight polynomial: no curvature, ratio 1
    line = Polynomial(a=(1.0, 2.0), b=(0.0, 0.5)).at(3.0)
    assert (line.c_c, line.g_c, line.h_c, line.ratio, line.ratio_rate) == (0.0, 0.0, 0.0, 1.0, 0.0)


def test_base_paths_have_unit_ratio_and_the_gilbert_elliott_state_is_0_or_1():
    for point in (Line(1.0, 2.0, 0.3).at(4.0), Circle(0.0, 0.0, 10.0, -1, 0.2).at(4.0)):
        assert point.ratio == 1.0 and point.ratio_rate == 0.0 and point.sigma == 1.0
    ge = Network(NetworkConfig(mac="periodic", period=1.0, payload_bytes=1, links=(Link(0, 1),),
                               loss=Loss("gilbert_elliott", p_gb=0.5, p_bg=0.5, loss_good=0.0, loss_bad=1.0)), 2, [1.0, 1.0])
    seen = set()
    for k in range(400):
        t = 0.05 * k
        ge.deliver(t)
        ge.transmit(t, [1.0, 2.0], [0.0, 0.0], [0.0, 10.0], [0.0, 0.0])
        seen |= set(ge.get_state()["bad"].values())
    assert seen == {0, 1} and sum(ge.lost) > 0 and sum(ge.rx) > 0
