"""Results of a run: streamed to disk while it goes, loaded back as a pandas DataFrame.

A run's folder holds one table: ``time`` [s] and one column per recorded
``instance.variable``, one row per recorded communication point.

* ``parquet`` (default): the folder ``results.parquet/`` of part files
  ``part-00000.parquet``, ... - one complete Parquet file per batch of rows
  (zstd-compressed, floats byte-stream-split).
* ``csv``: ``results.csv``, a header line then one line per row
  (``%.17g``: floats read back bit for bit).

Why Parquet (through pyarrow) and not HDF5: pyarrow is a wheel with no
system library, pandas reads Parquet natively with column projection (the
plots of a 64-vehicle run read the columns they draw, not the 1,700 others),
and because every batch is a closed, self-contained file a run that is
killed keeps every batch written before it - an HDF5 file being written
when its process dies can be left unreadable as a whole.

Writers are *sinks* of the master (:meth:`auvsync_orchestrator.cosim.master.CoSimulation.run`):
``open(names, times)`` is called once before the first row and returns the
step indices the sink wants (``None``: every one); ``write(k, t, row)`` is
called for each of them with the row of recorded values at ``t = times[k]``
(a buffer the master reuses: a sink copies what it keeps).  The caller
closes the sink (``with writer:``), also when the run fails or is
interrupted, so the rows computed so far are on disk.

:func:`load_results` is the Python API to read a run back; the plots use
:class:`RunView`, which loads columns on demand.
"""

from __future__ import annotations

import math
import shutil
import time as _time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FORMATS = ("parquet", "csv")
PARQUET_DIR = "results.parquet"
CSV_FILE = "results.csv"
#: a batch: this many bytes of rows, or BATCH_ROWS rows if more (a part costs ~50 us per column besides its values:
#: fewer rows a part for a wider fleet made the writing grow as N^2; 160 MB for the 10,000 columns of 256 vehicles)
BATCH_BYTES, BATCH_ROWS = 16 << 20, 2048


def output_every(interval, step_size) -> int:
    """Record every k-th communication point for an output interval [s] (None: every point)."""
    if interval is None:
        return 1
    if not (isinstance(interval, (int, float)) and math.isfinite(interval) and interval > 0.0):
        raise ValueError(f"--output-interval must be a positive number of seconds, got {interval!r}")
    k = round(interval / step_size)
    if k < 1 or abs(k * step_size - interval) > 1e-9 * max(1.0, interval):
        raise ValueError(f"--output-interval {interval:g} s must be a whole multiple of the step {step_size:g} s")
    return int(k)


def output_steps(n_steps: int, every: int) -> np.ndarray:
    """Step indices 0, every, 2 every, ... and always the last one, n_steps."""
    steps = np.arange(0, n_steps + 1, every)
    if steps[-1] != n_steps:
        steps = np.append(steps, n_steps)
    return steps


class MemorySink:
    """Keeps the rows it wants in memory (``steps``: indices, a function of the times, or None for all)."""

    def __init__(self, steps=None):
        self._wanted = steps
        self.names: list = []
        self.time = np.empty(0)
        self.values = np.empty((0, 0))
        self.rows = 0

    def open(self, names, times):
        wanted = self._wanted(times) if callable(self._wanted) else self._wanted
        self.names = list(names)
        n = len(times) if wanted is None else len(wanted)
        self.time = np.empty(n)
        self.values = np.empty((n, len(self.names)))
        self.rows = 0
        return None if wanted is None else np.unique(np.asarray(wanted, dtype=np.int64))

    def write(self, k, t, row):
        self.time[self.rows] = t
        self.values[self.rows] = row
        self.rows += 1

    def write_block(self, ks, ts, rows):
        m = len(ts)
        self.time[self.rows:self.rows + m] = ts
        self.values[self.rows:self.rows + m] = rows
        self.rows += m

    def kept(self):
        """(time, values) of the rows written so far."""
        return self.time[: self.rows], self.values[: self.rows]


