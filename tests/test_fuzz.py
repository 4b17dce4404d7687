"""Fuzzed scenario files: every outcome is exit 0, 1 or 2 with one line per error, never a traceback.

Scenario documents are generated from the documented format (experiment,
vehicle model, gains, controller, vehicles with line/circle/polynomial paths,
sync with edges or an adjacency matrix, formation phases), then mutated:
values of the wrong type, out of range or non-finite, integers too large for
a float, unicode, missing and unknown fields, huge fleets, deep nesting; and
at the byte level: flipped, inserted and dropped bytes, random binary, bad
UTF-8, truncation.  Each file goes through ``auvsync check`` in-process
(``auvsync_orchestrator.cli.main``); a share of them through ``export-ssp`` and,
with horizons of a few steps, ``auvsync run``; a handful through a real
``auvsync`` subprocess.  The TOML writer of the campaigns (each run's
scenario file) must give back what ``tomllib`` read, emoji included.

Every rejection must name its field - the path before the first ': ' must
lead into the document (``vehicles[2].path.R``; its last part may be the
missing one) - or say what the file is not (not valid TOML, not UTF-8 text,
a binary file).

Profiles: ``ci`` (the default; derandomised, so a fixed seed) runs about
1,300 examples in all (``make fuzz``, which CI runs after ``make test``);
``AUVSYNC_FUZZ=quick`` (``make test``) a tenth as many and ``short`` a fifth, derandomised too;
``AUVSYNC_FUZZ=nightly`` runs 25 times as many, with a random seed.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from auvsync_orchestrator import cli
from auvsync_orchestrator.scenario.errors import MAX_ERRORS
from auvsync_orchestrator.scenario.models.base import MAX_VEHICLES

PROFILE = os.environ.get("AUVSYNC_FUZZ", "ci")
SCALE = {"nightly": 25, "short": 0.2, "quick": 0.1}.get(PROFILE, 1)
COMMON = dict(deadline=None, database=None, derandomize=PROFILE != "nightly",
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much])
ROOT = Path(__file__).resolve().parent.parent

# --- documents from the documented format -------------------------------------------------

finite = st.floats(-50.0, 50.0, allow_nan=False)
positive = st.floats(0.05, 20.0)


def _path():
    line = st.fixed_dictionaries({"type": st.just("line")}, optional={"x0": finite, "y0": finite, "chi": finite, "offset": finite})
    circle = st.fixed_dictionaries({"type": st.just("circle"), "R": positive},
                                   optional={"x_c": finite, "y_c": finite, "direction": st.sampled_from([1, -1]), "theta0": finite})
    small = st.lists(st.floats(-0.01, 0.01), max_size=3)
    poly = st.fixed_dictionaries({"type": st.just("polynomial"),
                                  "a": st.tuples(finite, st.floats(0.5, 2.0), small).map(lambda c: [c[0], c[1], *c[2]]),
                                  "b": st.tuples(finite, st.floats(-1.0, 1.0), small).map(lambda c: [c[0], c[1], *c[2]])})
    return st.one_of(line, circle, poly)


def _vehicle(fleet: bool):
    required = {"x0": finite, "y0": finite, "psi0": st.floats(-3.0, 3.0), "u0": st.floats(0.2, 2.0), "path": _path()}
    optional = {"v0": st.floats(-0.5, 0.5), "r0": st.floats(-0.5, 0.5), "lambda0": finite, "u_d": st.floats(0.2, 2.0)}
    if fleet:
        required["speed_band"] = st.just([0.5, 1.5])
        optional.update(rho=st.floats(0.5, 20.0), formation_offset=finite)
    return st.fixed_dictionaries(required, optional=optional)


@st.composite
def documents(draw, max_vehicles=4):
    n = draw(st.integers(1, max_vehicles))
    fleet = n >= 2 and draw(st.booleans())
    doc = {"experiment": draw(st.fixed_dictionaries({"stop_time": st.floats(0.1, 100.0)},
                                                     optional={"step_size": st.sampled_from([0.01, 0.02, 0.05]),
                                                               "master": st.sampled_from(["gauss-seidel", "jacobi"])}))}
    if draw(st.booleans()):
        doc["description"] = draw(st.text(max_size=20))
    if draw(st.booleans()):
        doc["gains"] = draw(st.fixed_dictionaries({}, optional={k: st.floats(0.1, 5.0) for k in ("k0", "k1", "k2", "k3", "k4")}))
    if draw(st.booleans()):
        doc["controller"] = {"speed_reference": draw(st.sampled_from(["surge", "total"]))}
    if draw(st.booleans()):
        doc["vehicle_model"] = {"parameter_set": "REMUS100_PRESTERO2001"}
    doc["vehicles"] = [draw(_vehicle(fleet)) for _ in range(n)]
    if fleet:
        if draw(st.booleans()):
            doc["sync"] = {"edges": [[i, i + 1] for i in range(1, n)]}
        else:
            doc["sync"] = {"adjacency": [[1.0 if abs(i - j) == 1 else 0.0 for j in range(n)] for i in range(n)]}
        if draw(st.booleans()):
            doc["formation"] = [{"t_start": 0.0, "offsets": [0.0] * n}, {"t_start": 5.0, "offsets": [float(i) for i in range(n)], "transition": 2.0}]
    return doc


# --- mutations ------------------------------------------------------------------------------

EVIL = st.one_of(
    st.just(math.inf), st.just(-math.inf), st.just(math.nan), st.just(10**400), st.just(-(10**30)), st.just(1e308),
    st.just(0), st.just(-1), st.just(0.0), st.just(True), st.just(""), st.just([]), st.just({}),
    st.just([[[[[[1]]]]]]), st.just({"a": {"b": {"c": 1}}}),
    st.text(max_size=12), st.text(alphabet=st.characters(min_codepoint=0x80, max_codepoint=0x10FFFF, exclude_categories=("Cs",)), max_size=8),
    st.integers(), st.floats(), st.lists(st.floats(), max_size=6), st.lists(st.integers(-3, 10), max_size=4),
    st.dates(), st.booleans(),
)


def _locations(doc, prefix=()):
    """Every (container, key) in the document, depth first (without recursion: a "deep" mutation nests 200 levels)."""
    out = []
    stack = [(doc, prefix)]
    while stack:
        container, where = stack.pop()
        items = list(container.items() if isinstance(container, dict) else enumerate(container))
        children = []
        for k, v in items:
            out.append((container, k, where + (k,)))
            if isinstance(v, (dict, list)):
                children.append((v, where + (k,)))
        stack.extend(reversed(children))
    return out


@st.composite
def mutated(draw):
    doc = draw(documents())
    for _ in range(draw(st.integers(1, 3))):
        spots = _locations(doc)
        kind = draw(st.sampled_from(["replace", "replace", "replace", "delete", "unknown", "huge_fleet", "deep"]))
        if kind == "huge_fleet":
            if not (isinstance(doc.get("vehicles"), list) and doc["vehicles"]):
                continue
            n = draw(st.sampled_from([50, 300, MAX_VEHICLES + 1]))  # (a fleet at the bound itself: tests/test_bounds.py)
            doc["vehicles"] = [doc["vehicles"][0]] * n
            if "sync" in doc:
                doc["sync"] = {"edges": [[i, i + 1] for i in range(1, n)]}
            continue
        container, key, _ = draw(st.sampled_from(spots))
        if kind == "replace":
            container[key] = draw(EVIL)
        elif kind == "delete":
            if isinstance(container, dict):
                del container[key]
            else:
                container.pop(key)
        elif kind == "unknown" and isinstance(container[key], dict):
            container[key][draw(st.sampled_from(["stop_tme", "Rr", "bogus", "ü", "x" * 200]))] = 1.0
        elif kind == "deep":
            value = 1
            for _ in range(draw(st.sampled_from([10, 200]))):
                value = [value]
            container[key] = value
    return doc


def _toml(doc) -> bytes:
    return tomli_w.dumps(doc).encode()


@st.composite
def mutated_bytes(draw):
    data = bytearray(_toml(draw(documents())))
    kind = draw(st.sampled_from(["flip", "insert", "drop", "truncate", "binary", "bad_utf8", "deep_array", "deep_inline", "nul"]))
    if kind == "flip" and data:
        for _ in range(draw(st.integers(1, 8))):
            i = draw(st.integers(0, len(data) - 1))
            data[i] = draw(st.integers(0, 255))
    elif kind == "insert":
        i = draw(st.integers(0, len(data)))
        data[i:i] = draw(st.binary(min_size=1, max_size=16))
    elif kind == "drop" and data:
        i = draw(st.integers(0, len(data) - 1))
        del data[i:i + draw(st.integers(1, 40))]
    elif kind == "truncate":
        data = data[:draw(st.integers(0, len(data)))]
    elif kind == "binary":
        data = bytearray(draw(st.binary(min_size=0, max_size=2000)))
    elif kind == "bad_utf8":
        i = draw(st.integers(0, len(data)))
        data[i:i] = draw(st.sampled_from([b"\xff", b"\xc3\x28", b"\xe2\x82", b"\xed\xa0\x80", b"\xf0\x28\x8c\xbc"]))
    elif kind == "deep_array":
        depth = draw(st.sampled_from([50, 5000, 100_000]))
        data += b"\nextra = " + b"[" * depth + b"]" * depth + b"\n"
    elif kind == "deep_inline":
        depth = draw(st.sampled_from([50, 5000]))
        data = b"experiment = " + b"{a = " * depth + b"1" + b"}" * depth + b"\n" + data
    elif kind == "nul":
        data.insert(draw(st.integers(0, len(data))), 0)
    return bytes(data)


# --- the oracle -----------------------------------------------------------------------------

FILE_LEVEL = re.compile(r"(not valid TOML|not UTF-8 text|a binary file|too large for a scenario|nested too deeply)")
TRACEBACK = re.compile(r"Traceback \(most recent call last\)|^\w+Error: ", re.MULTILINE)


def _resolves(doc, where: str) -> bool:
    """True when the dotted path leads into the document (its last part may be missing: that is the error)."""
    if where in ("scenario", "vehicles[*].speed_band"):
        return True
    parts = re.findall(r"[^.\[\]]+|\[\d+\]|\[\*\]", where)
    node = doc
    for n, part in enumerate(parts):
        last = n == len(parts) - 1
        if part.startswith("["):
            if part == "[*]":
                return isinstance(node, list)
            i = int(part[1:-1])
            if not isinstance(node, list) or i >= len(node):
                return False
            node = node[i]
        else:
            if not isinstance(node, dict):
                return False
            if part not in node:
                key = next((k for k in node if isinstance(k, str) and len(k) > 60 and part.endswith("...") and k.startswith(part[:-3])), None)
                if key is None:
                    return last
                part = key
            node = node[part]
    return True


def _call(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(argv)
    return code, out.getvalue(), err.getvalue()


def _judge(code, out, err, data: bytes, allowed=(0, 2)):
    event(f"exit {code}")
    assert code in allowed, (code, err)
    assert not TRACEBACK.search(err), err
    if code == 0:
        return
    lines = err.strip().splitlines()
    if code == 1:  # a run that failed: the error, then where the results so far are
        assert lines[0].startswith("auvsync: run failed: ") and "summary (status: failed)" in lines[-1], err
        return
    assert 1 <= len(lines) <= MAX_ERRORS + 1, err  # every error of the file, one a line, the list bounded
    for message in lines:
        assert message.startswith("auvsync: error: "), message
    message = lines[0]
    text = message[len("auvsync: error: "):]
    if FILE_LEVEL.search(text):
        assert len(lines) == 1, err  # a file that is not a scenario at all: that one line
        return
    try:
        doc = tomllib.loads(data.decode())
    except (ValueError, RecursionError):
        pytest.fail(f"the file is not a valid TOML document, yet the message does not say so: {message}")
    for message in lines[:MAX_ERRORS]:
        where = message[len("auvsync: error: "):].split(": ", 1)[0]
        assert _resolves(doc, where), f"the message names no field of the document: {message}"


def _write(tmp_path_factory, data: bytes) -> Path:
    path = tmp_path_factory.mktemp("fuzz") / "scenario.toml"
    path.write_bytes(data)
    return path


# --- the tests ------------------------------------------------------------------------------

@settings(max_examples=max(1, int(450 * SCALE)), **COMMON)
@given(doc=mutated())
def test_check_mutated_documents(doc, tmp_path_factory):
    data = _toml(doc)
    path = _write(tmp_path_factory, data)
    code, out, err = _call(["check", str(path)])
    _judge(code, out, err, data)


@settings(max_examples=max(1, int(450 * SCALE)), **COMMON)
@given(data=mutated_bytes())
def test_check_mutated_bytes(data, tmp_path_factory):
    path = _write(tmp_path_factory, data)
    code, out, err = _call(["check", str(path)])
    _judge(code, out, err, data)


@settings(max_examples=max(1, int(300 * SCALE)), **COMMON)
@given(doc=documents())
def test_check_accepts_what_the_format_documents(doc, tmp_path_factory):
    """Generated from the documented format without mutation: always accepted."""
    data = _toml(doc)
    code, out, err = _call(["check", str(_write(tmp_path_factory, data))])
    _judge(code, out, err, data)
    assert code == 0, err


@settings(max_examples=max(1, int(40 * SCALE)), **COMMON)
@given(doc=st.one_of(mutated(), documents(max_vehicles=1)))
def test_export_ssp_of_fuzzed_scenarios(doc, tmp_path_factory, fmu_dir):
    vehicles = doc.get("vehicles")
    if isinstance(vehicles, list) and isinstance(doc.get("sync"), dict) and len(vehicles) not in (3, 4):
        doc.pop("sync")  # keep to the sync FMUs built for the session (3 and 4 vehicles)
        doc.pop("formation", None)
    data = _toml(doc)
    path = _write(tmp_path_factory, data)
    code, out, err = _call(["export-ssp", str(path), str(path.with_suffix(".ssp")), "--fmus", str(fmu_dir)])
    _judge(code, out, err, data)


@settings(max_examples=max(1, int(60 * SCALE)), **COMMON)
@given(doc=st.one_of(mutated(), documents(max_vehicles=1)), steps=st.integers(1, 5))
def test_run_fuzzed_scenarios_for_a_few_steps(doc, steps, tmp_path_factory, fmu_dir):
    vehicles = doc.get("vehicles")
    if isinstance(vehicles, list) and len(vehicles) > 4:
        doc["vehicles"] = vehicles[:1]  # a run of a huge fleet would build its sync FMU first: checked above instead
        doc.pop("sync", None)
        doc.pop("formation", None)
    if isinstance(doc.get("sync"), dict) and isinstance(doc.get("vehicles"), list) and len(doc["vehicles"]) not in (3, 4):
        doc.pop("sync")
        doc.pop("formation", None)
    data = _toml(doc)
    path = _write(tmp_path_factory, data)
    step = 0.01
    code, out, err = _call(["run", str(path), "--stop-time", f"{steps * step:g}", "--step", f"{step:g}", "--quiet",
                            "--out", str(path.parent / "out"), "--fmus", str(fmu_dir)])
    _judge(code, out, err, data, allowed=(0, 1, 2))
    if code == 1:
        assert "run failed" in err and (path.parent / "out" / "summary.json").exists()


BEYOND_BMP = st.characters(min_codepoint=0x10000, max_codepoint=0x10FFFF, exclude_categories=("Cs",))


def _same(a, b) -> bool:
    """Equal documents, a NaN equal to a NaN (what a round trip through TOML keeps)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


