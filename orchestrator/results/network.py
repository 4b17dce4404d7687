"""What a run's ``summary.json`` says about synchronisation and the network.

* ``sync_metrics``: the tail RMS of the synchronisation error (last 20 % of
  the run) and the settling time (the last time the error is above 1e-2;
  None when it is still above at the end: the error never settled).
* ``network_block``: broadcasts per vehicle, delivery ratio, age of
  information and per-link counts, from the sync outputs ``tx_i``, ``rx_i``,
  ``lost_i``, ``age_i`` and the packet event log.
* ``consensus_diagnostics``: the graph's lambda_2 and lambda_max and the
  classical bounds of linear consensus (see docs/guides/acoustic-network.md).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from auvsync_core.consensus import linear_gain
from auvsync_core.network import EVENT_LOG_HEADER, event_log_lines

from ..common.atomic import write_text_atomic
from ..scenario.network import consensus_bounds
from ..scenario.preflight_network import SETTLED
from .store import columns_of

#: the tail of the run over which the RMS error is taken
TAIL = 0.2


def sync_metrics(times: np.ndarray, errors: np.ndarray) -> dict:
    t_end = float(times[-1])
    tail = times >= times[0] + (1.0 - TAIL) * (t_end - times[0])
    above = np.nonzero(errors > SETTLED)[0]
    if not above.size:
        settled = float(times[0])
    elif above[-1] == len(times) - 1:  # still above at the last sample: it never settled
        settled = None
    else:
        settled = float(times[above[-1]])
    return {"sync_error_rms_tail": float(np.sqrt(np.mean(errors[tail] ** 2))), "sync_settling_time_s": settled}


def read_event_log(path: Path) -> list:
    """Events (time, kind, sender, receiver, stamp) from the sync FMU's CSV log; senders 0-based."""
    out = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            receiver = int(row["receiver"]) - 1 if row["receiver"] else -1
            out.append((float(row["time"]), row["event"], int(row["sender"]) - 1, receiver, float(row["stamp"])))
    return out


def write_event_log(events, path: Path) -> Path:
    """The same CSV as the sync FMU's ``event_log`` (vehicles 1-based)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_text_atomic(path, EVENT_LOG_HEADER + "".join(event_log_lines(events)))


def network_block(results, series, scenario, events=None) -> dict:
    """The ``network`` block of the summary; ``events`` adds per-link counts.

    Counts from the last row of ``results`` (the stop time), the age of
    information over the recorded rows ``series``.
    """
    n = len(scenario.vehicles)
    col = results.column
    last = -1
    tx = [int(col(f"sync.tx_{i}")[last]) for i in range(1, n + 1)]
    rx = sum(int(col(f"sync.rx_{i}")[last]) for i in range(1, n + 1))
    lost = sum(int(col(f"sync.lost_{i}")[last]) for i in range(1, n + 1))
    age = columns_of(series, [f"sync.age_{i}" for i in range(1, n + 1)])
    net = scenario.network
    block = {
        "mac": net.mac,
        "estimator": net.estimator,
        "loss_model": net.loss.model,
        "triggered": net.trigger is not None,
        "packet_duration_s": net.tx_duration,
        "transmissions": tx,
        "transmissions_total": sum(tx),
        "delivered": rx,
        "lost": lost,
        "delivery_ratio": rx / (rx + lost) if rx + lost else None,
        "age_mean_s": float(age.mean()),
        "age_max_s": float(age.max()),
    }
    if events is not None:
        links = {}
        reasons = {}
        delivered = {}  # (sender, receiver) -> [(arrival, stamp)]: one pass over the events, not one per link
        for t_event, kind, sender, receiver, stamp in events:
            if kind == "sent":
                continue
            entry = links.setdefault((sender, receiver), {"sender": sender + 1, "receiver": receiver + 1, "delivered": 0, "lost": 0})
            if kind == "delivered":
                entry["delivered"] += 1
                delivered.setdefault((sender, receiver), []).append((t_event, stamp))
            else:
                entry["lost"] += 1
                reasons[kind] = reasons.get(kind, 0) + 1
        t = series.time
        for (sender, receiver), entry in links.items():
            # age of what the receiver knows of the sender, on the recorded grid: a sawtooth that
            # drops to the packet's age at each delivery (until the first one: the time since the start)
            got = sorted(delivered.get((sender, receiver), ()))
            arrival = np.array([g[0] for g in got])
            newest = np.maximum.accumulate(np.array([g[1] for g in got])) if got else np.array([])
            k = np.searchsorted(arrival, t + 1e-9, side="right") - 1
            age = np.where(k >= 0, t - newest[np.maximum(k, 0)] if got else 0.0, t - t[0])
            entry["age_mean_s"] = float(age.mean())
            entry["age_max_s"] = float(age.max())
        block["links"] = [links[k] for k in sorted(links)]
        block["lost_by_reason"] = dict(sorted(reasons.items()))
    return block


def consensus_diagnostics(scenario) -> dict:
    return consensus_bounds(scenario.sync.graph, linear_gain(scenario.sync.bands))