class Tee:
    """Forwards each row to every sink that wants it."""

    def __init__(self, *sinks):
        self.sinks = sinks
        self._masks = []

    def open(self, names, times):
        n = len(times)
        union = np.zeros(n, dtype=bool)
        self._masks = []
        for s in self.sinks:
            wanted = s.open(names, times)
            mask = np.ones(n, dtype=bool) if wanted is None else np.isin(np.arange(n), wanted)
            self._masks.append(mask)
            union |= mask
        return np.flatnonzero(union)

    def write(self, k, t, row):
        for s, mask in zip(self.sinks, self._masks):
            if mask[k]:
                s.write(k, t, row)

    def write_block(self, ks, ts, rows):
        """Rows of a block; row by row (every sink gets row k before any gets row k + 1) unless all sinks take blocks."""
        if not all(hasattr(s, "write_block") for s in self.sinks):
            for j in range(len(ts)):
                self.write(int(ks[j]), float(ts[j]), rows[j])
            return
        for s, mask in zip(self.sinks, self._masks):
            pick = mask[ks]
            if pick.all():
                s.write_block(ks, ts, rows)
            elif pick.any():
                s.write_block(ks[pick], ts[pick], rows[pick])


class ResultWriter:
    """Streams every ``every``-th row (and the last) to ``out_dir`` as Parquet or CSV.

    Rows are buffered and written per batch - when about ``batch_bytes`` of
    rows are waiting (default: :data:`BATCH_BYTES` or :data:`BATCH_ROWS`
    rows, whichever is more) or ``flush_seconds`` have passed since the
    last write (a Parquet part per batch) -
    so memory stays bounded whatever the run's length, and a run that dies
    loses at most the current batch (none when it fails with an exception:
    :meth:`close`, or leaving the ``with`` block, writes it).  The buffer
    holds a column per recorded variable (each one contiguous, handed to
    Arrow without a copy).
    """

    def __init__(self, out_dir, fmt: str = "parquet", every: int = 1, batch_bytes: int | None = None, flush_seconds: float = 60.0):
        if fmt not in FORMATS:
            raise ValueError(f"--format must be one of {FORMATS}, got {fmt!r}")
        if not (isinstance(every, int) and every >= 1):
            raise ValueError(f"every must be a whole number >= 1, got {every!r}")
        self.out_dir = Path(out_dir)
        self.fmt = fmt
        self.every = every
        self.batch_bytes = batch_bytes
        self.flush_seconds = flush_seconds
        self.names: list = []
        self.rows_written = 0
        self.last_time = None
        self._buf = None
        self._times = None
        self._n = 0
        self._parts = 0
        self._csv = None
        self._last_flush = 0.0
        self._schema = None

    @property
    def path(self) -> Path:
        return self.out_dir / (PARQUET_DIR if self.fmt == "parquet" else CSV_FILE)

    # --- sink protocol -----------------------------------------------------------
    def open(self, names, times):
        self.out_dir.mkdir(parents=True, exist_ok=True)
        if self.path.is_dir() and not self.path.is_symlink():  # its own earlier rows (a run's folder is claimed first:
            shutil.rmtree(self.path)  # auvsync_orchestrator.results.folder; the other format's file is left alone)
        elif self.path.exists() or self.path.is_symlink():
            self.path.unlink()
        self.names = list(names)
        row_bytes = 8 * (len(self.names) + 1)
        rows = self.batch_bytes // row_bytes if self.batch_bytes is not None else max(BATCH_BYTES // row_bytes, BATCH_ROWS)
        steps = output_steps(len(times) - 1, self.every)
        batch = int(min(max(rows, 16), 65536, len(steps)))  # (a short run's rows only: the buffer is touched column by column)
        self._buf = np.empty((len(self.names), batch))  # column-major: column j is _buf[j]
        self._times = np.empty(batch)
        self._n = 0
        self._parts = 0
        self.rows_written = 0
        self.last_time = None
        if self.fmt == "parquet":
            import pyarrow as pa

            self.path.mkdir()
            self._schema = pa.schema([pa.field(n, pa.float64()) for n in ["time"] + self.names])
        else:
            self._csv = open(self.path, "w", encoding="utf-8", newline="\n")
            self._csv.write(",".join(["time"] + self.names) + "\n")
            self._csv.flush()
        self._last_flush = _time.monotonic()
        return steps

    def write(self, k, t, row):
        self._times[self._n] = t
        self._buf[:, self._n] = row
        self._n += 1
        if self._n == len(self._times) or _time.monotonic() - self._last_flush > self.flush_seconds:
            self.flush()

    def write_block(self, ks, ts, rows):
        """Rows ``rows`` at times ``ts`` (steps ``ks``), as many ``write`` calls would."""
        done, m = 0, len(ts)
        while done < m:
            take = min(m - done, len(self._times) - self._n)
            self._times[self._n:self._n + take] = ts[done:done + take]
            self._buf[:, self._n:self._n + take] = rows[done:done + take].T
            self._n += take
            done += take
            if self._n == len(self._times):
                self.flush()
        if _time.monotonic() - self._last_flush > self.flush_seconds:
            self.flush()

    # --- batches -------------------------------------------------------------------
    def flush(self) -> None:
        """Write the rows waiting in the buffer."""
        n = self._n
        if n == 0 or self._buf is None:
            return
        if self.fmt == "parquet":
            self._write_part(n)
        else:
            data = np.column_stack([self._times[:n], self._buf[:, :n].T])
            np.savetxt(self._csv, data, delimiter=",", fmt="%.17g")
            self._csv.flush()
        self.rows_written += n
        self.last_time = float(self._times[n - 1])
        self._n = 0
        self._last_flush = _time.monotonic()

    def _write_part(self, n):
        import pyarrow as pa
        import pyarrow.parquet as pq

        columns = [pa.array(self._times[:n])] + [pa.array(column) for column in self._buf[:, :n]]
        table = pa.Table.from_arrays(columns, schema=self._schema)
        final = self.path / f"part-{self._parts:05d}.parquet"
        partial = self.path / f".{final.name}.tmp"
        # written aside (a dot file: Parquet dataset readers skip it), then renamed: a part file is complete or absent;
        # every part costs ~0.2 MB of metadata for 1,700 columns (hence large batches); all float64: no Arrow schema stored
        pq.write_table(table, partial, compression="zstd", use_byte_stream_split=True, use_dictionary=False, write_statistics=False,
                       store_schema=False)
        partial.rename(final)
        self._parts += 1

    def close(self) -> None:
        try:
            self.flush()
        finally:
            if self._csv is not None:
                self._csv.close()
                self._csv = None
            self._buf = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def results_path(out_dir) -> Path:
    """The results of the run in ``out_dir`` (Parquet folder or CSV file); FileNotFoundError if none."""
    out_dir = Path(out_dir)
    for candidate in (out_dir / PARQUET_DIR, out_dir / CSV_FILE):
        if candidate.exists():
            return candidate
    raise FileNotFoundError(f"no results in {out_dir} (looked for {PARQUET_DIR}/ and {CSV_FILE})")


