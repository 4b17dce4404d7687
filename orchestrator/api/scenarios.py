"""A scenario you can change in code and run: [`Scenario`][auvsync.Scenario] and [`load_scenario`][auvsync.load_scenario].

A [`Scenario`][auvsync.Scenario] holds the scenario's TOML document (as a dict) and its
validated form (`Scenario.spec`, what the engines read).
[`Scenario.replace`][auvsync.Scenario.replace] returns a changed copy, validated again exactly as
a TOML file is: a bad value raises the same
`ScenarioError`, naming the field.
"""

from __future__ import annotations

import copy
import json
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..campaign.paths import PathError, get_path, set_path
from ..common.atomic import write_json_atomic
from ..scenario import Scenario as ScenarioSpec
from ..scenario import ScenarioError, builtin_names, builtin_text, parse_scenario
from ..scenario import load_scenario as _load_spec


class Scenario:
    """A validated scenario, as data you can change: built by [`load_scenario`][auvsync.load_scenario] or `from_dict`.

    Attributes:
        name: the scenario's name (a built-in's name, a file's stem).
        origin: where it came from (``built-in:case1``, a file path).
        changes: the paths and tables changed in code by `replace`, in order.
        source: the origin and the changes (``built-in:case1 + replace(network.slot)``), as ``summary.json`` records it.
        spec: the validated scenario the engines run (`auvsync_orchestrator.scenario.Scenario`, a frozen dataclass).

    Examples:
        >>> s = auvsync.load_scenario("case1_acoustic")
        >>> s["network.slot"]
        5.0
        >>> faster = s.replace({"network.slot": 4.0, "experiment.stop_time": 60.0})
        >>> run = auvsync.run(faster)
    """

    def __init__(self, data: Mapping[str, Any], name: str, origin: str = "", changes: tuple = ()):
        self._data = _plain(copy.deepcopy(dict(data)))
        self.name = name
        self.origin = origin
        self.changes = tuple(changes)
        self.source = origin + (f" + replace({', '.join(self.changes)})" if self.changes else "")
        self.spec: ScenarioSpec = parse_scenario(copy.deepcopy(self._data), name, self.source)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], name: str = "scenario", source: str = "") -> Scenario:
        """A scenario from its TOML document given as a dict (the tables as nested dicts); validated.

        Raises:
            ScenarioError: a field is missing, unknown or out of its bounds (the message names it: one
                line per error, in the order of the document; ``err.lines`` holds them).
        """
        return cls(data, name, source or f"dict:{name}")

    @property
    def data(self) -> dict:
        """A copy of the scenario's TOML document (change it and pass it to `from_dict`, or use `replace`)."""
        return copy.deepcopy(self._data)

    @property
    def description(self) -> str:
        """The scenario's one-line description."""
        return self.spec.description

    def __getitem__(self, path: str) -> Any:
        """The value at a dotted path of the document: ``s["network.slot"]``, ``s["vehicles[0].path.R"]``, ``s["vehicles[*].u0"]`` (a list).

        Only what the document says: a key left at its default is absent (KeyError naming it).
        """
        try:
            return copy.deepcopy(get_path(self._data, path))
        except PathError as err:
            raise KeyError(f"{path}: {err}") from None

    def replace(self, changes: Mapping[str, Any] | None = None, /, **tables: Any) -> Scenario:
        """A copy with some values changed, validated as a TOML file is.

        Args:
            changes: values by dotted path, as in a campaign spec: ``{"network.slot": 2.0}``,
                ``{"vehicles[1].path.R": 12.0}``, ``{"vehicles[*].u0": 1.5}`` (every vehicle); a
                missing table on the way is created.
            **tables: top-level tables (or keys) by name; a dict is merged into the table it
                names, key by key and at every depth (``network={"slot": 2.0, "loss": {"p": 0.1}}``),
                anything else replaces the value (``vehicles=[...]``).

        Returns:
            A new [`Scenario`][auvsync.Scenario] (this one is not changed), its ``source`` naming the changes.

        Raises:
            ScenarioError: a changed value is invalid (the same message a TOML file with that
                value gives, one line per error, naming the field: ``network.slot: must be > 0, got -1.0``), or a path
                does not fit the document.
        """
        data = copy.deepcopy(self._data)
        said = []
        for key, value in tables.items():
            data[key] = _merged(data.get(key), value)
            said.append(key)
        for path, value in (changes or {}).items():
            try:
                set_path(data, path, copy.deepcopy(value))
            except PathError as err:
                raise ScenarioError(f"replace {path!r}: {err}") from None
            said.append(path)
        return Scenario(data, self.name, self.origin, tuple(dict.fromkeys(self.changes + tuple(said))))

    def to_json(self, path: str | os.PathLike) -> Path:
        """Write the scenario as JSON: its document, name, origin and changes ([`load_scenario`][auvsync.load_scenario] reads it back); returns the path."""
        kept = {"name": self.name, "origin": self.origin, "changes": list(self.changes), "document": self._data}
        return write_json_atomic(Path(path), kept, indent=1)

    def __eq__(self, other) -> bool:
        return isinstance(other, Scenario) and other._data == self._data and other.name == self.name

    __hash__ = None  # type: ignore[assignment]  # (a document is mutable data: not hashable)

    def __repr__(self) -> str:
        spec = self.spec
        kind = f"fleet of {len(spec.vehicles)}" if spec.fleet else f"{len(spec.vehicles)} vehicle(s)"
        net = f", network {spec.network.mac}" if spec.network is not None and spec.network.mac != "ideal" else ""
        return (f"<Scenario {self.name!r}: {kind}{net}, {spec.experiment.stop_time:g} s in steps of "
                f"{spec.experiment.step_size:g} s; source {self.source}>")


