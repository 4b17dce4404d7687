"""What every package of the orchestrator may use: atomic file writes, temporary folders, signals, errors.

* :mod:`.atomic`: files that appear whole or not at all (summaries, records, FMUs);
* :mod:`.tempdirs`: the run's temporary folders, removed on every way out;
* :mod:`.interrupts`: SIGINT/SIGTERM turned into a stop at the end of a step;
* :mod:`.errors`: the errors of a run (a failed FMU call, a divergence, a timeout, an interrupt).
* :mod:`.filecache`: compiled files kept between builds (the C loop, the shim, the C FMUs' objects), checked before use.

May import: the standard library only (and numpy). Imported by every other package.
"""
