"""Figures of a run, after the paper's Figs. 3-8 (PNG, matplotlib's Agg backend).

* ``trajectories.png``   paths and vehicle tracks, with the fleet's shape at a
                         few instants (Figs. 3, 7)
* ``coordinates.png``    normalised path coordinates s_hat_i (Fig. 3)
* ``speeds.png``         surge speeds u_i and desired speeds u_d_i (Figs. 4, 8)
* ``sync_errors.png``    pairwise errors s_ij and u_ij, linear and logarithmic (Figs. 5, 6)
* ``tracking_errors.png`` along- and cross-track errors s_e, y_e (Fig. 8)
* ``distances.png``      inter-vehicle distances (Fig. 8), the closest approach and
                         ``[sync] safety_distance``
* ``network_*.png``      over an acoustic network: see :mod:`orchestrator.network_plots`

Single-vehicle runs get the trajectory, speed and tracking-error figures.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from . import sea
from .run import SYNC, _offsets_over_time, desired_speeds


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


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


def plot_run(results, scenario, out_dir: Path, coordinate_unit: str = "") -> list:
    """Write the figures into ``out_dir``; returns their paths.

    ``results``: a run's folder (read with :func:`orchestrator.results.load_results`,
    only the columns drawn), or anything with ``time`` and ``column(name)``
    (in-memory Results, a RunView).
    """
    if isinstance(results, (str, Path)):
        from .results import RunView

        results = RunView(results)
    plt = _pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t = results.time
    vehicles = scenario.vehicles
    names = [v.name for v in vehicles]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    written = []

    def save(fig, name):
        path = out_dir / name
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    # --- trajectories ------------------------------------------------------
    fig, ax = plt.subplots(figsize=(7.5, 6.5))
    for k, v in enumerate(vehicles):
        lam = results.column(f"{v.name}_ctrl.lam")
        px, py = _path_points(v, min(lam.min(), v.lambda0), lam.max())
        ax.plot(px, py, color="0.55", lw=1.0, ls="--", label="paths" if k == 0 else None)
        ax.plot(results.column(f"{v.name}.x"), results.column(f"{v.name}.y"), color=colours[k % len(colours)], lw=1.4, label=v.name)
        ax.plot(v.x0, v.y0, "o", color=colours[k % len(colours)], ms=5)
    if len(vehicles) > 1:
        for frac in np.linspace(0.2, 1.0, 5):
            row = min(int(frac * (len(t) - 1)), len(t) - 1)
            xs = [results.column(f"{n}.x")[row] for n in names]
            ys = [results.column(f"{n}.y")[row] for n in names]
            ax.plot(xs, ys, "k-", lw=0.7, alpha=0.6)
            ax.plot(xs, ys, "k.", ms=4)
            ax.annotate(f"{t[row]:.0f} s", (xs[0], ys[0]), fontsize=7, xytext=(3, 3), textcoords="offset points")
    sea.draw_current(ax, results, scenario)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{scenario.name}: trajectories (dots: starts; black: fleet at instants)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    save(fig, "trajectories.png")

    # --- speeds ------------------------------------------------------------
    u_d = desired_speeds(results, scenario)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for k, n in enumerate(names):
        c = colours[k % len(colours)]
        ax.plot(t, results.column(f"{n}.u"), color=c, lw=1.3, label=f"u {n}")
        ax.plot(t, u_d[:, k], color=c, lw=1.0, ls="--", label=f"u_d {n}")
    _phase_lines(ax, scenario)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [m/s]")
    ax.set_title("surge speeds u (solid) and desired speeds u_d (dashed)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    save(fig, "speeds.png")

    # --- tracking errors ---------------------------------------------------
    errors = {v: np.column_stack([results.column(f"{n}_ctrl.{v}") for n in names]) for v in ("s_e", "y_e")}
    worst = np.maximum(np.abs(errors["s_e"]).max(axis=1), np.abs(errors["y_e"]).max(axis=1))
    settled = np.nonzero(worst > 0.01 * worst.max())[0]
    t_focus = min(t[-1], max(3.0 * t[settled[-1]] if settled.size else t[-1], 1.0))
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5))
    for row, (var, label) in enumerate((("s_e", "along-track s_e [m]"), ("y_e", "cross-track y_e [m]"))):
        for k, n in enumerate(names):
            c = colours[k % len(colours)]
            axes[row, 0].plot(t, errors[var][:, k], color=c, lw=1.2, label=n)
            axes[row, 1].semilogy(t, np.abs(errors[var][:, k]) + 1e-16, color=c, lw=1.0)
        axes[row, 0].set_xlim(0.0, t_focus)
        axes[row, 0].set_ylabel(label)
        axes[row, 1].set_ylabel(f"|{var}| [m]")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
        _phase_lines(ax, scenario)
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].set_title(f"first {t_focus:.0f} s")
    axes[0, 1].set_title("whole run, logarithmic")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("path-following errors in the Serret-Frenet frame")
    save(fig, "tracking_errors.png")

    if not scenario.fleet:
        return written

    n_v = len(vehicles)
    s_hat = np.column_stack([results.column(f"{SYNC}.s_hat_{i}") for i in range(1, n_v + 1)])
    offsets = _offsets_over_time(results, scenario)
    unit = coordinate_unit or _coordinate_unit(scenario)

    # --- normalised coordinates --------------------------------------------
    fig, axes = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    e_all = s_hat - offsets
    mean = e_all.mean(axis=1)
    for k, n in enumerate(names):
        c = colours[k % len(colours)]
        axes[0].plot(t, s_hat[:, k], color=c, lw=1.3, label=f"{n}")
        axes[1].plot(t, e_all[:, k] - mean, color=c, lw=1.3, label=f"{n}")
    for ax in axes:
        _phase_lines(ax, scenario)
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel(f"s_hat [{unit}]")
    axes[1].set_ylabel(f"(s_hat_i - o_i) - fleet mean [{unit}]")
    axes[1].set_xlabel("time [s]")
    axes[0].set_title("normalised path coordinates of the virtual targets, and their spread")
    axes[0].legend(fontsize=8)
    save(fig, "coordinates.png")

    # --- pairwise synchronisation errors -----------------------------------
    rho = np.array([v.rho for v in vehicles])
    ratio = np.column_stack([results.column(f"{n}_ctrl.path_ratio") for n in names])
    v_t = np.column_stack([results.column(f"{n}.v_t") for n in names])
    u_hat = v_t / (rho * ratio)  # normalised speed along the path
    e = s_hat - offsets
    pairs = list(itertools.combinations(range(n_v), 2))
    show = pairs if len(pairs) <= 10 else pairs[:10]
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
    fig.suptitle("normalised synchronisation errors" + (f" (first {len(show)} of {len(pairs)} pairs)" if len(show) < len(pairs) else ""))
    save(fig, "sync_errors.png")

    # --- inter-vehicle distances -------------------------------------------
    from .separation import pairwise_distances

    fig, ax = plt.subplots(figsize=(8, 4.5))
    all_pairs, D = pairwise_distances(results, scenario)
    for k, (i, j) in enumerate(show):
        ax.plot(t, D[:, all_pairs.index((i, j))], color=colours[k % len(colours)], lw=1.2, label=f"{names[i]}-{names[j]}")
    if len(show) < len(all_pairs):
        ax.plot(t, D.min(axis=1), color="k", lw=0.9, ls="-.", label="closest pair")
    row, k_min = np.unravel_index(int(np.argmin(D)), D.shape)
    ax.plot(t[row], D[row, k_min], "kv", ms=7, label=f"closest approach {D[row, k_min]:.2f} m")
    safety = scenario.sync.safety_distance
    if safety is not None:
        ax.axhline(safety, color="r", lw=1.2, ls="--", label=f"safety distance {safety:g} m")
        ax.fill_between(t, 0.0, safety, color="r", alpha=0.08)
    _phase_lines(ax, scenario)
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("distance [m]")
    ax.set_title("inter-vehicle distances" + (" (dotted: formation changes)" if scenario.sync.schedule else ""))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, "distances.png")
    from .run import is_networked

    if is_networked(scenario):
        from .network_plots import plot_network

        written += plot_network(results, scenario, out_dir, plt)
    return written
