"""``auvsync campaign tune``: Optuna searches a spec's parameters, each trial a campaign run with its record.

The spec's ``[tune]`` table (:mod:`.tune_spec`) names the metrics to minimise
or maximise; ``[parameters]`` is the search space.  Optuna's study lives in
the campaign folder as a journal file (``optuna.journal``, Optuna's
``JournalStorage`` with a ``JournalFileBackend``), beside the folder's usual
manifest, design and records: trial k is run ``r<k>`` of the design, made
and executed as a campaign's run is (:func:`.runner.task_for`,
:func:`.execute.execute_run`) with its seed from the campaign's
SeedSequence, and recorded atomically.

Trials run in parallel on the campaign's Dask workers (a LocalCluster, or a
scheduler's): as one ends, Optuna is told its values and asked for the next
(the TPE sampler's ``constant_liar`` keeps the running trials apart).  A run
that does not end ``ok``, or lacks an objective's value, is told to Optuna as
a failed trial (samplers ignore it), with the reason in the trial's user
attribute :data:`FAILURE` (the run's status and error: a run that ended in
error, a task whose Dask worker was lost, a metric without a value); such a
trial counts towards ``n_trials`` and is not run again.  Run again on the
same folder, a tune resumes: the trials Optuna was told are kept (the failed
ones as failed, never as complete), a trial that was running when the tune
stopped is told from its record when it has one and run again when it has
not, and new trials are asked until ``n_trials`` exist.
"""

from __future__ import annotations

import math
import uuid
from pathlib import Path

import numpy as np

from ..common.atomic import write_json_atomic
from .cluster import connected
from .records import CampaignDir
from .runner import Events, Outcome, _infrastructure_record, _record_of, fmu_hashes, task_for
from .spec import CampaignError

JOURNAL = "optuna.journal"
STUDY = "auvsync-tune"
#: the user attribute of a failed trial: why it failed ({"status": the run's status, "error": its error})
FAILURE = "auvsync_failure"


def distributions(spec) -> dict:
    """Optuna's distribution of each parameter (by its dotted path)."""
    import optuna.distributions as od

    out = {}
    for p in spec.parameters:
        if p.kind == "values":
            out[p.path] = od.CategoricalDistribution(list(p.values))
        else:
            out[p.path] = od.FloatDistribution(p.a, p.b, log=p.kind == "loguniform")
    return out


def make_sampler(tune, seed: int):
    import optuna

    seed = seed % 2**32
    if tune.sampler == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if tune.sampler == "qmc":
        return optuna.samplers.QMCSampler(seed=seed, scramble=True, warn_independent_sampling=False)
    if tune.sampler == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, constant_liar=True, multivariate=True)


def journal_storage(folder: Path):
    """Optuna's storage of the tune in ``folder``: its journal file."""
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    return JournalStorage(JournalFileBackend(str(Path(folder) / JOURNAL)))


def open_study(folder: Path, spec, create: bool = True, storage=None):
    """The tune's Optuna study in ``folder``'s journal (created when ``create``); ``storage``: that journal's, if open."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = storage if storage is not None else journal_storage(folder)
    if not create:
        return optuna.load_study(study_name=STUDY, storage=storage)
    return optuna.create_study(study_name=STUDY, storage=storage, sampler=make_sampler(spec.tune, spec.seed),
                               directions=spec.tune.directions, load_if_exists=True)


class TrialPoints(list):
    """The design points of a tune: trial k's parameters, appended as Optuna chooses them."""


def make_tune_plan(spec):
    """The plan of a tune: the spec's scenario checked, no point yet (:class:`TrialPoints` grows as trials are asked)."""
    from .design import Plan, Runs, check_base, plan_hash

    name, base, scenario = check_base(spec)
    _, runs_ss = np.random.SeedSequence(spec.seed).spawn(2)
    runs = Runs(spec, base, name, TrialPoints(), runs_ss)
    return Plan(spec, base, name, runs, spec.tune.metrics, len(scenario.vehicles), scenario.fleet, plan_hash(spec, base))


def objective_values(record: dict, tune) -> list | None:
    """The values Optuna is told for a trial's record (None: a failed trial)."""
    if record.get("status") != "ok":
        return None
    values = [record.get("metrics", {}).get(m) for m, _ in tune.objectives]
    return values if all(_finite(v) for v in values) else None


def failure_of(record: dict, tune) -> dict:
    """Why a trial whose record gives no objective values failed: the run's status and error (or the metrics without a value)."""
    error = record.get("error")
    if record.get("status") == "ok":
        lacking = [m for m, _ in tune.objectives if not _finite(record.get("metrics", {}).get(m))]
        error = f"no finite value of {', '.join(lacking)}"
    return {"status": record.get("status"), "error": error}


def _finite(value) -> bool:
    return value is not None and math.isfinite(value)


