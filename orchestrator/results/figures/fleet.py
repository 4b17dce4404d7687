"""Figures of a run, after the paper's Figs. 3-8 (PNG, matplotlib's Agg backend).

* ``trajectories.png``   paths (dashed, drawn over the tracks) and vehicle tracks,
                         with the fleet's shape at a few instants (Figs. 3, 7)
* ``coordinates.png``    normalised path coordinates s_hat_i (Fig. 3)
* ``speeds.png``         surge speeds u_i and desired speeds u_d_i (Figs. 4, 8)
* ``sync_errors.png``    pairwise errors s_ij and u_ij, linear and logarithmic (Figs. 5, 6)
* ``tracking_errors.png`` along- and cross-track errors s_e, y_e (Fig. 8)
* ``distances.png``      inter-vehicle distances (Fig. 8), the closest approach and
                         ``[sync] safety_distance``
* ``network_*.png``      over an acoustic network: see :mod:`auvsync_orchestrator.results.figures.network`

Single-vehicle runs get the trajectory, speed and tracking-error figures.
``speeds.png``, ``distances.png`` and ``tracking_errors.png`` show the
path-following transient (:func:`transient_end`) in a panel of its own
beside the whole run.

:func:`figures` yields the figures unsaved (for tests and notebooks);
:func:`plot_run` writes them.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from ...fmus.system import SYNC
from ..summary import desired_speeds, offsets_over_time
from .sea import draw_current

#: zorder of the vehicle tracks, and of the paths drawn over them
TRACK_Z, PATH_Z = 2, 3
#: the tracking errors count as settled below this share of their peak (:func:`transient_end`)
SETTLED = 0.05
#: gids of the two panels of a figure with a zoom on the transient
ZOOM_GID, WHOLE_GID = "zoom", "whole run"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def tight(fig) -> None:
    """``fig.tight_layout()``'s layout, without the placeholder layout engine that call leaves on the figure, which
    makes ``savefig`` draw the whole figure once more before it draws it into the file: the same pixels, about 10 %
    sooner (case1's six figures: 5.1 s -> 4.6 s)."""
    from matplotlib.layout_engine import TightLayoutEngine

    TightLayoutEngine().execute(fig)


def _phase_lines(ax, scenario):
    if scenario.fleet and scenario.sync.schedule:
        for ph in scenario.sync.schedule[1:]:
            ax.axvline(ph.t_start, color="0.6", lw=0.8, ls=":")


def _path_points(spec, lam0, lam1, n=800):
    from auvsync_core.ops import array_ops

    lam = np.linspace(lam0, lam1, n)
    p = spec.path.at(lam, array_ops())
    return p.x, p.y


def _coordinate_unit(scenario) -> str:
    """rad for circles normalised by their radius, m for rho = 1 m, xi/rho otherwise."""
    from auvsync_core.paths import Circle

    vs = scenario.vehicles
    if all(isinstance(v.path, Circle) and v.rho == v.path.R for v in vs):
        return "rad"
    if all(v.rho == 1.0 for v in vs):
        return "m"
    return "xi/rho"


def transient_end(results, scenario) -> float:
    """End of the path-following transient [s]: 3 x the time the errors settle, from the start.

    They settle when the worst |s_e| or |y_e| of the fleet falls below
    :data:`SETTLED` (5 %) of its peak and stays below for as long again (the
    turns of a survey path later on do not count).  At least 1 s after the
    start, at most the end of the run.
    """
    t = results.time
    t0 = t[0]
    worst = np.zeros(len(t))
    for v in scenario.vehicles:
        worst = np.maximum(worst, np.maximum(np.abs(results.column(f"{v.name}_ctrl.s_e")), np.abs(results.column(f"{v.name}_ctrl.y_e"))))
    above = worst > SETTLED * worst.max()
    # the first time above the threshold at or after each row (inf: never again)
    next_above = np.minimum.accumulate(np.where(above, t, np.inf)[::-1])[::-1]
    settled = np.nonzero(~above & (next_above > t0 + 2.0 * (t - t0)))[0]
    end = t0 + 3.0 * (t[settled[0]] - t0) if settled.size else t[-1]
    return float(min(t[-1], max(end, t0 + 1.0)))


def _with_zoom(plt, t, t_focus, height=4.5):
    """A figure with a panel zoomed on [t0, t_focus] beside the whole run, when the transient is short; its axes."""
    t0, t1 = float(t[0]), float(t[-1])
    if t_focus >= t0 + 0.5 * (t1 - t0):
        fig, ax = plt.subplots(figsize=(8, height))
        ax.set_gid(WHOLE_GID)
        return fig, [ax]
    fig, axes = plt.subplots(1, 2, figsize=(12, height), sharey=True, gridspec_kw={"width_ratios": [1, 2]})
    axes[0].set_xlim(t0, t_focus)
    axes[0].set_gid(ZOOM_GID)
    axes[0].set_title(f"first {t_focus - t0:.3g} s", fontsize=9)
    axes[1].set_xlim(t0, t1)
    axes[1].set_gid(WHOLE_GID)
    axes[1].axvspan(t0, t_focus, color="0.85", alpha=0.5, lw=0, zorder=0)
    axes[1].set_title("whole run (shaded: the panel on the left)", fontsize=9)
    return fig, list(axes)


def figures(results, scenario, coordinate_unit: str = "", ideal=None, events=None):
    """Yield (file name, Figure) of every figure of the run, unsaved (the caller closes them).

    ``ideal``: the same fleet over an ideal network (overlaid on
    ``network_sync.png``; None: not drawn); ``events``: the packet log (None:
    from ``results`` or its run folder, see :func:`auvsync_orchestrator.results.figures.network.read_events`).
    """
    plt = _pyplot()
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    t_focus = transient_end(results, scenario)
    yield "trajectories.png", _trajectories(plt, results, scenario, colours)
    yield "speeds.png", _speeds(plt, results, scenario, colours, t_focus)
    yield "tracking_errors.png", _tracking_errors(plt, results, scenario, colours, t_focus)

    if not scenario.fleet:
        return
    yield from _fleet_figures(plt, results, scenario, colours, coordinate_unit or _coordinate_unit(scenario), t_focus)
    from ...scenario import is_networked

    if is_networked(scenario):
        from .network import network_figures, read_events

        yield from network_figures(plt, results, scenario, read_events(results) if events is None else events, ideal)


def _trajectories(plt, results, scenario, colours):
    t = results.time
    vehicles = scenario.vehicles
    fig, ax = plt.subplots(figsize=(7.5, 6.5))
    for k, v in enumerate(vehicles):
        c = colours[k % len(colours)]
        track, = ax.plot(results.column(f"{v.name}.x"), results.column(f"{v.name}.y"), color=c, lw=2.0, label=v.name, zorder=TRACK_Z)
        track.set_gid(f"track {v.name}")
        ax.plot(v.x0, v.y0, "o", color=c, ms=6, mec="k", mew=0.6, zorder=PATH_Z + 1)
    for k, v in enumerate(vehicles):
        lam = results.column(f"{v.name}_ctrl.lam")
        lam0, lam1 = min(lam.min(), v.lambda0), lam.max()
        if v.path.period:  # a closed path: one lap (the dashes of laps drawn over each other would merge)
            lam1 = min(lam1, lam0 + v.path.period)
        px, py = _path_points(v, lam0, lam1)
        # over the track, thin and dark: visible where the vehicle is on its path
        path, = ax.plot(px, py, color="k", lw=0.8, ls=(0, (4, 3)), alpha=0.8, zorder=PATH_Z,
                        label=("paths" if len(vehicles) > 1 else "path") if k == 0 else None)
        path.set_gid(f"path {v.name}")
    what = "trajectory" if len(vehicles) == 1 else "trajectories"
    legend = f"dashed: {'path' if len(vehicles) == 1 else 'paths'}; {'dot: start' if len(vehicles) == 1 else 'dots: starts'}"
    if len(vehicles) > 1:
        instants = []
        for frac in np.linspace(0.2, 1.0, 5):
            row = min(int(frac * (len(t) - 1)), len(t) - 1)
            xs = [results.column(f"{v.name}.x")[row] for v in vehicles]
            ys = [results.column(f"{v.name}.y")[row] for v in vehicles]
            ax.plot(xs, ys, "-", color="0.35", lw=0.7, zorder=PATH_Z + 1)
            ax.plot(xs, ys, ".", color="0.1", ms=4, zorder=PATH_Z + 1)
            ax.annotate(f"{t[row]:.0f} s", (xs[0], ys[0]), fontsize=7, xytext=(3, 3), textcoords="offset points")
            instants.append(f"{t[row]:.0f}")
        legend += f"; grey: the fleet at {', '.join(instants)} s"
    draw_current(ax, results, scenario)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{scenario.name}: {what}\n({legend})", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return fig


def _speeds(plt, results, scenario, colours, t_focus):
    """The surge speeds u and the desired speeds u_d, the transient beside the whole run."""
    t = results.time
    names = [v.name for v in scenario.vehicles]
    u_d = desired_speeds(results, scenario)
    fig, axes = _with_zoom(plt, t, t_focus)
    for ax in axes:
        for k, n in enumerate(names):
            c = colours[k % len(colours)]
            ax.plot(t, results.column(f"{n}.u"), color=c, lw=1.3, label=f"u {n}")
            ax.plot(t, u_d[:, k], color=c, lw=1.0, ls="--", label=f"u_d {n}")
        _phase_lines(ax, scenario)
        ax.set_xlabel("time [s]")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("speed [m/s]")
    axes[-1].legend(fontsize=7, ncol=1 if len(names) <= 8 else 2, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.suptitle(f"{scenario.name}: surge speeds u (solid) and desired speeds u_d (dashed)")
    return fig


def _tracking_errors(plt, results, scenario, colours, t_focus):
    """The along- and cross-track errors s_e, y_e: the transient, and the whole run on a logarithmic scale."""
    t = results.time
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5))
    for row, (var, label) in enumerate((("s_e", "along-track s_e [m]"), ("y_e", "cross-track y_e [m]"))):
        for k, n in enumerate(v.name for v in scenario.vehicles):
            c = colours[k % len(colours)]
            err = results.column(f"{n}_ctrl.{var}")
            axes[row, 0].plot(t, err, color=c, lw=1.2, label=n)
            axes[row, 1].semilogy(t, np.abs(err) + 1e-16, color=c, lw=1.0)
        axes[row, 0].set_xlim(t[0], t_focus)
        axes[row, 0].set_ylabel(label)
        axes[row, 1].set_ylabel(f"|{var}| [m]")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
        _phase_lines(ax, scenario)
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].set_title(f"first {t_focus - t[0]:.3g} s")
    axes[0, 1].set_title("whole run, logarithmic")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{scenario.name}: path-following errors in the Serret-Frenet frame")
    return fig


