"""Global sensitivity of a campaign's metrics: SALib's samples as the design, SALib's indices in the report.

``design.method = "saltelli"``: Sobol' indices.  The points are SALib's
``SALib.sample.sobol.sample`` (Saltelli's scheme on a scrambled Sobol'
sequence: ``n (2 d + 2)`` points, or ``n (d + 2)`` with ``second_order =
false``), the indices ``SALib.analyze.sobol.analyze``: first order ``S1``,
total ``ST`` and second order ``S2`` (Saltelli 2002, Saltelli et al. 2010), each
with its bootstrap confidence interval (``*_conf``, the half-width).

``design.method = "morris"``: elementary effects (Morris 1991, Campolongo et
al. 2007).  The points are ``n`` trajectories of ``SALib.sample.morris.sample``
on a grid of ``levels`` levels, the indices ``SALib.analyze.morris.analyze``:
``mu``, ``mu_star`` (with ``mu_star_conf``) and ``sigma``.

Both sample the unit cube, which each parameter maps through its inverse CDF
(:meth:`~.spec.Parameter.from_unit`, as the other designs do): a Sobol' index
does not change under such a map of one input; Morris's effects are changes
of the metric per unit of a parameter's quantile (a step of ``levels / (2
(levels - 1))`` of its range for a uniform).  The samples are kept in
``design.json`` (``unit``) for the analysis.

SALib needs every sample: a metric is analysed only when every run of the
design ended ``ok`` with a value of it; otherwise the report names the runs
that did not (the other metrics are still analysed).  With repetitions, a
point's value is the mean of its repetitions.  Nothing here estimates an
index itself: the numbers are SALib's.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import CampaignError

#: the bootstrap of the confidence intervals: resamples, level (SALib's conf_level)
NUM_RESAMPLES = 1000
CONF_LEVEL = 0.95
#: SALib's names of the indices of each method (what summary.json keeps)
INDICES = {"saltelli": ("S1", "S1_conf", "ST", "ST_conf"), "morris": ("mu", "mu_star", "mu_star_conf", "sigma")}
#: the failed runs a refusal names, at most
NAMED_RUNS = 8


def check_parameters(method: str, parameters) -> None:
    """A :class:`CampaignError` for parameters a saltelli or morris design cannot take."""
    if not parameters:
        raise CampaignError(f"parameters: a {method} design needs at least one parameter to vary")
    if method == "morris":
        for p in parameters:
            if p.kind == "normal":
                raise CampaignError(f'parameters."{p.path}": Morris steps over the levels of a bounded range; a normal '
                                    "distribution has none (give uniform, loguniform, a range or values)")


def problem(paths) -> dict:
    """SALib's problem of the unit cube, one input per parameter path."""
    return {"num_vars": len(paths), "names": list(paths), "bounds": [[0.0, 1.0]] * len(paths)}


def sample(spec, seed: int) -> np.ndarray:
    """The unit-cube samples of a saltelli or morris spec (one row per design point), drawn by SALib."""
    prob = problem([p.path for p in spec.parameters])
    if spec.method == "saltelli":
        from SALib.sample import sobol

        return sobol.sample(prob, spec.n, calc_second_order=spec.second_order, scramble=True, seed=seed)
    from SALib.sample import morris

    return morris.sample(prob, spec.n, num_levels=spec.levels, seed=seed)


def _point_values(manifest: dict, design: list, cols: dict, metric: str) -> tuple:
    """(X, Y, why): the unit samples and the metric per design point (the mean of its repetitions), or why not."""
    n_points = manifest["n_points"]
    sums, counts = [0.0] * n_points, [0] * n_points
    bad = []
    for i, status in enumerate(cols["status"]):
        value = cols[metric][i]
        if status != "ok" or value is None or not math.isfinite(value):
            bad.append(f"{cols['run_id'][i]} ({status if status != 'ok' else 'no value'})")
            continue
        point = cols["point"][i]
        sums[point] += value
        counts[point] += 1
    if bad:
        shown = ", ".join(bad[:NAMED_RUNS]) + (f" and {len(bad) - NAMED_RUNS} more" if len(bad) > NAMED_RUNS else "")
        return None, None, (f"not analysed: {len(bad)} of {len(cols['status'])} runs have no value of it ({shown}); "
                            "SALib needs every sample of the design: run the campaign again to resume, or look in failures.csv")
    units = {}
    for run in design:
        units.setdefault(run["point"], run.get("unit"))
    if any(units.get(k) is None for k in range(n_points)):
        return None, None, "not analysed: design.json holds no unit samples (a design written before the saltelli and morris methods)"
    X = np.array([units[k] for k in range(n_points)], dtype=float)
    Y = np.array([s / c for s, c in zip(sums, counts)], dtype=float)
    return X, Y, ""


def _clean(value):
    """A SALib result as JSON: arrays to lists, NaN (S2's lower triangle) to None."""
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    value = float(value)
    return value if math.isfinite(value) else None


