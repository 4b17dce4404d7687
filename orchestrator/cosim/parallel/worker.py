"""A spawned worker process of the parallel master: its share of the vehicles, in lock-step with the coordinator."""

from __future__ import annotations

import os
import signal
import threading
from multiprocessing import shared_memory

import numpy as np

from ...common import tempdirs
from ...common.errors import CoSimulationError, DivergenceError, FmuTimeoutError
from .shares import N_COLS, Share


def worker(scenario, fmus, vehicles, times, record_at, columns, names, barrier, errors, wait_s):
    """A spawned worker: its share of the vehicles, stepped in lock-step with the coordinator.

    ``wait_s``: the longest wait at a barrier (None: no limit), so that a worker
    does not outlive a coordinator whose watchdog ended it.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the coordinator handles interrupts and stops the workers
    blocks = [shared_memory.SharedMemory(name=n) for n in names]
    exchange = np.ndarray((len(scenario.vehicles), N_COLS), dtype=np.float64, buffer=blocks[0].buf)
    row = np.ndarray((len(columns),), dtype=np.float64, buffer=blocks[1].buf)
    fmu_times = np.ndarray((len(blocks[2].buf) // 8,), dtype=np.float64, buffer=blocks[2].buf)  # [s] per process
    share = Share(scenario, fmus, vehicles, with_sync=False)
    h = float(times[1] - times[0])
    try:
        share.start(float(times[0]), float(times[-1]), columns)

        def exchange_step(k, record):
            share.send_up(exchange)
            barrier.wait(wait_s)
            barrier.wait(wait_s)  # the coordinator has written u_d (and handed the last row to its sink)
            share.take_down(exchange)
            if record and record_at[k]:
                share.record(row)

        exchange_step(0, False)  # initialisation mode
        share.exit_init()
        exchange_step(0, True)
        for k in range(len(times) - 1):
            share.step(float(times[k]), h)
            exchange_step(k + 1, True)
        fmu_times[vehicles[0]] = share.fmu_time  # (worker j steps vehicles j, j + jobs, ...)
        barrier.wait(wait_s)  # the last row is in shared memory
        share.terminate()
    except threading.BrokenBarrierError:
        pass  # the coordinator stopped the run
    except BaseException as err:  # noqa: BLE001 - everything goes back to the coordinator
        if isinstance(err, CoSimulationError):
            errors.put((type(err).__name__, str(err), err.instance, err.variable, err.time))
        else:
            errors.put(("CoSimulationError", f"worker for vehicles {vehicles}: {err!r}", None, None, None))
        barrier.abort()
    finally:
        share.free()
        exchange = row = fmu_times = None
        for b in blocks:
            b.close()
        tempdirs.remove_all()  # this process's copies of the FMUs
        errors.close()
        errors.join_thread()  # the message (if any) is out
        # Leave without finalising the interpreter: pythonfmu's binaries stay
        # loaded, and a finalisation with them loaded aborts now and then.
        os._exit(0)


def worker_error(item) -> CoSimulationError:
    """A worker's error as it was raised there (its kind, instance, variable and time kept)."""
    kind, message, instance, variable, t = item
    cls = {"DivergenceError": DivergenceError, "FmuTimeoutError": FmuTimeoutError}.get(kind, CoSimulationError)
    return cls(message, instance=instance, variable=variable, time=t)