def _fleet_figures(plt, results, scenario, colours, unit, t_focus):
    """Yield the figures of a fleet: its path coordinates, its pairwise synchronisation errors, its distances."""
    n_v = len(scenario.vehicles)
    s_hat = np.column_stack([results.column(f"{SYNC}.s_hat_{i}") for i in range(1, n_v + 1)])
    e = s_hat - offsets_over_time(results, scenario)
    pairs = list(itertools.combinations(range(n_v), 2))
    show = pairs if len(pairs) <= 10 else pairs[:10]
    yield "coordinates.png", _coordinates(plt, results, scenario, colours, unit, s_hat, e)
    yield "sync_errors.png", _sync_errors(plt, results, scenario, colours, unit, e, show, len(pairs))
    yield "distances.png", _distances(plt, results, scenario, colours, t_focus, show)


def _coordinates(plt, results, scenario, colours, unit, s_hat, e):
    """The normalised path coordinates s_hat of the virtual targets, and their spread about the fleet's mean."""
    t = results.time
    fig, axes = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    mean = e.mean(axis=1)
    for k, n in enumerate(v.name for v in scenario.vehicles):
        c = colours[k % len(colours)]
        axes[0].plot(t, s_hat[:, k], color=c, lw=1.3, label=f"{n}")
        axes[1].plot(t, e[:, k] - mean, color=c, lw=1.3, label=f"{n}")
    for ax in axes:
        _phase_lines(ax, scenario)
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel(f"s_hat [{unit}]")
    axes[1].set_ylabel(f"(s_hat_i - o_i) - fleet mean [{unit}]")
    axes[1].set_xlabel("time [s]")
    axes[0].set_title(f"{scenario.name}: normalised path coordinates of the virtual targets, and their spread")
    axes[0].legend(fontsize=8)
    return fig


