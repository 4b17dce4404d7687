"""Random scenarios, C FMUs against Python FMUs: hypothesis draws the fleet, its paths, its sea and its network.

Each drawn scenario (2 to 8 vehicles, each on a line, circle, polynomial, waypoint, lawnmower, spline or
Lissajous path with or without a lateral offset; an ideal, periodic, TDMA or event-triggered network with no,
Bernoulli, Gilbert-Elliott or range-dependent loss, hold or predict, quantised packets or not; no current, a
constant one or a Gauss-Markov one; free actuators or the REMUS 100's limits) runs under our master with the
Python FMUs and with the C FMUs, and must agree as every built-in does (``tests/test_c_equality.py``): each
result column within 1e-12 x (1 + max|column|), identical packet event logs.

Profiles: the short one (``make test``) draws a few scenarios over a few seconds; ``AUVSYNC_C_RANDOM=long``
(``make c-random-long``, ``make test-long``) draws forty over 30 s.  Both draw the same scenarios every time (a
fixed seed, so that CI is repeatable); ``AUVSYNC_C_RANDOM=nightly`` draws forty new ones each run.
"""

from __future__ import annotations

import os
import shutil

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import auvsync
from auvsync_orchestrator.fmus.cfmu.package import C_ROOT
from auvsync_orchestrator.fmus.impl import ROLES
from tests.test_c_equality import assert_same_runs

PROFILE = os.environ.get("AUVSYNC_C_RANDOM", "short")
LONG = PROFILE in ("long", "nightly")
STOP = 30.0 if LONG else 4.0
EXAMPLES = 40 if LONG else 3
pytestmark = pytest.mark.skipif(shutil.which("cc") is None or not all((C_ROOT / r / "model.c").is_file() for r in ROLES),
                                reason="no C compiler or a C model missing")

finite = st.floats


def _path(draw, k: int) -> list:
    """The [vehicles.path] lines of vehicle k (its paths lie 12 m apart, starting near the origin)."""
    y = 12.0 * k
    kind = draw(st.sampled_from(("line", "circle", "polynomial", "waypoints", "lawnmower", "spline", "lissajous")))
    if kind == "line":
        lines = ["x0 = 0.0", f"y0 = {y!r}", f"chi = {draw(finite(-0.3, 0.3))!r}"]
    elif kind == "circle":
        lines = ["x_c = 0.0", f"y_c = {y + 25.0!r}", f"R = {draw(finite(15.0, 40.0))!r}",
                 f"direction = {draw(st.sampled_from((1, -1)))}", "theta0 = -1.5707963267948966"]
    elif kind == "polynomial":
        lines = ["a = [0.0, 0.87, -0.02, 1e-5, 1.5e-6]", f"b = [{y!r}, 0.5, -5e-4, 1e-5, 1e-7]"]
    elif kind == "waypoints":
        lines = [f"points = [[0.0, {y!r}], [30.0, {y!r}], [30.0, {y + 20.0!r}], [60.0, {y + 20.0!r}]]",
                 f"turn_radius = {draw(finite(2.0, 6.0))!r}"]
    elif kind == "lawnmower":
        lines = ["x0 = 0.0", f"y0 = {y!r}", "heading = 0.0", f"lanes = {draw(st.integers(1, 12))}", "lane_spacing = 10.0",
                 "lane_length = 30.0", f"turn_radius = {draw(finite(2.0, 5.0))!r}", "side = 1"]
    elif kind == "spline":
        ys = draw(st.lists(finite(-4.0, 4.0), min_size=4, max_size=9))
        lines = ["points = [" + ", ".join(f"[{12.0 * i!r}, {y + d!r}]" for i, d in enumerate(ys)) + "]"]
    else:
        # (a figure of eight; a phase near pi/4 makes a cusp, and a lateral offset crosses its tight ends)
        lines = ["x_c = 0.0", f"y_c = {y!r}", "A = 30.0", "B = 15.0", "a = 1", "b = 2",
                 f"phase = {draw(finite(0.0, 0.4))!r}"]
        return [f'type = "{kind}"', *lines]
    if draw(st.booleans()):
        lines.append(f"offset = {draw(finite(-2.0, 2.0))!r}")
    return [f'type = "{kind}"', *lines]


