"""Progress: how far the run is, reported to a callback ``progress(k, n_steps)`` (k of n_steps steps done).

The Python loops report every :data:`EVERY` steps (k = 1, 65, 129, ...), the
C loop after each block of steps (about ``BLOCK_SECONDS`` of them).  The
callback only watches: what it does has no effect on the run.
"""

from __future__ import annotations

#: steps between two reports of a Python loop (a power of two: the test is one bitwise and)
EVERY = 64


class Progress:
    """The reports of one run of ``n_steps`` communication steps to ``callback``."""

    __slots__ = ("callback", "n_steps")

    def __init__(self, callback, n_steps: int):
        self.callback, self.n_steps = callback, n_steps

    def after_step(self, k: int) -> None:
        """Step k (from 0) is done: reported every EVERY steps."""
        if (k & (EVERY - 1)) == 0:
            self.callback(k + 1, self.n_steps)

    def after_block(self, k_end: int) -> None:
        """The steps up to ``k_end`` are done (a block of the C loop)."""
        self.callback(k_end, self.n_steps)


def progress_of(callback, n_steps: int):
    """A :class:`Progress` for ``callback``, or None without one (the loops then skip the reports)."""
    return None if callback is None else Progress(callback, n_steps)
