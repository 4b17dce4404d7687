"""Pre-flight analysis (issue 15, section 5): the steady-state math, each check, the four cases of the issue, the built-ins."""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from auvsync_core.ops import array_ops
from auvsync_core.steady_state import coast_down_time, max_turn_curvature, max_turn_speed, steady_turn, top_speed
from auvsync_core.vehicle_model import NO_LIMITS, REMUS100_LIMITS, REMUS100_PRESTERO2001, accelerations, integrate_plant
from auvsync_orchestrator import cli
from auvsync_orchestrator.scenario import builtin_names, load_scenario, parse_scenario
from auvsync_orchestrator.scenario.preflight import analyse, plan, report_lines, warnings
from auvsync_orchestrator.scenario.preflight_network import loss_moments

DATA = Path(__file__).parent / "data"
P = REMUS100_PRESTERO2001

#: built-in scenarios that carry a pre-flight warning, and why (docs/guides/scenarios.md says it too); none today
DOCUMENTED = {}


def _builtin_data(name: str) -> dict:
    return tomllib.loads((resources.files("auvsync_orchestrator.scenario") / "builtin" / f"{name}.toml").read_text())


def _kinds(findings, severity="warning") -> dict:
    """kind -> sorted vehicles of the findings of that severity."""
    out = {}
    for f in findings:
        if f.severity == severity:
            out.setdefault(f.kind, set()).update(f.vehicles)
    return {k: sorted(v) for k, v in out.items()}


# --- the plant's steady states -----------------------------------------------------------


def test_top_speed_is_where_full_thrust_meets_the_drag():
    u_top = top_speed(P, REMUS100_LIMITS)
    assert u_top == pytest.approx(2.304, abs=1e-3)  # sqrt(8.6 / 1.62): the vendor's 2.3 m/s
    assert accelerations(u_top, 0.0, 0.0, REMUS100_LIMITS.F_max, 0.0, P)[0] == pytest.approx(0.0, abs=1e-12)
    assert top_speed(P, NO_LIMITS) == math.inf


@pytest.mark.parametrize("total", [True, False])
@pytest.mark.parametrize("kappa, U", [(1 / 3, 0.5), (-1 / 3, 0.75), (0.2, 1.0), (-0.05, 2.0), (0.1, 1.5)])
def test_steady_turn_is_a_steady_state_of_the_plant_on_that_circle(kappa, U, total):
    turn = steady_turn(P, kappa, U, total)
    v_t = math.hypot(turn.u, turn.v)
    assert turn.r / v_t == pytest.approx(kappa, rel=1e-12)
    assert (v_t if total else turn.u) == pytest.approx(U, rel=1e-12)
    assert turn.v * kappa < 0  # the stern slips out of the turn
    for rate in accelerations(turn.u, turn.v, turn.r, turn.F, turn.Gamma, P):
        assert abs(rate) < 1e-12


def test_steady_turn_is_reached_from_a_straight_run_under_its_torque():
    """Hold the steady turn's F and Gamma from a straight run at U: the plant settles on that circle (it is an attractor)."""
    turn = steady_turn(P, 1 / 3, 0.5, total_speed=False)
    state = (0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0)
    for k in range(600):
        state = integrate_plant(state, 0.1 * k, turn.F, 0.0, turn.Gamma, 0.0, P, 0.1, 0.01)
    _, _, _, u, v, r, _, _ = state
    assert r / math.hypot(u, v) == pytest.approx(1 / 3, rel=1e-6)
    assert u == pytest.approx(0.5, rel=1e-6)


def test_steady_turn_on_arrays_equals_the_scalar_one():
    kappa, U = np.array([1 / 3, -1 / 6, 0.0, 0.05]), np.array([0.5, 1.0, 1.2, 2.0])
    arr = steady_turn(P, kappa, U, True, array_ops())
    for k in range(4):
        one = steady_turn(P, float(kappa[k]), float(U[k]), True)
        assert arr.Gamma[k] == pytest.approx(one.Gamma, abs=1e-12) and arr.v[k] == pytest.approx(one.v, abs=1e-15)


