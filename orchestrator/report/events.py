"""The packet log as the report reads it (:func:`read_log`): every row it keeps checked, a long log thinned.

``network_events.csv`` (the sync FMU's ``event_log``: ``time,event,sender,receiver,stamp``,
vehicles 1-based) is read row by row, never whole: a kept row that is not one the log writes
(a time that is no finite number, a vehicle outside the fleet) is a :class:`LogError` naming
its line.  The ``event`` column is text from a file and stays text: it reaches the page only
as JSON data that ``replay.js`` puts into attributes and text nodes.

Above :data:`MAX_EVENTS` rows the log is thinned as it is read: every ``stride``-th row is
kept, the stride doubling each time the kept rows would pass the bound (so memory stays
bounded and the rows kept are spread evenly over the whole log); the :class:`Log` says by how
much, and the page says so.  A 6-million-row log is read in a few seconds into at most
:data:`MAX_EVENTS` rows.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

#: at most this many rows of the packet log reach the page (and the figures made for it)
MAX_EVENTS = 20_000
#: the log's columns, in order
COLUMNS = ("time", "event", "sender", "receiver", "stamp")


class LogError(ValueError):
    """A row of the packet log that no run writes: the message names the file and the line."""


@dataclass(frozen=True)
class Log:
    """The rows kept (``events``: (t, kind, sender, receiver, stamp), 0-based, receiver -1 for "sent"),
    how many the file holds (``total``) and every how many rows one was kept (``stride``, 1: all)."""

    events: list
    total: int
    stride: int

    @property
    def thinned(self) -> bool:
        return self.stride > 1


def _number(text: str, what: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise LogError(f"{where}: {what} {text[:40]!r} is not a number") from None
    if not math.isfinite(value):
        raise LogError(f"{where}: {what} {text[:40]!r} is not a finite number")
    return value


def _vehicle(text: str, what: str, n_vehicles: int, where: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= n_vehicles:
        raise LogError(f"{where}: {what} {text[:40]!r} is not a vehicle of this run (1..{n_vehicles})")
    return int(text) - 1


def _row(fields: list, n_vehicles: int, where: str) -> tuple:
    if len(fields) != len(COLUMNS):
        raise LogError(f"{where}: {len(fields)} fields, a row of the packet log has {len(COLUMNS)} ({','.join(COLUMNS)})")
    t, kind, sender, receiver, stamp = fields
    receiver_index = _vehicle(receiver, "receiver", n_vehicles, where) if receiver else -1
    return (_number(t, "time", where), kind, _vehicle(sender, "sender", n_vehicles, where), receiver_index,
            _number(stamp, "stamp", where))


def read_log(path: Path, n_vehicles: int, max_events: int = MAX_EVENTS) -> Log:
    """The packet log at ``path`` of a run of ``n_vehicles``, at most ``max_events`` rows of it (see the module)."""
    kept: list = []
    stride, total = 1, 0
    with open(path, newline="", encoding="utf-8", errors="replace") as f:
        rows = csv.reader(f)
        header = next(rows, None)
        if header is None:
            return Log([], 0, 1)
        if tuple(header) != COLUMNS:
            raise LogError(f"{path}: line 1: not the packet log's header ({','.join(COLUMNS)})")
        for line, fields in enumerate(rows, start=2):
            if total % stride == 0:
                kept.append(_row(fields, n_vehicles, f"{path}: line {line}"))
                if len(kept) > max_events:
                    kept = kept[::2]
                    stride *= 2
            total += 1
    return Log(kept, total, stride)