def _sync_errors(plt, results, scenario, colours, unit, e, show, n_pairs):
    """The pairwise errors s_ij and u_ij of the pairs ``show`` (of ``n_pairs``), linear and logarithmic."""
    t = results.time
    names = [v.name for v in scenario.vehicles]
    rho = np.array([v.rho for v in scenario.vehicles])
    ratio = np.column_stack([results.column(f"{n}_ctrl.path_ratio") for n in names])
    v_t = np.column_stack([results.column(f"{n}.v_t") for n in names])
    u_hat = v_t / (rho * ratio)  # normalised speed along the path
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for k, (i, j) in enumerate(show):
        c = colours[k % len(colours)]
        label = f"{i + 1}{j + 1}"
        s_ij = e[:, i] - e[:, j]
        u_ij = u_hat[:, i] - u_hat[:, j]
        axes[0, 0].plot(t, s_ij, color=c, lw=1.1, label=f"s_{label}")
        axes[0, 1].semilogy(t, np.abs(s_ij) + 1e-16, color=c, lw=1.0)
        axes[1, 0].plot(t, u_ij, color=c, lw=1.1, label=f"u_{label}")
        axes[1, 1].semilogy(t, np.abs(u_ij) + 1e-16, color=c, lw=1.0)
    axes[0, 0].set_ylabel(f"s_ij = (s_hat_i - o_i) - (s_hat_j - o_j) [{unit}]")
    axes[0, 1].set_ylabel(f"|s_ij| [{unit}]")
    speed_unit = {"rad": "rad/s", "m": "m/s"}.get(unit, "1/s")
    axes[1, 0].set_ylabel(f"u_ij = v_t,i/(rho_i k_i) - v_t,j/(rho_j k_j) [{speed_unit}]")
    axes[1, 1].set_ylabel(f"|u_ij| [{speed_unit}]")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
        _phase_lines(ax, scenario)
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7, ncol=2)
    axes[1, 0].legend(fontsize=7, ncol=2)
    fig.suptitle(f"{scenario.name}: normalised synchronisation errors"
                 + (f" (first {len(show)} of {n_pairs} pairs)" if len(show) < n_pairs else ""))
    return fig


