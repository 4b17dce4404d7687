"""Figures of a run over an acoustic network (PNG), added to ``plot_run``'s for networked fleets.

* ``network_timeline.png``  per link (sender -> receiver): each broadcast, and
                            each packet delivered or lost (by reason), in time
* ``network_age.png``       age of each vehicle's oldest neighbour information
* ``network_sync.png``      the synchronisation error over this network and,
                            overlaid, over the ideal network (the fleet
                            reference simulator with ``mac = "ideal"``)
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

LOSS_STYLE = {"lost_channel": ("x", "tab:red"), "lost_collision": ("X", "tab:purple"), "lost_half_duplex": ("v", "tab:orange")}


def plot_network(results, scenario, out_dir: Path, plt, ideal=None) -> list:
    """Write the network figures; ``ideal``: results of the same fleet over an ideal network (computed when None)."""
    from .run import sync_errors

    out_dir = Path(out_dir)
    n = len(scenario.vehicles)
    t = results.time
    paths = []
    events = getattr(results, "network_events", None) or []

    fig, ax = plt.subplots(figsize=(10, 1.2 + 0.35 * max(4, 2 * len(scenario.network.links))))
    links = sorted({(s, r) for _, kind, s, r, _ in events if r >= 0})
    row = {link: k for k, link in enumerate(links)}
    sent = [(tt, s) for tt, kind, s, r, _ in events if kind == "sent"]
    for s_ in range(n):
        times = [tt for tt, s in sent if s == s_]
        for link, k in row.items():
            if link[0] == s_ and times:
                ax.scatter(times, [k] * len(times), marker="|", s=120, color="0.3", label="sent" if k == 0 else None)
    for kind, (marker, color) in {"delivered": ("o", "tab:green"), **LOSS_STYLE}.items():
        pts = [(tt, row[(s, r)]) for tt, kd, s, r, _ in events if kd == kind and (s, r) in row]
        if pts:
            ax.scatter([p[0] for p in pts], [p[1] for p in pts], marker=marker, s=18, color=color, label=kind.replace("_", " "))
    ax.set_yticks(range(len(links)), [f"{scenario.vehicles[s].name} -> {scenario.vehicles[r].name}" for s, r in links])
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel("t [s]")
    ax.set_title(f"network: {scenario.network.mac}, {scenario.network.loss.model} loss, {scenario.network.estimator}"
                 + (", event-triggered" if scenario.network.trigger else ""))
    ax.legend(loc="upper right", fontsize=7, ncol=5)
    fig.tight_layout()
    paths.append(_save(fig, out_dir / "network_timeline.png", plt))

    fig, ax = plt.subplots(figsize=(8, 4))
    for i, v in enumerate(scenario.vehicles, start=1):
        ax.plot(t, results.column(f"{'sync'}.age_{i}"), lw=1, label=v.name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("age of the oldest neighbour information [s]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(_save(fig, out_dir / "network_age.png", plt))

    if ideal is None:
        from .reference import simulate

        ideal_scenario = replace(scenario, network=replace(scenario.network, mac="ideal", trigger=None))
        ideal = simulate(ideal_scenario, float(t[-1]), float(t[1] - t[0]))
    e = sync_errors(results, scenario)
    e_ideal = sync_errors(ideal, scenario)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.semilogy(t, np.maximum(e, 1e-16), lw=1.2, label=f"{scenario.network.mac} network")
    ax.semilogy(ideal.time, np.maximum(e_ideal, 1e-16), lw=1.0, ls="--", color="k", label="ideal network (reference)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("max_ij |e_i - e_j| (normalised)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(_save(fig, out_dir / "network_sync.png", plt))
    return paths


def _save(fig, path, plt):
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