def test_tightest_turn_and_fastest_speed_are_where_the_torque_runs_out():
    for U in (0.5, 1.0, 1.5):
        k_max = max_turn_curvature(P, REMUS100_LIMITS, U)
        assert abs(steady_turn(P, k_max, U).Gamma) == pytest.approx(REMUS100_LIMITS.Gamma_max, rel=1e-9)
        assert abs(steady_turn(P, 1.01 * k_max, U).Gamma) > REMUS100_LIMITS.Gamma_max
        assert max_turn_speed(P, REMUS100_LIMITS, k_max) == pytest.approx(U, rel=1e-6)
    # the yaw rate, not the radius, is what the torque bounds: r_max about sqrt(3.6 / 94) = 0.2 rad/s at every speed
    rates = [U * max_turn_curvature(P, REMUS100_LIMITS, U) for U in (0.5, 1.0, 1.5)]
    assert all(0.17 < r < 0.24 for r in rates), rates
    assert max_turn_curvature(P, NO_LIMITS, 1.0) == math.inf
    assert max_turn_curvature(P, REMUS100_LIMITS, 3.0) == 0.0  # above the top speed not even a straight run holds


def test_coast_down_time_matches_the_surge_equation():
    t_formula = coast_down_time(P, 1.0, 0.5)
    u, t, dt = 1.0, 0.0, 1e-3
    while u > 0.5:
        u += dt * P.X_uabsu * u * u / P.m_u
        t += dt
    assert t_formula == pytest.approx(19.41, abs=0.01) and t == pytest.approx(t_formula, abs=2e-3)


# --- loss moments ------------------------------------------------------------------------


def test_loss_moments_of_bernoulli_and_gilbert_elliott():
    from auvsync_core.network import Loss

    q, EK, EK2 = loss_moments(Loss("bernoulli", p=0.2))
    assert (q, EK, EK2) == pytest.approx((0.8, 1.25, 1.2 / 0.64))
    ge = Loss("gilbert_elliott", p_gb=0.1, p_bg=0.3, loss_good=0.05, loss_bad=0.9)
    q, EK, EK2 = loss_moments(ge)
    assert EK == pytest.approx(1.0 / q, rel=1e-12)  # renewal: one delivery per 1/q packets
    # against the chain itself, stepped as auvsync_core.network steps it
    rng = np.random.default_rng(5)
    bad, gaps, k = 0, [], 0
    for u, w in rng.random((400_000, 2)):
        bad = (0 if u < ge.p_bg else 1) if bad else (1 if u < ge.p_gb else 0)
        k += 1
        if w >= (ge.loss_bad if bad else ge.loss_good):
            gaps.append(k)
            k = 0
    gaps = np.array(gaps[1:])
    assert gaps.mean() == pytest.approx(EK, rel=0.02) and np.mean(gaps ** 2) == pytest.approx(EK2, rel=0.03)
    # bursts make the age worse than Bernoulli loss of the same rate: E[K^2] / E[K] larger
    assert EK2 / EK > (2 - q) / q


# --- the four cases of the issue ---------------------------------------------------------


def test_a_ring_with_a_24_s_tdma_cycle_breaks_the_sampling_bound(capsys):
    path = DATA / "preflight_a_ring_tdma.toml"
    findings = analyse(load_scenario(str(path)))
    sampling = [f for f in findings if f.kind == "sampling"]
    assert len(sampling) == 1 and sampling[0].severity == "warning"
    n = sampling[0].numbers
    assert n["gain_1_s"] == pytest.approx(0.8 / (2 * math.pi)) and n["lambda_max"] == pytest.approx(4.0)
    assert n["T_star_s"] == pytest.approx(3.93, abs=0.01) and n["refresh_interval_s"] == 24.0
    assert "T* = 3.93 s" in sampling[0].message and "narrow the speed bands" in sampling[0].remedy
    assert cli.main(["check", str(path), "--strict"]) == 1
    assert "warning [sampling]" in capsys.readouterr().out
    # the remedy works: a band as narrow as it says passes (T* = 4 pi / (width lambda_max) = 24 s > the cycle)
    sc = load_scenario(str(path))
    narrow = replace(sc, sync=replace(sc.sync, bands=tuple(replace(b, u_min=1.14, u_max=1.26) for b in sc.sync.bands)))
    assert "sampling" not in _kinds(analyse(narrow))


