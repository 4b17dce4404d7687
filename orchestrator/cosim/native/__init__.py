"""The master's stepping loop in C (``stepper.c``): built on first use, loaded with ctypes.

A communication step of the Python loop costs a ctypes call per FMI call
(about 0.4 us each, 52 per step for case1) plus the loop's own bytecode.
:class:`CLoop` hands the same calls, prepared once, to ``stepper.c``,
which makes them for a block of steps and returns.  The calls, their order
and their arguments are those of the Python loop, so the results are the
same bit for bit (``tests/test_native.py``).

The library is compiled with the C compiler the FMUs' build uses (``CC``,
else ``cc``) into ``$AUVSYNC_CACHE`` (default ``$XDG_CACHE_HOME/auvsync``,
else ``~/.cache/auvsync``), named by a hash of its source, the compiler
(its path and ``--version`` output), the flags and the platform, and
written atomically, so concurrent runs share one build.  A shared library
is code: only one this user built is loaded.

- The cache folder must be this user's, not a symbolic link, and not
  writable by group or others (``lstat``); so must the library and its
  sidecar ``stepper-<key>.so.sha256``, which holds the sha256 of the file as
  built.  The file is hashed and compared before each load; a file that
  fails a check is rebuilt (replaced atomically), never loaded
  (:mod:`auvsync_orchestrator.common.filecache` makes these checks).
- A cache that cannot be used (not writable, refused by a check) gives way
  to a private folder of this process (``mkdtemp``, mode 0700), built into
  anew and removed when the process ends (:mod:`auvsync_orchestrator.common.tempdirs`).
  :func:`cache_problem` says why.

Without a compiler, or with ``AUVSYNC_C_LOOP=0``, :func:`load` returns None
and the master keeps its Python loop.

It is loaded as a ``ctypes.PyDLL``: the loop holds the GIL, so the Python
FMUs it calls (pythonfmu, the loader shim) take it without a hand-over;
their Python code still runs signal handlers.  Under the watchdog
(``--fmu-timeout``) it is called through ``ctypes.CDLL`` instead, which
releases the GIL, and writes before each call which one it makes
(:attr:`CLoop.mark`), which the watchdog samples.

May import: :mod:`auvsync_orchestrator.common` (its temporary folders) only.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np

from ...common import filecache, tempdirs

SOURCE = Path(__file__).with_name("stepper.c")

FAILED_NONE, FAILED_STEP, FAILED_EXCHANGE, FAILED_RECORD, FAILED_SIGNAL = 0, 1, 2, 3, 4

_loaded: dict = {}


class Op(ctypes.Structure):
    _fields_ = [("fn", ctypes.c_void_p), ("comp", ctypes.c_void_p), ("vrs", ctypes.c_void_p), ("n", ctypes.c_size_t),
                ("buf", ctypes.c_void_p), ("set", ctypes.c_int), ("pad", ctypes.c_int), ("stride", ctypes.c_long),
                ("mask", ctypes.c_void_p),
                # an FMI 3 instance's call: fmi3Get/SetFloat64 of whole arrays, the elements at picks (see stepper.c)
                ("fmi3", ctypes.c_long), ("vrs3", ctypes.c_void_p), ("nvr3", ctypes.c_size_t), ("raw", ctypes.c_void_p),
                ("n_values", ctypes.c_size_t), ("picks", ctypes.c_void_p), ("spans", ctypes.c_void_p), ("n_spans", ctypes.c_size_t)]


class Step(ctypes.Structure):
    _fields_ = [("fn", ctypes.c_void_p), ("comp", ctypes.c_void_p), ("fmi3", ctypes.c_long)]


def _fmi3_fields(native) -> dict:
    """The Op fields of an FMI 3 call: ``native`` = (fn, vrs3, nvr3, raw, n_values, picks, spans, n_spans)."""
    fn, vrs3, nvr3, raw, n_values, picks, spans, n_spans = native
    return dict(fn=fn, fmi3=1, vrs3=vrs3, nvr3=nvr3, raw=raw, n_values=n_values, picks=picks, spans=spans, n_spans=n_spans)


def enabled_by_environment() -> bool:
    return os.environ.get("AUVSYNC_C_LOOP", "1").lower() not in ("0", "no", "off", "false")


#: how the library is compiled (part of its key)
FLAGS = ("-shared", "-fPIC", "-O2", "-fvisibility=hidden")


def _compiler() -> tuple:
    """(full path of the C compiler, what its ``--version`` says); OSError without one."""
    return filecache.compiler(os.environ.get("CC", "cc"))


def library_name(compiler=None) -> str:
    """``stepper-<key>.so``: the key hashes the source, the compiler (path, version), the flags and the platform."""
    path, version = compiler or _compiler()
    h = hashlib.sha256(SOURCE.read_bytes())
    for part in (path, version, " ".join(FLAGS), sys.platform, platform.machine(), " ".join(platform.libc_ver())):
        h.update(b"\0" + part.encode())
    return f"stepper-{h.hexdigest()[:16]}.so"


def _compile(tmp: str, compiler_path: str) -> None:
    done = subprocess.run([compiler_path, *FLAGS, "-o", tmp, str(SOURCE)], capture_output=True, text=True)
    if done.returncode != 0:
        raise OSError(f"compiling {SOURCE.name} failed: {done.stderr.strip()[-500:]}")


def _built() -> Path:
    """A library we built and verified: in the cache (built there if missing or not verified), else in a private folder."""
    compiler = _compiler()
    name = library_name(compiler)
    try:
        lib = filecache.usable() / name
        if not filecache.verified(lib):
            filecache.store(lib, lambda tmp: _compile(tmp, compiler[0]))
        if filecache.verified(lib):
            return lib
        raise OSError(f"{lib}: changed right after it was built")
    except OSError as err:
        _loaded["cache"] = str(err)
    private = Path(tempdirs.make("auvsync-native-"))
    lib = private / name
    filecache.store(lib, lambda tmp: _compile(tmp, compiler[0]))
    if not filecache.verified(lib):
        raise OSError(f"{lib}: the private build does not verify")
    return lib


def load(release_gil: bool = False):
    """The ``auvsync_run_steps`` function, or None (see :func:`why_not`).

    ``release_gil``: the variant that lets other Python threads run during
    the call (a watchdog must sample the marks while the loop runs; each
    Python FMU then takes the GIL per call, which costs a little).
    """
    key = "fn_released" if release_gil else "fn"
    if not enabled_by_environment():  # (not kept: the environment may say otherwise at the next run)
        _loaded["why"] = "AUVSYNC_C_LOOP=0"
        return None
    if key in _loaded:
        return _loaded[key]
    fn = None
    if _loaded.get("fn", False) is None:  # the library could not be had (or a test switched it off)
        fn = None
    else:
        try:
            if "path" not in _loaded:
                _loaded["path"] = str(_built())
            path = _loaded["path"]
            lib = ctypes.CDLL(path) if release_gil else ctypes.PyDLL(path)
            fn = lib.auvsync_run_steps
            p = ctypes.POINTER
            fn.argtypes = [p(Step), ctypes.c_int, p(Op), ctypes.c_int, p(Op), ctypes.c_int, p(Op), ctypes.c_int,
                           ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_double,
                           ctypes.c_void_p, ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long, p(ctypes.c_long),
                           p(ctypes.c_long), p(ctypes.c_double), p(ctypes.c_long)]
            fn.restype = ctypes.c_long
            _loaded.pop("why", None)
        except OSError as err:
            _loaded["why"] = str(err)
            fn = None
    _loaded[key] = fn
    return fn


def why_not() -> str | None:
    """Why :func:`load` returned None (None if it did not, or was not called)."""
    return _loaded.get("why")


def library_path() -> str | None:
    """The file :func:`load` loaded (None if none)."""
    return _loaded.get("path")


def cache_problem() -> str | None:
    """Why :func:`load` did not use the cache but a private folder (None if it used the cache, or was not called)."""
    return _loaded.get("cache")


def _address(obj) -> int:
    return ctypes.cast(obj, ctypes.c_void_p).value


class CLoop:
    """The prepared calls of one run's step, and the blocks of rows they fill.

    ``steppers``: (fmi2DoStep, component) per instance in order; ``signals``:
    the master's signal writers (inputs that are functions of time, set where
    their values change); ``exchange`` and ``record``: the master's ready
    calls (``auvsync_orchestrator.cosim.calls.Ready``: function, component, value
    references, count, buffer, and whether it sets); ``row``: the numpy row
    the record calls write into.
    """

    def __init__(self, fn, steppers, signals, exchange, record, row, times, record_at, block: int = 256, native_of=None):
        """``native_of(x, vrs, sets)``: None for an FMI 2 instance's call, else its FMI 3 form (see :func:`_fmi3_fields`);
        ``steppers`` hold (doStep, component) or, for an FMI 3 instance, (fmi3DoStep, component, True)."""
        self.fn = fn
        self.block_rows = block
        self.native_of = native_of or (lambda x, vrs, sets: None)
        self.steps = (Step * max(len(steppers), 1))(*[Step(_address(f), c, int(bool(rest and rest[0]))) for f, c, *rest in steppers])
        self.n_steps = len(steppers)
        self.signals = signals
        self.signal_values = [np.zeros((block, w.n)) for w in signals]
        self.signal_mask = [np.zeros(block, dtype=np.uint8) for w in signals]
        self.signal = (Op * max(len(signals), 1))(*[
            self._op(w.x, w.x.c_set, w.x.fmu.component, w.vrs, w.n, values.ctypes.data, True, w.n, mask.ctypes.data)
            for w, values, mask in zip(signals, self.signal_values, self.signal_mask)])
        self.exchange = self._ops(exchange)
        self.n_exchange = len(exchange)
        self.record = self._ops(record)
        self.n_record = len(record)
        self.row = row
        self.times = times
        self.record_at = record_at
        self.rows = np.zeros((block, len(row)))
        self.row_steps = np.zeros(block, dtype=np.int64)
        #: rows of the block so far (the C loop counts on from it; whoever hands the rows on sets it back to 0)
        self.n_rows = ctypes.c_long(0)
        self.failed = (ctypes.c_long * 3)()
        self.spent = (ctypes.c_double * 3)()
        #: step, phase (FAILED_STEP, ...) and index of the call being made, written before each call
        self.mark = (ctypes.c_long * 3)(-1, FAILED_NONE, 0)
        #: held while the rows of a block are handed on (by the master, or from the watchdog's thread: Recording.take_rows)
        self.lock = threading.Lock()

    def _op(self, x, fn, comp, vrs, n, buf, sets, stride=0, mask=None, plain=False) -> Op:
        native = None if plain else self.native_of(x, vrs, sets)
        fields = dict(fn=_address(fn)) if native is None else _fmi3_fields(native)
        return Op(comp=comp, vrs=ctypes.addressof(vrs), n=n, buf=buf, set=1 if sets else 0, stride=stride, mask=mask, **fields)

    def _ops(self, ready):
        return (Op * max(len(ready), 1))(*[self._integers(r) if r.integers is not None else
                                           self._op(r.x, r.fn, r.comp, r.vrs, r.n, ctypes.addressof(r.buf), r.sets, plain=r.plain)
                                           for r in ready])

    @staticmethod
    def _integers(r) -> Op:
        """The Op of an FMI 2 Integer read (``r.integers``: fmi2GetInteger and an int buffer): made here, without a callback."""
        get, ints = r.integers
        return Op(fn=_address(get), comp=r.comp, vrs=ctypes.addressof(r.vrs), n=r.n, buf=ctypes.addressof(r.buf), set=2,
                  raw=ctypes.addressof(ints))

    def _signals(self, k0, k1):
        """Each signal's values at the end of steps k0 .. k1-1, and where they change; their last values after each step.

        A function of time that drives the inputs of several instances (a formation's offsets) is evaluated once per time.
        """
        lasts = []
        times = self.times[k0 + 1:k1 + 1].tolist()
        of_fn: dict = {}
        for w, values, mask in zip(self.signals, self.signal_values, self.signal_mask):
            last, after = w.last, []
            if w.fn not in of_fn:
                of_fn[w.fn] = [w.fn(t) for t in times]
            positions = w.positions
            for j, all_values in enumerate(of_fn[w.fn]):
                picked = [all_values[pos] for pos in positions]
                if picked == last:
                    mask[j] = 0
                else:
                    mask[j] = 1
                    values[j] = picked
                    last = picked
                after.append(last)
            lasts.append(after)
        return lasts

    def run(self, k0: int, k1: int, h: float):
        """Steps k0 .. k1-1 at most: (first step not completed, (phase, index, status) of a failed call); rows in :attr:`n_rows`."""
        k1 = min(k1, k0 + self.block_rows)
        lasts = self._signals(k0, k1)
        k = self.fn(self.steps, self.n_steps, self.signal, len(self.signals), self.exchange, self.n_exchange, self.record, self.n_record,
                    self.times.ctypes.data, self.record_at.ctypes.data, k0, k1, h,
                    self.row.ctypes.data, len(self.row), self.rows.ctypes.data, self.row_steps.ctypes.data, self.block_rows,
                    ctypes.byref(self.n_rows), self.failed, self.spent, self.mark)
        failed = tuple(self.failed)
        # the last step whose signal inputs were set: k - 1, or k itself when its exchange or row failed
        applied = k - 1 if failed[0] in (FAILED_NONE, FAILED_STEP, FAILED_SIGNAL) else k
        if applied >= k0:
            for w, after in zip(self.signals, lasts):
                w.last = after[applied - k0]
        return int(k), failed

