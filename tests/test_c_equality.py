"""The C FMUs against the Python FMUs under our master: every built-in scenario over 30 s, and variants.

Each result column of a run with the C FMUs (``impl="c"``) must lie within 1e-12 x (1 + max|column|)
of the same run with the Python FMUs, and the sync FMU's packet event logs must be identical.  The two
implementations share their arithmetic operation for operation (the C core mirrors auvsync_core, and
both go through this machine's libm), so the bound is a margin over what is in practice 0.  A model
whose C twin is not written yet (no src/auvsync_c/<role>/model.c) is left out of the runs that need it
(the test says which); each C model is also run alone among Python FMUs.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import auvsync
from auvsync_orchestrator.cosim import native
from auvsync_orchestrator.fmus.cfmu.package import C_ROOT
from auvsync_orchestrator.fmus.impl import ROLES
from auvsync_orchestrator.scenario import builtin_names

STOP = 30.0
TOLERANCE = 1e-12
WRITTEN = [role for role in ROLES if (C_ROOT / role / "model.c").is_file()]
pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")

#: scenario variants beyond the built-ins: a Gauss-Markov current, REMUS 100 actuator limits, a bursty lossy TDMA network
VARIANTS = {
    "case1+gauss_markov": ("case1", {"environment.current": {"model": "gauss_markov", "speed": 0.2, "mu": 0.05, "sigma": 0.05,
                                                             "speed_max": 0.5, "seed": 7}}),
    "case2+remus100_limits": ("case2", {"vehicle_model.limits": {"preset": "REMUS100"}}),
    "case1_acoustic+gilbert_elliott": ("case1_acoustic", {"network.loss": {"model": "gilbert_elliott", "p_gb": 0.1, "p_bg": 0.4,
                                                                           "loss_good": 0.05, "loss_bad": 0.8}}),
}


@pytest.fixture(scope="module")
def fmus(fmu_dir):
    """The session's FMU folder: its Python FMUs and the C ones (c/), each built on first use (under the folder's lock)."""
    return fmu_dir


def _scenario(case):
    if case in VARIANTS:
        name, changes = VARIANTS[case]
        return auvsync.load_scenario(name).replace(changes)
    return auvsync.load_scenario(case)


def _run(scenario, impl, fmus, out):
    return auvsync.run(scenario, stop_time=STOP, impl=impl, fmus=fmus, out=out, fmu_timeout=0)


def assert_same_runs(python_run, c_run, stop=STOP):
    a, b = python_run.results, c_run.results
    assert list(a.columns) == list(b.columns)
    assert len(a) == len(b) == round(stop / python_run.summary["step_size"]) + 1
    worst = {}
    for column in a.columns:
        x, y = a[column].to_numpy(float), b[column].to_numpy(float)
        assert np.array_equal(np.isnan(x), np.isnan(y)), column
        bound = TOLERANCE * (1.0 + np.nanmax(np.abs(x)))
        worst[column] = np.nanmax(np.abs(x - y)) / bound
    column = max(worst, key=worst.get)
    assert worst[column] <= 1.0, f"{column}: {worst[column]:.3g} x the bound"
    logs = [r.out / "network_events.csv" for r in (python_run, c_run)]
    assert logs[0].exists() == logs[1].exists()
    if logs[0].exists():
        assert logs[0].read_bytes() == logs[1].read_bytes()
    return worst


def _needed(scenario) -> list:
    return ["vehicle", "controller"] + (["sync"] if len(scenario.spec.vehicles) > 1 else [])


@pytest.mark.parametrize("case", [*builtin_names(), *VARIANTS])
def test_the_c_fmus_run_every_scenario_as_the_python_fmus(case, fmus, tmp_path):
    scenario = _scenario(case)
    missing = [role for role in _needed(scenario) if role not in WRITTEN]
    if missing:
        pytest.skip(f"no C model yet for {', '.join(missing)} (src/auvsync_c/<role>/model.c)")
    assert native.load() is not None, native.cache_problem()  # the master's C stepping loop steps both
    python_run = _run(scenario, "python", fmus, tmp_path / "python")
    c_run = _run(scenario, "c", fmus, tmp_path / "c")
    assert c_run.summary["impl"] == "c" and python_run.summary["impl"] == "python"
    assert_same_runs(python_run, c_run)


@pytest.mark.parametrize("role", ROLES)
def test_each_c_model_among_python_fmus(role, fmus, tmp_path):
    """One C FMU in a system of Python ones (a mixed system), on the lossy TDMA network of case1_acoustic."""
    if role not in WRITTEN:
        pytest.skip(f"no C model yet for {role}")
    scenario = auvsync.load_scenario("case1_acoustic")
    python_run = _run(scenario, "python", fmus, tmp_path / "python")
    c_run = _run(scenario, f"{role}=c", fmus, tmp_path / "c")
    assert c_run.summary["impl"] == ",".join(f"{r}={'c' if r == role else 'python'}" for r in ROLES)
    assert_same_runs(python_run, c_run)


def test_the_c_fmus_in_several_processes(fmus, tmp_path):
    """--jobs 2 with the C FMUs of every model written: the results of one process, of the Python FMUs."""
    scenario = auvsync.load_scenario("case1_acoustic")
    impl = ",".join(f"{role}={'c' if role in WRITTEN else 'python'}" for role in ROLES)
    python_run = _run(scenario, "python", fmus, tmp_path / "python")
    c_run = auvsync.run(scenario, stop_time=STOP, impl=impl, fmus=fmus, out=tmp_path / "c", fmu_timeout=0, jobs=2)
    assert_same_runs(python_run, c_run)


def test_a_campaign_of_c_fmus(fmus, tmp_path):
    """``[campaign] impl = "c"``: each run's metrics are those of the same campaign with the Python FMUs."""
    missing = [role for role in ROLES if role not in WRITTEN]
    if missing:
        pytest.skip(f"no C model yet for {', '.join(missing)}")
    results = {}
    for impl in ("python", "c"):
        spec = tmp_path / f"{impl}.toml"
        spec.write_text(f'[campaign]\nscenario = "case1_acoustic"\nstop_time = 5.0\nimpl = "{impl}"\n'
                        '[parameters]\n"gains.k1" = [0.5, 2.0]\n'
                        '[metrics]\nnames = ["final.sync_error_abs_max", "network.delivery_ratio"]\n')
        done = auvsync.campaign(spec, tmp_path / f"out_{impl}", workers=1, fmus=fmus, report=False)
        results[impl] = done.results.sort_values("run_id").reset_index(drop=True)
        assert (results[impl]["status"] == "ok").all(), results[impl]
    for metric in ("final.sync_error_abs_max", "network.delivery_ratio"):
        a, b = results["python"][metric].to_numpy(float), results["c"][metric].to_numpy(float)
        assert np.allclose(a, b, rtol=0, atol=TOLERANCE * (1 + np.abs(a).max())), metric


def test_campaign_impl_is_checked(tmp_path):
    from auvsync_orchestrator.campaign.spec import CampaignError, load_spec

    spec = tmp_path / "bad.toml"
    spec.write_text('[campaign]\nscenario = "case1"\nimpl = "fortran"\n[parameters]\n"gains.k1" = [1.0]\n')
    with pytest.raises(CampaignError, match="campaign.impl: 'fortran' is neither python nor c nor role=impl"):
        load_spec(spec)
    spec.write_text('[campaign]\nscenario = "case1"\nengine = "reference"\nimpl = "c"\n[parameters]\n"gains.k1" = [1.0]\n')
    with pytest.raises(CampaignError, match="campaign.impl: the reference engine runs no FMUs"):
        load_spec(spec)