def test_three_abreast_on_a_lawnmower_the_inner_vehicles_cannot_hold_or_slow_for_the_turns():
    sc = load_scenario(str(DATA / "preflight_b_lawnmower_abreast.toml"))
    findings = analyse(sc)
    kinds = _kinds(findings)
    # the lawnmower turns left, then right: auv1 (+3 m) and auv3 (-3 m) take turns on the 3 m inner arcs; auv2 never
    assert kinds["turn"] == ["auv1", "auv3"] and kinds["speed_change"] == ["auv1", "auv3"], kinds
    turn = next(f for f in findings if f.kind == "turn")
    assert turn.numbers["radius_m"] == pytest.approx(3.0, rel=1e-6)
    assert turn.numbers["Gamma_needed_N_m"] > 3.6 and turn.numbers["speed_held_m_s"] < turn.numbers["speed_m_s"]
    drift = next(f for f in findings if f.kind == "speed_change")
    assert 2.0 < drift.numbers["drift_m"] < 6.0  # coasting from 1 to 0.5 m/s takes 19 s, the inner arc 9 s
    # with reverse thrust and a band the turn holds, both go away
    free = replace(sc, limits=replace(sc.limits, F_min=-8.6))
    free = replace(free, sync=replace(free.sync, bands=tuple(replace(b, u_min=0.6, u_max=1.4) for b in free.sync.bands)))
    assert _kinds(analyse(free)) == {}


def test_case1_with_remus_limits_asks_for_speeds_above_the_top_speed():
    data = _builtin_data("case1")
    data["vehicle_model"]["limits"] = {"preset": "REMUS100"}
    findings = analyse(parse_scenario(data, "case1_limits"))
    top = [f for f in findings if f.kind == "top_speed"]
    assert sorted(f.vehicles[0] for f in top) == ["auv3", "auv4"]  # 3 and 4 m/s; auv2's band reaches 2.25 m/s < 2.30
    for f in top:
        assert f.numbers["top_speed_m_s"] == pytest.approx(2.304, abs=1e-3) and f.numbers["speed_m_s"] > 2.304
    assert "raise F_max to at least 25.9 N" in next(f for f in top if f.vehicles == ("auv4",)).remedy
    assert "auv4" not in _kinds(findings).get("turn", [])  # above its top speed: reported once, as top_speed
    # the built-in case1 (ideal actuators) says as much in a note
    (note,) = [f for f in analyse(load_scenario("case1")) if f.kind == "actuators"]
    assert note.severity == "info" and "top_speed auv3, top_speed auv4" in note.message


def test_periodic_packets_longer_than_the_stagger_must_collide():
    path = DATA / "preflight_d_periodic_overlap.toml"
    findings = analyse(load_scenario(str(path)))
    (hit,) = [f for f in findings if f.kind == "collision"]
    assert hit.numbers["packet_s"] == pytest.approx(1.6) and hit.numbers["stagger_s"] == pytest.approx(4 / 3)
    assert hit.numbers["links_lost"] == 6 == hit.numbers["links"]
    assert "payload_bytes <= 13" in hit.remedy
    data = tomllib.loads(path.read_text())
    data["network"]["payload_bytes"] = 13  # the remedy
    assert "collision" not in _kinds(analyse(parse_scenario(data, "d_fixed")))


