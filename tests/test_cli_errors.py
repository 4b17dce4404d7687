"""Bad options and unusable folders: one line naming the option, exit 2 (or 1 for a failed validation), never a traceback."""

from __future__ import annotations

import pytest

from auvsync_orchestrator import cli


@pytest.mark.parametrize("extra, words", [
    (["--fmu-timeout", "nan"], "--fmu-timeout must be a finite number"),
    (["--fmu-timeout", "-1"], "--fmu-timeout must be a finite number"),
    (["--stop-time", "inf"], "--stop-time must be a positive finite number"),
    (["--step", "0"], "--step must be a positive finite number"),
    (["--step", "1e-300"], "more than 1e+08; use a larger step size"),
])
def test_bad_run_options(extra, words, tmp_path, capsys, fmu_dir):
    code = cli.main(["run", "line", "--quiet", "--out", str(tmp_path / "out"), "--fmus", str(fmu_dir), *extra])
    err = capsys.readouterr().err
    assert code == 2 and words in err and len(err.strip().splitlines()) == 1, err


def test_unusable_folders(tmp_path, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    assert cli.main(["run", "line", "--quiet", "--fmus", str(a_file)]) == 2
    assert "--fmus" in capsys.readouterr().err
    assert cli.main(["run", "line", "--quiet", "--out", str(a_file / "sub")]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "cannot be created" in err and len(err.strip().splitlines()) == 1


def test_validate_reports_a_corrupt_fmu_as_a_problem(tmp_path, capsys):
    (tmp_path / "Junk.fmu").write_bytes(bytes(range(256)) * 4)
    assert cli.main(["validate", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    assert "Junk.fmu: 1 problem(s)" in out and "not a zip archive" in out


def test_check_reports_what_a_scenario_is(capsys):
    assert cli.main(["check", "case1"]) == 0
    assert "built-in:case1: valid; a fleet of 4 vehicles, 450 s in steps of 0.01 s" in capsys.readouterr().out
    assert cli.main(["check", "no_such_scenario_xyz"]) == 2
    assert cli.main(["check", "/"]) == 2
    assert "is a folder, not a file" in capsys.readouterr().err


def test_build_and_export_into_a_file_are_clear_errors(tmp_path, capsys, fmu_dir):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    for argv in (["build", "--out", str(a_file)], ["export-osp", "line", str(a_file), "--fmus", str(fmu_dir)],
                 ["export-ssp", "line", str(a_file / "x.ssp"), "--fmus", str(fmu_dir)]):
        assert cli.main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith(f"auvsync: error: {a_file}") and len(err.strip().splitlines()) == 1, err


def test_a_missing_field_points_at_its_misspelling(tmp_path, capsys):
    path = tmp_path / "typo.toml"
    path.write_text("[experiment]\nstop_tme = 1\n")
    assert cli.main(["check", str(path)]) == 2
    assert "experiment.stop_time: missing (there is an unknown field 'stop_tme': misspelt?)" in capsys.readouterr().err


@pytest.mark.parametrize("extra, words", [
    (["--engine", "reference", "--jobs", "2"], "--jobs is for --engine cosim"),
    (["--engine", "reference", "--master", "jacobi"], "--master is for --engine cosim"),
    (["--engine", "reference", "--master", "gauss-seidel"], "--master is for --engine cosim"),
    (["--engine", "reference", "--fmu-timeout", "5"], "--fmu-timeout is for --engine cosim"),
    (["--engine", "reference", "--fmus", "fmus"], "--fmus is for --engine cosim"),
    (["--jobs", "2", "--master", "jacobi"], "--jobs runs the gauss-seidel master only, not --master jacobi"),
    (["--no-results-csv", "--format", "csv"], "--format needs the results file, which --no-results-file leaves out"),
])
def test_an_option_that_cannot_be_honoured_is_refused_not_ignored(extra, words, tmp_path, capsys):
    """One rule for every option of `run`: honoured, or refused with exit 2 and one line naming it (before anything runs)."""
    out = tmp_path / "out"
    code = cli.main(["run", "case2", "--quiet", "--stop-time", "1", "--out", str(out), *extra])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith(f"auvsync: error: {words}"), err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


@pytest.mark.parametrize("extra", [
    ["--engine", "reference", "--output-interval", "0.5", "--format", "csv", "--step", "0.05"],
    ["--engine", "reference", "--jobs", "1"],
    ["--engine", "cosim", "--master", "jacobi", "--fmu-timeout", "0", "--output-interval", "0.5"],
    ["--no-results-csv", "--output-interval", "0.5"],
    ["--no-results-csv", "--plot"],
])
def test_options_that_can_be_honoured_are(extra, tmp_path, capsys, fmu_dir):
    import json

    out = tmp_path / "out"
    fmus = [] if "reference" in extra else ["--fmus", str(fmu_dir)]
    assert cli.main(["run", "line", "--quiet", "--stop-time", "1", "--out", str(out), *fmus, *extra]) == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["engine"] == (extra[1] if extra[0] == "--engine" else "cosim")
    if "--step" in extra:
        assert summary["step_size"] == 0.05 and summary["steps"] == 20
    if "--format" in extra:
        import pandas as pd

        assert len(pd.read_csv(out / "results.csv")) == 3  # t = 0, 0.5, 1
    if "jacobi" in extra:
        assert summary["master"] == "jacobi"
    if "--plot" in extra:  # drawn from the rows kept in memory: no results file, every figure
        assert not (out / "results.parquet").exists()
        assert {"trajectories.png", "speeds.png", "tracking_errors.png"} <= {p.name for p in out.glob("*.png")}
