"""Instances kept between runs of one process, reset instead of instantiated again (a campaign's long-lived worker).

Within :func:`reusing_instances`, :class:`~.execution.Execution` takes each
instance it needs from the :class:`InstancePool` when one of that FMU file
and instance name is there, and calls ``fmi2Reset`` (FMI 2.0, section 2.1.6)
or ``fmi3Reset`` (FMI 3.0, section 3.2.1) on it instead of instantiating it;
after a run that ended with every instance terminated, the instances go back
to the pool instead of ``fmi2FreeInstance``.  An instance of a run that
failed, or of an FMU that returned Fatal, is freed (or left alone) as
without a pool: only an instance in a known state is reset.

Reset puts an instance back where instantiation left it: the start values
of every variable, nothing of the run before (pythonfmu builds its slave
object anew; the C FMUs clear their instance).  The pool is entered by the
code that owns the process (the campaign's worker): outside it, every run
instantiates and frees its instances as before.
"""

from __future__ import annotations

from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path

_POOL: ContextVar = ContextVar("auvsync_instance_pool", default=None)


def _key(fmu: str, instance_name: str) -> tuple:
    """An instance's place in the pool: its FMU file (path, modification time, size) and its name."""
    st = Path(fmu).stat()
    return (str(Path(fmu).resolve()), st.st_mtime_ns, st.st_size, instance_name)


class InstancePool:
    """Terminated instances (:class:`~.calls.Loaded`), by FMU file and instance name, waiting for their next run."""

    def __init__(self):
        self._idle: dict = {}
        #: instances taken from the pool (reset) and instantiated anew, over the pool's life
        self.reused = 0
        self.created = 0

    def take(self, fmu: str, instance_name: str):
        """An idle instance of ``fmu`` named ``instance_name`` (None: none, instantiate one)."""
        return self._idle.pop(_key(fmu, instance_name), None)

    def give(self, fmu: str, x) -> bool:
        """Keep ``x`` for a later run; False when one of that name is kept already (the caller frees ``x``)."""
        key = _key(fmu, x.name)
        if key in self._idle:
            return False
        self._idle[key] = x
        return True

    def drain(self) -> list:
        """Every idle instance, removed from the pool (for the caller to free)."""
        idle, self._idle = list(self._idle.values()), {}
        return idle

    def __len__(self) -> int:
        return len(self._idle)


def current_pool() -> InstancePool | None:
    """The pool of the running context, or None (instances are instantiated and freed)."""
    return _POOL.get()


@contextmanager
def reusing_instances(pool: InstancePool):
    """Runs in this block take and give back their instances through ``pool``."""
    token = _POOL.set(pool)
    try:
        yield pool
    finally:
        _POOL.reset(token)
