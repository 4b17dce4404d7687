"""Campaign throughput: runs per minute on a LocalCluster of 1 and of 2 workers, same machine, one invocation.

    python benchmarks/campaign_bench.py [--runs 16] [--stop-time 30] [--workers 1 2]

Each configuration runs the same grid over case1 (``gains.k1``, one child
process per run) into a fresh temporary folder.  Printed per configuration:
the wall time of the whole campaign (cluster start included) and of its
runs alone (first run started to last run finished, from the records), and
runs per minute for both.  A figure, not a test: on a shared machine the
numbers move with the load; ``os.getloadavg()`` is printed beside them.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

from common import tree_fmus, use_tree  # benchmarks/ (this script's folder) is on sys.path

ROOT = Path(__file__).resolve().parent.parent


def one(workers: int, runs: int, stop_time: float, fmu_dir: Path) -> dict:
    from auvsync_orchestrator.campaign.design import make_plan
    from auvsync_orchestrator.campaign.records import CampaignDir
    from auvsync_orchestrator.campaign.runner import run_campaign
    from auvsync_orchestrator.campaign.spec import parse_spec

    k1 = [0.5 + 1.5 * i / max(runs - 1, 1) for i in range(runs)]  # 0.5-2: case1 runs through (k1 >= 3.3 fails at t < 0.2 s)
    plan = make_plan(parse_spec({"campaign": {"scenario": "case1", "stop_time": stop_time, "seed": 1},
                                 "parameters": {"gains.k1": k1}}))
    with tempfile.TemporaryDirectory(prefix="auvsync-campaign-bench-") as tmp:
        load = os.getloadavg()[0]
        start = time.perf_counter()
        outcome = run_campaign(plan, Path(tmp) / "c", fmu_dir, workers=workers)
        total = time.perf_counter() - start
        records = CampaignDir(Path(tmp) / "c").records().values()
    ok = sum(r["status"] == "ok" for r in records)
    first = min(datetime.fromisoformat(r["started_at"]) for r in records)
    last = max(datetime.fromisoformat(r["finished_at"]) for r in records)
    span = (last - first).total_seconds()
    sim = sorted(r["metrics"]["wall_time_s"] for r in records if r["status"] == "ok")
    return {"workers": workers, "runs": outcome.ran, "ok": ok, "total_s": total, "span_s": span,
            "per_min_total": 60.0 * outcome.ran / total, "per_min_span": 60.0 * outcome.ran / span,
            "median_sim_s": sim[len(sim) // 2] if sim else float("nan"),
            "median_elapsed_s": sorted(r["elapsed_s"] for r in records)[len(sim) // 2], "load": load}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=16)
    p.add_argument("--stop-time", type=float, default=30.0, help="case1 horizon per run [s]")
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--fmus", type=Path, default=tree_fmus(ROOT), help="FMU folder, built when missing (default: %(default)s)")
    args = p.parse_args(argv)
    print(f"campaign throughput: {args.runs} runs of case1 to t = {args.stop_time:g} s, one child process per run; "
          f"{os.cpu_count()} cores")
    rows = [one(w, args.runs, args.stop_time, args.fmus) for w in args.workers]
    print(f"{'workers':>7} {'ok':>4} {'campaign s':>10} {'runs/min':>9} {'runs-only s':>11} {'runs/min':>9} "
          f"{'run s (median)':>14} {'sim s (median)':>14} {'load':>5}")
    for r in rows:
        print(f"{r['workers']:>7} {r['ok']:>4} {r['total_s']:>10.1f} {r['per_min_total']:>9.1f} {r['span_s']:>11.1f} "
              f"{r['per_min_span']:>9.1f} {r['median_elapsed_s']:>14.2f} {r['median_sim_s']:>14.2f} {r['load']:>5.1f}")
    base = rows[0]
    for r in rows[1:]:
        print(f"speed-up {r['workers']} vs {base['workers']} worker(s): {r['per_min_total'] / base['per_min_total']:.2f}x "
              f"(campaign), {r['per_min_span'] / base['per_min_span']:.2f}x (runs only)")
    return 0


if __name__ == "__main__":
    use_tree(ROOT)
    sys.exit(main())
