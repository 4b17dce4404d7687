"""A run's folder: the manifest of the files a run wrote there, and the rule that nothing else is touched.

A run names, in ``manifest.json``, every file it is about to write into
its folder (results, summary, packet log, scenario, figures, animation);
what is written later into the same folder (the figures of ``Run.plot``,
``report.html``) is added to it.  The next run into the folder removes
exactly the files the manifest names, and refuses to start
(:class:`FolderError`) when a file it would write is there and named by no
manifest: that file is someone else's, and it is neither deleted nor
overwritten.  A folder written by a version of auvsync before the manifest
(a run's ``summary.json``, no ``manifest.json``) counts as naming the
files such a run wrote (:data:`EARLIER_RUN_FILES`).

Names in a manifest are single file names; anything else in it (a path
with a separator, ``..``, a hidden name) is ignored, so a hand-edited
manifest cannot point a run at files outside its folder.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from ..common.atomic import write_json_atomic
from .store import CSV_FILE, PARQUET_DIR

MANIFEST = "manifest.json"
SUMMARY = "summary.json"
EVENT_LOG = "network_events.csv"
#: the scenario as run (written by ``auvsync run`` and ``auvsync.run``; ``report``, ``load`` and campaigns read it)
SCENARIO = "scenario.json"
#: every figure ``--plot`` can write (which ones depends on the scenario)
FIGURES = ("trajectories.png", "coordinates.png", "speeds.png", "sync_errors.png", "tracking_errors.png", "distances.png",
           "network_timeline.png", "network_age.png", "network_sync.png")
#: what ``--animate`` can write
ANIMATION = ("fleet.gif", "fleet.mp4")
REPORT = "report.html"
#: what a run of a version without manifests wrote (read as the manifest of a folder with its summary.json and no manifest)
EARLIER_RUN_FILES = (PARQUET_DIR, CSV_FILE, SUMMARY, EVENT_LOG, SCENARIO, *FIGURES, *ANIMATION, REPORT)


class FolderError(ValueError):
    """A file a run would write into its folder is there and is no earlier run's; the message names it."""


def run_files(results_format: str | None, networked: bool, plot: bool = False, animate: bool = False) -> list[str]:
    """The names a run writes into its folder: ``results_format`` ``"parquet"``, ``"csv"`` or None (no results file)."""
    names = [SUMMARY, SCENARIO]
    if results_format is not None:
        names.insert(0, PARQUET_DIR if results_format == "parquet" else CSV_FILE)
    if networked:
        names.append(EVENT_LOG)
    if plot:
        names += FIGURES
    if animate:
        names += ANIMATION
    return names


def _plain(name) -> bool:
    return isinstance(name, str) and name not in ("", ".", "..") and not name.startswith(".") and "/" not in name and "\\" not in name


def owned(out_dir: Path) -> set[str]:
    """The names the folder's manifest gives to earlier runs (an earlier version's run: :data:`EARLIER_RUN_FILES`).

    Raises :class:`FolderError` when ``manifest.json`` is there and is not a manifest.
    """
    out_dir = Path(out_dir)
    path = out_dir / MANIFEST
    if path.is_file() and not path.is_symlink():
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            raise FolderError(f"{path}: not a run's manifest ({err}); move it away or choose another folder") from None
        files = data.get("files") if isinstance(data, dict) else None
        if not isinstance(files, list):
            raise FolderError(f"{path}: not a run's manifest (no list 'files'); move it away or choose another folder")
        return {name for name in files if _plain(name)}
    if path.exists() or path.is_symlink():
        raise FolderError(f"{path}: not a run's manifest (not a regular file); move it away or choose another folder")
    if _earlier_summary(out_dir / SUMMARY):
        return set(EARLIER_RUN_FILES)
    return set()


def _earlier_summary(path: Path) -> bool:
    """Is ``path`` a run's summary.json (the keys every run writes)?"""
    if not path.is_file() or path.is_symlink():
        return False
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and "engine" in data and "scenario" in data and "status" in data


def _present(path: Path) -> bool:
    return path.exists() or path.is_symlink()


def check(out_dir: Path, names, what: str = "the run") -> None:
    """Raise :class:`FolderError` when one of ``names`` is in ``out_dir`` and no manifest there names it; touches nothing."""
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        return
    ours = owned(out_dir)
    for name in names:
        if name not in ours and _present(out_dir / name):
            raise FolderError(f"{out_dir / name}: {what} would write this file, and it is not an earlier run's "
                              f"(no {MANIFEST} there names it): move it away or choose another folder; nothing was changed")


def claim(out_dir: Path, names) -> Path:
    """Make ``out_dir`` the folder of a new run that writes ``names``: checked (:func:`check`), the files of
    the earlier run removed (every name its manifest gives), then the new manifest written; returns its path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    check(out_dir, names)
    for name in sorted(owned(out_dir)):
        _remove(out_dir / name)
    return _write(out_dir, list(dict.fromkeys(names)))


def record(out_dir: Path, names) -> Path:
    """Add ``names`` (files just written into ``out_dir``, e.g. figures, ``report.html``) to its manifest."""
    out_dir = Path(out_dir)
    kept = sorted(n for n in owned(out_dir) if _present(out_dir / n) or (out_dir / MANIFEST).is_file())
    return _write(out_dir, list(dict.fromkeys([*kept, *names])))


def _write(out_dir: Path, names: list) -> Path:
    return write_json_atomic(out_dir / MANIFEST, {"written_by": "auvsync", "files": names}, indent=1)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif _present(path):
        path.unlink()


#: the largest scenario.json read back (a run writes a few kB; a folder from elsewhere may hold anything)
_KEPT_MAX_BYTES = 16 * 2**20


def kept_document(run_dir: Path) -> tuple:
    """(name, source, TOML document as a dict) of the scenario a run kept in its folder (:data:`SCENARIO`).

    The format of ``auvsync.Scenario.to_json``: ``{"name", "origin", "changes", "document"}``.  Raises
    ``ScenarioError`` naming the file when it is missing or not such a file.
    """
    from ..scenario import ScenarioError

    path = Path(run_dir) / SCENARIO
    if path.is_symlink() or (path.exists() and not path.is_file()):
        raise ScenarioError(f"{path}: not a regular file of the run folder (a link or a folder), not read")
    if path.exists() and path.stat().st_size > _KEPT_MAX_BYTES:
        raise ScenarioError(f"{path}: larger than {_KEPT_MAX_BYTES // 2**20} MB, not a scenario a run kept")
    try:
        kept = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such file (the run folder keeps no scenario)") from None
    except (OSError, ValueError) as err:
        raise ScenarioError(f"{path}: not a scenario a run kept ({err})") from None
    if not isinstance(kept, dict) or not isinstance(kept.get("document"), dict):
        raise ScenarioError(f"{path}: not a scenario a run kept (no 'document' table)")
    changes = [str(c) for c in kept.get("changes") or ()] if isinstance(kept.get("changes"), list) else []
    origin = str(kept.get("origin") or path)
    source = origin + (f" + replace({', '.join(changes)})" if changes else "")
    return str(kept.get("name") or Path(run_dir).name), source, kept["document"]


def kept_scenario(run_dir: Path):
    """The validated scenario (``auvsync_orchestrator.scenario.Scenario``) a run kept in its folder; ``ScenarioError`` otherwise."""
    import copy

    from ..scenario import parse_scenario

    name, source, document = kept_document(run_dir)
    return parse_scenario(copy.deepcopy(document), name, source)

