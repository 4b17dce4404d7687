"""Results streamed to disk: formats, output interval, full-rate summary, rows kept on failure, the load API."""

import json

import numpy as np
import pytest

from auvsync_orchestrator.cli import main
from auvsync_orchestrator.results.store import MemorySink, ResultWriter, RunView, Tee, load_results, output_every, output_steps
from auvsync_orchestrator.run import RunSettings, run_cosim, run_scenario
from auvsync_orchestrator.scenario import load_scenario

T, H = 6.0, 0.01


@pytest.fixture(scope="module")
def in_memory(fmu_dir):
    return run_cosim(load_scenario("circle"), fmu_dir, "gauss-seidel", T, H)


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_streamed_rows_equal_the_in_memory_run_bit_for_bit(fmt, fmu_dir, in_memory, tmp_path):
    writer = ResultWriter(tmp_path, fmt, batch_bytes=64 * 1024)  # several batches
    with writer:
        run = run_cosim(load_scenario("circle"), fmu_dir, "gauss-seidel", T, H, sink=writer)
    assert run.values is None and len(run.time) == 601
    df = load_results(tmp_path)
    assert list(df.columns) == ["time"] + in_memory.names
    assert len(df) == 601 and writer.rows_written == 601
    assert np.array_equal(df["time"].to_numpy(), in_memory.time)
    assert np.array_equal(df[in_memory.names].to_numpy(), in_memory.values)
    if fmt == "parquet":
        assert len(list((tmp_path / "results.parquet").glob("part-*.parquet"))) > 1
        # the folder is an ordinary Parquet dataset for other tools too
        import pandas as pd

        other = pd.read_parquet(tmp_path / "results.parquet")
        assert np.array_equal(np.sort(other["time"].to_numpy()), in_memory.time)


def test_output_interval_keeps_every_kth_row_and_the_last(fmu_dir, in_memory, tmp_path):
    every = output_every(0.7, H)
    assert every == 70
    with ResultWriter(tmp_path, "parquet", every) as writer:
        run_cosim(load_scenario("circle"), fmu_dir, "gauss-seidel", T, H, sink=writer)
    df = load_results(tmp_path, columns=["auv1.x", "auv1_ctrl.y_e"])
    rows = output_steps(600, 70)
    assert list(rows) == [0, 70, 140, 210, 280, 350, 420, 490, 560, 600]
    assert np.allclose(df["time"].to_numpy(), 0.01 * rows, rtol=0, atol=1e-12)
    assert np.array_equal(df["auv1.x"].to_numpy(), in_memory.column("auv1.x")[rows])
    assert list(df.columns) == ["time", "auv1.x", "auv1_ctrl.y_e"]


def test_bad_output_interval_and_format_are_named():
    with pytest.raises(ValueError, match="--output-interval 0.015 s must be a whole multiple of the step 0.01 s"):
        output_every(0.015, 0.01)
    with pytest.raises(ValueError, match="--output-interval must be a positive"):
        output_every(-1.0, 0.01)
    with pytest.raises(ValueError, match="--format must be one of"):
        ResultWriter("x", "hdf5")


def test_summary_is_computed_at_full_rate_whatever_the_interval(fmu_dir, tmp_path):
    """case2's phase ends (100 s) are not on a 7 s output grid: the summary must not move."""
    sc = load_scenario("case2")
    _, full = run_scenario(sc, RunSettings(stop_time=120.0), tmp_path / "full", fmu_dir)
    view, sparse = run_scenario(sc, RunSettings(stop_time=120.0, output_interval=7.0, format="csv"), tmp_path / "sparse", fmu_dir)
    assert len(view.time) == 19  # 0, 7, ..., 119 and 120
    assert 100.0 not in set(view.time)
    assert sparse["phases"] == full["phases"] and len(full["phases"]) == 2
    assert sparse["phases"][0]["t_end"] == 100.0
    # final values are read at full rate; the figures over time are taken on the recorded rows (docs/guides/scenarios.md)
    over_time = {"sync_error_rms_tail", "sync_settling_time_s", "min_separation_m", "min_separation_time_s", "min_separation_pair"}
    assert {k: v for k, v in sparse["final"].items() if k not in over_time} == {k: v for k, v in full["final"].items() if k not in over_time}
    assert over_time <= set(sparse["final"])
    _, fine = run_scenario(sc, RunSettings(stop_time=120.0, output_interval=0.1), tmp_path / "fine", fmu_dir)
    assert fine["final"]["sync_error_rms_tail"] == pytest.approx(full["final"]["sync_error_rms_tail"], rel=0.02)
    assert fine["final"]["min_separation_m"] == pytest.approx(full["final"]["min_separation_m"], abs=0.05)
    # and the phase-end error is the one at t = 100 s in the full-rate results
    assert json.loads((tmp_path / "sparse" / "summary.json").read_text())["phases"] == full["phases"]
    assert (tmp_path / "sparse" / "results.csv").exists() and not (tmp_path / "sparse" / "results.parquet").exists()


