"""The master's C stepping loop (orchestrator/cosim/native) against its Python loop: the same calls, the same numbers.

Failures in the loop (a doStep that fails, a get that fails, a diverging
row, an interrupt) are tested with both loops in tests/test_faults.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from auvsync_orchestrator.cosim import native
from auvsync_orchestrator.results.store import MemorySink, ResultWriter, Tee, load_results
from auvsync_orchestrator.run import run_cosim
from auvsync_orchestrator.scenario import load_scenario


def _run(name, fmu_dir, master="gauss-seidel", stop=20.0, sink=None):
    return run_cosim(load_scenario(name), fmu_dir, master, stop, 0.01, sink=sink)


def test_the_c_loop_is_built_and_used(fmu_dir):
    assert native.load() is not None, native.why_not()
    res = _run("circle", fmu_dir, stop=1.0)
    assert res.fmu_time_s > 0.0 and res.transfer_time_s > 0.0 and res.record_time_s > 0.0  # timed in C, per phase


@pytest.mark.parametrize("name, master", [("case1_acoustic", "gauss-seidel"), ("case2", "gauss-seidel"), ("case1", "jacobi"),
                                          ("circle", "gauss-seidel")])
@pytest.mark.golden
def test_c_loop_equals_the_python_loop_bit_for_bit(name, master, fmu_dir, monkeypatch):
    """A network with losses and TDMA, a formation schedule (signals of time), Jacobi: every recorded value equal."""
    fast = _run(name, fmu_dir, master)
    monkeypatch.setattr(native, "_loaded", {"fn": None})
    slow = _run(name, fmu_dir, master)
    assert fast.names == slow.names
    assert fast.values.shape == slow.values.shape == (2001, len(slow.names))
    assert np.array_equal(fast.time, slow.time)
    assert np.array_equal(fast.values, slow.values)


@pytest.mark.golden
def test_c_loop_streams_sparse_rows_like_the_python_loop(fmu_dir, tmp_path, monkeypatch):
    """--output-interval through a Tee of a full-rate memory sink and a Parquet writer (rows in blocks)."""
    outs = []
    for loop in ("c", "python"):
        if loop == "python":
            monkeypatch.setattr(native, "_loaded", {"fn": None})
        memory = MemorySink(steps=lambda times: np.arange(0, len(times), 250))
        with ResultWriter(tmp_path / loop, "parquet", every=7, batch_bytes=8 * 200 * 40) as writer:  # several parts
            _run("case1", fmu_dir, stop=30.0, sink=Tee(memory, writer))
        outs.append((memory.kept(), load_results(tmp_path / loop)))
    (t_c, v_c), df_c = outs[0]
    (t_p, v_p), df_p = outs[1]
    assert len(t_c) == 13 and np.array_equal(t_c, t_p) and np.array_equal(v_c, v_p)
    assert len(df_c) == 3001 // 7 + 2  # every 7th row and the last
    assert df_c.equals(df_p)


@pytest.mark.golden
def test_a_run_that_diverges_ends_at_the_same_row_with_the_same_message(fmu_dir, monkeypatch):
    """case2 under Jacobi at h = 0.01 s diverges after about 1.2 s (the sampled loop of auv3 goes unstable)."""
    from auvsync_orchestrator.common.errors import DivergenceError

    seen = []
    for loop in ("c", "python"):
        if loop == "python":
            monkeypatch.setattr(native, "_loaded", {"fn": None})
        with pytest.raises(DivergenceError) as err:
            _run("case2", fmu_dir, "jacobi")
        partial = err.value.partial
        seen.append((str(err.value), err.value.time, partial.values.shape, partial.values))
    (msg_c, t_c, shape_c, v_c), (msg_p, t_p, shape_p, v_p) = seen
    assert "Gamma reached" in msg_c and msg_c == msg_p
    assert 1.0 < t_c == t_p < 2.0
    assert shape_c == shape_p == (round(t_c / 0.01) + 1, shape_c[1])  # every row up to the diverged one
    assert np.array_equal(v_c, v_p)