def analyse(manifest: dict, design: list, cols: dict) -> dict | None:
    """The ``sensitivity`` block of summary.json (None unless the design is saltelli or morris)."""
    method = manifest.get("method")
    if method not in INDICES:
        return None
    spec = manifest.get("spec") or {}
    d = spec.get("design", {})
    second = method == "saltelli" and d.get("second_order", True)
    params = manifest["parameters"]
    prob = problem(params)
    block = {"method": method, "parameters": list(params), "conf_level": CONF_LEVEL, "num_resamples": NUM_RESAMPLES,
             "second_order": bool(second), "metrics": {}, "refused": {}}
    if method == "morris":
        block["levels"] = d.get("levels", 4)
    for metric in manifest["metrics"]:
        X, Y, why = _point_values(manifest, design, cols, metric)
        if why:
            block["refused"][metric] = why
            continue
        if method == "saltelli" and not float(np.var(Y)) > 0:
            block["refused"][metric] = f"not analysed: constant over the design ({Y[0]:.6g}): every Sobol' index is 0/0"
            continue
        block["metrics"][metric] = _indices(method, prob, X, Y, second, block.get("levels", 4), manifest.get("seed", 0))
    return block


def _indices(method: str, prob: dict, X, Y, second: bool, levels: int, seed: int) -> dict:
    """SALib's indices of one metric, under SALib's names."""
    import warnings

    with warnings.catch_warnings():  # SALib warns of small samples; the report shows the intervals instead
        warnings.simplefilter("ignore")
        if method == "saltelli":
            from SALib.analyze import sobol

            res = sobol.analyze(prob, Y, calc_second_order=second, num_resamples=NUM_RESAMPLES, conf_level=CONF_LEVEL, seed=seed)
            names = INDICES["saltelli"] + (("S2", "S2_conf") if second else ())
        else:
            from SALib.analyze import morris

            res = morris.analyze(prob, X, Y, num_resamples=NUM_RESAMPLES, conf_level=CONF_LEVEL, num_levels=levels, seed=seed)
            names = INDICES["morris"]
    return {name: _clean(res[name]) for name in names}


def _f(x) -> str:
    return "-" if x is None else f"{x:.3g}"


def markdown(block: dict) -> list:
    """The lines of summary.md's sensitivity section."""
    method, params = block["method"], block["parameters"]
    title = "Sobol' indices (SALib, Saltelli's scheme)" if method == "saltelli" else "Morris elementary effects (SALib)"
    lines = ["", f"## Sensitivity: {title}", "",
             f"Half-widths of the {block['conf_level']:.0%} bootstrap confidence intervals ({block['num_resamples']} resamples) "
             "after each index; `summary.json` holds them under `sensitivity`, `figures/sensitivity.png` draws them."]
    for metric, why in block["refused"].items():
        lines += ["", f"`{metric}`: {why}"]
    for metric, res in block["metrics"].items():
        if method == "saltelli":
            lines += ["", f"### `{metric}`", "", "| parameter | S1 | ST |", "|---|---|---|"]
            lines += [f"| `{p}` | {_f(res['S1'][i])} ± {_f(res['S1_conf'][i])} | {_f(res['ST'][i])} ± {_f(res['ST_conf'][i])} |"
                      for i, p in enumerate(params)]
            if "S2" in res and len(params) > 1:
                pairs = [(i, j) for i in range(len(params)) for j in range(i + 1, len(params))]
                lines += ["", "| pair | S2 |", "|---|---|"]
                lines += [f"| `{params[i]}` x `{params[j]}` | {_f(res['S2'][i][j])} ± {_f(res['S2_conf'][i][j])} |" for i, j in pairs]
        else:
            lines += ["", f"### `{metric}`", "", "| parameter | mu_star | sigma | mu |", "|---|---|---|---|"]
            lines += [f"| `{p}` | {_f(res['mu_star'][i])} ± {_f(res['mu_star_conf'][i])} | {_f(res['sigma'][i])} | {_f(res['mu'][i])} |"
                      for i, p in enumerate(params)]
    return lines


def figure(block: dict, path) -> bool:
    """Draw the indices with their intervals, one panel per analysed metric, into ``path``; False when none was analysed."""
    if not block["metrics"]:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    params, metrics = block["parameters"], list(block["metrics"])
    fig, axes = plt.subplots(1, len(metrics), figsize=(max(4.0, 0.9 * len(params) + 2.0) * len(metrics), 3.8), squeeze=False)
    x = np.arange(len(params))
    for ax, metric in zip(axes[0], metrics):
        res = block["metrics"][metric]
        if block["method"] == "saltelli":
            bars = (("S1", "S1_conf", "first order S1"), ("ST", "ST_conf", "total ST"))
            ax.set_ylabel("Sobol' index")
        else:
            bars = (("mu_star", "mu_star_conf", "mu_star"), ("sigma", None, "sigma"))
            ax.set_ylabel("elementary effect (per unit quantile)")
        for k, (name, conf, label) in enumerate(bars):
            values = [math.nan if v is None else v for v in res[name]]
            err = None if conf is None else [0.0 if v is None else v for v in res[conf]]
            ax.bar(x + (k - 0.5) * 0.38, values, 0.38, yerr=err, capsize=3, label=label)
        ax.set_xticks(x, params, rotation=30, ha="right")
        ax.set_title(metric, fontsize=9)
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{block['method']}: indices with their {block['conf_level']:.0%} confidence intervals")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True
