"""Figure of the case1 study (case1_k1_u0.toml) from its results.parquet.

    python docs/campaign/plot_study.py CAMPAIGN_DIR OUT.png
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402


def main(folder: Path, out: Path) -> None:
    df = pd.read_parquet(folder / "results.parquet")
    ok = df[df.status == "ok"]
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 3.8))
    panels = (("final.sync_error_abs_max", "final sync error max |s_i/R_i - s_j/R_j| [rad]"),
              ("final.cross_track_abs_max", "final max |y_e| [m]"))
    for ax, (metric, label) in zip(axes, panels):
        for u0, group in ok.groupby("vehicles[*].u0"):
            group = group.sort_values("gains.k1")
            ax.semilogy(group["gains.k1"], group[metric], "o-", label=f"u0 = {u0:g} m/s")
        ax.set_xlabel("k1 [1/s]")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8)
    bad = df[df.status != "ok"]
    failed = "; ".join(f"k1 = {k:g}, u0 = {u:g}" for k, u in zip(bad["gains.k1"], bad["vehicles[*].u0"]))
    stop = pd.read_json(folder / "manifest.json", typ="series")["spec"]["campaign"]["stop_time"]
    fig.suptitle(f"case1 at t = {stop:g} s: {len(ok)} runs ok" + (f"; failed: {failed}" if failed else ""), fontsize=9)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(out, dpi=80)


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
