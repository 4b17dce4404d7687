"""The JSON Schema of a scenario file (`auvsync schema`), from the same pydantic models that load it."""

from __future__ import annotations

import json
import tomllib
from importlib import resources

import pytest
from jsonschema import Draft202012Validator

from auvsync_orchestrator.cli import main
from auvsync_orchestrator.scenario import ScenarioError, builtin_names, json_schema, load_scenario, parse_scenario


@pytest.fixture(scope="module")
def validator():
    schema = json_schema()
    Draft202012Validator.check_schema(schema)
    return Draft202012Validator(schema)


def _builtin(name: str) -> str:
    return (resources.files("auvsync_orchestrator.scenario") / "builtin" / f"{name}.toml").read_text()


def test_the_schema_is_draft_2020_12():
    schema = json_schema()
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["type"] == "object" and schema["additionalProperties"] is False
    assert schema["required"] == ["experiment", "vehicles"]


@pytest.mark.parametrize("name", builtin_names())
def test_every_builtin_validates(validator, name):
    errors = [e.message for e in validator.iter_errors(tomllib.loads(_builtin(name)))]
    assert errors == []


# (what is changed in circle.toml, the message load_scenario gives today, a word of the schema's error)
BAD = {
    "negative radius": ("R = 10.0", "R = -3", "vehicles[0].path.R: must be > 0, got -3.0", "minimum"),
    "unknown key": ("lambda0 = -5.0", "lamda0 = -5.0", "vehicles[0].lamda0: unknown field (did you mean 'lambda0'?)", "Additional"),
    "wrong path type": ('type = "circle"', 'type = "spiral"',
                        "vehicles[0].path.type: unknown value 'spiral' (did you mean one of 'circle', 'polynomial', 'spline'?); "
                        "expected one of ['line', 'circle', 'polynomial', "
                        "'waypoints', 'lawnmower', 'spline', 'lissajous']", "valid"),
    "string for a number": ("R = 10.0", 'R = "10"', "vehicles[0].path.R: must be a number, got '10'", "number"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_file_is_rejected_by_the_schema_and_by_the_loader(validator, tmp_path, case):
    old, new, message, word = BAD[case]
    text = _builtin("circle")
    assert old in text
    text = text.replace(old, new, 1)
    errors = list(validator.iter_errors(tomllib.loads(text)))
    assert errors, f"the schema accepts {new!r}"
    assert any(word in str(e.message) or any(word in str(c.message) for c in e.context) for e in errors), [e.message for e in errors]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(path))
    assert str(err.value) == message


def test_the_loader_and_the_schema_agree_on_bounds(validator):
    """A few bounds the schema states are the loader's: a probability in [0, 1], a seed in 32 bits, F_max > 0."""
    base = tomllib.loads(_builtin("case1_acoustic"))
    base["network"]["loss"] = {"model": "gilbert_elliott", "p_gb": 1.5}
    assert list(validator.iter_errors(base))
    base["network"]["loss"] = {"model": "gilbert_elliott", "p_gb": 0.5}
    base["network"]["seed"] = 2**31
    assert list(validator.iter_errors(base))
    base["network"]["seed"] = 2**31 - 1
    base["vehicle_model"] = {"limits": {"F_max": 0.0}}
    assert list(validator.iter_errors(base))
    base["vehicle_model"] = {"limits": {"F_max": 8.6}}
    assert not list(validator.iter_errors(base))


def test_the_cli_prints_the_schema(capsys, tmp_path):
    assert main(["schema"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == json_schema()
    out = tmp_path / "scenario.schema.json"
    assert main(["schema", "--out", str(out)]) == 0
    assert json.loads(out.read_text()) == printed


def _field(schema: dict, table: str, key: str) -> dict:
    return schema["$defs"][table]["properties"][key]


@pytest.mark.parametrize(("table", "key", "unit"), [
    ("NetworkTable", "bit_rate", "[bit/s]"),
    ("GilbertElliottLoss", "p_gb", "in [0, 1]"),
    ("LawnmowerPath", "lane_spacing", "[m]"),
    ("Controller", "current_compensation", '"feedforward"'),
    ("Limits", "tau_F", "[s]"),
    ("GaussMarkovCurrent", "mu", "[1/s]"),
    ("Vehicle", "psi0", "[rad]"),
])
def test_fields_carry_descriptions_with_units(table, key, unit):
    described = _field(json_schema(), table, key)
    assert unit in described["description"], described


def test_every_field_has_a_description():
    schema = json_schema()
    missing = [f"{name}.{key}" for name, table in schema["$defs"].items() for key, prop in table.get("properties", {}).items()
               if not prop.get("description")]
    missing += [key for key, prop in schema["properties"].items() if not prop.get("description")]
    assert missing == []


def test_bounds_are_in_the_schema():
    schema = json_schema()
    assert _field(schema, "CirclePath", "R")["exclusiveMinimum"] == 0
    p = _field(schema, "BernoulliLoss", "p")
    assert (p["minimum"], p["maximum"]) == (0, 1)
    assert _field(schema, "NetworkTable", "seed")["maximum"] == 2**31 - 1
    assert _field(schema, "CirclePath", "direction")["enum"] == [1, -1]


# keys of another variant of a union (current model, loss model) are named as such, by the loader and the schema alike
VARIANT_KEYS = [
    ({"environment": {"current": {"speed": 0.2, "mu": 0.02}}}, 'environment.current.mu: only used with model = "gauss_markov"'),
    ({"network": {"loss": {"p": 0.2}}}, 'network.loss.p: only used with model = "bernoulli"'),
    ({"network": {"loss": {"model": "bernoulli", "p_gb": 0.2}}}, 'network.loss.p_gb: only used with model = "gilbert_elliott"'),
    ({"network": {"loss": {"model": "radio"}}},
     "network.loss.model: unknown value 'radio' (did you mean 'range'?); expected one of ['none', 'bernoulli', 'gilbert_elliott', 'range']"),
    ({"environment": {"current": {"model": "gauss_markov", "speed": 0.2, "mu": 0.02, "sigma": 0.0, "speed_max": 0.1}}},
     "environment.current.speed_max: must be >= speed = 0.2, got 0.1"),
]


@pytest.mark.parametrize(("change", "message"), VARIANT_KEYS)
def test_keys_of_another_variant(validator, change, message):
    data = tomllib.loads(_builtin("case1_acoustic"))
    for table, value in change.items():
        data[table] = {**data.get(table, {}), **value}
    with pytest.raises(ScenarioError) as err:
        parse_scenario(data, "x")
    assert str(err.value) == message
    if "speed_max" not in message:  # (speed_min <= speed <= speed_max is the loader's alone)
        assert list(validator.iter_errors(data))
