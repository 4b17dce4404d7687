"""A campaign's folder: manifest, design, one record per run (written atomically), resume.

::

    DIR/manifest.json     spec, spec hash, FMU hashes, package versions, sizes
    DIR/design.json       every run: index, run_id, point, repetition, seed, parameters
    DIR/records/<run_id>.json   one per finished run (see execute.py for the statuses)

A record is written to a temporary file in ``records/`` and renamed
(``os.replace`` is atomic on POSIX), so a campaign killed at any moment
leaves only whole records.  On ``run`` over an existing folder, runs with a
final record (ok, failed, crashed, timeout) are skipped; runs whose worker
was lost or whose task raised (``lost``, ``error``) run again.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import tempfile
from collections import Counter
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

from .spec import CampaignError

FINAL = ("ok", "failed", "crashed", "timeout")
STATUSES = FINAL + ("lost", "error")
PACKAGES = ("auvsync", "fmpy", "pythonfmu", "numpy", "scipy", "dask", "distributed", "pyarrow", "pandas")
#: files `report` writes; `--fresh` removes them with the records
REPORT_FILES = ("results.parquet", "failures.csv", "summary.md")


def write_json_atomic(path: Path, data) -> None:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1, allow_nan=True)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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

    def clear(self) -> None:
        """Remove what a campaign wrote here (records, manifest, design, report), nothing else."""
        if self.records_dir.is_dir():
            shutil.rmtree(self.records_dir)
        for name in ("manifest.json", "design.json") + REPORT_FILES:
            (self.path / name).unlink(missing_ok=True)
        figures = self.path / "figures"
        if figures.is_dir():
            shutil.rmtree(figures)

    def prepare(self, plan, fmu_hashes: dict, fresh: bool = False) -> None:
        """Start a campaign here, or check that the one here is the same (spec and FMUs)."""
        if fresh:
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
        design = [{"index": r.index, "run_id": r.run_id, "point": r.point, "repetition": r.repetition, "seed": r.seed,
                   "parameters": r.parameters} for r in plan.runs]
        write_json_atomic(self.design_path, design)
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
            "n_points": len({r.point for r in plan.runs}),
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

    def records(self) -> dict:
        """run_id -> record, for every record file (temporary files are ignored)."""
        out = {}
        if self.records_dir.is_dir():
            for path in sorted(self.records_dir.glob("r*.json")):
                record = json.loads(path.read_text())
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
