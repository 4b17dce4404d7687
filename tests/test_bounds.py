"""Bounds on every size a user can type: scenario fields (``auvsync check``, the JSON Schema) and campaign specs.

Each input below once ran for minutes, filled the memory or ended in a traceback (a Lissajous
frequency of 10^30, 10^8 lawnmower lanes, a spline point at 1e20, a stop time of 1e308, a
campaign of 10^6 repetitions, a Sobol design of 2^40 points, a timeout of 1e308 s); each must
now be one line naming the field and its bound, exit 2, before anything is sampled or planned.
The values at the bounds themselves are accepted.
"""

from __future__ import annotations

import copy
import re
import tomllib

import pytest
import tomli_w
from jsonschema import Draft202012Validator

from auvsync_orchestrator.campaign.design import make_plan
from auvsync_orchestrator.campaign.limits import MAX_RUNS, MAX_RUNS_CEILING
from auvsync_orchestrator.campaign.spec import CampaignError, check_size, count_runs, parse_spec
from auvsync_orchestrator.cli import main
from auvsync_orchestrator.scenario import json_schema, parse_scenario
from auvsync_orchestrator.scenario.models.base import MAX_DISTANCE, MAX_FREQUENCY, MAX_LANES, MAX_POINTS, MAX_SPLINE_POINTS, MAX_VEHICLES
from auvsync_orchestrator.scenario.models.scenario import MAX_STEPS, MAX_STOP_TIME

BASE = {"experiment": {"stop_time": 10.0}, "vehicles": [{"x0": 0.0, "y0": 0.0, "psi0": 0.0, "u0": 1.0,
                                                           "path": {"type": "circle", "R": 10.0}}]}
LISSAJOUS = {"type": "lissajous", "A": 20.0, "B": 20.0}
LAWNMOWER = {"type": "lawnmower", "lane_spacing": 20.0, "lane_length": 100.0, "turn_radius": 5.0}


def _with(path=None, experiment=None, vehicle=None) -> dict:
    doc = copy.deepcopy(BASE)
    if path is not None:
        doc["vehicles"][0]["path"] = path
    doc["experiment"].update(experiment or {})
    doc["vehicles"][0].update(vehicle or {})
    return doc


#: (case, document, the field, what the line says of the bound, whether the JSON Schema can say it too)
SCENARIOS = [
    ("lissajous a = 10^30", _with({**LISSAJOUS, "a": 10**30}), "vehicles[0].path.a", rf"in 1..{MAX_FREQUENCY}", True),
    ("lissajous b = 10^400", _with({**LISSAJOUS, "b": 10**400}), "vehicles[0].path.b", rf"in 1..{MAX_FREQUENCY}", True),
    ("lawnmower lanes = 10^8", _with({**LAWNMOWER, "lanes": 10**8}), "vehicles[0].path.lanes", rf"at most {MAX_LANES}, got", True),
    ("lawnmower lanes = 10^6", _with({**LAWNMOWER, "lanes": 10**6}), "vehicles[0].path.lanes", rf"at most {MAX_LANES}, got", True),
    ("a spline point at 1e20", _with({"type": "spline", "points": [[0, 0], [1e20, 1], [2, 3]]}), "vehicles[0].path.points[1]",
     r"within \+-1e\+07 m", True),
    ("a spline point of 10^400", _with({"type": "spline", "points": [[0, 0], [10**400, 1], [2, 3]]}), "vehicles[0].path.points[1]",
     r"within \+-1e\+07 m", True),
    ("too many spline points", _with({"type": "spline", "points": [[k, k % 2] for k in range(MAX_SPLINE_POINTS + 1)]}),
     "vehicles[0].path.points", rf"at most {MAX_SPLINE_POINTS} points", True),
    ("too many waypoints", _with({"type": "waypoints", "points": [[k, 0] for k in range(MAX_POINTS + 1)], "turn_radius": 1.0}),
     "vehicles[0].path.points", rf"at most {MAX_POINTS} points", True),
    ("a polynomial coefficient of 1e20", _with({"type": "polynomial", "a": [0.0, 1e20], "b": [0.0, 1.0]}), "vehicles[0].path.a[1]",
     r"<= 10000000", True),
    ("a circle of radius 1e300", _with({"type": "circle", "R": 1e300}), "vehicles[0].path.R", r"at most 1e\+07 m", True),
    ("a line through x0 = -1e9", _with({"type": "line", "x0": -1e9}), "vehicles[0].path.x0", r"within \+-1e\+07 m", True),
    ("a vehicle at y0 = 1e12", _with(vehicle={"y0": 1e12}), "vehicles[0].y0", r"within \+-1e\+07 m", True),
    ("stop_time = 1e308", _with(experiment={"stop_time": 1e308}), "experiment.stop_time", r"at most 1e\+07 s", True),
    ("10^11 steps", _with(experiment={"stop_time": 1e6, "step_size": 1e-5}), "experiment.stop_time",
     r"1e\+11 steps, more than " + re.escape(f"{MAX_STEPS:g}"), False),
    ("a step of 1e-300", _with(experiment={"step_size": 1e-300}), "experiment.stop_time", r"steps, more than 1e\+08", False),
    ("too many vehicles", dict(_with(), vehicles=_with()["vehicles"] * (MAX_VEHICLES + 1)), "vehicles",
     rf"at most {MAX_VEHICLES:,} tables \(\[\[vehicles\]\]\), got {MAX_VEHICLES + 1}", True),
]


