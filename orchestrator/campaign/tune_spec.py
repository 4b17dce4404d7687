"""The ``[tune]`` table of a campaign spec: what ``auvsync campaign tune`` searches for, and how.

::

    [tune]
    minimize = ["final.sync_settling_time_s"]   # metrics (dotted paths into summary.json) to minimise
    maximize = []                               # ... and to maximise; two or more in all: a Pareto front
    n_trials = 40                               # trials in all (a resumed tune counts those done)
    sampler = "tpe"                             # tpe | random | qmc | nsga2 (Optuna's samplers)

The search space is ``[parameters]``: ``uniform`` and ``loguniform`` are
Optuna's float distributions on [low, high] (``log=True``), a list or a range
its categorical choice among the values; a ``normal`` has no bounds to search
and is refused.  ``[metrics] names`` adds metrics recorded (and reported) but
not optimised.  A tune runs each trial once (``campaign.repetitions = 1``).
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import CampaignError
from .limits import MAX_RUNS_CEILING
from .paths import PathError, parse_paths

SAMPLERS = ("tpe", "random", "qmc", "nsga2")
DIRECTIONS = ("minimize", "maximize")


@dataclass(frozen=True)
class TuneSpec:
    #: (metric, "minimize" | "maximize"), in the order of Optuna's objectives
    objectives: tuple
    n_trials: int
    sampler: str = "tpe"
    #: every metric a trial records: the objectives first, then the other ``[metrics] names``
    metrics: tuple = ()

    @property
    def directions(self) -> list:
        return [d for _, d in self.objectives]


def _names(where: str, value) -> list:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
        raise CampaignError(f"{where}: must be a list of dotted paths into summary.json, got {value!r}")
    try:
        parse_paths(value)
    except PathError as err:
        raise CampaignError(f"{where}{err}") from None
    return value


def parse_tune(t, parameters, metrics, repetitions: int) -> TuneSpec:
    """Check ``[tune]`` against the spec's parameters; a :class:`CampaignError` naming the entry."""
    if not isinstance(t, dict):
        raise CampaignError(f"tune: must be a table, got {t!r}")
    known = DIRECTIONS + ("n_trials", "sampler")
    for key in t:
        if key not in known:
            raise CampaignError(f"tune.{key}: unknown field; expected one of {list(known)}")
    objectives = [(m, d) for d in DIRECTIONS for m in _names(f"tune.{d}", t.get(d, []))]
    if not objectives:
        raise CampaignError("tune: give the metrics to optimise: minimize = [...] and/or maximize = [...]")
    names = [m for m, _ in objectives]
    twice = sorted({m for m in names if names.count(m) > 1})
    if twice:
        raise CampaignError(f"tune: {twice} named twice (a metric is minimised or maximised, once)")
    if "n_trials" not in t:
        raise CampaignError("tune.n_trials: missing (how many trials Optuna runs in all)")
    n_trials = t["n_trials"]
    if isinstance(n_trials, bool) or not isinstance(n_trials, int) or not 1 <= n_trials <= MAX_RUNS_CEILING:
        raise CampaignError(f"tune.n_trials: must be an integer in 1..{MAX_RUNS_CEILING}, got {n_trials!r}")
    sampler = t.get("sampler", "tpe")
    if sampler not in SAMPLERS:
        raise CampaignError(f"tune.sampler: unknown value {sampler!r}; expected one of {list(SAMPLERS)}")
    if not parameters:
        raise CampaignError("parameters: a tune needs at least one parameter to search")
    for p in parameters:
        if p.kind == "normal":
            raise CampaignError(f'parameters."{p.path}": a normal distribution has no bounds to search; give uniform = [low, high], '
                                "loguniform, a range or values")
    if repetitions != 1:
        raise CampaignError(f"campaign.repetitions: a tune runs each trial once (Optuna sees one value per trial), got {repetitions}")
    others = tuple(m for m in (metrics or ()) if m not in names)
    return TuneSpec(objectives=tuple(objectives), n_trials=n_trials, sampler=sampler, metrics=tuple(names) + others)

