"""Case 1 under ideal, periodic, TDMA, lossy and event-triggered networks, and a delay sweep.

    python benchmarks/network_study.py [--stop-time 450] [--out out/network_study]

Prints one table row per network (final and tail-RMS synchronisation
error, settling time, broadcasts, delivery ratio, age of information) and
the steady error of ``hold`` and ``predict`` against a fixed extra delay,
with the classical delay bound of linear consensus for comparison.  Not a
test: it takes several minutes.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

from common import cache_dir, tree_fmus, use_tree  # benchmarks/ (this script's folder) is on sys.path

ROOT = Path(__file__).resolve().parent.parent
use_tree(ROOT)

from auvsync_core.network import Loss  # noqa: E402
from auvsync_orchestrator.results.network import consensus_diagnostics  # noqa: E402
from auvsync_orchestrator.run import RunSettings, run_scenario  # noqa: E402
from auvsync_orchestrator.scenario import load_scenario  # noqa: E402


def variants():
    case1 = load_scenario("case1")
    acoustic = load_scenario("case1_acoustic")
    triggered = load_scenario("case1_triggered")
    periodic = replace(triggered.network, trigger=None)
    yield "ideal", case1
    yield "periodic 1 s, predict", replace(case1, network=periodic)
    yield "TDMA 4 x 5 s, no loss", replace(acoustic, network=replace(acoustic.network, loss=Loss()))
    yield "TDMA, 20 % loss (case1_acoustic)", acoustic
    yield "TDMA, Gilbert-Elliott", replace(acoustic, network=replace(acoustic.network, loss=Loss("gilbert_elliott", p_gb=0.1, p_bg=0.3, loss_good=0.05, loss_bad=0.9)))
    yield "triggered (case1_triggered)", triggered


def delay_variants(delays):
    triggered = load_scenario("case1_triggered")
    periodic = replace(triggered.network, trigger=None)
    for estimator in ("hold", "predict"):
        for d in delays:
            yield estimator, d, replace(triggered, network=replace(periodic, estimator=estimator, extra_delay=d))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop-time", type=float, default=450.0)
    ap.add_argument("--out", default=str(cache_dir("network_study")), help="folder of the runs and study.json (default: %(default)s)")
    ap.add_argument("--delays", type=float, nargs="*", default=[0.0, 2.0, 5.0, 10.0, 20.0, 40.0])
    args = ap.parse_args(argv)
    out = Path(args.out)
    settings = RunSettings(stop_time=args.stop_time)
    rows = []
    print(f"case1, {args.stop_time:g} s, co-simulation at h = 0.01 s")
    print(f"{'network':36s} {'final':>9s} {'tail RMS':>9s} {'settle s':>8s} {'tx':>5s} {'delivery':>8s} {'age mean':>8s} {'age max':>8s} {'wall s':>6s}")
    for label, sc in variants():
        t0 = time.perf_counter()
        _, s = run_scenario(sc, settings, out / label.split()[0].lower(), tree_fmus(ROOT), None)
        f, net = s["final"], s.get("network", {})
        dr = net.get("delivery_ratio")
        row = dict(network=label, final=f["sync_error_abs_max"], tail=f["sync_error_rms_tail"], settle=f["sync_settling_time_s"],
                   tx=net.get("transmissions_total", 0), delivery=dr, age_mean=net.get("age_mean_s", 0.0), age_max=net.get("age_max_s", 0.0))
        rows.append(row)
        settle = "never" if row["settle"] is None else f"{row['settle']:.1f}"
        print(f"{label:36s} {row['final']:9.2e} {row['tail']:9.2e} {settle:>8s} {row['tx']:5d} {dr if dr is not None else float('nan'):8.3f} "
              f"{row['age_mean']:8.2f} {row['age_max']:8.2f} {time.perf_counter() - t0:6.1f}", flush=True)
    bounds = consensus_diagnostics(load_scenario("case1"))
    print(f"\nclassical bounds on case1's graph: lambda_2 = {bounds['lambda_2']:.3f}, lambda_max = {bounds['lambda_max']:.3f}, "
          f"k = {bounds['gain']:.4f} 1/s: tau* = {bounds['delay_max_s']:.1f} s, T* = {bounds['sampling_max_s']:.1f} s")
    print("\nperiodic 1 s broadcasts with an extra delay: tail-RMS sync error [rad]")
    sweep = {}
    for estimator, d, sc in delay_variants(args.delays):
        _, s = run_scenario(sc, settings, out / f"delay_{estimator}_{d:g}", tree_fmus(ROOT), None)
        sweep.setdefault(estimator, {})[d] = s["final"]["sync_error_rms_tail"]
        print(f"  {estimator:7s} delay {d:5.1f} s: tail RMS {s['final']['sync_error_rms_tail']:.2e}, final {s['final']['sync_error_abs_max']:.2e}", flush=True)
    (out / "study.json").write_text(json.dumps({"rows": rows, "bounds": bounds, "delay_sweep": sweep}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
