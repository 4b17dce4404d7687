"""The small things a newcomer meets in the second hour: help, a mistyped command, a built-in's name as a file, the
report's default folder, the option errors, the deprecated --no-results-csv, the actuators note, and the packaging
and Makefile lines around them."""

from __future__ import annotations

import os
import re
import tomllib
from pathlib import Path

import pytest

from auvsync_orchestrator import cli
from auvsync_orchestrator.api.options import RunOptions, bad_horizon
from auvsync_orchestrator.report.command import last_run
from auvsync_orchestrator.scenario import load_scenario
from auvsync_orchestrator.scenario.preflight import analyse

ROOT = Path(__file__).resolve().parents[1]


def test_help_command_prints_a_commands_help(capsys):
    assert cli.main(["help", "run"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: auvsync run") and "--no-results-file" in out
    assert cli.main(["help"]) == 0 and "commands:" in capsys.readouterr().out
    assert cli.main(["help", "campaign", "run"]) == 0 and capsys.readouterr().out.startswith("usage: auvsync campaign run")
    assert cli.main(["help", "runn"]) == 2
    assert "auvsync: error: help: unknown command 'runn' (did you mean 'run'?)" in capsys.readouterr().err


@pytest.mark.parametrize("word, hint", [("runn", " (did you mean 'run'?)"), ("reprot", " (did you mean 'report'?)"),
                                         ("xyzzy", "; the commands: build, validate, run")])
def test_a_mistyped_command_gets_a_suggestion(word, hint, capsys):
    assert cli.main([word, "circle"]) == 2
    err = capsys.readouterr().err
    assert f"auvsync: error: unknown command {word!r}{hint}" in err, err
    assert cli.main(["--help", word]) == 0  # (an option first: argparse's own, as before)
    capsys.readouterr()


def test_a_builtin_name_given_as_a_file_says_it_is_a_builtin(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["check", "circle.toml"]) == 2
    err = capsys.readouterr().err
    assert "circle.toml does not exist; 'circle' is a built-in scenario" in err and "auvsync check" not in err
    assert "auvsync scenarios --show circle > circle.toml" in err and len(err.strip().splitlines()) == 1
    assert cli.main(["check", "mine.toml"]) == 2
    assert "built-in" not in capsys.readouterr().err  # not a built-in's name: the plain message


def _fake_run(folder: Path, mtime: int) -> Path:
    folder.mkdir(parents=True)
    (folder / "summary.json").write_text("{}")
    os.utime(folder / "summary.json", ns=(mtime, mtime))
    return folder


def test_the_last_run_is_the_newest_summary_among_out_and_runs(tmp_path):
    assert last_run(tmp_path) is None
    _fake_run(tmp_path / "out", 10**18)
    assert last_run(tmp_path) == tmp_path / "out"
    newest = _fake_run(tmp_path / "runs" / "circle-20260101-120000", 3 * 10**18)
    _fake_run(tmp_path / "out" / "mine", 2 * 10**18)
    (tmp_path / "runs" / "empty").mkdir()  # no summary.json: not a run
    assert last_run(tmp_path) == newest


def test_report_without_a_folder_reports_the_last_run(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["report"]) == 2
    assert "no RUN_DIR given and no run here" in capsys.readouterr().err
    assert cli.main(["run", "line", "--engine", "reference", "--stop-time", "2", "--quiet", "--out", "out/mine"]) == 0
    capsys.readouterr()
    assert cli.main(["report"]) == 0
    assert capsys.readouterr().out.strip() == str(Path("out/mine/report.html"))
    assert (tmp_path / "out" / "mine" / "report.html").stat().st_size > 10_000
    assert cli.main(["report", "no_such_run"]) == 2
    err = capsys.readouterr().err
    assert "no_such_run: no such folder (it does not exist)" in err and "not a folder" not in err


def test_a_step_that_does_not_divide_the_stop_time_names_step_and_a_valid_one(tmp_path, capsys):
    code = cli.main(["run", "line", "--engine", "reference", "--quiet", "--step", "0.03", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "--step 0.03 s" in err, err
    (valid,) = re.findall(r"--step ([0-9.e-]+) \(", err)
    steps = 80.0 / float(valid)  # line.toml: 80 s
    assert abs(steps - round(steps)) < 1e-9 and abs(float(valid) - 0.03) < 0.0021, err
    assert bad_horizon(load_scenario("line"), RunOptions(step_size=float(valid)), cli=True) is None


@pytest.mark.parametrize("extra, words", [(["--jobs", "9"], "--jobs must be a whole number from 2"),
                                          (["--jobs", "2"], "--jobs runs the gauss-seidel master only, not experiment.master jacobi")])
def test_no_preflight_findings_before_a_refusal(extra, words, tmp_path, capsys):
    """A scenario whose pre-flight check says something, refused for its options: the refusal alone, nothing in --out."""
    from auvsync_orchestrator.scenario import builtin_text

    path = tmp_path / "jacobi.toml"
    path.write_text(builtin_text("case2").replace('master = "gauss-seidel"', 'master = "jacobi"', 1))
    out = tmp_path / "o"
    assert cli.main(["check", str(path)]) == 0 and "preflight:" in capsys.readouterr().out  # (it has findings)
    code = cli.main(["run", str(path), "--quiet", "--stop-time", "1", "--out", str(out), *extra])
    printed = capsys.readouterr()
    assert code == 2 and printed.out == "" and printed.err.startswith(f"auvsync: error: {words}"), printed
    assert len(printed.err.strip().splitlines()) == 1 and not any(out.iterdir() if out.exists() else [])


def test_no_results_csv_is_a_deprecated_alias_that_warns(tmp_path, capsys):
    assert cli.main(["help", "run"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--no-results-file write no results file (neither results.parquet/ nor results.csv)" in text
    assert "--no-results-csv deprecated spelling of --no-results-file" in text
    for flag, warns in (("--no-results-csv", True), ("--no-results-file", False)):
        out = tmp_path / flag
        assert cli.main(["run", "line", "--engine", "reference", "--stop-time", "1", "--quiet", flag, "--out", str(out)]) == 0
        err = capsys.readouterr().err
        assert ("--no-results-csv is deprecated, use --no-results-file" in err) is warns, err
        assert (out / "summary.json").exists() and not (out / "results.parquet").exists() and not (out / "results.csv").exists()


def test_the_ideal_actuators_note_is_short():
    for name in ("case1", "line", "circle"):
        (note,) = [f for f in analyse(load_scenario(name)) if f.kind == "actuators"]
        assert len(note.message) <= 150, (name, len(note.message), note.message)  # (it was 300 characters)
        assert "ideal actuators" in note.message and "REMUS100" in note.message


def test_packaging_has_no_deprecated_license_and_lists_the_builtin_folder():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert project["project"]["license"] == "MIT"
    assert "auvsync_orchestrator.scenario.builtin" in project["tool"]["setuptools"]["packages"]
    assert project["tool"]["setuptools"]["package-data"]["auvsync_orchestrator.scenario.builtin"] == ["*.toml"]
    shipped = sorted(p.name for p in (ROOT / "orchestrator" / "scenario" / "builtin").glob("*.toml"))
    assert "circle.toml" in shipped and "case1.toml" in shipped


def test_make_demo_ends_with_the_activation_hint_and_system_deps_says_what_it_installs():
    text = (ROOT / "Makefile").read_text()
    demo = text[text.index("\ndemo:"):text.index("\ntest:")]
    recipe = [line for line in demo.splitlines()[2:] if line.startswith("\t")]  # (the target's own lines)
    assert "activate" in recipe[-1]
    deps = text[text.index("\nsystem-deps:"):text.index("\nfmus:")]
    assert deps.index("as root") < deps.index("apt-get update")


def test_readme_fmi3_line_and_the_two_default_folders(capsys):
    readme = (ROOT / "README.md").read_text()
    assert "three FMUs" not in readme and "`--vehicles N` adds the sync FMU" in readme
    assert "runs/circle-<time>/" in readme and "the CLI's --out is out/" in readme
    assert cli.main(["help", "run"]) == 0
    assert "auvsync.run from Python keeps every run instead, in runs/<name>-<time>/" in " ".join(capsys.readouterr().out.split())
    import auvsync

    assert "``auvsync run`` writes into ``out/``" in auvsync.__doc__
