"""Campaigns over random scenarios: seeds the FMUs can hold, repetitions that differ, null metrics, failures said.

Found by trying a campaign over ``case1_acoustic`` with 4 repetitions: run
seeds are 32-bit words, and ``[network] seed`` went into the sync FMU's
32-bit signed Integer, wrapping negative for half of them (3 of 4 runs
failed with ``seed: must be an integer >= 0, got -1918112481``, exit 0).
Each campaign here runs 8 repetitions on a 2-worker LocalCluster (about
15 s each on a quiet machine).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path

import pytest

from auvsync_orchestrator.campaign.design import SEED_FIELDS, field_seed, make_plan
from auvsync_orchestrator.campaign.records import CampaignDir
from auvsync_orchestrator.campaign.spec import parse_spec
from auvsync_orchestrator.campaign.toml_write import dumps
from auvsync_orchestrator.cli import main

SEED_MAX = 2**31 - 1


def cli(argv) -> subprocess.CompletedProcess:
    """``auvsync ARGV`` in its own process (FMUs and Dask stay out of the test process)."""
    done = subprocess.run([sys.executable, "-m", "auvsync_orchestrator", *argv], capture_output=True, text=True, timeout=900)
    print(done.stdout, done.stderr)  # shown by pytest when the test fails
    return done


def _builtin(name: str) -> dict:
    return tomllib.loads((resources.files("auvsync_orchestrator.scenario") / "builtin" / f"{name}.toml").read_text())


# --- validation: a seed the FMUs cannot hold is refused, naming the field and the range ----------------------------------

@pytest.mark.parametrize("seed", [3509516835, 2**31, -1])
def test_check_refuses_a_network_seed_beyond_the_fmu_integer(tmp_path, capsys, seed):
    data = _builtin("case1_acoustic")
    data["network"]["seed"] = seed
    path = tmp_path / "s.toml"
    path.write_text(dumps(data))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"auvsync: error: network.seed: must be an integer in 0..{SEED_MAX} (the FMUs hold seeds in a 32-bit FMI Integer), got {seed}"


def test_check_refuses_a_current_seed_beyond_the_fmu_integer_and_accepts_the_largest(tmp_path, capsys):
    data = _builtin("line")
    data["environment"] = {"current": {"model": "gauss_markov", "speed": 0.1, "speed_max": 0.3, "mu": 0.05, "sigma": 0.02}}
    path = tmp_path / "s.toml"
    for seed, code in ((SEED_MAX + 1, 2), (-5, 2), (SEED_MAX, 0), (0, 0)):
        data["environment"]["current"]["seed"] = seed
        path.write_text(dumps(data))
        assert main(["check", str(path)]) == code, seed
        err = capsys.readouterr().err
        if code:
            assert f"environment.current.seed: must be an integer in 0..{SEED_MAX}" in err and str(seed) in err


def test_the_largest_network_seed_runs(tmp_path, fmu_dir):
    """``check`` and ``run`` agree: the largest accepted seed reaches the FMU intact (before, 2**31 and up died with fmi2Fatal)."""
    data = _builtin("case1_acoustic")
    data["network"]["seed"] = SEED_MAX
    path = tmp_path / "s.toml"
    path.write_text(dumps(data))
    done = cli(["run", str(path), "--stop-time", "1", "--out", str(tmp_path / "out"), "--fmus", str(fmu_dir), "--quiet",
                "--no-results-csv"])
    assert done.returncode == 0
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["status"] == "completed"


def test_campaign_field_seeds_are_in_range_and_distinct_for_many_runs():
    plan = make_plan(parse_spec({"campaign": {"scenario": "case1_acoustic", "stop_time": 1.0, "repetitions": 500, "seed": 5}}))
    net = [r.scenario["network"]["seed"] for r in plan.runs]
    assert all(isinstance(s, int) and 0 <= s <= SEED_MAX for s in net)
    assert len(set(net)) == 500 and len({r.seed for r in plan.runs}) == 500
    assert max(net) > SEED_MAX // 2  # the whole range is used (half of 500 draws below it would be a 2^-500 event)
    assert [t for t, _ in SEED_FIELDS] == ["network", "environment.current"]
    assert net[0] == field_seed(plan.runs[0].seed, 0) != field_seed(plan.runs[0].seed, 1)


def test_a_campaign_parameter_setting_a_seed_beyond_the_fmu_integer_is_refused_before_any_run():
    from auvsync_orchestrator.campaign.spec import CampaignError

    spec = parse_spec({"campaign": {"scenario": "case1_acoustic"}, "parameters": {"network.seed": [1, 2**31]}})
    with pytest.raises(CampaignError, match=rf"^design point 1 \(network.seed = 2147483648\): network.seed: must be an integer in 0..{SEED_MAX} "):
        make_plan(spec)


# --- campaigns that run -----------------------------------------------------------------------------------------------------

def _run_campaign(tmp_path, fmu_dir, text: str):
    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    out = tmp_path / "campaign"
    done = cli(["campaign", "run", str(spec), "--out", str(out), "--workers", "2", "--fmus", str(fmu_dir), "--quiet"])
    records = CampaignDir(out).records()
    return done, out, [records[k] for k in sorted(records)]


def test_a_networked_campaign_runs_every_repetition_with_its_own_losses(tmp_path, fmu_dir):
    """case1_acoustic (Bernoulli losses, p = 0.2) with a faster modem: 10 TDMA cycles in 10 s, 10 packets per directed link."""
    done, out, records = _run_campaign(tmp_path, fmu_dir, """