def _distances(plt, results, scenario, colours, t_focus, show):
    """The distances of the pairs ``show``, the closest approach and ``[sync] safety_distance``."""
    from ..separation import pairwise_distances

    t = results.time
    names = [v.name for v in scenario.vehicles]
    all_pairs, D = pairwise_distances(results, scenario)
    row, k_min = np.unravel_index(int(np.argmin(D)), D.shape)
    safety = scenario.sync.safety_distance
    fig, axes = _with_zoom(plt, t, t_focus)
    for ax in axes:
        for k, (i, j) in enumerate(show):
            ax.plot(t, D[:, all_pairs.index((i, j))], color=colours[k % len(colours)], lw=1.2, label=f"{names[i]}-{names[j]}")
        if len(show) < len(all_pairs):
            ax.plot(t, D.min(axis=1), color="k", lw=0.9, ls="-.", label="closest pair")
        ax.plot(t[row], D[row, k_min], "kv", ms=7, label=f"closest approach {D[row, k_min]:.2f} m at {t[row]:.3g} s")
        if safety is not None:
            ax.axhline(safety, color="r", lw=1.2, ls="--", label=f"safety distance {safety:g} m")
            ax.fill_between(t, 0.0, safety, color="r", alpha=0.08)
        _phase_lines(ax, scenario)
        ax.set_ylim(bottom=0.0)
        ax.set_xlabel("time [s]")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("distance [m]")
    axes[-1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.suptitle(f"{scenario.name}: inter-vehicle distances" + (" (dotted: formation changes)" if scenario.sync.schedule else ""))
    return fig


def plot_run(results, scenario, out_dir: Path, coordinate_unit: str = "", ideal=None, events=None) -> list:
    """Write the figures into ``out_dir``; returns their paths.

    ``results``: a run's folder (read with :func:`auvsync_orchestrator.results.load_results`,
    only the columns drawn), or anything with ``time`` and ``column(name)``
    (in-memory Results, a RunView).  Over an acoustic network, ``ideal`` (the
    same fleet over the ideal network: :func:`auvsync_orchestrator.run.ideal_network_run`)
    is overlaid on ``network_sync.png`` when given; the packets come from
    ``events``, else from ``results.network_events`` or the run folder's
    ``network_events.csv``.
    """
    if isinstance(results, (str, Path)):
        from ..store import RunView

        results = RunView(results)
    plt = _pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, fig in figures(results, scenario, coordinate_unit, ideal, events):
        path = out_dir / name
        try:
            tight(fig)
            fig.savefig(path, dpi=110)
        finally:
            plt.close(fig)
        written.append(path)
    return written
