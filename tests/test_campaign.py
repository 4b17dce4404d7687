"""Campaigns without running anything: dotted paths, the TOML writer, specs, designs, seeds, bad specs."""

from __future__ import annotations

import copy
import json
import math
import tomllib
from importlib import resources

import numpy as np
import pytest

from auvsync_orchestrator.campaign.design import SEED_FIELDS, apply_seeds, make_plan, scenario_data
from auvsync_orchestrator.campaign.execute import read_metrics
from auvsync_orchestrator.campaign.paths import PathError, get_path, parse_path, set_path
from auvsync_orchestrator.campaign.spec import CampaignError, parse_spec
from auvsync_orchestrator.campaign.toml_write import dumps
from auvsync_orchestrator.cli import main
from auvsync_orchestrator.scenario import builtin_names, parse_scenario


def spec(parameters=None, design=None, **campaign):
    data = {"campaign": {"scenario": "case1", "stop_time": 5.0, "seed": 7, **campaign}}
    if design is not None:
        data["design"] = design
    data["parameters"] = parameters if parameters is not None else {"gains.k1": [0.5, 1.0, 2.0]}
    return parse_spec(data)


# --- dotted paths -------------------------------------------------------------------------------------------------------

def test_paths_set_every_vehicle_and_one_and_create_missing_tables():
    _, data = scenario_data("case1")
    assert set_path(data, "vehicles[*].u0", 1.25) == [f"vehicles[{i}].u0" for i in range(4)]
    assert [v["u0"] for v in data["vehicles"]] == [1.25] * 4
    assert set_path(data, "vehicles[2].path.R", 17.0) == ["vehicles[2].path.R"]
    assert data["vehicles"][2]["path"]["R"] == 17.0 and data["vehicles"][1]["path"]["R"] == 10.0
    set_path(data, "vehicle_model.coefficients.m", 31.5)  # the coefficients table is created
    assert parse_scenario(data, "case1").vehicle.m == 31.5
    assert get_path(data, "vehicles[*].u0") == [1.25] * 4
    assert get_path({"final": {"u": [1.0, 2.0]}}, "final.u[1]") == 2.0


@pytest.mark.parametrize("path, message", [
    ("vehicles[9].u0", "index 9 is out of range; vehicles has 4 entries"),
    ("gains.k1.x", "gains.k1 is not a table"),
    ("gains[0]", "gains is not a list"),
    ("nothing[0].x", "nothing does not exist"),
])
def test_paths_that_do_not_fit_the_data_say_why(path, message):
    _, data = scenario_data("case1")
    with pytest.raises(PathError, match=message.replace("[", r"\[").replace("]", r"\]")):
        set_path(data, path, 1.0)


@pytest.mark.parametrize("bad", ["", "a..b", "a[x]", "a[1", ".a", "a.[0]", "a b"])
def test_malformed_paths_are_rejected(bad):
    with pytest.raises(PathError):
        parse_path(bad)


# --- TOML writer --------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", builtin_names())
def test_toml_writer_round_trips_every_builtin_scenario(name):
    text = (resources.files("auvsync_orchestrator.scenario") / "builtin" / f"{name}.toml").read_text()
    data = tomllib.loads(text)
    again = tomllib.loads(dumps(data))
    assert again == data
    assert parse_scenario(again, name) == parse_scenario(data, name)


def test_toml_writer_keeps_floats_exact_and_quotes_odd_keys():
    data = {"a": {"x": 0.1 + 0.2, "y": 1e-300, "z": -0.0, "n": 3, "s": 'q"uote\n', "b": True,
                  "odd key": [1.5, 2], "t": {"deep": [0.7]}}, "arr": [{"k": 1.0}, {"k": 2.0, "sub": {"v": 1}}]}
    again = tomllib.loads(dumps(data))
    assert again == data
    assert math.copysign(1.0, again["a"]["z"]) == -1.0 and isinstance(again["a"]["n"], int)


def test_toml_writer_writes_characters_beyond_the_bmp_and_escapes_what_toml_needs():
    """An emoji broke every campaign run: JSON's surrogate-pair escapes (\\ud83d\\udc1f) are not valid TOML (issue 19)."""
    text = "AUV \U0001F41F in \u00e9t\u00e9, \U0001D6FC\u2192\U0010FFFF; \"q\" \\ \x00\x1f\x7f\t\n end"
    data = {"description": text, "vehicles": [{"name": "\U0001F6A4"}], "t": {"\U0001F41F key": 1}}
    written = dumps(data)
    assert "\U0001F41F" in written and "\\ud83d" not in written.lower()  # the character itself, as UTF-8
    assert tomllib.loads(written) == data
    scenario = tomllib.loads((resources.files("auvsync_orchestrator.scenario") / "builtin" / "line.toml").read_text())
    scenario["description"] = text
    assert parse_scenario(tomllib.loads(dumps(scenario)), "line").description == text