class _Interrupt:
    """A sink that interrupts the run (as Ctrl-C would) when it gets row k."""

    def __init__(self, k):
        self.k = k

    def open(self, names, times):
        return None

    def write(self, k, t, row):
        if k == self.k:
            raise KeyboardInterrupt


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_an_interrupt_keeps_every_row_up_to_the_last_one_written(fmt, fmu_dir, in_memory, tmp_path):
    writer = ResultWriter(tmp_path, fmt, batch_bytes=1 << 30)  # one big batch: nothing on disk before close
    with pytest.raises(KeyboardInterrupt):
        with writer:
            run_cosim(load_scenario("circle"), fmu_dir, "gauss-seidel", T, H, sink=Tee(writer, _Interrupt(345)))
    df = load_results(tmp_path)
    assert len(df) == 346  # rows 0..345: the writer got row 345 before the interrupt
    assert np.array_equal(df[in_memory.names].to_numpy(), in_memory.values[:346])


def test_rows_are_on_disk_per_batch_while_the_run_goes(fmu_dir, tmp_path):
    seen = []

    class Probe:
        def open(self, names, times):
            return None

        def write(self, k, t, row):
            if k == 500:
                seen.append(len(load_results(tmp_path)))

    writer = ResultWriter(tmp_path, "parquet", batch_bytes=40 * 1024)
    with writer:
        run_cosim(load_scenario("circle"), fmu_dir, "gauss-seidel", T, H, sink=Tee(writer, Probe()))
    batch = len(writer.names) and max(40 * 1024 // (8 * (len(writer.names) + 1)), 16)
    assert 500 - batch < seen[0] <= 501  # all but the rows of the current batch
    assert len(load_results(tmp_path)) == 601


def test_memory_sink_and_run_view(fmu_dir, in_memory, tmp_path):
    sink = MemorySink([0, 600, 300])
    run_cosim(load_scenario("circle"), fmu_dir, "gauss-seidel", T, H, sink=sink)
    t, v = sink.kept()
    assert list(t) == [0.0, 3.0, 6.0]
    assert np.array_equal(v, in_memory.values[[0, 300, 600]])
    with ResultWriter(tmp_path) as w:
        run_cosim(load_scenario("circle"), fmu_dir, "gauss-seidel", T, H, sink=w)
    view = RunView(tmp_path)
    assert view.names == in_memory.names
    assert np.array_equal(view.column("auv1.y"), in_memory.column("auv1.y"))
    with pytest.raises(KeyError, match="nope"):
        view.column("nope")
    with pytest.raises(KeyError, match="no column"):
        load_results(tmp_path, ["auv1.nope"])
    with pytest.raises(FileNotFoundError, match="no results in"):
        load_results(tmp_path / "empty")


def test_the_load_api_is_the_packages_as_the_readme_and_run_help_say(fmu_dir, in_memory, tmp_path):
    import auvsync_orchestrator.results as api
    from auvsync_orchestrator.results import store

    for name in ("load_results", "RunView", "ResultWriter", "MemorySink", "Tee", "Results"):
        assert getattr(api, name) is getattr(store, name), name
    with api.ResultWriter(tmp_path, "csv") as w:
        run_cosim(load_scenario("circle"), fmu_dir, "gauss-seidel", 1.0, H, sink=w)
    df = api.load_results(tmp_path, ["auv1.y"])
    assert list(df.columns) == ["time", "auv1.y"] and len(df) == 101
    assert np.array_equal(df["auv1.y"].to_numpy(), in_memory.column("auv1.y")[:101])


def test_cli_output_interval_and_format(fmu_dir, tmp_path, capsys):
    out = tmp_path / "o"
    args = ["run", "circle", "--out", str(out), "--stop-time", "3", "--fmus", str(fmu_dir), "--quiet"]
    assert main(args + ["--output-interval", "0.5", "--format", "csv"]) == 0
    assert "results.csv" in capsys.readouterr().out
    df = load_results(out)
    assert list(df["time"]) == [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
    # a new run replaces the old results, in the other format
    assert main(args) == 0
    assert not (out / "results.csv").exists() and len(load_results(out)) == 301
    assert main(args + ["--output-interval", "0.025"]) == 2
    err = capsys.readouterr().err
    assert "--output-interval 0.025 s must be a whole multiple of the step 0.01 s" in err and "Traceback" not in err
    assert main(args + ["--output-interval", "0"]) == 2


def test_a_failed_run_keeps_its_rows_and_says_so(fmu_dir, tmp_path, capsys, monkeypatch):
    """An FMU error at t = 2.5 s (simulated here by a sink): exit 1, rows 0..250 on disk, the message names t."""
    import auvsync_orchestrator.run as run_module
    from auvsync_orchestrator.common.errors import CoSimulationError

    class Fails:
        def open(self, names, times):
            return None

        def write(self, k, t, row):
            if k == 250:
                raise CoSimulationError("FMU instance 'auv1' (AuvsyncVehicle): doStep at t = 2.5 s failed: test")

    real = run_module.run_cosim
    monkeypatch.setattr(run_module, "run_cosim", lambda *a, sink=None, **kw: real(*a, sink=Tee(sink, Fails()), **kw))
    out = tmp_path / "o"
    code = main(["run", "circle", "--out", str(out), "--stop-time", "5", "--fmus", str(fmu_dir), "--quiet", "--format", "csv"])
    assert code == 1
    err = capsys.readouterr().err
    assert "doStep at t = 2.5 s failed" in err
    assert f"results up to t = 2.5 s written to {out / 'results.csv'}" in err
    df = load_results(out)
    assert len(df) == 251 and df["time"].iloc[-1] == pytest.approx(2.5)
    summary = json.loads((out / "summary.json").read_text())  # the failure is said there too (issue 11)
    assert summary["status"] == "failed" and summary["rows"] == 251 and summary["time_reached"] == pytest.approx(2.5)
