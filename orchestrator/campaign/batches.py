"""Records written in batches: ``records/batch-<n>.parquet``, each written whole and renamed into place.

A batch holds the records of the runs that finished since the one before
it, one row per record:

* ``record``: the record itself as JSON (every field, exactly: what
  :meth:`.records.CampaignDir.records` gives back);
* ``run_id``, ``index``, ``status``, ``error``, ``elapsed_s``: the fields a
  reader filters on;
* one ``float64`` column per metric, named ``metrics.<name>`` (null unless
  the run is ok and the metric defined): the metric table of those runs.

``pandas.read_parquet(DIR / "records")`` reads every batch of a campaign as
one table.  A batch is written to a temporary file beside it and renamed
(:func:`auvsync_orchestrator.common.atomic.atomic_path`, ``os.replace``), so a
campaign killed at any moment leaves whole batches only: it loses the
records not yet written, which its resume runs again.  A run recorded in
two batches (a ``lost`` run run again) is the later batch's.

:class:`BatchWriter` collects the records as runs finish and writes a batch
when :data:`BATCH_RUNS` are waiting or the oldest has waited
:data:`BATCH_SECONDS`, and whatever is left when the campaign ends or is
interrupted.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

from ..common.atomic import atomic_path, sync_folder

#: a batch's file name in ``records/``
BATCH = re.compile(r"batch-([0-9]{6,})\.parquet\Z")
#: the most records a batch waits for, and the longest the first of them waits [s]
BATCH_RUNS = 64
BATCH_SECONDS = 5.0
#: the columns beside ``record`` and the metrics
FIELDS = ("run_id", "index", "status", "error", "elapsed_s")


def batch_name(number: int) -> str:
    return f"batch-{number:06d}.parquet"


def batch_files(folder: Path) -> list:
    """The batch files of ``folder`` in the order they were written (by number)."""
    if not Path(folder).is_dir():
        return []
    found = [(int(m.group(1)), p) for p in Path(folder).iterdir() if (m := BATCH.match(p.name))]
    return [p for _, p in sorted(found)]


def write_batch(path: Path, records: list, metrics) -> Path:
    """One batch file of ``records`` (dicts) with a column per metric of ``metrics``, written atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = {
        "record": pa.array([json.dumps(r, allow_nan=True) for r in records], type=pa.string()),
        "run_id": pa.array([r["run_id"] for r in records], type=pa.string()),
        "index": pa.array([r.get("index") for r in records], type=pa.int64()),
        "status": pa.array([r.get("status") for r in records], type=pa.string()),
        "error": pa.array([r.get("error") for r in records], type=pa.string()),
        "elapsed_s": pa.array([r.get("elapsed_s") for r in records], type=pa.float64()),
    }
    for name in metrics:
        values = [(r.get("metrics") or {}).get(name) if r.get("status") == "ok" else None for r in records]
        columns[f"metrics.{name}"] = pa.array([None if v is None else float(v) for v in values], type=pa.float64())
    with atomic_path(path) as tmp:
        pq.write_table(pa.table(columns), tmp)
    sync_folder(path.parent)  # the rename on disk too: the batch is what says its runs are done
    return path


def read_batch(path: Path) -> list:
    """The records of one batch file, in its order."""
    import pyarrow.parquet as pq

    return [json.loads(text) for text in pq.read_table(path, columns=["record"]).column("record").to_pylist()]


class BatchWriter:
    """Records collected as runs finish, written to ``folder`` a batch at a time (see the module)."""

    def __init__(self, folder: Path, metrics, runs: int = BATCH_RUNS, seconds: float = BATCH_SECONDS, clock=time.monotonic):
        self.folder, self.metrics = Path(folder), list(metrics)
        self.runs, self.seconds, self.clock = runs, seconds, clock
        existing = batch_files(self.folder)
        self.next_number = int(BATCH.match(existing[-1].name).group(1)) + 1 if existing else 1
        self.waiting: list = []
        self._since: float | None = None
        #: the batch files written, in order
        self.written: list = []

    def add(self, record: dict) -> Path | None:
        """Keep ``record``; write the batch when it is full or its first record waited long enough (its path, else None)."""
        if not self.waiting:
            self._since = self.clock()
        self.waiting.append(record)
        if len(self.waiting) >= self.runs or self.clock() - self._since >= self.seconds:
            return self.flush()
        return None

    def flush(self) -> Path | None:
        """Write the records waiting as one batch (None when none waits)."""
        if not self.waiting:
            return None
        path = write_batch(self.folder / batch_name(self.next_number), self.waiting, self.metrics)
        self.next_number += 1
        self.waiting, self._since = [], None
        self.written.append(path)
        return path