# --- specs and designs --------------------------------------------------------------------------------------------------

def test_grid_design_is_the_product_times_repetitions_with_one_seed_per_run():
    s = spec({"gains.k1": [0.5, 1.0, 2.0], "vehicles[*].u0": {"range": [1.0, 3.0], "num": 3}}, repetitions=2)
    plan = make_plan(s)
    assert len(plan.runs) == 18
    combos = [(r.parameters["gains.k1"], r.parameters["vehicles[*].u0"]) for r in plan.runs[::2]]
    assert combos == [(k, u) for k in (0.5, 1.0, 2.0) for u in (1.0, 2.0, 3.0)]
    assert len({r.seed for r in plan.runs}) == 18
    for r in plan.runs:
        assert r.scenario["gains"]["k1"] == r.parameters["gains.k1"]
        assert [v["u0"] for v in r.scenario["vehicles"]] == [r.parameters["vehicles[*].u0"]] * 4
        assert r.scenario["experiment"]["stop_time"] == 5.0
    assert plan.metrics[-1] == "final.sync_error_abs_max"  # default metrics of a fleet


def test_same_spec_and_seed_give_the_same_design_and_another_seed_another():
    params = {"gains.k1": {"uniform": [0.5, 2.0]}, "vehicles[0].x0": {"normal": [0.0, 1.0]}, "gains.k2": [1.0, 2.0]}
    for method in ("random", "lhs", "sobol"):
        a = make_plan(spec(params, {"method": method, "n": 8}))
        b = make_plan(spec(params, {"method": method, "n": 8}))
        c = make_plan(spec(params, {"method": method, "n": 8}, seed=8))
        key = [(r.parameters, r.seed) for r in a.runs]
        assert key == [(r.parameters, r.seed) for r in b.runs]
        assert a.spec_hash == b.spec_hash != c.spec_hash
        assert all(ra.parameters["gains.k1"] != rc.parameters["gains.k1"] for ra, rc in zip(a.runs, c.runs))
        assert len({r.seed for r in a.runs} & {r.seed for r in c.runs}) == 0
        assert all(0.5 <= r.parameters["gains.k1"] <= 2.0 for r in a.runs)


def test_lhs_puts_one_point_in_each_stratum_of_each_parameter():
    n = 16
    plan = make_plan(spec({"gains.k1": {"uniform": [1.0, 3.0]}, "gains.k2": {"uniform": [0.5, 1.5]}}, {"method": "lhs", "n": n}))
    for path, (a, b) in (("gains.k1", (1.0, 3.0)), ("gains.k2", (0.5, 1.5))):
        strata = sorted(int((r.parameters[path] - a) / (b - a) * n) for r in plan.runs)
        assert strata == list(range(n))


def test_a_distribution_in_a_grid_gets_one_draw_per_point():
    plan = make_plan(spec({"gains.k1": [0.5, 1.0, 2.0, 4.0], "vehicles[0].x0": {"uniform": [-2.0, 2.0]}}))
    xs = [r.parameters["vehicles[0].x0"] for r in plan.runs]
    assert len(set(xs)) == 4 and all(-2.0 <= x <= 2.0 for x in xs)
    assert all(r.scenario["vehicles"][0]["x0"] == x and r.scenario["vehicles"][1]["x0"] == 0.0 for r, x in zip(plan.runs, xs))


# --- seeds --------------------------------------------------------------------------------------------------------------

def test_seeds_go_only_into_seed_tables_the_scenario_has():
    _, base = scenario_data("case1")
    data = copy.deepcopy(base)
    assert apply_seeds(data, 12345) == [] and data == base
    data["network"] = {"loss_probability": 0.1}
    data["environment"] = {"current": {"speed": 0.2}}
    assert apply_seeds(data, 12345) == ["network.seed", "environment.current.seed"]
    s1, s2 = data["network"]["seed"], data["environment"]["current"]["seed"]
    assert s1 != s2 and all(isinstance(s, int) and 0 <= s < 2**31 for s in (s1, s2))  # an FMU Integer holds them
    again = copy.deepcopy(data)
    apply_seeds(again, 12345)
    assert again == data  # a function of the run's seed only
    apply_seeds(again, 12346)
    assert again["network"]["seed"] != s1
    fixed = copy.deepcopy(data)
    fixed["network"]["seed"] = 3
    assert apply_seeds(fixed, 999, fixed_paths={"network.seed"}) == ["environment.current.seed"]
    assert fixed["network"]["seed"] == 3
    assert [t for t, _ in SEED_FIELDS] == ["network", "environment.current"]


