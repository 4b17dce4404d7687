"""The report of a tune (``auvsync campaign tune``): its best trials or Pareto front, and its history.

Read from the folder's Optuna journal (:mod:`.tune`): with one objective the
best trials in order of their value, with several the trials
of Optuna's Pareto front (``Study.best_trials``: no other completed trial is
at least as good in every objective and better in one).  Each entry names
its run, its objectives' values and its parameters.
``figures/tune_history.png`` draws every trial's values against its number
(and the best so far, with one objective); with two objectives or more, the
first two against each other with the front marked.
"""

from __future__ import annotations

import math

#: the best trials listed with one objective
LISTED = 10


def _trial(t, objectives) -> dict:
    return {"trial": t.number, "run_id": f"r{t.number:06d}", "values": dict(zip([m for m, _ in objectives], t.values)),
            "parameters": dict(t.params)}


def analyse(folder, manifest: dict, cols: dict) -> dict:
    """The ``tune`` block of summary.json."""
    from optuna.trial import TrialState

    from .tune import open_study

    tune = from_spec_data(manifest["spec"])
    study = open_study(folder, None, create=False)
    trials = study.get_trials(deepcopy=False)
    done = [t for t in trials if t.state == TrialState.COMPLETE]
    block = {"objectives": [{"metric": m, "direction": d} for m, d in tune.objectives], "sampler": tune.sampler,
             "n_trials": tune.n_trials, "trials": len(trials), "completed": len(done),
             "failed": sum(t.state == TrialState.FAIL for t in trials), "pareto": len(tune.objectives) > 1, "best": []}
    if not done:
        return block
    if len(tune.objectives) == 1:
        sign = 1.0 if tune.objectives[0][1] == "minimize" else -1.0
        ranked = sorted(done, key=lambda t: (sign * t.values[0], t.number))
        block["best"] = [_trial(t, tune.objectives) for t in ranked[:LISTED]]
    else:
        front = sorted(study.best_trials, key=lambda t: tuple(t.values))
        block["best"] = [_trial(t, tune.objectives) for t in front]
    return block


def from_spec_data(data: dict):
    """The :class:`TuneSpec` of a spec document kept in a manifest (its scenario is not looked for)."""
    from .spec import _metrics, parse_parameter
    from .tune_spec import parse_tune

    parameters = tuple(parse_parameter(path, entry) for path, entry in data.get("parameters", {}).items())
    return parse_tune(data["tune"], parameters, _metrics(data.get("metrics", {})), data["campaign"].get("repetitions", 1))


def _f(x) -> str:
    return "-" if x is None else f"{x:.4g}" if isinstance(x, float) else str(x)


def markdown(block: dict) -> list:
    """The lines of summary.md's tune section."""
    objectives = [o["metric"] for o in block["objectives"]]
    aims = ", ".join(f"{o['direction']} `{o['metric']}`" for o in block["objectives"])
    lines = ["", "## Tune (Optuna)", "", f"{aims}; sampler {block['sampler']}: {block['trials']} of {block['n_trials']} trials, "
             f"{block['completed']} completed, {block['failed']} failed (a failed trial: a run not ok, or an objective without a value)."]
    if not block["best"]:
        return lines + ["", "No trial completed."]
    title = "Pareto front" if block["pareto"] else f"Best trials (at most {LISTED})"
    params = list(block["best"][0]["parameters"])
    lines += ["", f"### {title}", "", "| trial | run | " + " | ".join(f"`{m}`" for m in objectives + params) + " |",
              "|" + "---|" * (2 + len(objectives) + len(params))]
    for b in block["best"]:
        cells = [str(b["trial"]), b["run_id"]] + [_f(b["values"][m]) for m in objectives] + [_f(b["parameters"].get(p)) for p in params]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def figure(block: dict, manifest: dict, cols: dict, path) -> bool:
    """The optimisation history into ``path``; False when no trial completed."""
    if not block["best"]:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    objectives = block["objectives"]
    front = {b["trial"] for b in block["best"]}
    n_panels = len(objectives) + (1 if len(objectives) > 1 else 0)
    fig, axes = plt.subplots(1, n_panels, figsize=(4.6 * n_panels, 3.6), squeeze=False)
    ok = [i for i, s in enumerate(cols["status"]) if s == "ok"]
    for ax, o in zip(axes[0], objectives):
        m = o["metric"]
        pts = [(cols["index"][i], cols[m][i]) for i in ok if cols[m][i] is not None and math.isfinite(cols[m][i])]
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o", ms=4, alpha=0.7, label="trial")
        if len(objectives) == 1 and pts:
            best, line = None, []
            for k, v in sorted(pts):
                best = v if best is None else (min(best, v) if o["direction"] == "minimize" else max(best, v))
                line.append((k, best))
            ax.step([p[0] for p in line], [p[1] for p in line], where="post", color="C3", label="best so far")
        values = [p[1] for p in pts]
        if values and min(values) > 0 and max(values) > 100 * min(values):  # decades apart: a log axis shows the best ones
            ax.set_yscale("log")
        ax.set_xlabel("trial")
        ax.set_ylabel(m)
        ax.set_title(f"{o['direction']} {m}", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    if len(objectives) > 1:
        ax = axes[0][-1]
        a, b = objectives[0]["metric"], objectives[1]["metric"]
        rows = [i for i in ok if cols[a][i] is not None and cols[b][i] is not None]
        ax.plot([cols[a][i] for i in rows], [cols[b][i] for i in rows], "o", ms=4, alpha=0.5, label="trial")
        on = [i for i in rows if cols["index"][i] in front]
        ax.plot([cols[a][i] for i in on], [cols[b][i] for i in on], "o", ms=6, color="C3", label="Pareto front")
        ax.set_xlabel(a)
        ax.set_ylabel(b)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"Optimisation history ({block['sampler']}, {block['trials']} trials)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True
