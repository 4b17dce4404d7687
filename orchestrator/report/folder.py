"""What the report reads from a run's folder, checked before any of it reaches the page.

A report is often made of a folder someone else sent, so nothing in it is trusted:

* :func:`read_summary`: ``summary.json``, at most :data:`MAX_SUMMARY_BYTES`, nested at most
  :data:`MAX_DEPTH` levels, its known entries of their types (``status``, ``scenario``:
  text; ``vehicles``: distinct names; ``final``, ``units``: tables; ...).  Any ``status``
  is accepted: a stopped run's summary is reported as it is.
* :func:`read_results`: the results, readable (a corrupt Parquet part, an empty CSV: a
  :class:`ReportError`), holding the columns the page draws for every vehicle of the
  summary, finite: a completed run with a non-finite value is refused; a stopped one is
  reported up to its last finite row (a diverged run), with a note.
* :func:`figure_files`: the folder's PNG and GIF figures, each a regular file in the folder
  itself (a symbolic link, or anything else, is left out and named in a note), whose bytes
  begin as a PNG's (a GIF's) do, at most :data:`MAX_FIGURE_BYTES` each.

Every file is looked at without following a symbolic link out of the folder
(:func:`inside`): a link to ``/etc/shadow`` named ``a.png`` or ``summary.json`` is never read.
"""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path

import numpy as np

#: the largest summary.json read [bytes] (a run's is a few kB; a 256-vehicle fleet's well under 1 MB)
MAX_SUMMARY_BYTES = 16 << 20
#: the deepest nesting of lists and tables in a summary.json (a run's is 4 levels deep)
MAX_DEPTH = 16
#: the largest figure inlined [bytes] (a fleet.gif of a long run is a few MB)
MAX_FIGURE_BYTES = 32 << 20
#: what each kind of figure's bytes begin with
MAGIC = {".png": b"\x89PNG\r\n\x1a\n", ".gif": (b"GIF87a", b"GIF89a")}
#: the summary's entries of a known type, and that type's name in a message
_TYPES = {"status": (str, "text"), "scenario": (str, "text"), "source": ((str, type(None)), "text"),
          "engine": (str, "text"), "master": ((str, type(None)), "text"), "final": (dict, "a table"), "units": (dict, "a table"),
          "warnings": (list, "a list"), "n_vehicles": (int, "an integer")}
_NUMBERS = ("stop_time", "requested_stop_time", "step_size", "wall_time_s", "fmu_step_time_s")


class ReportError(ValueError):
    """The folder is not a run's, or holds what no run writes: the CLI says so in one line and exits 2."""


def inside(run_dir: Path, path: Path) -> bool:
    """Whether ``path`` is in ``run_dir`` once every symbolic link is followed."""
    try:
        return path.resolve().is_relative_to(run_dir.resolve())
    except (OSError, RuntimeError):  # a loop of links
        return False


def _depth(value) -> int:
    """How deeply ``value`` nests lists and tables (iteratively: the value may nest deeper than the stack)."""
    deepest, todo = 0, [(value, 1)]
    while todo:
        node, level = todo.pop()
        if isinstance(node, (dict, list)):
            deepest = max(deepest, level)
            if level > MAX_DEPTH:
                return level
            todo.extend((v, level + 1) for v in (node.values() if isinstance(node, dict) else node))
    return deepest


def _checked(path: Path, summary) -> dict:
    def bad(text):
        return ReportError(f"{path}: not a run's summary ({text})")

    if not isinstance(summary, dict):
        raise bad(f"a JSON {type(summary).__name__}, not an object")
    missing = [k for k in ("status", "scenario", "vehicles") if k not in summary]
    if missing:
        raise bad(f"no {', '.join(missing)}")
    if _depth(summary) > MAX_DEPTH:
        raise bad(f"nested deeper than {MAX_DEPTH} levels")
    for key, (kind, words) in _TYPES.items():
        if key in summary and (not isinstance(summary[key], kind) or isinstance(summary[key], bool)):
            raise bad(f"{key} must be {words}, got a JSON {type(summary[key]).__name__}")
    for key in _NUMBERS:
        value = summary.get(key)
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise bad(f"{key} must be a number, got a JSON {type(value).__name__}")
    vehicles = summary["vehicles"]
    if not isinstance(vehicles, list) or not vehicles or not all(isinstance(v, str) and v for v in vehicles):
        raise bad("vehicles must be a non-empty list of names")
    if len(set(vehicles)) != len(vehicles):
        raise bad("vehicles must be distinct names")
    return summary


