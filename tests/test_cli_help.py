"""The CLI explains itself: help on every argument and command, --version, the exit codes, the scenario table, --show."""

from __future__ import annotations

import argparse
import re
import signal
import tomllib
from pathlib import Path

import pytest

from auvsync_orchestrator import PROJECT_VERSION, cli, commands
from auvsync_orchestrator.common.errors import RunInterrupted
from auvsync_orchestrator.scenario import builtin_names, load_scenario

BUILTIN = Path(cli.__file__).resolve().parent / "scenario" / "builtin"
WALL_TIMES = Path(cli.__file__).resolve().parent / "scenario" / "wall_times.toml"


def _parsers(parser: argparse.ArgumentParser, path: str = "auvsync"):
    """Every (command path, parser) under ``parser``, campaign's subcommands included; asserts each has its one-line help."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                assert helps.get(name) and helps[name].strip(), f"{path} {name}: no one-line help"
                yield from _parsers(sub, f"{path} {name}")


def test_every_command_has_a_help_and_a_description():
    seen = set()
    for path, parser in _parsers(cli._parser()):
        seen.add(path)
        assert parser.description and parser.description.strip(), f"{path}: no description"
    # the walk reaches every command, campaign's included
    assert {"auvsync run", "auvsync scenarios", "auvsync campaign run", "auvsync campaign status",
            "auvsync campaign report", "auvsync export-osp", "auvsync schema"} <= seen, seen
    assert len(seen) >= 13  # auvsync, its 9 commands, campaign run, status, report


def test_every_argument_has_help_with_its_default_and_unit():
    n = 0
    for path, parser in _parsers(cli._parser()):
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                continue
            name = "/".join(action.option_strings) or action.dest
            assert action.help and action.help.strip() and action.help != argparse.SUPPRESS, f"{path} {name}: no help"
            n += 1
            if isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
                continue
            if action.option_strings or action.nargs == "?":  # may be left out: say what happens then
                assert "default" in action.help, f"{path} {name}: the help does not say its default: {action.help!r}"
            if action.type is float:  # every number of seconds says so
                assert "[s]" in action.help, f"{path} {name}: no unit in {action.help!r}"
    assert n > 50  # the options of run, campaign run, ... (a walk that saw nothing would pass)


def test_scenario_and_master_and_engine_are_explained():
    parsers = dict(_parsers(cli._parser()))
    run = {a.dest: a.help for a in parsers["auvsync run"]._actions}
    assert "built-in" in run["scenario"] and "TOML" in run["scenario"]
    assert "gauss-seidel" in run["master"] and "jacobi" in run["master"] and "reference" in run["engine"]
    shown = " ".join(parsers["auvsync run"].format_help().split())  # as printed, %(default)s filled in
    assert "(default: cosim)" in shown and "(default: out/)" in shown, shown
    assert f"default: {commands.DEFAULT_FMU_TIMEOUT:g};" in shown and "%(" not in shown
    for path, parser in parsers.items():
        assert "%(" not in parser.format_help(), path  # every %(default)s is filled in


def test_version(capsys):
    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out == f"auvsync {PROJECT_VERSION}\n"
    assert re.fullmatch(r"\d+\.\d+\.\d+\S*", PROJECT_VERSION)


@pytest.mark.parametrize("argv, epilog", [([], cli.EXIT_CODES), (["run"], cli.RUN_EXIT_CODES)])
def test_the_epilog_names_the_exit_codes(argv, epilog, capsys):
    assert cli.main([*argv, "--help"]) == 0
    out = capsys.readouterr().out
    assert epilog in out  # line for line: the formatter keeps the epilog's lines
    table = out[out.index("exit codes"):]
    for code in ("0", "1", "2"):
        assert re.search(rf"^  {code} ", table, re.M), (code, table)
    # the codes of a run stopped by a signal are those the run returns
    stopped = f"{RunInterrupted(signal.SIGINT).exit_code}, {RunInterrupted(signal.SIGTERM).exit_code}"
    assert stopped == "130, 143" and re.search(rf"^  {stopped} ", table, re.M), table
    assert "--fmu-timeout" in table and "Ctrl-C" in table


def _rows(out: str) -> dict:
    """The table of ``auvsync scenarios``: name -> (vehicles, stop time, wall time or "-", first line of the description)."""
    rows = {}
    for line in out.splitlines():
        m = re.match(r"^(\S+) +(\d+) +(\S+) +(\S+)  (\S.*)$", line)
        if m and m.group(1) != "name":
            rows[m.group(1)] = (int(m.group(2)), float(m.group(3)), m.group(4), m.group(5))
    return rows


def test_scenarios_lists_every_builtin_with_its_numbers(capsys):
    assert cli.main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert max(map(len, out.splitlines())) <= commands.TABLE_WIDTH
    assert out.splitlines()[0].split() == ["name", "vehicles", "sim", "[s]", "wall", "[s]", "description"]
    rows = _rows(out)
    walls = tomllib.loads(WALL_TIMES.read_text())["wall_time_s"]
    assert sorted(rows) == builtin_names() and len(rows) >= 11
    for name, (vehicles, stop_time, wall, first) in rows.items():
        scenario = load_scenario(name)
        assert vehicles == len(scenario.vehicles), name
        assert stop_time == scenario.experiment.stop_time, name
        assert wall == f"{walls[name]:.1f}", name  # measured: the committed file covers every built-in
        assert 0.1 < walls[name] < 3600, (name, walls[name])
        assert scenario.description.startswith(first), name
    # the description column is aligned: every row's text starts in one column
    starts = {line.index(row[3]) for line in out.splitlines() for row in rows.values() if line.endswith(row[3])}
    assert len(starts) == 1, starts
    assert rows["case1"][:2] == (4, 450.0) and rows["line"][:2] == (1, 80.0)


def test_a_scenario_not_measured_shows_a_dash(capsys, monkeypatch):
    import auvsync_orchestrator.scenario as scenario_package

    monkeypatch.setattr(scenario_package, "builtin_wall_times", lambda: {"line": 1.25})
    assert cli.main(["scenarios"]) == 0
    rows = _rows(capsys.readouterr().out)
    assert rows["line"][2] == "1.2" and rows["case1"][2] == "-" and rows["circle"][2] == "-"


def test_the_wall_times_file_says_how_it_was_made():
    text = WALL_TIMES.read_text()
    assert "benchmarks/scenario_times.py" in text and re.search(r"\d{4}-\d\d-\d\d", text) and re.search(r"\d+ CPUs", text)


def test_show_prints_the_builtin_toml_which_check_accepts(tmp_path, capsys):
    assert cli.main(["scenarios", "--show", "line"]) == 0
    out = capsys.readouterr().out
    assert out == (BUILTIN / "line.toml").read_text()
    mine = tmp_path / "my.toml"
    mine.write_text(out)
    assert cli.main(["check", str(mine)]) == 0
    assert f"{mine}: valid; 1 vehicle(s) without synchronisation, 80 s in steps of 0.01 s" in capsys.readouterr().out


@pytest.mark.parametrize("name, suggestion", [("nosuch", None), ("circel", "circle"), ("case_1", "case1")])
def test_show_of_an_unknown_name_is_a_one_line_error(name, suggestion, capsys):
    assert cli.main(["scenarios", "--show", name]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err
    assert len(err.strip().splitlines()) == 1 and err.startswith("auvsync: error: scenarios --show: ")
    assert f"scenario {name!r}: no built-in scenario of that name" in err and "'survey_spline'" in err
    if suggestion is None:
        assert "did you mean" not in err
    else:
        assert f"(did you mean {suggestion!r}?)" in err


def test_a_reader_that_leaves_early_ends_the_command_quietly():
    """``auvsync scenarios | head -1`` with head gone: no BrokenPipeError traceback, exit 141 (128 + SIGPIPE)."""
    import os
    import subprocess
    import sys

    read, write = os.pipe()
    os.close(read)  # the reader has left before the first line
    try:
        done = subprocess.run([str(Path(sys.executable).with_name("auvsync")), "scenarios"], stdout=write, stderr=subprocess.PIPE,
                              text=True, timeout=120)
    finally:
        os.close(write)
    assert "Traceback" not in done.stderr and "BrokenPipe" not in done.stderr, done.stderr
    assert done.returncode == 141, done.stderr
