"""A campaign's folder: manifest, design, one record per run (written atomically), resume.

::

    DIR/manifest.json     spec, spec hash, FMU hashes, package versions, sizes
    DIR/design.json       every run: index, run_id, point, repetition, seed, parameters
    DIR/records/batch-<n>.parquet   the records of the runs, a batch at a time (batches.py;
                                    see execute.py for the statuses)
    DIR/records/<run_id>.json       one record alone (write_record; earlier campaigns wrote one per run)

A batch (or a record alone) is written to a temporary file in ``records/``
and renamed (``os.replace`` is atomic on POSIX), so a campaign killed at any
moment leaves only whole batches: it loses at most the records of the batch
not yet written.  On ``run`` over an existing folder, runs with a final
record (ok, failed, crashed, timeout) are skipped; runs without a record,
and runs whose worker was lost or whose task raised (``lost``, ``error``),
run again.
"""

from __future__ import annotations

import hashlib
import json
import platform
import re
from collections import Counter
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

from ..common.atomic import atomic_path, write_json_atomic
from .batches import BATCH, BatchWriter, batch_files, read_batch
from .spec import CampaignError

FINAL = ("ok", "failed", "crashed", "timeout")
STATUSES = FINAL + ("lost", "error")
PACKAGES = ("auvsync", "fmpy", "pythonfmu", "numpy", "scipy", "dask", "distributed", "pyarrow", "pandas")
#: files `report` writes; `--fresh` removes them with the records
REPORT_FILES = ("results.parquet", "failures.csv", "summary.md", "summary.json")
#: other files a campaign writes that `--fresh` removes: a tune's Optuna journal; and the report's figures of no metric
OWN_FILES = ("optuna.journal",)
ANALYSIS_FIGURES = ("sensitivity.png", "tune_history.png")
#: a record's file name (the run ids are r000000, r000001, ...) and a temporary one of ours (atomic.py)
_RECORD = re.compile(r"r[0-9]{6,}\.json\Z")
_TEMPORARY = re.compile(r"\.(.+)\.[^.]+\.tmp\Z")


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def package_versions() -> dict:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


