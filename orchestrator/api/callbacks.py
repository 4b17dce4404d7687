"""The user's progress callback, guarded: what it raises is kept, not raised into the run, and said at the run's end.

`runs.execute` wraps the callback in a `Guarded`; once the run's
``summary.json`` is written, a callback that raised is a
[`ProgressCallbackError`][auvsync.ProgressCallbackError] that carries the [`Run`][auvsync.Run].

May import: nothing of the orchestrator.
"""

from __future__ import annotations

from typing import Callable

#: a progress callback: (communication points done, points in all)
Progress = Callable[[int, int], None]


class ProgressCallbackError(RuntimeError):
    """The progress callback raised; the run went on without it and its folder is complete.

    Raised after ``summary.json`` is written.  Attributes: ``run``, the [`Run`][auvsync.Run]; the
    callback's exception is the ``__cause__``.
    """

    def __init__(self, message: str, run):
        super().__init__(message)
        self.run = run


class Guarded:
    """A progress callback whose first exception is kept (and the callback no longer called), not raised into the run."""

    def __init__(self, progress: Progress):
        self.progress = progress
        self.error: Exception | None = None

    def __call__(self, done: int, total: int) -> None:
        if self.error is None:
            try:
                self.progress(done, total)
            except Exception as err:  # the user's code: whatever it raises, the run goes on and says so at its end
                self.error = err