def test_metrics_are_read_by_dotted_path_and_a_missing_one_is_named():
    summary = {"final": {"u": [1.0, 2.0], "cross_track_abs_max": 0.25}, "wall_time_s": 3}
    assert read_metrics(summary, ["final.cross_track_abs_max", "final.u[1]", "wall_time_s"]) == {
        "final.cross_track_abs_max": 0.25, "final.u[1]": 2.0, "wall_time_s": 3.0}
    with pytest.raises(ValueError, match="metric final.sync_error_abs_max"):
        read_metrics(summary, ["final.sync_error_abs_max"])
    with pytest.raises(ValueError, match=r"index lists, e.g. final.u\[0\]"):
        read_metrics(summary, ["final.u"])


# --- bad specs: exit 2 naming the entry, nothing written -----------------------------------------------------------------

BAD_SPECS = [
    ('[parameters]\n"gains.kk" = [1.0, 2.0]', 'parameters."gains.kk": gains.kk: unknown field'),
    ('[parameters]\n"vehicle[0].u0" = [1.0]', r'parameters."vehicle\[0\].u0": vehicle does not exist \(did you mean \'vehicles\'\?\)'),
    ('[parameters]\n"vehicles[7].u0" = [1.0]', r'parameters."vehicles\[7\].u0": index 7 is out of range; vehicles has 4 entries'),
    ('[parameters]\n"controller.speed_ref" = ["surge"]', r'parameters."controller.speed_ref": controller.speed_ref: unknown field \(did you mean \'speed_ref.*'),
    ('[parameters]\n"gains.k1" = [1.0, -1.0]', r"design point 1 \(gains.k1 = -1.0\): gains.k1: must be > 0"),
    ('[parameters]\n"vehicles[*].path.R" = [5.0, "big"]', 'parameters."vehicles\\[\\*\\].path.R": values must be all numbers'),
    ('[parameters]\n"vehicles[1].path.R" = [0.0]', r"design point 0 \(vehicles\[1\].path.R = 0.0\): vehicles\[1\].path.R: must be > 0"),
    ('[parameters]\n"gains.k1" = []', 'parameters."gains.k1": an empty list'),
    ('[design]\nmethod = "random"\nn = 0\n[parameters]\n"gains.k1" = {uniform = [1.0, 2.0]}', "design.n: must be >= 1"),
    ('[parameters]\n"gains.k1" = {range = [1.0, 2.0], num = 0}', 'parameters."gains.k1".num: must be >= 1'),
    ('[design]\nmethod = "lhs"\nn = 4\n[parameters]\n"gains.k1" = {uniform = [2.0]}', r'parameters."gains.k1".uniform: must be a list of two numbers'),
    ('[design]\nmethod = "lhs"\nn = 4\n[parameters]\n"gains.k1" = {uniform = [3.0, 1.0]}', "needs low < high"),
    ('[design]\nmethod = "lhs"\nn = 4\n[parameters]\n"gains.k1" = {normal = [1.0, 0.0]}', "standard deviation > 0"),
    ('[design]\nmethod = "lhs"\nn = 4\n[parameters]\n"gains.k1" = {unifrom = [1.0, 2.0]}', 'parameters."gains.k1": give exactly one of'),
    ('[design]\nmethod = "lhs"\nn = 4\n[parameters]\n"gains.k1" = {uniform = [1.0, 2.0], num = 3}', 'parameters."gains.k1".num: unknown field'),
    ('[design]\nmethod = "sobol"\nn = 12\n[parameters]\n"gains.k1" = {uniform = [1.0, 2.0]}', "design.n: a Sobol design needs a power of 2"),
    ('[design]\nmethod = "grdi"\n[parameters]\n"gains.k1" = [1.0]', "design.method: unknown value 'grdi'"),
    ('[parameters]\n"gains.k1" = {uniform = [1.0, 2.0]}', "a grid needs at least one list or range"),
    ('[metrics]\nnames = ["final..x"]', r"metrics.names\[0\]"),
    ('engine = "reference"\nmaster = "jacobi"', r"campaign.master: the reference engine integrates the closed loop as one ODE; it has no co-simulation master"),
]


