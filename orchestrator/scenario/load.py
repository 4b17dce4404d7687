"""Loading a scenario: a built-in by name or a TOML file by path, validated and built.

:func:`parse_scenario` validates a TOML document (a dict) against
:class:`~.models.ScenarioFile` and builds the :class:`~.spec.Scenario`; every
error is one :class:`~.errors.ScenarioError` line naming the field.  Nothing in a
scenario is evaluated as code.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from pydantic import ValidationError

from .build import build
from .errors import ScenarioError, did_you_mean, show, translate
from .models import ScenarioFile
from .spec import Scenario

#: Largest scenario file read [bytes]: the biggest fleets are a few hundred kB.
MAX_SCENARIO_BYTES = 16 * 1024 * 1024


def parse_scenario(data: dict, name: str, source: str = "") -> Scenario:
    """Validate a scenario given as a TOML document (a dict)."""
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario: must be a table, got {type(data).__name__} {show(data)}")
    vehicles, network = data.get("vehicles"), data.get("network")
    context = {"n": len(vehicles) if isinstance(vehicles, list) else 0,
               "topology": isinstance(network, dict) and "topology" in network}
    try:
        f = ScenarioFile.model_validate(data, context=context)
    except ValidationError as err:
        raise translate(err, ScenarioFile, data) from None
    return build(f, name, source)


def builtin_names() -> list:
    """The names of the built-in scenarios, sorted (``auvsync scenarios`` describes each)."""
    folder = resources.files("auvsync_orchestrator.scenario") / "builtin"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def builtin_text(name: str) -> str:
    """The TOML text of the built-in scenario ``name``, exactly as shipped; a ScenarioError (with a suggestion) for another name."""
    names = builtin_names()
    if name not in names:
        raise ScenarioError(f"scenario {name!r}: no built-in scenario of that name{did_you_mean(name, names)}; built-in: {names}")
    return (resources.files("auvsync_orchestrator.scenario") / "builtin" / f"{name}.toml").read_text(encoding="utf-8")


def builtin_wall_times() -> dict:
    """The typical wall time [s] of each built-in scenario's ``auvsync run``, as measured into ``wall_times.toml``.

    ``benchmarks/scenario_times.py`` measures them (its comment says when, how and on
    how many CPUs); a scenario it did not measure, or a file that is missing or
    unreadable, has no entry.
    """
    try:
        data = tomllib.loads((resources.files("auvsync_orchestrator.scenario") / "wall_times.toml").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    times = data.get("wall_time_s")
    if not isinstance(times, dict):
        return {}
    return {name: float(t) for name, t in times.items()
            if isinstance(t, (int, float)) and not isinstance(t, bool) and t >= 0}


def load_scenario(name_or_path: str) -> Scenario:
    """Load a built-in scenario by name, or a TOML file by path."""
    path = Path(name_or_path)
    if name_or_path in builtin_names():
        text = builtin_text(name_or_path)
        source = f"built-in:{name_or_path}"
        name = name_or_path
    elif path.suffix == ".toml" and not path.exists() and path.stem in builtin_names():
        raise ScenarioError(f"scenario file {path} does not exist; {path.stem!r} is a built-in scenario: give its name "
                            f"without .toml ({path.stem}), or write its file first with "
                            f"`auvsync scenarios --show {path.stem} > {path}`")
    elif path.suffix == ".toml" or path.exists():
        text = _read_scenario_file(path)
        source = str(path)
        name = path.stem
    else:
        extra = did_you_mean(name_or_path, builtin_names())
        raise ScenarioError(f"scenario {name_or_path!r}: no built-in scenario of that name{extra} and no such file; built-in: {builtin_names()}")
    try:
        data = tomllib.loads(text)
    except ValueError as err:  # TOMLDecodeError, or an integer of more than 4300 digits
        raise ScenarioError(f"{source}: not valid TOML: {' '.join(str(err).split())}") from None
    except RecursionError:
        raise ScenarioError(f"{source}: not valid TOML for a scenario: nested too deeply") from None
    return parse_scenario(data, name, source)


def _read_scenario_file(path: Path) -> str:
    """The text of a scenario file, or a ScenarioError saying what the file is not."""
    if path.is_dir():
        raise ScenarioError(f"scenario file {path} is a folder, not a file")
    if not path.is_file():
        raise ScenarioError(f"scenario file {path} does not exist" if not path.exists() else f"scenario file {path} is not a regular file")
    try:
        size = path.stat().st_size
        if size > MAX_SCENARIO_BYTES:
            raise ScenarioError(f"scenario file {path}: {size} bytes, too large for a scenario (at most {MAX_SCENARIO_BYTES})")
        data = path.read_bytes()
    except OSError as err:
        raise ScenarioError(f"scenario file {path} cannot be read: {err.strerror or err}") from None
    if b"\x00" in data:
        raise ScenarioError(f"{path}: a binary file (it holds NUL bytes), not a TOML scenario")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ScenarioError(f"{path}: not UTF-8 text (byte 0x{data[err.start]:02x} at offset {err.start}), so not a TOML scenario") from None
