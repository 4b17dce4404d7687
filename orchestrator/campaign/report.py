"""Compact a campaign folder's records into results.parquet, failures.csv, summary.md and figures.

``results.parquet`` has one row per run of the design (a run without a
record yet has status ``pending``): ``run_id``, ``index``, ``point``,
``repetition``, ``seed``, ``status``, ``error``, ``signal``, ``returncode``,
``elapsed_s`` (the run's process, wall clock), ``host``, ``worker`` (its Dask address),
``preflight_warnings`` (the kinds of the run's pre-flight warnings, comma-separated; null without
a record of them), then one column per
parameter (named by its dotted path) and one per metric (named as in
``[metrics] names``; null unless the run is ``ok``).  ``summary.md`` counts the runs per pre-flight warning.  pandas reads it with
``pandas.read_parquet``.  ``figures/<metric>.png`` plots each metric against
each parameter (ok runs).

``summary.json`` holds the same counts and metric figures as data, and for a
``saltelli`` or ``morris`` design the indices of every metric under
``sensitivity`` (:mod:`.sensitivity`: SALib's names), which summary.md shows
as tables and ``figures/sensitivity.png`` draws; for a tune (``auvsync
campaign tune``) the best trials or the Pareto front under ``tune``
(:mod:`.tune_report`) and ``figures/tune_history.png``.
"""

from __future__ import annotations

import csv
import json
import math
import statistics
from collections import Counter
from pathlib import Path

from ..common.atomic import atomic_path, write_json_atomic, write_text_atomic
from .records import STATUSES, CampaignDir, figure_name
from .spec import CampaignError

BASE_COLUMNS = ("run_id", "index", "point", "repetition", "seed", "status", "error", "signal", "returncode", "elapsed_s", "host", "worker")
PREFLIGHT = "preflight_warnings"


def _preflight_kinds(record: dict):
    """The kinds of a record's pre-flight warnings, comma-separated ("" for none; None when the record has no findings)."""
    findings = record.get("preflight")
    if not isinstance(findings, list):
        return None
    return ",".join(sorted({f.get("kind", "?") for f in findings if isinstance(f, dict) and f.get("severity") == "warning"}))


def table(folder) -> tuple:
    """(columns: dict name -> list, parameter names, metric names) of a campaign folder."""
    store = CampaignDir(folder)
    manifest = store.manifest()
    records = store.records()
    params, metrics = manifest["parameters"], manifest["metrics"]
    clash = sorted(set(params) & (set(metrics) | set(BASE_COLUMNS) | {PREFLIGHT}))
    if clash:
        raise CampaignError(f"metrics.names: the parameters {clash} have the names of metrics or record columns; results.parquet needs distinct columns")
    cols = {name: [] for name in BASE_COLUMNS + (PREFLIGHT,) + tuple(params) + tuple(metrics)}
    for run in store.design():
        rec = records.get(run["run_id"], {})
        status = rec.get("status", "pending")
        for name in BASE_COLUMNS:
            cols[name].append(run[name] if name in run else rec.get(name, status if name == "status" else None))
        cols[PREFLIGHT].append(_preflight_kinds(rec))
        for p in params:
            cols[p].append(run["parameters"][p])
        for m in metrics:
            value = rec.get("metrics", {}).get(m) if status == "ok" else None
            cols[m].append(value)
    return cols, params, metrics


def _write_parquet(cols: dict, path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays = {}
    for name, values in cols.items():
        if name in ("elapsed_s",) or (values and all(isinstance(v, (int, float)) and not isinstance(v, bool) or v is None for v in values)
                                      and any(isinstance(v, float) for v in values)):
            arrays[name] = pa.array([None if v is None else float(v) for v in values], type=pa.float64())
        else:
            arrays[name] = pa.array(values)
    pq.write_table(pa.table(arrays), path)


def _write_failures(cols: dict, params, path: Path) -> int:
    n = 0
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["run_id", "status", "signal", "returncode", "elapsed_s", "parameters", "error"])
        for i, status in enumerate(cols["status"]):
            if status in ("ok", "pending"):
                continue
            n += 1
            error = " | ".join(str(cols["error"][i] or "").splitlines())
            w.writerow([cols["run_id"][i], status, cols["signal"][i] or "", cols["returncode"][i], cols["elapsed_s"][i],
                        json.dumps({p: cols[p][i] for p in params}), error])
    return n