@pytest.mark.parametrize("body, message", BAD_SPECS)
def test_bad_specs_exit_2_naming_the_entry_before_any_run(body, message, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text('[campaign]\nscenario = "case1"\nstop_time = 5.0\n' + body + "\n")
    out = tmp_path / "out"
    assert main(["campaign", "run", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("auvsync: error:") == 1
    import re

    assert re.search(message, err), err
    assert not out.exists()  # refused before anything ran or was written


@pytest.mark.parametrize("campaign, message", [
    ({"scenario": "case9"}, "campaign.scenario: 'case9' is neither a built-in scenario"),
    ({"scenario": "case1", "timeout_s": 0}, "campaign.timeout_s: must be > 0"),
    ({"scenario": "case1", "repetitions": 1.5}, "campaign.repetitions: must be an integer"),
    ({"scenario": "case1", "stop_tme": 5.0}, "campaign.stop_tme: unknown field \\(did you mean 'stop_time'\\?\\)"),
    ({"scenario": "case1", "engine": "fast"}, "campaign.engine: unknown value 'fast'"),
    ({"scenario": "case1", "test_crash_runs": [99]}, r"campaign.test_crash_runs\[0\]: run 99 does not exist"),
])
def test_bad_campaign_tables_name_the_field(campaign, message, monkeypatch, tmp_path):
    monkeypatch.setenv("AUVSYNC_TEST_HOOKS", str(tmp_path))  # (the test-only fields are read)
    with pytest.raises(CampaignError, match=message):
        make_plan(parse_spec({"campaign": campaign, "parameters": {"gains.k1": [1.0]}}))


def test_a_spec_without_parameters_is_repetitions_of_the_scenario():
    plan = make_plan(parse_spec({"campaign": {"scenario": "line", "repetitions": 3}}))
    assert len(plan.runs) == 3 and len({r.seed for r in plan.runs}) == 3
    assert plan.metrics[-1] == "wall_time_s"  # no fleet: no sync error among the defaults
    assert json.dumps([r.scenario for r in plan.runs])  # plain data, ready to send to a worker
    assert np.all([r.parameters == {} for r in plan.runs])


def test_the_scheduler_address_comes_from_the_option_then_dasks_config(monkeypatch):
    import dask

    from auvsync_orchestrator.campaign.cluster import scheduler_address

    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://10.0.0.1:8786")
    dask.config.refresh()  # what `import dask` does with DASK_* variables
    try:
        assert scheduler_address(None) == "tcp://10.0.0.1:8786"
        assert scheduler_address("tcp://127.0.0.1:9999") == "tcp://127.0.0.1:9999"
        monkeypatch.delenv("DASK_SCHEDULER_ADDRESS")
        dask.config.refresh()
        assert scheduler_address(None) is None
    finally:
        dask.config.refresh()


# --- the campaign folder: --fresh deletes only what a campaign wrote (issue 19) -----------------------------------------

def _snapshot(root) -> dict:
    """Every file under ``root`` (relative path -> bytes)."""
    from pathlib import Path

    return {str(p.relative_to(root)): p.read_bytes() for p in Path(root).rglob("*") if p.is_file()}


def _someone_elses_folder(folder):
    """What a user keeps in a folder of their own: files with the names a campaign writes, and others."""
    (folder / "figures").mkdir(parents=True)
    (folder / "figures" / "final.sync_error_abs_max.png").write_bytes(b"\x89PNG my own figure")
    (folder / "summary.md").write_text("# my notes\n")
    (folder / "records").mkdir()
    (folder / "records" / "lab-notebook.txt").write_text("day 1: calibrated the DVL\n")
    (folder / "records" / "r000000.json").write_text('{"my": "record"}\n')
    (folder / "design.json").write_text("{}\n")


@pytest.mark.parametrize("manifest", [None, '{"name": "my-package", "version": "1.0.0"}\n', "not json at all"])
def test_fresh_refuses_a_folder_that_is_not_a_campaigns_and_deletes_nothing(manifest, tmp_path, fmu_dir, capsys):
    folder = tmp_path / "mine"
    _someone_elses_folder(folder)
    if manifest is not None:
        (folder / "manifest.json").write_text(manifest)
    before = _snapshot(folder)
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text('[campaign]\nscenario = "line"\nstop_time = 1.0\n')
    for fresh in (["--fresh"], []):
        code = main(["campaign", "run", str(spec_file), "--out", str(folder), "--fmus", str(fmu_dir), "--quiet", *fresh])
        err = capsys.readouterr().err
        assert code == 2, err  # with --fresh or without: a campaign neither clears nor writes into someone's folder
        assert err.count("auvsync: error:") == 1 and f"{folder}: not a campaign folder" in err and "nothing was deleted" in err, err
        assert _snapshot(folder) == before  # nothing deleted, nothing changed, nothing added
    assert "records/lab-notebook.txt" in before and "figures/final.sync_error_abs_max.png" in before


def test_fresh_on_a_campaign_deletes_only_the_campaigns_files(tmp_path):
    from auvsync_orchestrator.campaign.records import CampaignDir
    from auvsync_orchestrator.campaign.report import write_report

    plan = make_plan(spec({"gains.k1": [1.0, 2.0]}, engine="reference"))
    store = CampaignDir(tmp_path / "c")
    store.prepare(plan, {"AuvsyncVehicle.fmu": "0" * 64})
    for k, run in enumerate(plan.runs):
        store.write_record({"run_id": run.run_id, "status": "ok", "metrics": {m: 0.1 * (k + 1) for m in plan.metrics}})
    ours = {p.name for p in write_report(store.path)}
    assert {"results.parquet", "failures.csv", "summary.md", "final.sync_error_abs_max.png"} <= ours
    (store.records_dir / ".r000001.json.k2j4x9.tmp").write_text("half a record of a killed campaign")
    (store.path / ".summary.md.5fz8q1.tmp").write_text("half a report")
    theirs = {"records/lab-notebook.txt": b"notes", "records/notes.json": b"{}", "records/r1.json.bak": b"old",
              "figures/my-plot.png": b"png", "lab-notebook.txt": b"more notes", "extra/r000000.json": b"{}",
              ".summary.md.tmp": b"mine, not of the temporary form"}
    for name, data in theirs.items():
        (store.path / name).parent.mkdir(exist_ok=True)
        (store.path / name).write_bytes(data)
    before = _snapshot(store.path)
    assert {"records/r000000.json", "records/r000001.json", "manifest.json", "design.json"} <= set(before)

    other = make_plan(spec({"gains.k1": [3.0]}, engine="reference"))  # another spec: --fresh starts over
    store.prepare(other, {"AuvsyncVehicle.fmu": "1" * 64}, fresh=True)
    after = _snapshot(store.path)
    assert {name: after.get(name) for name in theirs} == theirs  # every file of someone else's is there, unchanged
    assert set(after) == set(theirs) | {"manifest.json", "design.json"}  # and of ours only the new campaign's
    assert json.loads(after["manifest.json"])["spec_hash"] == other.spec_hash and store.records() == {}
    # with every file of ours gone, the campaign's folders go too (only when empty)
    for name in theirs:
        (store.path / name).unlink()
    store.clear()
    assert sorted(p.name for p in store.path.iterdir()) == ["extra"]


# --- test hooks: out of reach of a spec in a normal run (issue 19) ------------------------------------------------------

@pytest.mark.parametrize("field", ["test_crash_runs", "test_hang_runs", "test_lost_worker_runs"])
def test_a_spec_cannot_switch_on_a_test_hook(field, tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("AUVSYNC_TEST_HOOKS", raising=False)
    path = tmp_path / "hook.toml"
    path.write_text(f'[campaign]\nscenario = "case1"\nstop_time = 5.0\n{field} = [0]\n')
    out = tmp_path / "out"
    assert main(["campaign", "run", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"auvsync: error: campaign.{field}: a test-only field, refused" in err and "AUVSYNC_TEST_HOOKS" in err, err
    assert not out.exists()
    monkeypatch.setenv("AUVSYNC_TEST_HOOKS", str(tmp_path / "no such folder"))  # set, but to no folder: still refused
    with pytest.raises(CampaignError, match=f"campaign.{field}: a test-only field"):
        parse_spec({"campaign": {"scenario": "case1", field: [0]}})
    monkeypatch.setenv("AUVSYNC_TEST_HOOKS", str(tmp_path))
    assert getattr(parse_spec({"campaign": {"scenario": "case1", field: [0]}}), field) == (0,)


def test_a_worker_of_a_normal_run_refuses_a_task_with_a_test_hook(tmp_path, monkeypatch):
    from auvsync_orchestrator.campaign.execute import execute_run
    from auvsync_orchestrator.campaign.runner import task_for

    monkeypatch.setenv("AUVSYNC_TEST_HOOKS", str(tmp_path))
    plan = make_plan(parse_spec({"campaign": {"scenario": "line", "engine": "reference", "test_lost_worker_runs": [0]}}))
    task = task_for(plan, plan.runs[0], tmp_path, fmus={})
    assert task["test_hook"] == "lose-worker-once"
    monkeypatch.delenv("AUVSYNC_TEST_HOOKS")  # a worker without the tests' variable
    record = execute_run(task)
    assert record["status"] == "failed" and "test hook 'lose-worker-once' refused" in record["error"]
    assert record["returncode"] is None and list(tmp_path.iterdir()) == []  # no child started, no marker written
