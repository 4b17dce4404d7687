"""Figures of a run over an acoustic network (PNG), added to ``plot_run``'s for networked fleets.

* ``network_timeline.png``  the packets in time: each broadcast as a bar as long as
                            it is on the air, and what became of it at each receiver
                            (delivered, or lost: channel, collision, half-duplex).
                            Up to :data:`MAX_LINK_ROWS` directed links, one row per
                            link under its sender's row; beyond, one row per sender,
                            each broadcast's bar split by the share of its receptions
                            delivered and lost (by reason).
* ``network_age.png``       age of each vehicle's oldest neighbour information
* ``network_sync.png``      the synchronisation error over this network and,
                            when given, over the ideal network (``ideal``: the same
                            fleet with ``mac = "ideal"``, see
                            :func:`auvsync_orchestrator.run.ideal_network_run`)

The packets come from the run's event log (``network_events``: the
``network_events.csv`` of the run folder, or ``Results.network_events``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: what became of a packet at a receiver: (marker, colour, legend label)
OUTCOMES = {
    "delivered": ("o", "tab:green", "delivered"),
    "lost_channel": ("x", "tab:red", "lost: channel"),
    "lost_collision": ("X", "tab:purple", "lost: collision"),
    "lost_half_duplex": ("v", "tab:orange", "lost: half-duplex"),
}
#: more directed links than this: one row per sender instead of one per link
MAX_LINK_ROWS = 30
#: the narrowest bar drawn, as a share of the time axis
MIN_BAR = 0.003
#: gid of the collection of broadcast bars (one path per transmission) and prefix of the outcome collections
SENT_GID = "packets sent"
OUTCOME_GID = "packets "


def read_events(results):
    """The run's packet events (t, kind, sender, receiver, stamp), or None when the run kept no log.

    From ``results.network_events``, else the ``network_events.csv`` of the
    run's folder (``results.out_dir``: a :class:`auvsync_orchestrator.results.RunView`).
    """
    from ..network import read_event_log

    events = getattr(results, "network_events", None)
    if events is not None:
        return list(events)
    folder = getattr(results, "out_dir", None)
    if folder is not None and (Path(folder) / "network_events.csv").is_file():
        return read_event_log(Path(folder) / "network_events.csv")
    return None


def describe(scenario) -> str:
    """The network in words: 'TDMA, 4 slots of 5 s, 3.2 s packets; Bernoulli loss p = 0.2; predict estimator'."""
    net = scenario.network
    if net.mac == "tdma":
        mac = f"TDMA, {len(scenario.vehicles)} slots of {net.slot:g} s"
    elif net.mac == "periodic":
        mac = f"periodic broadcasts every {net.period:g} s"
    else:
        mac = net.mac
    loss = net.loss
    losses = {
        "none": "no channel loss",
        "bernoulli": f"Bernoulli loss p = {loss.p:g}",
        "gilbert_elliott": f"Gilbert-Elliott loss (p_gb {loss.p_gb:g}, p_bg {loss.p_bg:g})",
        "range": f"range loss (range_max {loss.range_max:g} m)",
    }
    text = f"{mac}, {net.tx_duration:g} s packets; {losses.get(loss.model, loss.model)}; {net.estimator} estimator"
    return text + ("; event-triggered" if net.trigger is not None else "")


def network_figures(plt, results, scenario, events=None, ideal=None):
    """Yield (file name, Figure) of the network figures; ``events``: the packet log (None: not recorded)."""
    from ...fmus.system import SYNC
    from ..summary import sync_errors

    t = results.time
    net = scenario.network
    yield "network_timeline.png", timeline_figure(plt, scenario, events, (float(t[0]), float(t[-1])))

    from ..network import consensus_diagnostics

    fig, ax = plt.subplots(figsize=(8, 4))
    for i, v in enumerate(scenario.vehicles, start=1):
        ax.plot(t, results.column(f"{SYNC}.age_{i}"), lw=1, label=v.name)
    tau = consensus_diagnostics(scenario)["delay_max_s"]
    if np.isfinite(tau):
        ax.axhline(tau, color="k", ls=":", lw=1.0, label=f"tau* = {tau:.3g} s (delay bound of linear consensus)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("age [s]")
    ax.set_title(f"{scenario.name}: age of each vehicle's oldest neighbour information\n{describe(scenario)}", fontsize=10)
    ax.legend(fontsize=8, ncol=2 if len(scenario.vehicles) > 6 else 1)
    ax.grid(alpha=0.3)
    yield "network_age.png", fig

    fig, ax = plt.subplots(figsize=(8, 4))
    e = sync_errors(results, scenario)
    ax.semilogy(t, np.maximum(e, 1e-16), lw=1.2, label=f"this run ({net.mac} network)")
    if ideal is not None:
        ax.semilogy(ideal.time, np.maximum(sync_errors(ideal, scenario), 1e-16), lw=1.0, ls="--", color="k",
                    label=getattr(ideal, "description", "ideal network"))
        note = "over this network and over an ideal one"
    else:
        note = "over this network (no ideal-network overlay computed)"
    ax.set_xlabel("t [s]")
    ax.set_ylabel("max_ij |e_i - e_j| (normalised)")
    ax.set_title(f"{scenario.name}: synchronisation error {note}\n{describe(scenario)}", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    yield "network_sync.png", fig


def timeline_figure(plt, scenario, events, t_range):
    """The packets in time (see the module docstring); ``events`` None or empty: a figure that says so."""
    from matplotlib.collections import PolyCollection

    net = scenario.network
    names = [v.name for v in scenario.vehicles]
    T = net.tx_duration
    logged = events is not None
    events = events or []
    sent = [(tt, s) for tt, kind, s, _r, _st in events if kind == "sent"]
    outcomes = [ev for ev in events if ev[1] != "sent"]
    links = sorted({(lk.i, lk.j) for lk in net.links} | {(lk.j, lk.i) for lk in net.links} | {(s, r) for _, _, s, r, _ in outcomes})
    per_link = len(links) <= MAX_LINK_ROWS
    rows, labels = _timeline_rows(names, links, per_link)
    height = min(1.8 + 0.26 * len(labels), 30.0)
    fig, ax = plt.subplots(figsize=(11, height))

    width = max(T, MIN_BAR * (t_range[1] - t_range[0]))  # a packet of a few ms stays visible
    if sent:
        label = f"broadcast ({T:g} s on the air" + (f", drawn {width:.2g} s wide)" if width > T else ")")
        bars = PolyCollection([_bar(tt, rows[s], width) for tt, s in sent], facecolors="0.55" if per_link else "none",
                              edgecolors="0.25", linewidths=0.6, label=label, zorder=2)
        bars.set_gid(SENT_GID)
        ax.add_collection(bars)
    counts = {kind: 0 for kind in OUTCOMES}
    for _t, kind, _s, _r, _st in outcomes:
        counts[kind] = counts.get(kind, 0) + 1
    if per_link:
        _draw_outcomes(ax, outcomes, rows)
    else:
        _draw_outcome_shares(ax, outcomes, rows, width, counts)
    ax.set_ylim(len(labels) - 0.5, -0.5)
    step = max(1, int(np.ceil(len(labels) / 60)))  # at most about 60 labels
    ax.set_yticks(range(0, len(labels), step), labels[::step], fontsize=8 if len(labels) <= 40 else 6)
    ax.set_xlim(*t_range)
    ax.set_xlabel("t [s]")
    ax.grid(axis="x", alpha=0.3)
    tally = _tally(len(sent), counts)
    if not events:
        tally = "no packet was sent" if logged else "no packet event log in this run"
        ax.text(0.5, 0.5, tally, transform=ax.transAxes, ha="center", va="center", color="0.4")
    layout = "" if per_link else f"\n{len(links)} links: one row per sender, each bar split by the outcomes at its receivers"
    ax.set_title(f"{scenario.name}: packets over the network\n{describe(scenario)}\n{tally}{layout}", fontsize=10)
    if per_link:
        for s in range(1, len(names)):
            ax.axhline(rows[s] - 0.5, color="0.7", lw=0.6)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False)
    return fig


def _timeline_rows(names, links, per_link):
    """The timeline's rows: sender or (sender, receiver) -> row, and the rows' labels."""
    if not per_link:
        return {s: s for s in range(len(names))}, list(names)
    rows, labels = {}, []
    for s in range(len(names)):
        rows[s] = len(labels)
        labels.append(f"{names[s]} sends")
        for link in (lk for lk in links if lk[0] == s):
            rows[link] = len(labels)
            labels.append(f"  -> {names[link[1]]}")
    return rows, labels


def _bar(t0, row, width, lo=-0.32, hi=0.32):
    """The corners of a packet's bar (or of a share of it, from ``lo`` to ``hi`` about the row)."""
    return [(t0, row + lo), (t0 + width, row + lo), (t0 + width, row + hi), (t0, row + hi)]