@pytest.mark.parametrize("case, doc, field, bound, in_schema", SCENARIOS, ids=[c[0] for c in SCENARIOS])
def test_check_refuses_a_size_past_its_bound_in_one_line(case, doc, field, bound, in_schema, tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(tomli_w.dumps(doc))
    assert main(["check", str(path)]) == 2, case
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"auvsync: error: {field}: ") and re.search(bound, err), err
    errors = list(Draft202012Validator(json_schema()).iter_errors(tomllib.loads(path.read_text())))
    assert bool(errors) == in_schema, errors  # the schema carries every bound it can express


AT_THE_BOUNDS = [
    ("lissajous a = b + 1 = max", _with({**LISSAJOUS, "a": MAX_FREQUENCY, "b": MAX_FREQUENCY - 1})),
    ("lanes = max", _with({**LAWNMOWER, "lanes": MAX_LANES})),
    ("a spline point at the bound", _with({"type": "spline", "points": [[0, 0], [MAX_DISTANCE, 1], [2, -MAX_DISTANCE]]})),
    ("stop_time = max, steps = max", _with(experiment={"stop_time": MAX_STOP_TIME, "step_size": MAX_STOP_TIME / MAX_STEPS})),
    ("vehicles = max", dict(_with(), vehicles=[dict(_with()["vehicles"][0], name=f"v{k}") for k in range(MAX_VEHICLES)])),
]


@pytest.mark.parametrize("case, doc", AT_THE_BOUNDS, ids=[c[0] for c in AT_THE_BOUNDS])
def test_the_bounds_themselves_are_accepted(case, doc):
    parse_scenario(doc, "bounds")
    assert not list(Draft202012Validator(json_schema()).iter_errors(doc))


