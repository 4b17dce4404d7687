"""A wide fleet's results: batches of BATCH_ROWS rows whatever the width, columns read back bit for bit.

The writer's buffer holds one column per variable; rows go in one by one (``write``) and in blocks
(``write_block``), and must come back in order, in both formats, through ``load_results`` and through
``RunView`` (which opens the part files once and reads one column of each).
"""

import numpy as np
import pytest

from auvsync_orchestrator.results.store import BATCH_BYTES, BATCH_ROWS, ResultWriter, RunView, load_results

COLUMNS = 3000  # 24 kB a row: BATCH_BYTES holds fewer than BATCH_ROWS of them


def _rows(n_rows, n_cols, seed=3):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.standard_normal((n_rows, n_cols)), axis=0)


def _write(writer, names, times, values, block=97):
    """Rows through write() for the first 10, then write_block() in blocks of ``block`` rows."""
    writer.open(names, times)
    for k in range(10):
        writer.write(k, float(times[k]), values[k].copy())
    k = 10
    while k < len(times):
        m = min(block, len(times) - k)
        writer.write_block(np.arange(k, k + m), times[k:k + m], values[k:k + m])
        k += m
    writer.close()


def test_a_wide_run_is_written_in_parts_of_batch_rows_and_read_back_bit_for_bit(tmp_path):
    assert BATCH_BYTES // (8 * (COLUMNS + 1)) < BATCH_ROWS  # the floor is what sets the batch here
    n_rows = BATCH_ROWS + 300
    names = [f"v{j // 3}.{'xyz'[j % 3]}" for j in range(COLUMNS)]
    times = 0.01 * np.arange(n_rows)
    values = _rows(n_rows, COLUMNS)
    _write(ResultWriter(tmp_path, "parquet"), names, times, values)
    import pyarrow.parquet as pq

    parts = sorted((tmp_path / "results.parquet").glob("part-*.parquet"))
    assert [pq.ParquetFile(p).metadata.num_rows for p in parts] == [BATCH_ROWS, 300]
    view = RunView(tmp_path)
    assert view.names == names and np.array_equal(view.time, times)
    for j in (0, 1, 1234, COLUMNS - 1):
        assert np.array_equal(view.column(names[j]), values[:, j]), names[j]
    frame = load_results(tmp_path, columns=[names[7], names[2999]])
    assert np.array_equal(frame[names[7]].to_numpy(), values[:, 7]) and np.array_equal(frame[names[2999]].to_numpy(), values[:, 2999])
    with pytest.raises(KeyError, match="no column 'v0.w'"):
        view.column("v0.w")
    with pytest.raises(KeyError, match="no column 'time'"):
        view.column("time")  # (time is view.time, not one of the recorded variables)


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_rows_one_by_one_and_in_blocks_across_batches_keep_their_order(fmt, tmp_path):
    names = [f"c{j}" for j in range(5)]
    times = 0.5 * np.arange(503)
    values = _rows(503, 5, seed=4)
    _write(ResultWriter(tmp_path, fmt, batch_bytes=8 * 6 * 64), names, times, values, block=150)  # batches of 64 rows
    view = RunView(tmp_path)
    assert np.array_equal(view.time, times)
    assert np.array_equal(view.values, values)
    if fmt == "parquet":
        assert len(list((tmp_path / "results.parquet").glob("part-*.parquet"))) == 8


def test_a_closed_view_keeps_its_columns_and_opens_the_parts_again_to_read_more(tmp_path):
    names = [f"c{j}" for j in range(4)]
    times = 0.1 * np.arange(300)
    values = _rows(300, 4, seed=5)
    _write(ResultWriter(tmp_path, "parquet", batch_bytes=8 * 5 * 100), names, times, values)  # 3 parts
    view = RunView(tmp_path)
    first = view.column("c1")
    view.close()
    assert view.column("c1") is first  # kept
    assert np.array_equal(view.columns(["c3", "c0"]), values[:, [3, 0]])  # read after the close
    view.close()
    view.close()  # (twice: nothing to close)