[campaign]
scenario = "case1_acoustic"
stop_time = 10.0
repetitions = 8
seed = 3
[parameters]
"network.bit_rate" = [3200.0]   # 0.08 s packets
"network.slot" = [0.25]
"network.guard" = [0.1]
[metrics]
names = ["network.delivery_ratio", "network.delivered", "final.sync_error_abs_max"]
""")
    assert done.returncode == 0
    assert len(records) == 8 and [r["status"] for r in records] == ["ok"] * 8, [r["error"] for r in records]
    assert "did not end ok" not in done.stderr
    assert len({r["seed"] for r in records}) == 8
    design = {r.run_id: r for r in make_plan(parse_spec(tomllib.loads((tmp_path / "spec.toml").read_text()))).runs}
    assert len({design[r["run_id"]].scenario["network"]["seed"] for r in records}) == 8
    patterns = []
    for r in records:
        net = r["summary"]["network"]
        assert net["transmissions_total"] == 40  # 10 cycles x 4 vehicles: the same schedule in every run
        links = net["links"]
        assert len(links) == 8 and all(lk["delivered"] + lk["lost"] == 10 for lk in links)
        patterns.append(tuple(lk["delivered"] for lk in links))
        assert 0.5 < net["delivery_ratio"] < 1.0  # p = 0.2: 80 receptions, 64 expected
    assert len(set(patterns)) == 8, patterns  # each repetition lost other packets
    assert len({r["metrics"]["final.sync_error_abs_max"] for r in records}) == 8


def test_a_gauss_markov_current_campaign_gives_each_repetition_its_own_current(tmp_path, fmu_dir):
    data = _builtin("line")
    data["environment"] = {"current": {"model": "gauss_markov", "speed": 0.2, "direction": 0.5, "mu": 0.05, "sigma": 0.05,
                                       "speed_max": 0.6, "dt": 0.5}}
    (tmp_path / "gm.toml").write_text(dumps(data))
    done, out, records = _run_campaign(tmp_path, fmu_dir, """
[campaign]
scenario = "gm.toml"
stop_time = 5.0
repetitions = 8
seed = 4
[metrics]
names = ["sea.current_speed_min", "sea.current_speed_max", "final.cross_track_abs_max"]
""")
    assert done.returncode == 0
    assert [r["status"] for r in records] == ["ok"] * 8, [r["error"] for r in records]
    assert len({r["seed"] for r in records}) == 8
    lows = [r["metrics"]["sea.current_speed_min"] for r in records]
    highs = [r["metrics"]["sea.current_speed_max"] for r in records]
    assert all(0.0 <= lo < hi <= 0.6 for lo, hi in zip(lows, highs))
    assert all(hi - lo > 1e-3 for lo, hi in zip(lows, highs))  # the current moves within each run
    assert len(set(lows)) == 8 and len(set(highs)) == 8  # and differs between runs
    assert len({r["metrics"]["final.cross_track_abs_max"] for r in records}) == 8


def test_a_null_metric_is_missing_not_a_failure_and_failed_runs_are_said(tmp_path, fmu_dir):
    """At t = 2 s of case1_acoustic no packet has arrived yet: delivery_ratio is null, the run is ok.

    k1 = 3 with u0 = 0.5 m/s diverges (see test_campaign_runs): a failed run; the campaign exits 0
    (every run recorded) and its closing warning says how many failed, with the error."""
    done, out, records = _run_campaign(tmp_path, fmu_dir, """
[campaign]
scenario = "case1_acoustic"
stop_time = 2.0
[parameters]
"gains.k1" = [1.0, 3.0]
"vehicles[*].u0" = [0.5]
[metrics]
names = ["network.delivery_ratio", "final.sync_error_abs_max"]
""")
    assert done.returncode == 0
    ok, failed = records
    assert ok["status"] == "ok" and ok["missing_metrics"] == ["network.delivery_ratio"]
    assert ok["metrics"]["network.delivery_ratio"] is None and math.isfinite(ok["metrics"]["final.sync_error_abs_max"])
    assert ok["summary"]["network"]["delivered"] == 0
    assert failed["status"] == "failed" and "diverged" in failed["error"]
    assert "auvsync: warning: 1 of 2 runs did not end ok (failed 1)" in done.stderr
    assert "auvsync: first: r000001 (failed): auvsync: run failed: auv1_ctrl:" in done.stderr
    assert cli(["campaign", "report", str(out)]).returncode == 0
    md = (Path(out) / "summary.md").read_text()
    assert "**1 of 2 runs did not end ok**" in md
    assert "| `network.delivery_ratio` | 0 | 1 | - | - | - |" in md


def test_an_unknown_parameter_path_suggests_the_close_match(tmp_path, capsys):
    hints = {"gains.k11": "(did you mean 'k1'?)", "gains.kk": "(did you mean one of 'k0', 'k1', 'k2', 'k3', 'k4'?)",
             "network.sed": "(did you mean 'seed'?)", "vehicle[0].u0": "(did you mean 'vehicles'?)",
             "vehicles[0].u00": "(did you mean 'u0'?)"}
    for path, hint in hints.items():
        spec = tmp_path / "bad.toml"
        spec.write_text(f'[campaign]\nscenario = "case1_acoustic"\n[parameters]\n"{path}" = [1.0]\n')
        assert main(["campaign", "run", str(spec), "--out", str(tmp_path / "c"), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f'auvsync: error: parameters."{path}": ') and hint in err, err
        assert not (tmp_path / "c").exists()