def _fmt(x) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.4g}" if isinstance(x, float) else str(x)


def _counts(cols: dict) -> dict:
    return {s: cols["status"].count(s) for s in STATUSES + ("pending",)}


def _metric_figures(cols: dict, metrics) -> dict:
    """metric -> {n, missing, min, median, max} over the ok runs (None where no run has a value)."""
    ok = [i for i, s in enumerate(cols["status"]) if s == "ok"]
    out = {}
    for m in metrics:
        values = [cols[m][i] for i in ok if cols[m][i] is not None and math.isfinite(cols[m][i])]
        out[m] = {"n": len(values), "missing": len(ok) - len(values), "min": min(values) if values else None,
                  "median": statistics.median(values) if values else None, "max": max(values) if values else None}
    return out


def _summary_md(folder: Path, manifest: dict, cols: dict, params, metrics, extra=()) -> str:
    counts = _counts(cols)
    ok = [i for i, s in enumerate(cols["status"]) if s == "ok"]
    lines = [f"# Campaign {folder.name}", "",
             f"Scenario `{manifest['scenario_name']}`, engine {manifest['engine']}, design {manifest['method']}: "
             f"{manifest['n_points']} points x {manifest['repetitions']} repetitions = {manifest['n_runs']} runs, seed {manifest['seed']}.",
             f"Spec: `{manifest.get('spec_source')}`, hash `{manifest['spec_hash'][:12]}`.", "",
             "| status | runs |", "|---|---|"]
    lines += [f"| {s} | {n} |" for s, n in counts.items() if n]
    not_ok = manifest["n_runs"] - counts["ok"] - counts["pending"]
    if not_ok:
        lines += ["", f"**{not_ok} of {manifest['n_runs']} runs did not end ok** (see `failures.csv`)."]
    warned = Counter(k for value in cols[PREFLIGHT] if value for k in value.split(","))
    if warned:
        lines += ["", "## Pre-flight warnings", "", "| kind | runs |", "|---|---|"] + [f"| {k} | {n} |" for k, n in sorted(warned.items())]
    lines += ["", "## Metrics (ok runs)", "", "missing: null in the run's summary.json (undefined for that run, "
              "e.g. a delivery ratio before any packet arrived).", "",
              "| metric | n | missing | min | median | max |", "|---|---|---|---|---|---|"]
    for m, f in _metric_figures(cols, metrics).items():
        lines.append(f"| `{m}` | {f['n']} | {f['missing']} | {_fmt(f['min'])} | {_fmt(f['median'])} | {_fmt(f['max'])} |")
    lines += list(extra)
    kinds = manifest.get("parameter_kinds", {})
    for p in params:
        levels = sorted({cols[p][i] for i in ok}, key=lambda v: (isinstance(v, str), v))
        if kinds.get(p) != "values" or not 1 < len(levels) <= 20:
            continue  # distributions: see the figures
        lines += ["", f"## Mean of each metric by `{p}`", "", "| " + " | ".join([f"`{p}`"] + [f"`{m}`" for m in metrics]) + " |",
                  "|" + "---|" * (len(metrics) + 1)]
        for level in levels:
            row = [_fmt(level)]
            for m in metrics:
                values = [cols[m][i] for i in ok if cols[p][i] == level and cols[m][i] is not None]
                row.append(_fmt(statistics.fmean(values)) if values else "-")
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def _summary_json(folder: Path, manifest: dict, cols: dict, metrics, blocks: dict) -> dict:
    """summary.json: the campaign, its counts, its metrics' figures, and the blocks of the analyses (sensitivity, tune)."""
    return {"campaign": folder.name, "scenario": manifest["scenario_name"], "engine": manifest["engine"], "method": manifest["method"],
            "n_points": manifest["n_points"], "n_runs": manifest["n_runs"], "repetitions": manifest["repetitions"],
            "seed": manifest["seed"], "spec_hash": manifest["spec_hash"],
            "counts": {s: n for s, n in _counts(cols).items() if n}, "metrics": _metric_figures(cols, metrics),
            **{k: v for k, v in blocks.items() if v is not None}}