@settings(max_examples=max(1, int(150 * SCALE)), **COMMON)
@given(doc=st.one_of(mutated(), documents()), text=st.text(min_size=1, max_size=12),
       emoji=st.text(alphabet=BEYOND_BMP, min_size=1, max_size=4))
def test_the_campaign_writer_round_trips_what_tomllib_reads(doc, text, emoji):
    """Each campaign run's scenario is written back as TOML (auvsync_orchestrator.campaign.toml_write) and read by the run.

    Whatever ``tomllib`` read from a scenario file must come back the same,
    characters beyond the Basic Multilingual Plane (emoji) included: written
    as JSON escapes they are surrogate pairs, not valid TOML, and every run
    of such a campaign failed (issue 19).
    """
    from auvsync_orchestrator.campaign.toml_write import dumps

    doc = tomllib.loads(_toml(doc).decode())  # what a scenario file gives the campaign
    doc["description"] = text[: len(text) // 2] + emoji + text[len(text) // 2:]
    if isinstance(doc.get("vehicles"), list) and doc["vehicles"] and isinstance(doc["vehicles"][0], dict):
        doc["vehicles"][0][emoji] = emoji  # in a key too (the scenario rejects it by name; the writer must keep it)
    written = dumps(doc)
    assert _same(tomllib.loads(written), doc), written
    event("description beyond the BMP")


SUBPROCESS_CASES = [
    ("binary", bytes(range(256)) * 8),
    ("bad utf-8", b'description = "caf\xe9"\n'),
    ("deep nesting", b"a = " + b"[" * 100_000 + b"]" * 100_000),
    ("huge integer", b"[experiment]\nstop_time = " + b"9" * 400 + b"\n[[vehicles]]\nx0 = 0\ny0 = 0\npsi0 = 0\nu0 = 1\n[vehicles.path]\ntype = 'line'\n"),
    ("nan", b"[experiment]\nstop_time = nan\n"),
]


@pytest.mark.parametrize("name, data", SUBPROCESS_CASES, ids=[c[0] for c in SUBPROCESS_CASES])
@pytest.mark.parametrize("command", ["check", "run"])
def test_real_subprocess_gives_one_line(name, data, command, tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_bytes(data)
    argv = [command, str(path)] + (["--stop-time", "0.02", "--quiet", "--out", str(tmp_path / "out")] if command == "run" else [])
    done = subprocess.run([sys.executable, "-m", "auvsync_orchestrator", *argv], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert "Traceback" not in done.stderr and all(line.startswith("auvsync: error: ") for line in lines), done.stderr
    if str(path) in done.stderr:  # the file is not a scenario at all: that one line
        assert len(lines) == 1, done.stderr
    else:  # a scenario's errors, one a line, the stop time's first
        assert lines[0].startswith("auvsync: error: experiment.stop_time: must be") and len(lines) <= MAX_ERRORS + 1, done.stderr