def load_results(out_dir, columns=None):
    """The results of the run in ``out_dir`` as a pandas DataFrame.

    One row per recorded communication point, the column ``time`` [s] and
    one column per ``instance.variable`` (e.g. ``auv1.x``, ``auv1_ctrl.y_e``,
    ``sync.u_d_1``).  ``columns``: load only these (``time`` is always
    included); a name that is not in the results is a KeyError naming it.
    Reads ``results.parquet/`` (every complete part, in order) or
    ``results.csv``.
    """
    import pandas as pd

    path = results_path(out_dir)
    wanted = None if columns is None else ["time"] + [c for c in columns if c != "time"]
    if path.is_dir():
        import pyarrow.parquet as pq

        parts = sorted(path.glob("part-*.parquet"))
        if not parts:
            return pd.DataFrame(columns=wanted or ["time"], dtype=float)
        schema = pq.read_schema(parts[0])
        if wanted is not None:
            missing = [c for c in wanted if c not in schema.names]
            if missing:
                raise KeyError(f"{path}: no column(s) {missing}")
        tables = [pq.read_table(p, columns=wanted) for p in parts]
        import pyarrow as pa

        return pa.concat_tables(tables).to_pandas()
    header = path.read_text(encoding="utf-8").split("\n", 1)[0].split(",") if path.stat().st_size else []
    if wanted is not None:
        missing = [c for c in wanted if c not in header]
        if missing:
            raise KeyError(f"{path}: no column(s) {missing}")
    # %.17g round-trips; pandas < 3 parses it exactly only with float_precision="round_trip" (3 does by default)
    exact = {"float_precision": "round_trip"} if int(pd.__version__.split(".")[0]) < 3 else {}
    return pd.read_csv(path, usecols=wanted, **exact)[wanted or header]