def _plain(value):
    """``value`` with numpy scalars and arrays (a value computed with numpy, given to `Scenario.replace`) as Python
    numbers and lists, at every depth: what TOML and JSON hold."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if type(value).__module__ == "numpy" and hasattr(value, "tolist"):
        return _plain(value.tolist())
    return value


def _merged(old, new):
    """``new`` merged into ``old``: dicts key by key at every depth, anything else replaced."""
    if isinstance(old, dict) and isinstance(new, Mapping):
        out = dict(old)
        for k, v in new.items():
            out[k] = _merged(old.get(k), v)
        return out
    return copy.deepcopy(new)


def load_scenario(name_or_path: str | os.PathLike) -> Scenario:
    """A built-in scenario by name (``auvsync scenarios`` lists them) or a scenario file by path, validated.

    Args:
        name_or_path: a built-in's name (``"case1"``), the path of a TOML file, or of a ``.json``
            file written by [`Scenario.to_json`][auvsync.Scenario.to_json] (or found in a run folder: ``scenario.json``).

    Returns:
        A [`Scenario`][auvsync.Scenario] to change with [`Scenario.replace`][auvsync.Scenario.replace] and run with [`run`][auvsync.run].

    Raises:
        ScenarioError: no such built-in or file, not TOML, or an invalid field (the message names it).
    """
    text = os.fspath(name_or_path)
    path = Path(text)
    if text in builtin_names():
        return Scenario(tomllib.loads(builtin_text(text)), text, f"built-in:{text}")
    if path.suffix == ".json":
        try:
            kept = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            raise ScenarioError(f"scenario file {path} cannot be read as JSON: {err}") from None
        if not isinstance(kept, dict) or not isinstance(kept.get("document"), dict):
            raise ScenarioError(f"{path}: not a scenario written by Scenario.to_json (no 'document' table)")
        return Scenario(kept["document"], str(kept.get("name") or path.stem), str(kept.get("origin") or path),
                        tuple(map(str, kept.get("changes") or ())))
    spec = _load_spec(text)  # every error of a file (missing, binary, not TOML, invalid) said as the CLI says it
    return Scenario(tomllib.loads(path.read_text(encoding="utf-8")), spec.name, spec.source)


def as_spec(scenario) -> tuple:
    """(validated spec, [`Scenario`][auvsync.Scenario] or None) of a built-in name, a path, a [`Scenario`][auvsync.Scenario] or a spec."""
    if isinstance(scenario, Scenario):
        return scenario.spec, scenario
    if isinstance(scenario, ScenarioSpec):
        return scenario, None
    if isinstance(scenario, (str, os.PathLike)):
        doc = load_scenario(scenario)
        return doc.spec, doc
    raise TypeError(f"scenario must be a built-in name, a path or a Scenario, got {type(scenario).__name__}")
