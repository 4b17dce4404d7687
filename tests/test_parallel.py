"""The process-parallel master (--jobs): the serial master's results bit for bit, errors from workers, bad options."""

import json
from dataclasses import replace

import numpy as np
import pytest

from orchestrator.cli import main
from orchestrator.master import CoSimulationError
from orchestrator.results import ResultWriter, load_results
from orchestrator.run import run_cosim
from orchestrator.scenario import load_scenario, ring_fleet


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
    (["case2", "--jobs", "2", "--master", "jacobi"], "--jobs runs the gauss-seidel master only"),
])
def test_bad_jobs_exit_2(args, message, fmu_dir, tmp_path, capsys):
    assert main(["run", *args, "--out", str(tmp_path), "--stop-time", "1", "--fmus", str(fmu_dir), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_an_interrupt_stops_the_workers_and_keeps_the_rows(fmu_dir, tmp_path):
    import multiprocessing

    from orchestrator.results import Tee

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
