"""The command line's one-line progress bar (stderr), which ``auvsync run`` draws while a run goes."""

from __future__ import annotations


class ProgressBar:
    """A one-line progress bar on stderr, shown only once a run has taken more than 2 s."""

    def __init__(self, stream, delay: float = 2.0, width: int = 40):
        import time

        self.stream = stream
        self.delay = delay
        self.width = width
        self.clock = time.perf_counter
        self.start = self.clock()
        self.last = 0.0
        self.shown = False

    def __call__(self, done, total):
        now = self.clock()
        if now - self.start < self.delay or now - self.last < 0.2:
            return
        self.last = now
        frac = min(max(done / total, 0.0), 1.0) if total else 1.0
        filled = int(frac * self.width)
        eta = (now - self.start) * (1 - frac) / frac if frac > 0 else float("nan")
        self.stream.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {100 * frac:5.1f} %  eta {eta:5.0f} s")
        self.stream.flush()
        self.shown = True

    def close(self):
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
            self.shown = False