def test_a_lawnmower_at_its_bound_is_checked(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(tomli_w.dumps(_with({**LAWNMOWER, "lanes": MAX_LANES})))
    assert main(["check", str(path)]) == 0
    assert "valid; 1 vehicle(s)" in capsys.readouterr().out


# --- campaigns ---------------------------------------------------------------------------

UNIFORM = {"gains.k1": {"uniform": [0.5, 2.0]}}
#: (case, spec, what the line says)
CAMPAIGNS = [
    ("repetitions = 10^6", {"campaign": {"scenario": "line", "repetitions": 10**6}},
     rf"design: 1000000 runs \(1 design points x 1000000 repetitions\), more than {MAX_RUNS}: raise the bound with --max-runs"),
    ("a grid of 10^6 points", {"campaign": {"scenario": "line"}, "parameters": {
        "gains.k1": {"range": [0.5, 2.0], "num": 1000}, "gains.k2": {"range": [0.5, 2.0], "num": 1000}}},
     r"design: 1000000 runs \(1000000 design points x 1 repetitions\)"),
    ("design.n = 10^9", {"campaign": {"scenario": "line"}, "design": {"method": "random", "n": 10**9}, "parameters": UNIFORM},
     rf"design.n: must be at most {MAX_RUNS_CEILING}"),
    ("Sobol n = 2^40", {"campaign": {"scenario": "line"}, "design": {"method": "sobol", "n": 2**40}, "parameters": UNIFORM},
     rf"design.n: must be at most {MAX_RUNS_CEILING}"),
    ("a range of 10^12 values", {"campaign": {"scenario": "line"}, "parameters": {"gains.k1": {"range": [0.5, 2.0], "num": 10**12}}},
     r'parameters."gains.k1".num: must be at most'),
    ("timeout_s = 1e308", {"campaign": {"scenario": "line", "timeout_s": 1e308}}, r"campaign.timeout_s: must be at most 604800 s"),
    ("timeout_s = 10^400", {"campaign": {"scenario": "line", "timeout_s": 10**400}}, r"campaign.timeout_s: must be a finite number"),
    ("memory_mb = 10^30", {"campaign": {"scenario": "line", "memory_mb": 10**30}}, r"campaign.memory_mb: must be at most 1048576 MiB"),
    ("stop_time = 1e308", {"campaign": {"scenario": "line", "stop_time": 1e308}}, r"campaign.stop_time: must be at most 1e\+07 s"),
    ("seed = 2^100", {"campaign": {"scenario": "line", "seed": 2**100}}, r"campaign.seed: must be at most 18446744073709551615"),
]


@pytest.mark.parametrize("case, spec, says", CAMPAIGNS, ids=[c[0] for c in CAMPAIGNS])
def test_a_campaign_past_its_bounds_is_refused_before_planning(case, spec, says, tmp_path, capsys):
    path = tmp_path / "spec.toml"
    path.write_text(tomli_w.dumps(spec))
    assert main(["campaign", "run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2, case
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and re.search(says, err), err
    assert not (tmp_path / "out").exists()


def test_max_runs_raises_the_bound_up_to_its_ceiling(tmp_path, capsys):
    spec = parse_spec({"campaign": {"scenario": "line", "repetitions": 20_000}})
    assert count_runs(spec) == (1, 20_000)
    with pytest.raises(CampaignError, match=r"design: 20000 runs .* more than 10000"):
        make_plan(spec)
    assert check_size(spec, 20_000) == 20_000
    with pytest.raises(CampaignError, match=rf"--max-runs: must be an integer in 1..{MAX_RUNS_CEILING}, got 0"):
        check_size(spec, 0)
    path = tmp_path / "spec.toml"
    path.write_text(tomli_w.dumps({"campaign": {"scenario": "line", "repetitions": 3}}))
    assert main(["campaign", "run", str(path), "--out", str(tmp_path / "out"), "--max-runs", "2", "--quiet"]) == 2
    assert "design: 3 runs (1 design points x 3 repetitions), more than 2" in capsys.readouterr().err


def test_a_large_allowed_campaign_is_planned_lazily(monkeypatch):
    import auvsync_orchestrator.campaign.design as design

    calls = []
    real = design.parse_scenario
    monkeypatch.setattr(design, "parse_scenario", lambda *a, **k: calls.append(1) or real(*a, **k))
    spec = parse_spec({"campaign": {"scenario": "line", "repetitions": 1000}, "parameters": {"gains.k1": {"range": [0.5, 2.0], "num": 1000}}})
    plan = make_plan(spec, max_runs=10**6)
    assert len(plan.runs) == 10**6 and len(plan.runs.points) == 1000
    assert len(calls) <= design.EAGER_POINTS + 3  # (the base, one per parameter, the first points): not one per run
    last = plan.runs[10**6 - 1]
    assert (last.run_id, last.point, last.repetition) == ("r999999", 999, 999) and last.parameters == {"gains.k1": 2.0}
    assert last.scenario["gains"]["k1"] == 2.0 and not last.invalid


def test_lazy_points_and_seeds_are_the_point_by_point_design():
    import itertools

    import numpy as np

    from auvsync_orchestrator.campaign.design import Points

    spec = parse_spec({"campaign": {"scenario": "line", "repetitions": 2, "seed": 7}, "parameters": {
        "gains.k1": [0.5, 1.0, 2.0], "gains.k2": {"uniform": [0.5, 1.5]}, "gains.k3": {"range": [1.0, 2.0], "num": 4}}})
    design_ss, runs_ss = np.random.SeedSequence(7).spawn(2)
    rng = np.random.default_rng(design_ss)
    want = []  # the loop the lazy design replaces: the product, one draw per distribution and point, in order
    for k1, k3 in itertools.product([0.5, 1.0, 2.0], [1.0, 1.0 + 1 / 3, 1.0 + 2 / 3, 2.0]):
        want.append({"gains.k1": k1, "gains.k2": 0.5 + float(rng.random()), "gains.k3": k3})
    points = Points(spec, np.random.default_rng(np.random.SeedSequence(7).spawn(2)[0]))
    got = [points[k] for k in range(len(points))]
    assert len(got) == 12
    for g, w in zip(got, want):
        assert g.keys() == w.keys() and all(abs(g[p] - w[p]) < 1e-12 for p in g)
    plan = make_plan(spec)
    assert [r.seed for r in plan.runs] == [int(s.generate_state(1, np.uint32)[0]) for s in runs_ss.spawn(24)]


def test_a_point_past_the_eager_ones_that_the_scenario_refuses_is_a_refused_run():
    from auvsync_orchestrator.campaign.design import EAGER_POINTS

    values = [1.0] * (EAGER_POINTS + 5) + [-1.0]
    plan = make_plan(parse_spec({"campaign": {"scenario": "line"}, "parameters": {"gains.k1": values}}))
    assert not plan.runs[EAGER_POINTS + 4].invalid
    bad = plan.runs[EAGER_POINTS + 5]
    assert bad.invalid == f"design point {EAGER_POINTS + 5} (gains.k1 = -1.0): gains.k1: must be > 0, got -1.0"
    with pytest.raises(CampaignError, match=r"design point 3 \(gains.k1 = -1.0\): gains.k1: must be > 0"):
        make_plan(parse_spec({"campaign": {"scenario": "line"}, "parameters": {"gains.k1": [1.0, 1.0, 1.0, -1.0]}}))