def _draw_outcomes(ax, outcomes, rows):
    """One row per link: a marker at each reception, by what became of the packet."""
    for kind, (marker, colour, label) in OUTCOMES.items():
        pts = [(ta, rows[(s, r)]) for ta, kd, s, r, _st in outcomes if kd == kind]
        if pts:
            art = ax.scatter([p[0] for p in pts], [p[1] for p in pts], marker=marker, s=22, color=colour,
                             label=f"{label} ({len(pts)})", zorder=3, linewidths=1.0)
            art.set_gid(OUTCOME_GID + kind)


def _draw_outcome_shares(ax, outcomes, rows, width, counts):
    """One row per sender: each broadcast's bar split by what became of it at its receivers."""
    from matplotlib.collections import PolyCollection

    by_packet = {}
    for _ta, kind, s, _r, stamp in outcomes:
        by_packet.setdefault((s, stamp), {}).setdefault(kind, 0)
        by_packet[(s, stamp)][kind] += 1
    parts = {kind: [] for kind in OUTCOMES}
    for (s, stamp), got in by_packet.items():
        total, lo = sum(got.values()), -0.32
        for kind in OUTCOMES:
            if got.get(kind):
                hi = lo + 0.64 * got[kind] / total
                parts[kind].append(_bar(stamp, rows[s], width, lo, hi))
                lo = hi
    for kind, (_marker, colour, label) in OUTCOMES.items():
        if parts[kind]:
            art = PolyCollection(parts[kind], facecolors=colour, edgecolors="none", zorder=1,
                                 label=f"share {label} ({counts[kind]} receptions)")
            art.set_gid(OUTCOME_GID + kind)
            ax.add_collection(art)


def _tally(n_sent, counts) -> str:
    """'12 broadcasts, 36 receptions: 30 delivered, 6 lost (channel 4, collision 2)'."""
    received = sum(counts.values())
    lost = received - counts["delivered"]
    reasons = ", ".join(f"{k.removeprefix('lost_').replace('_', '-')} {c}" for k, c in counts.items() if k != "delivered" and c)
    return f"{n_sent} broadcasts, {received} receptions: {counts['delivered']} delivered, {lost} lost" + (f" ({reasons})" if lost else "")