class RunView:
    """A run on disk seen like :class:`Results`: ``time``, ``names``, ``column(name)``.

    Columns are read when first asked for (Parquet) and kept, so plotting a large run holds only the
    columns drawn.  The part files are opened once (their footers, which list every column, parsed
    once), until :meth:`close`: a column costs the same in a run of 4 vehicles as in one of 256.
    """

    def __init__(self, out_dir):
        self.out_dir = Path(out_dir)
        self.path = results_path(out_dir)
        self._cache: dict = {}
        self._parts: list = []
        self._open: list | None = None
        self._index: dict = {}
        if self.path.is_dir():
            self._parts = sorted(self.path.glob("part-*.parquet"))
            stored = self._files()[0].schema_arrow.names if self._parts else []
            self._index = {n: k for k, n in enumerate(stored)}
            self.names = [n for n in stored if n != "time"]
        else:
            frame = load_results(out_dir)
            self.names = [c for c in frame.columns if c != "time"]
            self._cache = {c: frame[c].to_numpy() for c in frame.columns}
            self._index = {c: k for k, c in enumerate(frame.columns)}
        self.time = self._get("time")

    def _get(self, name):
        if name not in self._cache:
            self._load([name])
        return self._cache[name]

    def _load(self, names) -> None:
        """Read ``names`` (not cached yet) from every part, in order (as load_results concatenates them), in one call per part."""
        if not self._parts:
            frame = load_results(self.out_dir, names)
            self._cache.update({n: frame[n].to_numpy() for n in names})
            return
        tables = [f.read(names, use_threads=False) for f in self._files()]
        for k, name in enumerate(names):
            self._cache[name] = np.concatenate([t.column(k).to_numpy() for t in tables])

    def _files(self) -> list:
        """The part files, open (opened on first use)."""
        if self._open is None:
            import pyarrow.parquet as pq

            self._open = [pq.ParquetFile(p) for p in self._parts]
        return self._open

    def close(self) -> None:
        """Close the part files (the columns read stay)."""
        for f in self._open or ():
            f.close()
        self._open = None

    def column(self, name: str) -> np.ndarray:
        if name == "time" or name not in self._index:
            raise KeyError(f"{self.path}: no column {name!r}")
        return self._get(name)

    def columns(self, names) -> np.ndarray:
        """The columns ``names`` side by side, shape (rows, len(names)); those not read yet are read together."""
        for name in names:
            if name == "time" or name not in self._index:
                raise KeyError(f"{self.path}: no column {name!r}")
        missing = list(dict.fromkeys(n for n in names if n not in self._cache))
        if missing:
            self._load(missing)
        return np.column_stack([self._cache[n] for n in names]) if names else np.empty((len(self.time), 0))

    @property
    def values(self) -> np.ndarray:
        """Every column (loads them all)."""
        return np.column_stack([self.column(n) for n in self.names]) if self.names else np.empty((len(self.time), 0))


@dataclass
class Results:
    """Recorded outputs: ``time`` [s] and one column per ``instance.variable``."""

    names: list
    time: np.ndarray
    #: shape (len(time), len(names)); None when the rows went to a sink (see CoSimulation.run)
    values: np.ndarray
    wall_time_s: float = 0.0
    #: time inside the FMUs' doStep calls [s]
    fmu_time_s: float = 0.0
    steps: int = 0
    #: time in getReal/setReal of connections (includes the controllers'
    #: on-demand evaluation of their outputs) and of recording [s]
    transfer_time_s: float = 0.0
    record_time_s: float = 0.0
    #: time of the stepping loop alone (no instantiation or initialisation) [s]
    loop_time_s: float = 0.0
    #: reference simulator only: evaluations of the right-hand side
    rhs_evaluations: int = 0

    def column(self, name: str) -> np.ndarray:
        return self.values[:, self._position(name)]

    def columns(self, names) -> np.ndarray:
        """The columns ``names`` side by side, shape (rows, len(names))."""
        return self.values[:, [self._position(n) for n in names]]

    def _position(self, name: str) -> int:
        """The index of ``name`` in ``names`` (a dict built once per list of names: a wide fleet asks thousands)."""
        index = self.__dict__.get("_index")
        if index is None or index[0] is not self.names or index[1] != len(self.names):
            index = self.__dict__["_index"] = (self.names, len(self.names), {n: k for k, n in reversed(list(enumerate(self.names)))})
        try:
            return index[2][name]
        except KeyError:
            raise ValueError(f"{name!r} is not in list") from None


def columns_of(results, names) -> np.ndarray:
    """``results``' columns ``names`` side by side, shape (rows, len(names)): in one read where it can (``columns``)."""
    if hasattr(results, "columns"):
        return results.columns(names)
    return np.column_stack([results.column(n) for n in names]) if names else np.empty((len(results.time), 0))
