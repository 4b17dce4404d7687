"""The process-parallel master (--jobs): the serial master's results bit for bit, errors from workers, bad options."""

import json
from dataclasses import replace

import numpy as np
import pytest

from auvsync_orchestrator.cli import main
from auvsync_orchestrator.common.errors import CoSimulationError
from auvsync_orchestrator.results.store import ResultWriter, load_results
from auvsync_orchestrator.run import run_cosim
from auvsync_orchestrator.scenario import load_scenario, ring_fleet


@pytest.mark.golden
@pytest.mark.parametrize("jobs", [2, 3])
def test_case2_in_processes_equals_the_serial_master(fmu_dir, jobs):
    """case2 has a formation schedule (time signals into the sync FMU) and three vehicles."""
    sc = load_scenario("case2")
    serial = run_cosim(sc, fmu_dir, "gauss-seidel", 4.0, 0.01)
    parallel = run_cosim(sc, fmu_dir, "gauss-seidel", 4.0, 0.01, jobs=jobs)
    assert parallel.names == serial.names and parallel.values.shape == (401, len(serial.names))
    assert np.array_equal(parallel.time, serial.time)
    assert np.array_equal(parallel.values, serial.values)
    assert np.ptp(serial.column("auv2.x")) > 1.0  # the vehicles really moved


@pytest.mark.golden
def test_a_ring_with_uneven_shares_streams_the_same_rows(fmu_dir, tmp_path):
    sc = ring_fleet(7, 2.0)
    serial = run_cosim(sc, fmu_dir, "gauss-seidel", 2.0, 0.01)
    with ResultWriter(tmp_path, "parquet", every=7) as writer:
        run = run_cosim(sc, fmu_dir, "gauss-seidel", 2.0, 0.01, sink=writer, jobs=3)
    assert run.values is None and run.steps == 200
    df = load_results(tmp_path)
    rows = list(range(0, 201, 7)) + [200]
    assert list(df.columns) == ["time"] + serial.names
    assert np.array_equal(df[serial.names].to_numpy(), serial.values[rows])


@pytest.mark.golden
def test_cli_jobs_gives_the_same_files(fmu_dir, tmp_path):
    common = ["run", "case2", "--stop-time", "3", "--fmus", str(fmu_dir), "--quiet", "--output-interval", "0.5"]
    assert main(common + ["--out", str(tmp_path / "one")]) == 0
    assert main(common + ["--out", str(tmp_path / "two"), "--jobs", "2"]) == 0
    one, two = load_results(tmp_path / "one"), load_results(tmp_path / "two")
    assert one.equals(two) and len(one) == 7
    s1 = json.loads((tmp_path / "one" / "summary.json").read_text())
    s2 = json.loads((tmp_path / "two" / "summary.json").read_text())
    assert s1["final"] == s2["final"]


def test_a_failing_worker_is_reported_by_the_coordinator(fmu_dir):
    """Vehicle 2 (a worker's, with 2 jobs) gets a circle of negative radius: its controller fails to initialise."""
    from auvsync_core.paths import Circle

    sc = load_scenario("case2")
    bad_path = Circle(R=5.0)
    object.__setattr__(bad_path, "R", -5.0)  # past the scenario's validation, as a broken FMU would be
    vehicles = list(sc.vehicles)
    vehicles[1] = replace(vehicles[1], path=bad_path)
    bad = replace(sc, vehicles=tuple(vehicles))
    with pytest.raises(CoSimulationError, match="(?s)auv2_ctrl.*enterInitializationMode failed.*R must be > 0"):
        run_cosim(bad, fmu_dir, "gauss-seidel", 1.0, 0.01, jobs=2)