def test_a_run_carries_its_preflight_in_summary_json(fmu_dir, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["run", str(DATA / "preflight_d_periodic_overlap.toml"), "--stop-time", "12", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr()
    assert printed.out.index("warning [collision]") < printed.out.index("preflight_d_periodic_overlap [cosim")  # before the run
    assert "the pre-flight analysis found 1 warning(s)" in printed.err
    summary = json.loads((out / "summary.json").read_text())
    assert [(f["kind"], f["severity"]) for f in summary["preflight"]] == [("collision", "warning"), ("actuators", "info")]
    assert summary["preflight"][0]["severity"] == "warning" and summary["preflight"][0]["remedy"]
    assert summary["warnings"][0].startswith("preflight [collision]")
    assert summary["network"]["delivery_ratio"] == 0.0  # what the finding said would happen


# --- the other checks --------------------------------------------------------------------


def test_linearised_exchange_against_the_ideal_limit_and_the_runs():
    """Fast exchange without delay: the consensus rate exp(-k lambda_2 P) per interval.  Case (a): growth (its run ends
    at a sync error of 1.1 after 300 s); case1_acoustic, even with 9 s slots (a 36 s cycle above T* = 31.4 s): shrinks
    (its runs settle at about 300 s and 343 s)."""
    from auvsync_core.consensus import Graph
    from auvsync_orchestrator.scenario.preflight_network import linear_exchange

    ring = Graph.ring(6)
    links = [(j, i, w) for i in range(6) for j, w in ring.neighbours()[i]]
    k = np.full(6, 0.127)
    rho = linear_exchange(6, links, k, 0.5, np.arange(6) * 0.5 / 6, {(j, i): 0.0 for j, i, _ in links},
                          {(j, i): 1.0 for j, i, _ in links}, "predict")
    assert rho == pytest.approx(math.exp(-0.127 * 1.0 * 0.5), rel=2e-3)  # lambda_2 of a 6-ring is 1
    (a,) = [f for f in analyse(load_scenario(str(DATA / "preflight_a_ring_tdma.toml"))) if f.kind == "sampling"]
    assert a.severity == "warning" and a.numbers["contraction_per_interval"] > 1.5
    data = _builtin_data("case1_acoustic")
    (net,) = [f for f in analyse(parse_scenario(data, "c")) if f.kind == "network"]
    assert 0.5 < net.numbers["contraction_per_interval"] < 0.9 and 40 < net.numbers["time_constant_s"] < 90
    data["network"]["slot"] = 9.0
    (slow,) = [f for f in analyse(parse_scenario(data, "c9")) if f.kind == "sampling"]
    assert slow.severity == "info" and slow.numbers["refresh_interval_s"] == 36.0 > slow.numbers["T_star_s"]
    assert slow.numbers["contraction_per_interval"] < 0.9


def test_hold_bias_depends_on_the_neighbourhoods():
    data = _builtin_data("case1_acoustic")
    data["network"]["estimator"] = "hold"
    findings = analyse(parse_scenario(data, "case1_hold"))
    (bias,) = [f for f in findings if f.kind == "hold_bias"]
    assert bias.severity == "warning" and bias.numbers["sync_error_expected"] > 0.1  # degrees 1, 3, 2, 2: uneven
    assert "auv1" in bias.vehicles  # the leaf (one neighbour) is the least biased: it ends ahead
    ring = tomllib.loads((DATA / "preflight_a_ring_tdma.toml").read_text())
    ring["network"].update(estimator="hold", sound_speed=1e12)  # equal ages on every link (no propagation differences)
    (even,) = [f for f in analyse(parse_scenario(ring, "ring_hold")) if f.kind == "hold_bias"]
    assert even.severity == "info" and even.numbers["sync_error_expected"] < 1e-9  # a ring: every vehicle equally biased


def test_links_beyond_range_lose_every_packet():
    data = _builtin_data("case1_acoustic")
    data["network"]["loss"] = {"model": "range", "range_max": 7.0}  # the circles' radial line: neighbours 5-10 m apart
    (lost,) = [f for f in analyse(parse_scenario(data, "short_range")) if f.kind == "link_loss"]
    assert {tuple(sorted(link)) for link in lost.links} == {("auv2", "auv4")}  # 10 m apart; the others 5 m


def test_guidance_condition_and_separation_from_the_paths():
    data = _builtin_data("survey_lawnmower")
    data["gains"]["k0"] = 4.0  # 4 m x 1/3 1/m on the inner arcs
    data["sync"]["safety_distance"] = 4.5  # abreast they are 4 m apart
    kinds = _kinds(analyse(parse_scenario(data, "lawnmower_k0")))
    assert kinds == {"guidance": ["auv1", "auv2"], "separation": ["auv1", "auv2"]}, kinds
    data["gains"]["k0"], data["sync"]["safety_distance"] = 2.9, 3.9
    assert _kinds(analyse(parse_scenario(data, "lawnmower_ok"))) == {}


def test_a_crowded_fleet_lists_ten_close_pairs_and_counts_the_rest():
    """Thirty vehicles on one line, 1 m apart (hull 1.6 m): 29 neighbouring pairs too close, ten listed, 19 counted."""
    data = _builtin_data("survey_lawnmower")
    first = data["vehicles"][0]
    data["vehicles"] = [dict(first, name=f"v{k + 1}", y0=float(k), path={"type": "line", "y0": float(k)}) for k in range(30)]
    data["sync"] = {"edges": [[k, k + 1] for k in range(1, 30)]}
    close = [f for f in analyse(parse_scenario(data, "crowd")) if f.kind == "separation"]
    assert len(close) == 11, [f.message for f in close]
    assert [f.vehicles for f in close[:10]] == [(f"v{k + 1}", f"v{k + 2}") for k in range(10)]
    assert close[10].numbers["pairs"] == 19 and "19 more pairs" in close[10].message
    assert close[10].numbers["distance_min_m"] == pytest.approx(1.0, abs=1e-6)


def test_the_plan_puts_the_fleet_in_its_synchronised_formation():
    m = plan(load_scenario("case1"))
    # normalised coordinates equal: all four on one radial line of the concentric circles, 5 m apart, at 1-4 m/s
    assert np.allclose(np.hypot(m.x[:, 3] - m.x[:, 0], m.y[:, 3] - m.y[:, 0]), 15.0)
    assert np.allclose(m.U[0], [1.0, 2.0, 3.0, 4.0]) and np.allclose(m.U_top[0], [1.125, 2.25, 3.375, 4.5])
    m = plan(load_scenario("case2"))  # a polynomial (lambda is not arc length) with offsets: abreast 4 m apart at most times
    d = np.hypot(m.x[:, 1] - m.x[:, 2], m.y[:, 1] - m.y[:, 2])
    assert np.allclose(d, 8.0, atol=0.05)


# --- every built-in scenario -------------------------------------------------------------


@pytest.mark.parametrize("name", builtin_names())
def test_every_builtin_passes_check_strict(name, capsys):
    code = cli.main(["check", name, "--strict"])
    out = capsys.readouterr().out
    if name in DOCUMENTED:
        assert code == 1 and f"warning [{DOCUMENTED[name]}]" in out
    else:
        assert code == 0, out
        assert "warning [" not in out
    assert warnings(analyse(load_scenario(name))) == [] or name in DOCUMENTED
    assert report_lines([])[0] == "preflight: nothing found"


def test_campaign_records_keep_each_runs_preflight(fmu_dir, tmp_path):
    """Periodic broadcasts every 5 s staggered by 1.25 s, with 3.2 s packets, must collide: both runs' records
    say so, the one that diverges (k1 = 3) too."""
    from auvsync_orchestrator.campaign.design import make_plan
    from auvsync_orchestrator.campaign.execute import execute_run
    from auvsync_orchestrator.campaign.runner import task_for
    from auvsync_orchestrator.campaign.spec import parse_spec

    plan_ = make_plan(parse_spec({"campaign": {"scenario": "case1_acoustic", "stop_time": 1.0},
                                  "parameters": {"network.mac": ["periodic"], "gains.k1": [1.0, 3.0], "vehicles[*].u0": [0.5]}}))
    ok, failed = (execute_run(task_for(plan_, run, fmu_dir)) for run in plan_.runs)
    assert ok["status"] == "ok" and failed["status"] == "failed"
    for record in (ok, failed):
        (collision,) = [f for f in record["preflight"] if f["severity"] == "warning"]
        assert collision["kind"] == "collision" and collision["numbers"]["links_lost"] == collision["numbers"]["links"] == 8
        assert collision["numbers"]["stagger_s"] == pytest.approx(1.25)
    # and the report: a column of the warning kinds, a count in summary.md
    import pandas as pd

    from auvsync_orchestrator.campaign.records import CampaignDir
    from auvsync_orchestrator.campaign.report import write_report
    from auvsync_orchestrator.campaign.runner import fmu_hashes

    store = CampaignDir(tmp_path / "campaign")
    store.prepare(plan_, fmu_hashes(plan_, fmu_dir))
    for record in (ok, failed):
        store.write_record(record)
    write_report(store.path)
    assert list(pd.read_parquet(store.path / "results.parquet")["preflight_warnings"]) == ["collision", "collision"]
    assert "| collision | 2 |" in (store.path / "summary.md").read_text()


@pytest.mark.parametrize("case", ["a", "b", "c", "d"])
def test_check_strict_fails_on_each_case_of_the_issue(case, tmp_path, capsys):
    from auvsync_orchestrator.campaign.toml_write import dumps

    if case == "c":
        data = _builtin_data("case1")
        data["vehicle_model"]["limits"] = {"preset": "REMUS100"}
        path = tmp_path / "case1_remus_limits.toml"
        path.write_text(dumps(data))
        expected = "top_speed"
    else:
        path = next(DATA.glob(f"preflight_{case}_*.toml"))
        expected = {"a": "sampling", "b": "turn", "d": "collision"}[case]
    assert cli.main(["check", str(path)]) == 0  # valid: without --strict the findings are printed only
    assert f"warning [{expected}]" in capsys.readouterr().out
    assert cli.main(["check", str(path), "--strict"]) == 1