def _network(draw, n: int) -> list:
    mac = draw(st.sampled_from(("ideal", "periodic", "tdma", "triggered")))
    if mac == "ideal":
        return []
    bit_rate = draw(st.sampled_from((80.0, 500.0, 5000.0)))  # (32 B take 3.2 s at 80 bit/s: a TDMA slot must hold them)
    lines = ["[network]", f'mac = "{"periodic" if mac == "triggered" else mac}"', "payload_bytes = 32",
             f"bit_rate = {bit_rate!r}",
             f'estimator = "{draw(st.sampled_from(("hold", "predict")))}"', f"seed = {draw(st.integers(0, 2**31 - 1))}",
             f"bits = {draw(st.sampled_from((0, 0, 12, 16)))}"]
    if mac == "tdma":
        lines += [f"slot = {draw(st.sampled_from((5.0, 8.0) if bit_rate == 80.0 else (1.0, 2.0, 5.0)))!r}", "guard = 0.3"]
    else:
        # (a period must hold one packet: 3.2 s at 80 bit/s, 0.512 s at 500, 0.0512 s at 5000)
        periods = {80.0: (4.0, 5.0), 500.0: (1.0, 2.0)}.get(bit_rate, (0.5, 1.0, 2.0))
        lines.append(f"period = {draw(st.sampled_from(periods))!r}")
    loss = draw(st.sampled_from(("none", "bernoulli", "gilbert_elliott", "range")))
    lines += ["[network.loss]", f'model = "{loss}"']
    if loss == "bernoulli":
        lines.append(f"p = {draw(finite(0.0, 0.6))!r}")
    elif loss == "gilbert_elliott":
        lines += [f"p_gb = {draw(finite(0.01, 0.3))!r}", f"p_bg = {draw(finite(0.1, 0.6))!r}", "loss_good = 0.05",
                  f"loss_bad = {draw(finite(0.5, 1.0))!r}"]
    elif loss == "range":
        lines += [f"range_max = {draw(finite(30.0, 200.0))!r}", "p_at_range_max = 0.5"]
    if mac == "triggered":
        lines += ["[network.trigger]", f"c0 = {draw(finite(0.0005, 0.01))!r}", "c1 = 0.05", "alpha = 0.1"]
    return lines


@st.composite
def scenarios(draw):
    """The TOML text of a random fleet."""
    n = draw(st.integers(2, 8))
    edges = [[i, i + 1] for i in range(1, n)] + ([[n, 1]] if n > 2 and draw(st.booleans()) else [])
    text = ['description = "a random fleet"', "[experiment]", f"stop_time = {STOP!r}", "step_size = 0.01",
            "[vehicle_model]", 'parameter_set = "REMUS100_PRESTERO2001"']
    if draw(st.booleans()):
        text += ["[vehicle_model.limits]", 'preset = "REMUS100"']
    text += ["[controller]", f'speed_reference = "{draw(st.sampled_from(("total", "surge")))}"', "[sync]", f"edges = {edges}"]
    current = draw(st.sampled_from(("none", "constant", "gauss_markov")))
    if current == "constant":
        text += ["[environment.current]", 'model = "constant"', f"speed = {draw(finite(0.0, 0.3))!r}",
                 f"direction = {draw(finite(-3.0, 3.0))!r}"]
    elif current == "gauss_markov":
        text += ["[environment.current]", 'model = "gauss_markov"', "speed = 0.2", f"direction = {draw(finite(-3.0, 3.0))!r}",
                 "mu = 0.05", "sigma = 0.05", "speed_max = 0.5", f"seed = {draw(st.integers(0, 1000))}"]
    for k in range(n):
        text += ["[[vehicles]]", f'name = "auv{k + 1}"', f"x0 = {draw(finite(-3.0, 3.0))!r}",
                 f"y0 = {12.0 * k + draw(finite(-2.0, 2.0))!r}", f"psi0 = {draw(finite(-0.5, 0.5))!r}", "u0 = 1.0",
                 "rho = 1.0", "speed_band = [0.5, 1.5]", "[vehicles.path]", *_path(draw, k)]
    text += _network(draw, n)
    return "\n".join(text) + "\n"


@pytest.fixture(scope="module")
def fmus(fmu_dir):
    return fmu_dir  # the session's FMUs; a fleet size drawn here is built on first use, under the folder's lock


@settings(max_examples=EXAMPLES, deadline=None, derandomize=PROFILE != "nightly", database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(text=scenarios())
def test_random_scenarios_run_on_the_c_fmus_as_on_the_python_fmus(text, fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("random")
    path = out / "random.toml"
    path.write_text(text)
    scenario = auvsync.load_scenario(str(path))  # every draw is a valid scenario: a refusal fails the test
    try:
        python_run = auvsync.run(scenario, stop_time=STOP, impl="python", fmus=fmus, out=out / "python", fmu_timeout=0)
    except auvsync.CoSimulationError as python_error:
        # a draw whose loop diverges (the long profile's random draws found one: a controller's Gamma_dot past 1e9
        # at t = 1.16 s): the C FMUs must fail the same way, at the same step, with the same message
        with pytest.raises(type(python_error)) as c_error:
            auvsync.run(scenario, stop_time=STOP, impl="c", fmus=fmus, out=out / "c", fmu_timeout=0)
        assert str(c_error.value) == str(python_error), text
        return
    c_run = auvsync.run(scenario, stop_time=STOP, impl="c", fmus=fmus, out=out / "c", fmu_timeout=0)
    assert c_run.summary["impl"] == "c"
    worst = assert_same_runs(python_run, c_run, STOP)
    assert max(worst.values()) <= 1.0, text
    assert c_run.results.index[-1] == pytest.approx(STOP)  # (indexed by time)
