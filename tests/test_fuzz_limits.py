"""Fuzzed sizes under a memory limit: the loader and ``check``, the campaign planner and ``report``.

Inputs are real ones mutated: a built-in scenario, a small campaign spec or a real run's folder
with one to three of their values replaced by what a user (or an attacker) may type: integers of
10^6 to 10^400 digits' worth, 1e308, 5e-324, negative and zero sizes, text, lists grown a
thousandfold, NaN and inf in the results, truncated files, figures that are no images.  Each
goes to one worker process (tests/fuzz_worker.py) whose address space is limited to
:data:`LIMIT_MB` with ``resource.setrlimit``; every answer must be exit 0, 1 (``check`` only: a
pre-flight warning is not an error here) or 2 with exactly one line on stderr, never a
traceback, never a MemoryError, never a dead worker.

Profiles: short (the default, derandomised: about 130 examples in all); ``AUVSYNC_FUZZ_LIMITS=long``
runs 25 times as many with a random seed.
"""

from __future__ import annotations

import copy
import json
import os
import select
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from auvsync_orchestrator.cli import main
from auvsync_orchestrator.scenario import builtin_names, builtin_text
from auvsync_orchestrator.scenario.errors import MAX_ERRORS

LONG = os.environ.get("AUVSYNC_FUZZ_LIMITS", "short") == "long"
SCALE = 25 if LONG else 1
#: the worker's address-space limit [MiB]: the interpreter with numpy, pandas, pyarrow and matplotlib takes ~700
LIMIT_MB = 1024
#: the longest one answer may take before the worker counts as hung [s] (a hang guard, not a speed check)
HANG_S = 300
ROOT = Path(__file__).resolve().parent.parent
COMMON = dict(deadline=None, database=None, derandomize=not LONG,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.function_scoped_fixture])

#: what a user may type where a number or a size is expected
EXTREMES = (0, -1, 1, 3, 10**6, 10**8, 10**30, 10**400, 2**63, 2**64 + 1, 1e308, -1e308, 1e20, -1e20, 1e-300, 5e-324,
            0.5, -0.0, "x", "", True, [], [1e20, 1e20], {"a": 1})


@pytest.fixture(scope="module")
def worker(tmp_path_factory):
    log = tmp_path_factory.mktemp("worker") / "stderr.txt"
    with open(log, "w") as err:
        proc = subprocess.Popen([sys.executable, str(ROOT / "tests" / "fuzz_worker.py"), str(LIMIT_MB)], cwd=ROOT, text=True,
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err)
    yield proc, log
    proc.stdin.close()
    proc.wait(timeout=60)


def _ask(worker, request: dict, what: str) -> dict:
    proc, log = worker
    proc.stdin.write(json.dumps(request) + "\n")
    proc.stdin.flush()
    ready, _, _ = select.select([proc.stdout], [], [], HANG_S)
    line = proc.stdout.readline() if ready else ""
    if not line:
        pytest.fail(f"the worker died or hung ({proc.poll()}) on {what}: {log.read_text()[-2000:]}")
    return json.loads(line)


def _judge(answer: dict, what: str, allowed=(0, 2)) -> None:
    assert answer["code"] != "exception", f"{what}: {answer['err']}"
    assert answer["code"] in allowed, f"{what}: exit {answer['code']}: {answer.get('err')}"
    if answer["code"] == 2:
        err = answer["err"]
        lines = err.splitlines()  # every error of a scenario, one a line, the list bounded
        assert 1 <= len(lines) <= MAX_ERRORS + 1 and err.endswith("\n") and "Traceback" not in err, f"{what}: {err!r}"
        assert all(line.startswith("auvsync: error: ") for line in lines), f"{what}: {err!r}"