def run_tune(spec, out_dir, fmu_dir, workers: int | None = None, scheduler: str | None = None, fresh: bool = False,
             events: Events | None = None, security=None) -> Outcome:
    """Run (or resume) the tune of ``spec`` into ``out_dir``; the counts of this call (Ctrl-C: ``interrupted``)."""
    from optuna.trial import TrialState

    if spec.tune is None:
        raise CampaignError("tune: the spec has no [tune] table (what to minimise or maximise); `auvsync campaign run` runs a design")
    events = events or Events()
    out_dir = Path(out_dir)
    plan = make_tune_plan(spec)
    store = CampaignDir(out_dir)
    hashes = fmu_hashes(plan, fmu_dir)
    store.prepare(plan, hashes, fresh=fresh)
    storage = journal_storage(out_dir)
    study = open_study(out_dir, spec, storage=storage)
    search = _Search(study, storage, plan, store, spec.tune, events)
    again = search.restore(TrialState)
    outcome = Outcome(total=spec.tune.n_trials, skipped=search.told)
    search.outcome = outcome
    if search.told >= spec.tune.n_trials and not again:
        events.started(outcome, 0)
        events.closed()
        return outcome
    try:
        with connected(scheduler, workers, spec.tune.n_trials - search.told, None, security, "auvsync-tune-") as conn:
            outcome.scheduler = conn.scheduler
            events.started(outcome, spec.tune.n_trials - search.told)
            try:
                search.run(conn.client, again, fmu_dir, hashes, conn.scratch_root, conn.workers())
            except KeyboardInterrupt:
                outcome.interrupted = True
                conn.client.cancel(list(search.in_flight))
    finally:
        events.closed()
    return outcome


class _Search:
    """Optuna's ask and tell around the campaign's runs: the points, the design file, the records."""

    def __init__(self, study, storage, plan, store: CampaignDir, tune, events: Events):
        self.study, self.storage, self.plan, self.store, self.tune, self.events = study, storage, plan, store, tune, events
        self.dists = distributions(plan.spec)
        self.points: TrialPoints = plan.runs.points
        self.told = 0
        self.in_flight: dict = {}  # future -> (trial number, task)
        self.outcome: Outcome | None = None

    def _write_design(self) -> None:
        """design.json and the manifest's sizes, for every trial asked so far (before its run starts)."""
        runs = self.plan.runs
        write_json_atomic(self.store.design_path, [runs.entry(k) for k in range(len(runs))], indent=None)
        manifest = self.store.manifest()
        manifest["n_points"] = manifest["n_runs"] = len(runs)
        write_json_atomic(self.store.manifest_path, manifest)

    def restore(self, TrialState) -> list:
        """The points of the study's trials; tell the trials whose record exists; the numbers to run again."""
        records = self.store.records()
        again = []
        for trial in sorted(self.study.get_trials(deepcopy=False), key=lambda t: t.number):
            self.points.append({p: trial.params.get(p) for p in self.dists})
            if trial.state in (TrialState.COMPLETE, TrialState.FAIL, TrialState.PRUNED):
                self.told += 1
                continue
            record = records.get(f"r{trial.number:06d}")
            if record is not None:  # (recorded, then stopped before it was told: told now, as it would have been)
                self._tell(trial.number, record)
            elif any(trial.params.get(p) is None for p in self.dists):  # stopped while Optuna chose them: never ran
                self.study.tell(trial.number, state=TrialState.FAIL)
                self.told += 1
            else:
                again.append(trial.number)
        self._write_design()
        return again

    def _tell(self, number: int, record: dict) -> None:
        from optuna.trial import TrialState

        values = objective_values(record, self.tune)
        if values is None:
            storage = self.storage  # (by trial number: the trial may be one asked before a resume)
            trial_id = storage.get_trial_id_from_study_id_trial_number(storage.get_study_id_from_name(STUDY), number)
            if not storage.get_trial(trial_id).state.is_finished():
                storage.set_trial_user_attr(trial_id, FAILURE, failure_of(record, self.tune))
            self.study.tell(number, state=TrialState.FAIL, skip_if_finished=True)
        else:
            self.study.tell(number, values if len(values) > 1 else values[0], skip_if_finished=True)
        self.told += 1

    def _next(self, again: list) -> int | None:
        """The trial to run next: one to run again, else a new one Optuna asks for (None: enough trials)."""
        if again:
            return again.pop(0)
        if len(self.points) >= self.tune.n_trials:
            return None
        trial = self.study.ask(self.dists)
        if trial.number != len(self.points):
            raise CampaignError(f"{self.store.path / JOURNAL}: trial {trial.number} where {len(self.points)} was expected "
                                "(another process writes this tune?)")
        self.points.append({p: trial.params[p] for p in self.dists})
        self._write_design()
        return trial.number

    def _submit(self, client, number: int, fmu_dir, hashes: dict, scratch_root) -> bool:
        from .execute import execute_run

        run = self.plan.runs[number]
        task = dict(task_for(self.plan, run, fmu_dir, hashes), scratch_root=scratch_root)
        if run.invalid:
            self._finish(number, _infrastructure_record(task, "failed", run.invalid))
            return False
        fut = client.submit(execute_run, task, key=f"auvsync-tune-{run.run_id}-{uuid.uuid4().hex[:8]}", pure=False, retries=0)
        self.in_flight[fut] = (number, task)
        return True

    def _finish(self, number: int, record: dict) -> None:
        self.store.write_record(record)  # the record first: a tune stopped before the tell finds it on resume
        self._tell(number, record)  # (a lost or failed run: a failed trial, with its reason)
        self.outcome.ran += 1
        self.outcome.counts[record["status"]] = self.outcome.counts.get(record["status"], 0) + 1
        self.events.finished(record)

    def run(self, client, again: list, fmu_dir, hashes: dict, scratch_root, window: int) -> None:
        from dask.distributed import as_completed

        done = as_completed()

        def fill():
            while len(self.in_flight) < window:
                number = self._next(again)
                if number is None:
                    return
                if self._submit(client, number, fmu_dir, hashes, scratch_root):
                    done.add(next(reversed(self.in_flight)))

        fill()
        for fut in done:
            number, task = self.in_flight.pop(fut)
            record = _record_of(fut, task)
            if record is not None:
                self._finish(number, record)
            fill()