class CampaignDir:
    def __init__(self, path):
        self.path = Path(path)
        self.manifest_path = self.path / "manifest.json"
        self.design_path = self.path / "design.json"
        self.records_dir = self.path / "records"

    def exists(self) -> bool:
        return self.manifest_path.is_file()

    def manifest(self) -> dict:
        if not self.exists():
            raise CampaignError(f"{self.path}: not a campaign folder (no manifest.json)")
        return json.loads(self.manifest_path.read_text())

    def design(self) -> list:
        return json.loads(self.design_path.read_text())

    def ours(self) -> bool:
        """True when manifest.json is one a campaign wrote (format 1, with a spec hash), not a file of that name."""
        try:
            manifest = self.manifest()
        except (OSError, ValueError):  # unreadable, or not JSON
            return False
        return isinstance(manifest, dict) and manifest.get("format") == 1 and isinstance(manifest.get("spec_hash"), str)

    def clear(self) -> list:
        """Remove what a campaign wrote here, nothing else; returns the paths removed.

        Only in a folder with our manifest (else :class:`CampaignError`, and
        nothing is removed).  Removed: the manifest, the design, the report
        files, the figures of the manifest's metrics, and in ``records/`` the
        record files (``r<index>.json``); the temporary files of ours beside
        any of them (``.<name>.<random>.tmp``, left by a killed process); a
        folder (``records/``, ``figures/``) only if that leaves it empty.  A
        file of anyone else's stays, wherever it is.
        """
        if not self.ours():
            raise CampaignError(f"{self.path}: not a campaign folder (no manifest.json of ours); --fresh deletes only "
                                "what a campaign wrote, so it refuses here and deletes nothing; choose another --out")
        metrics = self.manifest().get("metrics") or []
        figures = self.path / "figures"
        top = ("manifest.json", "design.json") + REPORT_FILES + OWN_FILES
        names = {self.path / n for n in top[1:]}
        names |= {p for p in self.path.iterdir() if (tmp := _TEMPORARY.match(p.name)) and tmp.group(1) in top}  # left by a kill
        if _real_folder(figures):
            names |= {figures / figure_name(m) for m in metrics if isinstance(m, str)} | {figures / f for f in ANALYSIS_FIGURES}
        if _real_folder(self.records_dir):
            names |= {p for p in self.records_dir.iterdir() if _ours_in_records(p.name)}
        removed = []
        for path in sorted(names) + [self.manifest_path]:  # the manifest last: a clear cut short can be run again
            if path.is_file() and not path.is_symlink():
                path.unlink()
                removed.append(path)
        for folder in (self.records_dir, figures):
            try:
                folder.rmdir()  # only when empty
            except OSError:
                pass
        return removed

    def prepare(self, plan, fmu_hashes: dict, fresh: bool = False) -> None:
        """Start a campaign here, or check that the one here is the same (spec and FMUs)."""
        if self.path.exists() and not self.path.is_dir():
            raise CampaignError(f"{self.path}: is a file, not a folder; choose another --out")
        if self.path.is_dir() and not self.ours() and any(self.path.iterdir()):
            raise CampaignError(f"{self.path}: not a campaign folder (no manifest.json of ours) and not empty: a campaign "
                                "starts in a new or empty folder, or resumes its own (--fresh deletes only what a campaign "
                                "wrote, so nothing was deleted here); choose another --out")
        if fresh and self.exists():
            self.clear()
        if self.exists():
            old = self.manifest()
            if old.get("spec_hash") != plan.spec_hash:
                raise CampaignError(f"{self.path} holds a campaign of another spec ({old.get('spec_source') or 'unknown source'}, "
                                    f"hash {str(old.get('spec_hash'))[:12]}; this spec {plan.spec_hash[:12]}): "
                                    "use --fresh to start over, or another --out")
            if old.get("fmus") != fmu_hashes:
                raise CampaignError(f"{self.path}: the FMUs changed since this campaign started (their hashes differ from "
                                    "manifest.json); its results would mix two builds: use --fresh to start over, or another --out")
            self.records_dir.mkdir(exist_ok=True)
            return
        self.path.mkdir(parents=True, exist_ok=True)
        self.records_dir.mkdir(exist_ok=True)
        spec = plan.spec
        with atomic_path(self.design_path) as tmp, open(tmp, "w", encoding="utf-8") as f:  # one run at a time: a million fit
            f.write("[")
            for k in range(len(plan.runs)):
                f.write(("," if k else "") + "\n" + json.dumps(plan.runs.entry(k), allow_nan=True))
            f.write("\n]\n")
        write_json_atomic(self.manifest_path, {
            "format": 1,
            "created_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "spec_hash": plan.spec_hash,
            "spec_source": spec.source,
            "spec": spec.data,
            "scenario": spec.scenario,
            "scenario_name": plan.scenario_name,
            "engine": spec.engine,
            "method": spec.method,
            "parameters": [p.path for p in spec.parameters],
            "parameter_kinds": {p.path: p.kind for p in spec.parameters},
            "metrics": list(plan.metrics),
            "n_points": len(plan.runs.points),
            "n_runs": len(plan.runs),
            "repetitions": spec.repetitions,
            "seed": spec.seed,
            "fmus": fmu_hashes,
            "versions": package_versions(),
        })

    def record_path(self, run_id: str) -> Path:
        return self.records_dir / f"{run_id}.json"

    def write_record(self, record: dict) -> Path:
        path = self.record_path(record["run_id"])
        write_json_atomic(path, record)
        return path

    def batch_writer(self, metrics) -> BatchWriter:
        """A writer of this folder's records in batches (:mod:`.batches`), numbered after those here."""
        self.records_dir.mkdir(parents=True, exist_ok=True)
        return BatchWriter(self.records_dir, metrics)

    def records(self) -> dict:
        """run_id -> record: the record files alone, then every batch in order, a later record of a run replacing
        an earlier one (temporary and other files are ignored)."""
        out = {}
        if self.records_dir.is_dir():
            for path in sorted(p for p in self.records_dir.iterdir() if _RECORD.match(p.name)):
                record = json.loads(path.read_text())
                out[record["run_id"]] = record
            for path in batch_files(self.records_dir):
                for record in read_batch(path):
                    out[record["run_id"]] = record
        return out

    def finished(self) -> set:
        return {k for k, r in self.records().items() if r.get("status") in FINAL}

    def status(self) -> dict:
        """Counts: total, done (final records), per status, and pending."""
        manifest = self.manifest()
        counts = Counter(r.get("status") for r in self.records().values())
        done = sum(counts[s] for s in FINAL)
        return {"total": manifest["n_runs"], "done": done, "pending": manifest["n_runs"] - done,
                **{s: counts[s] for s in STATUSES}, "spec_source": manifest.get("spec_source"), "scenario": manifest.get("scenario_name")}


def figure_name(metric: str) -> str:
    """The file in ``figures/`` that the report plots ``metric`` into."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", metric).strip("_") + ".png"


def _ours_in_records(name: str) -> bool:
    """A record or batch file, or a temporary one of ours (``.r000003.json.<random>.tmp``) left by a killed campaign."""
    tmp = _TEMPORARY.match(name)
    name = tmp.group(1) if tmp else name
    return bool(_RECORD.match(name) or BATCH.match(name))


def _real_folder(path: Path) -> bool:
    """A folder, not a symbolic link to one (clear never deletes through a link)."""
    return path.is_dir() and not path.is_symlink()
