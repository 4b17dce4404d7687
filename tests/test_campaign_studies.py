"""Global sensitivity (saltelli, morris designs: SALib) and tuning (``campaign tune``: Optuna) of campaigns.

Closed forms the indices are held to:

* Ishigami (Ishigami & Homma 1990; a = 7, b = 0.1, inputs uniform on [-pi, pi]):
  the first-order, total and second-order Sobol' indices from its variance
  decomposition (Sobol' & Levitan 1999).  Its values are written as the
  records of a planned design (no run), so that every step from the design
  to the report is checked on a function with interactions.
* A linear model through the real pipeline: ``consensus.gain`` of a run's
  summary.json is ``max_i (u_max_i - u_min_i) / (2 pi)`` (the law's
  linearised gain, eq. (21)); with every vehicle's speed band set alike it
  is ``(b - a) / (2 pi)``: Sobol' indices ``w_a^2 / (w_a^2 + w_b^2)`` for
  widths ``w`` of the two ranges, Morris effects exactly ``w / (2 pi)`` per
  unit quantile, and 0 for a gain the figure does not depend on.
* A tune's known optimum through the real pipeline: the closest approach of
  case1's vehicles at the start (x = 0, y = 0, y1, -10, -15 m) is
  ``min(|y1|, |y1 + 10|, 5)``, largest (5 m) at y1 = -5 m.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from auvsync_orchestrator.campaign.design import make_plan
from auvsync_orchestrator.campaign.records import CampaignDir
from auvsync_orchestrator.campaign.report import write_report
from auvsync_orchestrator.campaign.spec import CampaignError, count_runs, parse_spec

A, B = 7.0, 0.1


def ishigami(x1, x2, x3):
    return math.sin(x1) + A * math.sin(x2) ** 2 + B * x3 ** 4 * math.sin(x1)


def ishigami_indices() -> dict:
    v1 = 0.5 * (1 + B * math.pi ** 4 / 5) ** 2
    v2 = A ** 2 / 8
    v13 = B ** 2 * math.pi ** 8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    return {"S1": [v1 / v, v2 / v, 0.0], "ST": [(v1 + v13) / v, v2 / v, v13 / v], "S13": v13 / v}


def _spec(text: str, base: Path = Path(".")):
    import tomllib

    return parse_spec(tomllib.loads(text), base)


ISHIGAMI_SPEC = """
[campaign]
scenario = "case1"
engine = "reference"
seed = {seed}
[design]
method = "{method}"
n = {n}
[parameters]
"vehicles[0].x0" = {{ uniform = [-3.141592653589793, 3.141592653589793] }}
"vehicles[0].y0" = {{ uniform = [-3.141592653589793, 3.141592653589793] }}
"vehicles[1].x0" = {{ uniform = [-3.141592653589793, 3.141592653589793] }}
[metrics]
names = ["ishigami", "linear"]
"""

PATHS = ("vehicles[0].x0", "vehicles[0].y0", "vehicles[1].x0")


def _fake_campaign(folder: Path, spec, value_of) -> None:
    """The campaign folder of ``spec`` with every run recorded ok, its metrics ``value_of(parameters)`` (no process)."""
    plan = make_plan(spec)
    store = CampaignDir(folder)
    store.prepare(plan, {})
    for k in range(len(plan.runs)):  # (written plainly: thousands of records, without the runner's fsync of each)
        entry = plan.runs.entry(k)
        metrics = value_of(entry["parameters"])
        record = {**entry, "status": "ok", "error": None, "returncode": 0, "signal": None, "metrics": metrics,
                  "missing_metrics": [m for m, v in metrics.items() if v is None], "elapsed_s": 0.0, "host": None, "worker": None}
        store.record_path(entry["run_id"]).write_text(json.dumps(record))


def _metrics(params: dict) -> dict:
    x = [params[p] for p in PATHS]
    return {"ishigami": ishigami(*x), "linear": 2.0 * x[0] - 1.0 * x[2]}


def test_sizes_and_bad_specs_are_named():
    spec = _spec(ISHIGAMI_SPEC.format(seed=1, method="saltelli", n=64))
    assert count_runs(spec) == (64 * 8, 64 * 8)
    spec = _spec(ISHIGAMI_SPEC.format(seed=1, method="saltelli", n=64).replace("n = 64", "n = 64\nsecond_order = false"))
    assert count_runs(spec) == (64 * 5, 64 * 5)
    spec = _spec(ISHIGAMI_SPEC.format(seed=1, method="morris", n=10).replace("n = 10", "n = 10\nlevels = 6"))
    assert count_runs(spec) == (40, 40) and spec.levels == 6
    assert len(make_plan(spec).runs) == 40
    bad = {
        ("saltelli", 48, ""): r"design.n: a Saltelli design needs a power of 2",
        ("morris", 1, ""): r"design.n: Morris needs at least 2",
        ("morris", 4, "levels = 5"): r"design.levels: Morris's levels must be even",
        ("morris", 4, "second_order = true"): r"design.second_order: for method = \"saltelli\" only",
        ("saltelli", 4, "levels = 4"): r"design.levels: for method = \"morris\" only",
        ("saltelli", 4, "second_order = 1"): r"design.second_order: must be true or false",
    }
    for (method, n, extra), message in bad.items():
        with pytest.raises(CampaignError, match=message):
            _spec(ISHIGAMI_SPEC.format(seed=1, method=method, n=n).replace(f"n = {n}", f"n = {n}\n{extra}"))
    with pytest.raises(CampaignError, match=r'parameters."gains.k1": Morris steps over the levels'):
        _spec(ISHIGAMI_SPEC.format(seed=1, method="morris", n=4).replace("[metrics]", '"gains.k1" = { normal = [1.0, 0.1] }\n[metrics]'))


TUNE = """
[campaign]
scenario = "case1"
stop_time = 0.05
engine = "reference"
seed = {seed}
timeout_s = 120
[parameters]
"vehicles[1].y0" = {{ uniform = [-10.0, 0.0] }}
[tune]
maximize = ["final.min_separation_m"]
n_trials = {n}
sampler = "tpe"
[metrics]
names = ["final.min_separation_m", "final.cross_track_abs_max"]
"""


def test_tune_tables_are_checked():
    spec = _spec(TUNE.format(seed=1, n=5))
    assert spec.method == "tune" and spec.n == 5 and spec.tune.objectives == (("final.min_separation_m", "maximize"),)
    assert spec.tune.metrics == ("final.min_separation_m", "final.cross_track_abs_max")
    cases = {
        "n_trials = 5": ("n_trials = 0", r"tune.n_trials: must be an integer in 1\.\."),
        'sampler = "tpe"': ('sampler = "grid"', r"tune.sampler: unknown value 'grid'"),
        'maximize = ["final.min_separation_m"]': ("", r"tune: give the metrics to optimise"),
        "[tune]": ("[tune]\nminimize = [\"final.min_separation_m\"]", r"named twice"),
        "seed = 1": ("seed = 1\nrepetitions = 2", r"campaign.repetitions: a tune runs each trial once"),
        "{ uniform = [-10.0, 0.0] }": ("{ normal = [-5.0, 1.0] }", r"a normal distribution has no bounds to search"),
        "[parameters]": ("[design]\nmethod = \"lhs\"\nn = 4\n[parameters]", r"design: a spec with \[tune\] has no design"),
    }
    for old, (new, message) in cases.items():
        with pytest.raises(CampaignError, match=message):
            _spec(TUNE.format(seed=1, n=5).replace(old, new, 1))
    with pytest.raises(CampaignError, match=r"run it with `auvsync campaign tune SPEC`"):
        make_plan(spec)


def test_ishigami_indices_through_the_design_and_the_report_are_the_closed_form(tmp_path):
    spec = _spec(ISHIGAMI_SPEC.format(seed=7, method="saltelli", n=512))
    _fake_campaign(tmp_path / "c", spec, _metrics)
    paths = write_report(tmp_path / "c")
    assert tmp_path / "c" / "figures" / "sensitivity.png" in paths
    block = json.loads((tmp_path / "c" / "summary.json").read_text())["sensitivity"]
    assert block["method"] == "saltelli" and block["parameters"] == list(PATHS) and not block["refused"]
    res = block["metrics"]["ishigami"]
    exact = ishigami_indices()
    for name in ("S1", "ST"):
        for i in range(3):
            conf = res[f"{name}_conf"][i]
            assert 0 < conf < 0.15, (name, i, conf)  # an interval that says something
            assert abs(res[name][i] - exact[name][i]) <= conf, (name, i, res[name][i], exact[name][i], conf)
    s2, s2_conf = np.array(res["S2"], dtype=float), np.array(res["S2_conf"], dtype=float)
    assert abs(s2[0, 2] - exact["S13"]) <= s2_conf[0, 2] < 0.2
    for i, j in ((0, 1), (1, 2)):
        assert abs(s2[i, j]) <= s2_conf[i, j]
    assert s2[1, 0] != s2[1, 0]  # (SALib leaves the lower triangle NaN: None in JSON)
    # the linear metric: 2 x1 - x3, equal ranges: S1 = ST = 4/5, 0, 1/5
    lin = block["metrics"]["linear"]
    for i, s in enumerate((0.8, 0.0, 0.2)):
        assert abs(lin["S1"][i] - s) <= max(lin["S1_conf"][i], 1e-9) and abs(lin["ST"][i] - s) <= max(lin["ST_conf"][i], 1e-9)
    md = (tmp_path / "c" / "summary.md").read_text()
    assert "## Sensitivity: Sobol' indices (SALib, Saltelli's scheme)" in md and "| `vehicles[0].x0` x `vehicles[1].x0` |" in md


def test_a_missing_value_refuses_that_metric_naming_the_run_and_keeps_the_others(tmp_path):
    spec = _spec(ISHIGAMI_SPEC.format(seed=3, method="morris", n=8))
    _fake_campaign(tmp_path / "c", spec, _metrics)
    store = CampaignDir(tmp_path / "c")
    record = store.records()["r000005"]
    record["metrics"]["ishigami"] = None
    store.write_record(record)
    record = store.records()["r000011"]
    record.update(status="failed", metrics={}, error="auvsync: run failed")
    store.write_record(record)
    write_report(tmp_path / "c")
    block = json.loads((tmp_path / "c" / "summary.json").read_text())["sensitivity"]
    why = block["refused"]["ishigami"]
    assert "2 of 32 runs" in why and "r000005 (no value)" in why and "r000011 (failed)" in why and "SALib needs every sample" in why
    assert block["refused"]["linear"].startswith("not analysed: 1 of 32 runs") and "r000011 (failed)" in block["refused"]["linear"]
    md = (tmp_path / "c" / "summary.md").read_text()
    assert "`ishigami`: not analysed: 2 of 32 runs" in md
    assert (tmp_path / "c" / "results.parquet").is_file()  # the rest of the report is written


LINEAR = """
[campaign]
scenario = "case1"
stop_time = 0.05
engine = "reference"
seed = {seed}
timeout_s = 120
[design]
method = "{method}"
n = {n}
{extra}
[parameters]
"vehicles[*].speed_band[0]" = {{ uniform = [0.10, 0.15] }}
"vehicles[*].speed_band[1]" = {{ uniform = [0.25, 0.40] }}
{more}
[metrics]
names = ["consensus.gain"]
"""


@pytest.fixture(scope="module")
def linear_campaigns(tmp_path_factory, fmu_dir):
    """A saltelli (8 x 4 runs) and a morris (3 x 4 runs) campaign of the linear model, run and reported."""
    from auvsync import campaign

    tmp = tmp_path_factory.mktemp("linear")
    out = {}
    for method, n, extra, more in (("saltelli", 8, "second_order = false", ""), ("morris", 3, "", '"gains.k1" = { uniform = [0.5, 2.0] }')):
        path = tmp / f"{method}.toml"
        path.write_text(LINEAR.format(seed=21, method=method, n=n, extra=extra, more=more))
        done = campaign(path, tmp / method, workers=2, fmus=fmu_dir)
        assert done.status()["ok"] == done.status()["total"]
        out[method] = (tmp / method, json.loads((tmp / method / "summary.json").read_text())["sensitivity"])
    return out


def test_saltelli_indices_of_a_linear_model_through_the_pipeline(linear_campaigns):
    """Every run's metric is the closed form at its point, and the indices are SALib's of those values.

    (At 8 x 4 runs the intervals are wide: the closeness of Saltelli's estimates to the closed-form indices
    is held tightly by the Ishigami test above, at 512 x 8 points.)
    """
    from SALib.analyze import sobol

    from auvsync_orchestrator.campaign import sensitivity

    folder, block = linear_campaigns["saltelli"]
    design = CampaignDir(folder).design()
    records = CampaignDir(folder).records()
    paths = ["vehicles[*].speed_band[0]", "vehicles[*].speed_band[1]"]
    Y = np.zeros(len(design))
    for run in design:
        a, b = (run["parameters"][p] for p in paths)
        assert [a, b] == [0.10 + run["unit"][0] * (0.15 - 0.10), 0.25 + run["unit"][1] * (0.40 - 0.25)]  # the unit sample, mapped
        value = records[run["run_id"]]["metrics"]["consensus.gain"]
        assert value == pytest.approx((b - a) / (2 * math.pi), rel=1e-12)
        Y[run["point"]] = value
    res = block["metrics"]["consensus.gain"]
    again = sobol.analyze(sensitivity.problem(paths), Y, calc_second_order=False, num_resamples=sensitivity.NUM_RESAMPLES,
                          conf_level=sensitivity.CONF_LEVEL, seed=21)
    for name in ("S1", "S1_conf", "ST", "ST_conf"):
        assert res[name] == pytest.approx(list(again[name]), rel=1e-12), name
    wa, wb = 0.05, 0.15
    exact = (wa ** 2 / (wa ** 2 + wb ** 2), wb ** 2 / (wa ** 2 + wb ** 2))  # 0.1, 0.9
    for name in ("S1", "ST"):
        for i, s in enumerate(exact):
            assert abs(res[name][i] - s) <= res[f"{name}_conf"][i], (name, i, res[name][i], s)
    assert "S2" not in res


def test_morris_effects_of_a_linear_model_through_the_pipeline_are_exact(linear_campaigns):
    res = linear_campaigns["morris"][1]["metrics"]["consensus.gain"]
    expected = (-0.05 / (2 * math.pi), 0.15 / (2 * math.pi), 0.0)
    for i, mu in enumerate(expected):
        assert res["mu"][i] == pytest.approx(mu, rel=1e-9, abs=1e-15)
        assert res["mu_star"][i] == pytest.approx(abs(mu), rel=1e-9, abs=1e-15)
        assert res["sigma"][i] == pytest.approx(0.0, abs=1e-12)  # a linear model: every effect the same


class _StopAfter:
    """Events that raise KeyboardInterrupt (as Ctrl-C would) once ``n`` trials have been recorded."""

    def __init__(self, n: int):
        self.n, self.seen = n, 0

    def started(self, outcome, pending):
        pass

    def finished(self, record):
        self.seen += 1
        if self.seen == self.n:
            raise KeyboardInterrupt

    def closed(self):
        pass


def test_tune_finds_the_known_optimum_and_resumes_after_an_interrupt(tmp_path, fmu_dir):
    from auvsync import tune

    spec = tmp_path / "tune.toml"
    spec.write_text(TUNE.format(seed=4, n=20))
    out = tmp_path / "tune"
    first = tune(spec, out, workers=2, fmus=fmu_dir, events=_StopAfter(6))
    assert first.interrupted and first.outcome.ran == 6
    kept = {p.name: p.read_bytes() for p in (out / "records").iterdir()}
    assert len(kept) == 6
    done = tune(spec, out, workers=2, fmus=fmu_dir)
    assert not done.interrupted and done.outcome.skipped >= 6 and done.outcome.skipped + done.outcome.ran == 20
    records = CampaignDir(out).records()
    assert sorted(records) == [f"r{k:06d}" for k in range(20)] and all(r["status"] == "ok" for r in records.values())
    assert all((out / "records" / name).read_bytes() == data for name, data in kept.items())  # nothing recorded twice
    from auvsync_orchestrator.campaign.tune import open_study

    study = open_study(out, None, create=False)
    assert [t.state.name for t in study.trials] == ["COMPLETE"] * 20
    for t in study.trials:  # each trial told its own run's value
        assert t.values[0] == records[f"r{t.number:06d}"]["metrics"]["final.min_separation_m"]
        assert t.params["vehicles[1].y0"] == records[f"r{t.number:06d}"]["parameters"]["vehicles[1].y0"]
        y1 = t.params["vehicles[1].y0"]
        assert abs(t.values[0] - min(abs(y1), abs(y1 + 10.0), 5.0)) < 0.01  # the closed form, to the drift of 0.05 s
    block = json.loads((out / "summary.json").read_text())["tune"]
    best = block["best"][0]
    assert best["values"]["final.min_separation_m"] >= 4.5 and abs(best["parameters"]["vehicles[1].y0"] + 5.0) <= 0.5
    assert best["values"]["final.min_separation_m"] == max(t.values[0] for t in study.trials)
    assert block["completed"] == 20 and (out / "figures" / "tune_history.png").is_file()
    assert "### Best trials" in (out / "summary.md").read_text()
    again = tune(spec, out, workers=2, fmus=fmu_dir)  # all done: nothing runs
    assert again.outcome.ran == 0 and again.outcome.skipped == 20


def test_a_trial_whose_run_is_lost_is_told_failed_with_its_reason_and_stays_failed_on_resume(tmp_path, fmu_dir, monkeypatch):
    import dask
    from optuna.trial import TrialState

    from auvsync import tune
    from auvsync_orchestrator.campaign.tune import FAILURE, open_study

    hooks = tmp_path / "hooks"
    hooks.mkdir()
    monkeypatch.setenv("AUVSYNC_TEST_HOOKS", str(hooks))  # (the test-only fields are read; the workers inherit it)
    spec = tmp_path / "lost.toml"
    spec.write_text(TUNE.format(seed=5, n=4).replace("timeout_s = 120", "timeout_s = 120\ntest_lost_worker_runs = [1]"))
    out = tmp_path / "tune"
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):  # Dask gives up on trial 1 at its first lost worker
        first = tune(spec, out, workers=2, fmus=fmu_dir)
    assert first.outcome.counts == {"ok": 3, "lost": 1} and not first.interrupted
    study = open_study(out, None, create=False)
    assert [t.state for t in study.trials] == [TrialState.COMPLETE, TrialState.FAIL, TrialState.COMPLETE, TrialState.COMPLETE]
    failure = study.trials[1].user_attrs[FAILURE]
    assert failure["status"] == "lost" and failure["error"].startswith("worker lost while running (Dask gave up)"), failure
    assert all(FAILURE not in t.user_attrs for t in study.trials if t.number != 1)
    record = CampaignDir(out).records()["r000001"]
    assert record["status"] == "lost" and record["error"] == failure["error"]
    block = json.loads((out / "summary.json").read_text())["tune"]
    assert (block["trials"], block["completed"], block["failed"]) == (4, 3, 1)
    assert all(b["trial"] != 1 for b in block["best"])
    again = tune(spec, out, workers=2, fmus=fmu_dir)  # the failed trial is told: nothing runs, nothing becomes complete
    assert again.outcome.ran == 0 and again.outcome.skipped == 4
    study = open_study(out, None, create=False)
    assert [t.state for t in study.trials] == [TrialState.COMPLETE, TrialState.FAIL, TrialState.COMPLETE, TrialState.COMPLETE]
    assert len(list(hooks.iterdir())) == 1  # trial 1 ran once: the hook's marker of its one attempt


def test_a_trial_recorded_lost_but_never_told_is_told_failed_on_resume_and_not_run(tmp_path, fmu_dir):
    from optuna.trial import TrialState

    from auvsync_orchestrator.campaign.runner import _infrastructure_record, fmu_hashes, task_for
    from auvsync_orchestrator.campaign.tune import FAILURE, distributions, make_tune_plan, open_study, run_tune

    spec = _spec(TUNE.format(seed=6, n=1))
    out = tmp_path / "tune"
    plan = make_tune_plan(spec)
    store = CampaignDir(out)
    store.prepare(plan, fmu_hashes(plan, fmu_dir))
    trial = open_study(out, spec).ask(distributions(spec))  # asked, its run lost, the tune stopped before the tell
    plan.runs.points.append(dict(trial.params))
    lost = _infrastructure_record(task_for(plan, plan.runs[0], fmu_dir, {}), "lost", "worker lost while running (Dask gave up): w")
    store.write_record(lost)
    outcome = run_tune(spec, out, fmu_dir)  # (no cluster is started: every trial is told)
    assert (outcome.ran, outcome.skipped, outcome.scheduler) == (0, 1, None)
    (told,) = open_study(out, None, create=False).trials
    assert told.state == TrialState.FAIL and told.user_attrs[FAILURE] == {"status": "lost", "error": lost["error"]}
    assert CampaignDir(out).records()["r000000"]["status"] == "lost"


def test_two_objectives_give_optunas_pareto_front_in_the_report(tmp_path):
    """The front of a journal's trials (minimise a, maximise b) against the non-dominated set found here by brute force."""
    import optuna

    from auvsync_orchestrator.campaign import tune_report
    from auvsync_orchestrator.campaign.tune import open_study

    spec = _spec(TUNE.format(seed=2, n=30).replace("[tune]", '[tune]\nminimize = ["final.cross_track_abs_max"]'))
    study = open_study(tmp_path, spec)
    dist = {"vehicles[1].y0": optuna.distributions.FloatDistribution(-10.0, 0.0)}
    rng = np.random.default_rng(5)
    points = []
    for _ in range(30):
        y, a, b = -10.0 * rng.random(), rng.random(), rng.random()
        study.add_trial(optuna.trial.create_trial(params={"vehicles[1].y0": y}, distributions=dist, values=[a, b]))
        points.append((a, b))
    # (Optuna orders the directions as [tune] lists them: minimize first, then maximize)
    assert spec.tune.objectives == (("final.cross_track_abs_max", "minimize"), ("final.min_separation_m", "maximize"))
    front = {k for k, (a, b) in enumerate(points)
             if not any(a2 <= a and b2 >= b and (a2, b2) != (a, b) for a2, b2 in points)}
    assert 1 < len(front) < 30
    cols = {"status": ["ok"] * 30, "index": list(range(30)), "final.cross_track_abs_max": [p[0] for p in points],
            "final.min_separation_m": [p[1] for p in points]}
    block = tune_report.analyse(tmp_path, {"spec": spec.data}, cols)
    assert block["pareto"] and block["completed"] == 30
    assert {b["trial"] for b in block["best"]} == front
    assert all(b["values"]["final.cross_track_abs_max"] == points[b["trial"]][0] for b in block["best"])
    assert "### Pareto front" in "\n".join(tune_report.markdown(block))
    assert tune_report.figure(block, {}, cols, tmp_path / "history.png") and (tmp_path / "history.png").stat().st_size > 1000


def test_the_cli_refuses_a_design_to_tune_and_a_tune_to_run_in_one_line(tmp_path):
    import subprocess
    import sys

    design = tmp_path / "design.toml"
    design.write_text(ISHIGAMI_SPEC.format(seed=1, method="morris", n=4))
    tuned = tmp_path / "tuned.toml"
    tuned.write_text(TUNE.format(seed=1, n=4))
    for argv, message in ((["tune", str(design)], "auvsync: error: tune: the spec has no [tune] table (what to minimise or "
                                                  "maximise); `auvsync campaign run` runs a design"),
                          (["run", str(tuned)], "auvsync: error: tune: this spec searches with Optuna instead of a design: "
                                                "run it with `auvsync campaign tune SPEC`")):
        done = subprocess.run([sys.executable, "-m", "auvsync_orchestrator", "campaign", *argv, "--out", str(tmp_path / "out")],
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 2 and done.stderr.strip().splitlines() == [message], done.stderr
        assert not (tmp_path / "out").exists()  # nothing written