def read_summary(run_dir: Path) -> dict:
    """The run's ``summary.json``, checked (see the module); a :class:`ReportError` naming the file otherwise."""
    if not run_dir.is_dir():
        raise ReportError(f"{run_dir}: not a folder")
    path = run_dir / "summary.json"
    if not path.is_file():
        raise ReportError(f"{run_dir}: not a run folder (no summary.json; auvsync run SCENARIO --out {run_dir} makes one)")
    if not inside(run_dir, path):
        raise ReportError(f"{path}: a link out of the run's folder, not read")
    size = path.stat().st_size
    if size > MAX_SUMMARY_BYTES:
        raise ReportError(f"{path}: {size} bytes, too large for a run's summary (at most {MAX_SUMMARY_BYTES})")
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ReportError(f"{path}: not a run's summary ({err})") from None
    except RecursionError:
        raise ReportError(f"{path}: not a run's summary (nested deeper than {MAX_DEPTH} levels)") from None
    return _checked(path, summary)


class FirstRows:
    """The first ``n`` recorded rows of a run (``time``, ``names``, ``column``): a stopped run up to its last finite row."""

    def __init__(self, results, n: int):
        self._results, self.n = results, n
        self.names = results.names
        self.time = results.time[:n]

    def column(self, name: str) -> np.ndarray:
        return self._results.column(name)[: self.n]


def drawn_columns(names) -> list:
    """The result columns the page draws of the vehicles ``names``."""
    return [f"{n}{c}" for n in names for c in (".x", ".y", ".psi", "_ctrl.y_e")]


def read_results(run_dir: Path, summary: dict):
    """(results or None when the run kept none, notes): the run's results checked as the module says."""
    import pyarrow

    from ..results.store import RunView, results_path

    try:
        where = results_path(run_dir)
    except FileNotFoundError:  # (--no-results-csv)
        return None, []
    if not inside(run_dir, where) or any(not inside(run_dir, p) for p in (where.iterdir() if where.is_dir() else ())):
        raise ReportError(f"{where}: a link out of the run's folder, not read")
    try:
        results = RunView(run_dir)
        if not len(results.time):
            return None, []
        missing = [c for c in drawn_columns(summary["vehicles"]) if c not in results.names]
        if missing:
            raise ReportError(f"{where}: no column {missing[0]} (of {len(missing)} missing): the results do not hold the vehicles "
                              f"of the summary {summary['vehicles'][:8]}")
        columns = {c: np.asarray(results.column(c), dtype=float) for c in ["time"] + drawn_columns(summary["vehicles"])
                   if c != "time"}
        columns["time"] = np.asarray(results.time, dtype=float)
    except ReportError:
        raise
    except (ValueError, TypeError, KeyError, IndexError, OSError, pyarrow.ArrowException) as err:
        raise ReportError(f"{where}: not readable as a run's results ({' '.join(str(err).split())[:200]})") from None
    first_bad = min((int(np.argmin(np.isfinite(v))) for v in columns.values() if not np.isfinite(v).all()), default=None)
    if first_bad is None:
        if np.any(np.diff(columns["time"]) < 0):
            raise ReportError(f"{where}: time goes backwards at row {int(np.argmax(np.diff(columns['time']) < 0)) + 1}")
        return results, []
    name = next(c for c, v in columns.items() if not math.isfinite(v[first_bad]))
    if summary["status"] == "completed" or first_bad == 0:
        raise ReportError(f"{where}: {name} is not finite at row {first_bad} (t = {columns['time'][first_bad]:.6g} s): "
                          "not what a completed run records")
    note = (f"The run stopped ({summary['status']}) with {name} not finite from t = {columns['time'][first_bad]:.6g} s: "
            f"the page shows its first {first_bad} recorded rows.")
    return FirstRows(results, first_bad), [note]


def _figure_bytes(run_dir: Path, path: Path):
    """The bytes of the figure at ``path``, or (None, why it is left out)."""
    try:
        info = os.lstat(path)
    except OSError as err:
        return None, err.strerror or str(err)
    if stat.S_ISLNK(info.st_mode):
        return None, "a symbolic link (only the folder's own files are read)"
    if not stat.S_ISREG(info.st_mode):
        return None, "not a regular file"
    if info.st_size > MAX_FIGURE_BYTES:
        return None, f"{info.st_size} bytes, more than {MAX_FIGURE_BYTES}"
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
        with os.fdopen(fd, "rb") as f:
            data = f.read(MAX_FIGURE_BYTES + 1)
    except OSError as err:
        return None, err.strerror or str(err)
    if not data.startswith(MAGIC[path.suffix]) or len(data) > MAX_FIGURE_BYTES:
        return None, f"not a {path.suffix[1:].upper()} image"
    return data, ""


def figure_files(run_dir: Path, order=()) -> tuple:
    """([(name, bytes)] of the folder's figures, ``order``'s names first, then by name; [notes on those left out])."""
    found = sorted((p for p in run_dir.iterdir() if p.suffix in MAGIC),
                   key=lambda p: (order.index(p.name) if p.name in order else len(order), p.name))
    figures, notes = [], []
    for p in found:
        data, why = _figure_bytes(run_dir, p)
        if data is None:
            notes.append(f"{p.name}: left out ({why}).")
        else:
            figures.append((p.name, data))
    return figures, notes
