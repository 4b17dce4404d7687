"""Every error of a scenario file at once, in the file's order, each naming its table; a key at the wrong level
says where it belongs."""

from __future__ import annotations

import tomllib

import pytest

from auvsync_orchestrator import cli
from auvsync_orchestrator.scenario import ScenarioError, builtin_text, parse_scenario
from auvsync_orchestrator.scenario.errors import MAX_ERRORS
from auvsync_orchestrator.scenario.models import ScenarioFile
from auvsync_orchestrator.scenario.placement import belongs_in

#: the README's first-scenario lines pasted at the top of line.toml, a misspelt gain and a speed given as a word
PASTED = '''stop_time = 60.0
u_d = 2.0
chi = 0.5236
'''


def _line(*, top: str = "", gains: str = "", vehicle: str = "") -> str:
    text = top + builtin_text("line")
    text = text.replace("k4 = 1.0              # 1/s\n", "k4 = 1.0\n" + gains)
    return text.replace("u_d = 1.5             # m/s, constant desired surge speed\n", vehicle or "u_d = 1.5\n")


def _errors(text: str) -> list:
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(tomllib.loads(text), "t")
    assert str(caught.value) == "\n".join(caught.value.lines)
    return caught.value.lines


def test_every_error_is_listed_in_file_order():
    lines = _errors(_line(top=PASTED, gains="kk2 = 1.0\n", vehicle='u_d = "fast"\n'))
    assert lines == [
        "stop_time: unknown field here; it belongs in [experiment]",
        "u_d: unknown field here; it belongs in [[vehicles]]",
        "chi: unknown field here; it belongs in [vehicles.path] (for 'line')",
        "gains.kk2: unknown field (did you mean 'k2'?)",
        "vehicles[0].u_d: must be a number, got 'fast'",
    ], lines


def test_a_key_of_another_variant_says_which():
    text = _line().replace('type = "line"\n', 'type = "line"\nR = 3.0\n')
    assert _errors(text) == ["vehicles[0].path.R: unknown field for 'line'; it belongs in [vehicles.path] (for 'circle')"]


def test_the_first_error_alone_is_what_a_single_error_file_says():
    assert _errors(_line(gains="kk2 = 1.0\n")) == ["gains.kk2: unknown field (did you mean 'k2'?)"]


def test_the_list_stops_at_its_stated_length():
    many = "".join(f"bad_{k:03d} = 1\n" for k in range(MAX_ERRORS + 7))
    lines = _errors(_line(gains=many))
    assert len(lines) == MAX_ERRORS + 1
    assert lines[0].startswith("gains.bad_000:") and lines[MAX_ERRORS - 1].startswith(f"gains.bad_{MAX_ERRORS - 1:03d}:")
    assert lines[-1] == f"... and 7 more error(s) (the first {MAX_ERRORS} shown)"


def test_a_key_known_in_several_tables_names_each_and_not_its_own():
    assert belongs_in(ScenarioFile, "stop_time", ScenarioFile) == "[experiment]"
    assert belongs_in(ScenarioFile, "R", ScenarioFile).startswith("[vehicles.path] (for 'circle'")
    assert belongs_in(ScenarioFile, "no_such_key_anywhere", ScenarioFile) == ""
    assert belongs_in(ScenarioFile, "description", None) == "the top level of the file"


@pytest.mark.parametrize("command", ["check", "run"])
def test_check_and_run_print_one_line_per_error_and_exit_2(command, tmp_path, capsys):
    path = tmp_path / "pasted.toml"
    path.write_text(_line(top=PASTED, gains="kk2 = 1.0\n", vehicle='u_d = "fast"\n'))
    argv = [command, str(path)] + (["--quiet", "--engine", "reference", "--out", str(tmp_path / "out")] if command == "run" else [])
    assert cli.main(argv) == 2
    printed = capsys.readouterr()
    err = printed.err.strip().splitlines()
    assert len(err) == 5 and all(line.startswith("auvsync: error: ") for line in err), err
    assert err[0] == "auvsync: error: stop_time: unknown field here; it belongs in [experiment]"
    assert err[-1] == "auvsync: error: vehicles[0].u_d: must be a number, got 'fast'"
    assert printed.out == "" and not (tmp_path / "out").exists()


def test_the_api_lists_every_error_of_a_replace_too():
    import auvsync

    with pytest.raises(ScenarioError) as caught:
        auvsync.load_scenario("line").replace({"experiment.step_size": -1.0, "gains.k1": "fast"})
    assert caught.value.lines == ["experiment.step_size: must be > 0, got -1.0", "gains.k1: must be a number, got 'fast'"]


def test_a_fleet_of_bad_vehicles_gets_the_first_errors_and_a_count_of_the_rest():
    data = tomllib.loads(builtin_text("line"))
    vehicle = data["vehicles"][0]
    data["vehicles"] = [dict(vehicle, u_d="fast", name=f"a{k}", bogus=1) for k in range(500)]
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(data, "fleet")
    lines = caught.value.lines
    assert lines[:2] == ["vehicles[0].u_d: must be a number, got 'fast'", "vehicles[0].bogus: unknown field"]
    assert lines[MAX_ERRORS - 1] == f"vehicles[{MAX_ERRORS // 2 - 1}].bogus: unknown field"
    assert lines[-1] == f"... and {2 * 500 - MAX_ERRORS} more error(s) (the first {MAX_ERRORS} shown)"