def _leaves(node, prefix=()):
    """Every path to a value of ``node`` (tables and lists walked, the lists themselves included)."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, prefix + (k,))
    elif isinstance(node, list):
        yield prefix
        for i, v in enumerate(node[:6]):
            yield from _leaves(v, prefix + (i,))
    else:
        yield prefix


def _set(doc, path, value):
    node = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


def _get(doc, path):
    for p in path:
        doc = doc[p]
    return doc


@st.composite
def mutated_document(draw, doc: dict, grow=True):
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _leaves(doc) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        old = _get(doc, path)
        if grow and isinstance(old, list) and old and draw(st.booleans()):
            value = old * draw(st.sampled_from((10, 1000, 20000)))  # a list grown past any bound
        else:
            value = draw(st.sampled_from(EXTREMES) | st.floats(allow_nan=False) | st.integers(-(2**70), 2**70))
        _set(doc, path, value)
    return doc


SCENARIOS = {name: tomllib.loads(builtin_text(name)) for name in builtin_names()}


@st.composite
def scenarios(draw):
    return draw(mutated_document(SCENARIOS[draw(st.sampled_from(sorted(SCENARIOS)))]))


def _changed(name: str, path: tuple, value) -> dict:
    doc = copy.deepcopy(SCENARIOS[name])
    _set(doc, path, value)
    return doc


#: the issue's inputs, always among the examples: each once ran past 12 GB, into a MemoryError or a traceback
ISSUE_INPUTS = (
    _changed("survey_lissajous", ("vehicles", 0, "path", "a"), 10**30),
    _changed("survey_lissajous", ("vehicles", 0, "path", "b"), 10**400),
    _changed("survey_lawnmower", ("vehicles", 0, "path", "lanes"), 10**8),
    _changed("survey_lawnmower", ("vehicles", 0, "path", "lanes"), 10**6),
    _changed("survey_spline", ("vehicles", 0, "path", "points", 3), [1e20, 1.0]),
    _changed("circle", ("experiment", "stop_time"), 1e308),
)


def _with_examples(test):
    for doc in ISSUE_INPUTS:
        test = example(doc=doc)(test)
    return test


@settings(max_examples=60 * SCALE, **COMMON)
@_with_examples
@given(doc=scenarios())
def test_check_of_mutated_sizes_stays_within_the_limit(worker, tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("scenario") / "s.toml"
    path.write_text(tomli_w.dumps(doc))
    _judge(_ask(worker, {"argv": ["check", str(path)]}, path.read_text()[:3000]), path.read_text()[:3000], allowed=(0, 1, 2))


SPECS = (
    {"campaign": {"scenario": "line", "engine": "reference", "repetitions": 2, "seed": 1, "timeout_s": 60, "memory_mb": 512,
                  "stop_time": 5.0}, "parameters": {"gains.k1": [0.5, 1.0], "vehicles[0].u_d": {"range": [0.5, 1.5], "num": 3}}},
    {"campaign": {"scenario": "circle", "repetitions": 1}, "design": {"method": "sobol", "n": 8},
     "parameters": {"gains.k2": {"uniform": [0.5, 2.0]}, "gains.k3": {"loguniform": [0.1, 10.0]}}},
    {"campaign": {"scenario": "line"}, "design": {"method": "lhs", "n": 4}, "parameters": {"gains.k1": {"normal": [1.0, 0.1]}}},
)


@st.composite
def specs(draw):
    return draw(mutated_document(draw(st.sampled_from(SPECS)), grow=False))


@settings(max_examples=40 * SCALE, **COMMON)
@given(spec=specs())
def test_the_planner_of_mutated_specs_stays_within_the_limit(worker, spec):
    what = json.dumps(spec, default=str)[:2000]
    answer = _ask(worker, {"plan": json.loads(json.dumps(spec))}, what)
    _judge(answer, what)


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("base") / "run"
    assert main(["run", "case1_acoustic", "--engine", "reference", "--stop-time", "4", "--format", "csv", "--quiet", "--plot",
                 "--out", str(out)]) == 0
    return out


def _break_results(run: Path, draw) -> str:
    lines = (run / "results.csv").read_text().splitlines(keepends=True)
    kind = draw(st.sampled_from(("cell", "truncate", "empty", "header")))
    if kind == "truncate":
        text = "".join(lines)
        (run / "results.csv").write_text(text[: draw(st.integers(0, len(text)))])
    elif kind == "empty":
        (run / "results.csv").write_text("")
    elif kind == "header":
        (run / "results.csv").write_text(lines[0].replace("auv1.x", draw(st.sampled_from(("auv1.X", "", "auv1.x,auv1.x")))) + "".join(lines[1:]))
    else:
        row = draw(st.integers(1, len(lines) - 1))
        cells = lines[row].rstrip("\n").split(",")
        cells[draw(st.integers(0, len(cells) - 1))] = draw(st.sampled_from(("nan", "inf", "-inf", "1e308", "x", "", "1e400")))
        lines[row] = ",".join(cells) + "\n"
        (run / "results.csv").write_text("".join(lines))
    return f"results.csv: {kind}"


def _break_events(run: Path, draw) -> str:
    fields = ["0.5", "delivered", "1", "2", "0.1"]
    fields[draw(st.integers(0, 4))] = str(draw(st.sampled_from(EXTREMES)))
    with open(run / "network_events.csv", "a") as f:
        f.write(",".join(fields) + "\n")
    return f"network_events.csv: {fields}"


def _break_figure(run: Path, draw) -> str:
    name = draw(st.sampled_from(("trajectories.png", "new.png", "fleet.gif")))
    (run / name).unlink(missing_ok=True)
    kind = draw(st.sampled_from(("bytes", "link", "folder")))
    if kind == "bytes":
        (run / name).write_bytes(draw(st.binary(max_size=64)))
    elif kind == "link":
        (run / name).symlink_to(draw(st.sampled_from(("/etc/passwd", "/nonexistent", str(run / "summary.json")))))
    else:
        (run / name).mkdir()
    return f"{name}: {kind}"


@settings(max_examples=25 * SCALE, **COMMON)
@given(data=st.data())
def test_report_of_mutated_folders_stays_within_the_limit(worker, run_folder, tmp_path_factory, data):
    run = tmp_path_factory.mktemp("report") / "run"
    shutil.copytree(run_folder, run, symlinks=True)
    summary = json.loads((run / "summary.json").read_text())
    said = []
    for _ in range(data.draw(st.integers(1, 3))):
        part = data.draw(st.sampled_from(("summary", "results", "events", "figure")))
        if part == "summary":
            summary = data.draw(mutated_document(summary))
            (run / "summary.json").write_text(json.dumps(summary))
            said.append("summary.json")
        else:
            said.append({"results": _break_results, "events": _break_events, "figure": _break_figure}[part](run, data.draw))
    _judge(_ask(worker, {"argv": ["report", str(run)]}, "; ".join(said)), "; ".join(said))
