"""Bad options and unusable folders: one line naming the option, exit 2 (or 1 for a failed validation), never a traceback."""

from __future__ import annotations

import pytest

from orchestrator import cli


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