@pytest.mark.parametrize("args, message", [
    (["circle", "--jobs", "2"], "--jobs needs a fleet scenario"),
    (["case2", "--jobs", "4"], "--jobs must be a whole number from 2 to the number of vehicles (3), got 4"),
    (["case2", "--jobs", "0"], "--jobs must be a whole number from 2"),
    (["case2", "--jobs", "2", "--master", "jacobi"], "--jobs runs the gauss-seidel master only, not --master jacobi"),
])
def test_bad_jobs_exit_2(args, message, fmu_dir, tmp_path, capsys):
    assert main(["run", *args, "--out", str(tmp_path), "--stop-time", "1", "--fmus", str(fmu_dir), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_an_interrupt_stops_the_workers_and_keeps_the_rows(fmu_dir, tmp_path):
    import multiprocessing

    from auvsync_orchestrator.results.store import Tee

    class Interrupt:
        def open(self, names, times):
            return None

        def write(self, k, t, row):
            if k == 150:
                raise KeyboardInterrupt

    sc = load_scenario("case2")
    serial = run_cosim(sc, fmu_dir, "gauss-seidel", 3.0, 0.01)
    writer = ResultWriter(tmp_path, "csv")
    with pytest.raises(KeyboardInterrupt):
        with writer:
            run_cosim(sc, fmu_dir, "gauss-seidel", 3.0, 0.01, sink=Tee(writer, Interrupt()), jobs=2)
    assert multiprocessing.active_children() == []
    df = load_results(tmp_path)
    assert len(df) == 151 and np.array_equal(df[serial.names].to_numpy(), serial.values[:151])


def _networked(tmp_path, **network):
    """case1_acoustic with a faster modem (0.08 s packets, 1 s TDMA cycles) and other [network] values: many packets in 5 s."""
    import tomllib
    from importlib import resources

    from auvsync_orchestrator.campaign.toml_write import dumps

    data = tomllib.loads((resources.files("auvsync_orchestrator.scenario") / "builtin" / "case1_acoustic.toml").read_text())
    data["network"].update(bit_rate=3200.0, slot=0.25, guard=0.1, **network)
    path = tmp_path / "net.toml"
    path.write_text(dumps(data))
    return path


@pytest.mark.parametrize("network", [
    {},  # Bernoulli losses, p = 0.2
    {"mac": "periodic", "period": 0.5, "loss": {"model": "range", "range_max": 8.0, "p_at_range_max": 1.0}},  # losses by range
], ids=["bernoulli", "range"])
def test_jobs_on_a_networked_fleet_equals_the_serial_run_with_its_event_log(network, fmu_dir, tmp_path):
    """Found: --jobs never gave the sync FMU the vehicles' positions (propagation delays, range losses), so deliveries
    shifted a step from t = 3.2 s on case1_acoustic; and it wrote no network_events.csv nor the per-link summary."""
    import pandas as pd

    scenario = _networked(tmp_path, **network)
    common = ["run", str(scenario), "--stop-time", "5", "--fmus", str(fmu_dir), "--quiet", "--format", "csv"]
    assert main(common + ["--out", str(tmp_path / "one")]) == 0
    assert main(common + ["--out", str(tmp_path / "two"), "--jobs", "2"]) == 0
    one, two = (tmp_path / d for d in ("one", "two"))
    assert (one / "results.csv").read_bytes() == (two / "results.csv").read_bytes()  # bit for bit (written with %.17g)
    assert (one / "network_events.csv").read_bytes() == (two / "network_events.csv").read_bytes()
    events = pd.read_csv(two / "network_events.csv")
    kinds = events["event"].value_counts().to_dict()
    assert kinds.get("delivered", 0) >= 20 and sum(v for k, v in kinds.items() if k.startswith("lost")) >= 3, kinds
    s1, s2 = (json.loads((d / "summary.json").read_text()) for d in (one, two))
    assert s2["network"]["links"] and s2["network"] == s1["network"] and s2["final"] == s1["final"]
    assert s2["network"]["delivered"] == kinds["delivered"]


def test_jobs_honours_the_divergence_check_and_names_the_quantity(fmu_dir, tmp_path, capsys):
    """k1 = 3 with u0 = 0.5 m/s diverges at t = 0.15 s (see test_campaign_runs); under --jobs too the run stops there, exit 1."""
    import tomllib
    from importlib import resources

    from auvsync_orchestrator.campaign.toml_write import dumps

    data = tomllib.loads((resources.files("auvsync_orchestrator.scenario") / "builtin" / "case1_acoustic.toml").read_text())
    data["gains"]["k1"] = 3.0
    for v in data["vehicles"]:
        v["u0"] = 0.5
    path = tmp_path / "diverges.toml"
    path.write_text(dumps(data))
    common = ["run", str(path), "--stop-time", "1", "--fmus", str(fmu_dir), "--quiet", "--format", "csv"]
    assert main(common + ["--out", str(tmp_path / "one")]) == 1
    serial = capsys.readouterr().err
    assert main(common + ["--out", str(tmp_path / "two"), "--jobs", "2"]) == 1
    parallel = capsys.readouterr().err
    assert "auv1_ctrl: Gamma reached" in parallel and "t = 0.15 s" in parallel
    s1, s2 = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("one", "two"))
    assert s2["status"] == "failed" and s2["error"]["kind"] == "divergence" == s1["error"]["kind"]
    assert s2["time_reached"] == s1["time_reached"] == 0.15 and s2["rows"] == s1["rows"] == 16
    assert (tmp_path / "one" / "results.csv").read_bytes() == (tmp_path / "two" / "results.csv").read_bytes()
    assert serial.splitlines()[0] == parallel.splitlines()[0]


def test_jobs_honours_the_fmu_timeout(fmu_dir, tmp_path):
    """A worker's FMU call that hangs ends the run after --fmu-timeout, with the rows so far, instead of waiting forever."""
    import time

    from auvsync_orchestrator.common.errors import FmuTimeoutError
    from auvsync_orchestrator.cosim.parallel import run_parallel
    from auvsync_orchestrator.fmus.system import fmu_paths

    sc = load_scenario("case2")
    fmus = fmu_paths(fmu_dir, 3)

    class Stall:  # the sink blocks the coordinator at row 50, as a hung FMU call would
        def open(self, names, times):
            return None

        def write(self, k, t, row):
            if k == 50:
                time.sleep(30.0)

    with pytest.raises(FmuTimeoutError, match=r"--jobs 2: the communication step at t = 0\.5\d* s did not end within --fmu-timeout 1 s") as caught:
        run_parallel(sc, fmus, 2.0, 0.01, 2, sink=Stall(), fmu_timeout=1.0)
    assert caught.value.partial is not None and len(caught.value.partial.time) == 50


def test_a_signal_ends_a_jobs_run_at_a_step_with_the_results_so_far(fmu_dir, tmp_path):
    """SIGTERM under --jobs: exit 143 and summary.json "interrupted", as in one process (before, the coordinator's
    KeyboardInterrupt was reported as "interrupted before the run started; no results written")."""
    import signal
    import sys

    from tests.test_faults import _results, _summary, _TerminalRun

    cmd = [sys.executable, "-m", "auvsync_orchestrator", "run", "case1", "--out", str(tmp_path), "--fmus", str(fmu_dir), "--jobs", "2"]
    run = _TerminalRun(cmd)  # (the bar, which says the run is stepping, is drawn on a terminal only)
    run.wait_for_progress(percent=2.0)  # (2 % of case1: 3 s of the run, well past its first ten rows)
    assert run.proc.poll() is None, run.communicate()
    run.proc.send_signal(signal.SIGTERM)
    err = run.communicate(timeout=120)
    assert run.proc.returncode == 143, err
    assert "interrupted by SIGTERM at t = " in err and "before the run started" not in err
    summary = _summary(tmp_path)
    data = _results(tmp_path)
    assert summary["status"] == "interrupted" and summary["signal"] == "SIGTERM"
    assert len(data) == summary["rows"] > 10 and summary["time_reached"] == pytest.approx(data["time"][-1])