def _figures(folder: Path, cols: dict, params, metrics) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = folder / "figures"
    out_dir.mkdir(exist_ok=True)
    ok = [i for i, s in enumerate(cols["status"]) if s == "ok"]
    paths = []
    if not params or not ok:
        return paths
    for m in metrics:
        fig, axes = plt.subplots(1, len(params), figsize=(4.0 * len(params), 3.4), squeeze=False)
        for ax, p in zip(axes[0], params):
            xs = [cols[p][i] for i in ok]
            ys = [cols[m][i] for i in ok]
            if any(isinstance(x, (str, bool)) for x in xs):
                levels = sorted({str(x) for x in xs})
                ax.set_xticks(range(len(levels)), levels)
                xs = [levels.index(str(x)) for x in xs]
            ax.plot(xs, [math.nan if y is None else y for y in ys], "o", alpha=0.7, ms=4)
            ax.set_xlabel(p)
            ax.set_ylabel(m)
            ax.grid(True, alpha=0.3)
        fig.suptitle(f"{m} against each parameter ({len(ok)} ok runs)")
        fig.tight_layout()
        path = out_dir / figure_name(m)
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


def write_report(folder) -> list:
    """Write the report files into ``folder``; returns their paths."""
    folder = Path(folder)
    manifest = CampaignDir(folder).manifest()
    cols, params, metrics = table(folder)
    paths = [folder / "results.parquet", folder / "failures.csv", folder / "summary.md", folder / "summary.json"]
    # each written whole or not at all (a neighbour reading them, a report cut short)
    with atomic_path(paths[0]) as tmp:
        _write_parquet(cols, tmp)
    with atomic_path(paths[1]) as tmp:
        _write_failures(cols, params, tmp)
    figures = _figures(folder, cols, params, metrics)
    blocks, extra = _analyses(folder, manifest, cols, figures)
    write_text_atomic(paths[2], _summary_md(folder, manifest, cols, params, metrics, extra))
    write_json_atomic(paths[3], _summary_json(folder, manifest, cols, metrics, blocks))
    return paths + figures


def _analyses(folder: Path, manifest: dict, cols: dict, figures: list) -> tuple:
    """({name: block of summary.json}, lines of summary.md) of a sensitivity design or a tune; their figures appended to ``figures``."""
    from . import sensitivity, tune_report

    blocks, lines = {}, []
    block = sensitivity.analyse(manifest, CampaignDir(folder).design(), cols)
    if block is not None:
        blocks["sensitivity"] = block
        lines += sensitivity.markdown(block)
        (folder / "figures").mkdir(exist_ok=True)
        if sensitivity.figure(block, folder / "figures" / "sensitivity.png"):
            figures.append(folder / "figures" / "sensitivity.png")
    if manifest["method"] == "tune":
        block = tune_report.analyse(folder, manifest, cols)
        blocks["tune"] = block
        lines += tune_report.markdown(block)
        (folder / "figures").mkdir(exist_ok=True)
        if tune_report.figure(block, manifest, cols, folder / "figures" / "tune_history.png"):
            figures.append(folder / "figures" / "tune_history.png")
    return blocks, lines
