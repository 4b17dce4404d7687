"""Run a scenario with either engine and write its results and ``summary.json``.

Results are streamed to the output folder while the run goes
(:mod:`auvsync_orchestrator.results`: ``results.parquet/`` by default, ``results.csv``
on request), every ``output_interval`` seconds of simulated time; the
summary is computed from the communication points it needs at full rate
(the last one and the end of each formation phase), kept in memory.

* ``cosim``: the built FMUs wired by :mod:`auvsync_orchestrator.cosim` - one vehicle
  FMU and one controller FMU per vehicle.
* ``reference``: the same closed loop as one ODE (:mod:`auvsync_orchestrator.reference`).

Both write the same columns (``<vehicle>.<output>`` for the plant,
``<vehicle>_ctrl.<output>`` for the controller), so results compare directly.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .common.atomic import commit, temporary_path
from .common.errors import CoSimulationError, RunInterrupted, signal_name
from .common.interrupts import stop_on_signals
from .cosim.master import CoSimulation
from .fmus.system import fmu_paths, system, with_event_log
from .results import network as network_summary
from .results.folder import EARLIER_RUN_FILES, EVENT_LOG, SCENARIO, claim, run_files
from .results.store import MemorySink, Results, ResultWriter, RunView, Tee, output_every, output_steps
from .results.summary import add_preflight, summarise, summary_steps, write_summary
from .scenario import is_networked
from .scenario import preflight as _preflight

ENGINES = ("cosim", "reference")
#: every file a run of an earlier version wrote into its folder (a run now names its own in the folder's manifest.json,
#: :mod:`auvsync_orchestrator.results.folder`)
RUN_FILES = EARLIER_RUN_FILES


@dataclass(frozen=True)
class RunSettings:
    engine: str = "cosim"
    master: str | None = None
    stop_time: float | None = None
    step_size: float | None = None
    #: end an FMU call that takes longer than this [s] (None: no watchdog)
    fmu_timeout: float | None = None
    #: simulated seconds between recorded rows (None: every communication point)
    output_interval: float | None = None
    #: "parquet" or "csv" (auvsync_orchestrator.results.FORMATS)
    format: str = "parquet"
    #: processes of the co-simulation (auvsync_orchestrator.cosim.parallel); 1: this process only
    jobs: int = 1
    #: FMI version of the FMUs the co-simulation runs: 2, or 3 (those in the fmi3/ subfolder of the FMU folder)
    fmi: int = 2
    #: the FMUs' implementation, python or c per role (auvsync_orchestrator.fmus.impl; "python", "c" or "vehicle=c,...")
    impl: str = "python"


def files_of(scenario, settings: RunSettings, results_csv: bool = True) -> list[str]:
    """The names :func:`run_scenario` writes into the run's folder (the results, the summary, the packet log)."""
    names = run_files(settings.format if results_csv else None, is_networked(scenario))
    return [n for n in names if n != SCENARIO]


def run_cosim(scenario, fmu_dir, master, stop_time, step_size, progress=None, fmu_timeout=None, on_abandon=None,
              event_log=None, sink=None, jobs=1, fmi=2, impl="python") -> Results:
    """The co-simulation of ``scenario``; rows to ``sink`` if given (see CoSimulation.run), else in memory.

    ``event_log``: a file for the sync FMU's packet events (read back into
    ``network_events``).  ``jobs`` > 1: the fleet's vehicles spread over that
    many processes (:mod:`auvsync_orchestrator.cosim.parallel`; Gauss-Seidel only), with
    the same results, event log included.  ``fmi``: the FMI version of the FMUs (2, or 3: ``fmu_dir/fmi3``).
    ``impl``: python or c per role (:func:`auvsync_orchestrator.fmus.impl.parse_impl`; the C FMUs of ``fmu_dir/c``).
    """
    if jobs != 1 and master != "gauss-seidel":
        raise ValueError(f"--jobs runs the gauss-seidel master only, not {master!r}")
    fmus = fmu_paths(fmu_dir, len(scenario.vehicles) if scenario.fleet else None, fmi, impl)
    if jobs != 1:
        from .cosim.parallel import run_parallel

        def run(log, abandon):
            return run_parallel(scenario, fmus, stop_time, step_size, jobs, progress=progress, sink=sink, event_log=log,
                                fmu_timeout=fmu_timeout, on_abandon=abandon)
    else:
        instances, connections, fixed, signals = system(scenario, fmus)

        def run(log, abandon):
            sim = CoSimulation(with_event_log(instances, scenario, log), connections, fixed, signals=signals)
            return sim.run(stop_time, step_size, master, progress=progress, fmu_timeout=fmu_timeout, on_abandon=abandon, sink=sink)
    if event_log is None or not is_networked(scenario):
        return run(None, on_abandon)
    # the sync FMU appends to a temporary file beside the log, renamed to it when the run ends (however it ends:
    # the events up to a failure are kept, as the rows are); a reader never sees a log still being written
    partial = temporary_path(event_log)

    def finish_log():  # (empty: the sync FMU was never initialised, there is no log)
        if partial.exists() and partial.stat().st_size:
            commit(partial, event_log)
        else:
            partial.unlink(missing_ok=True)

    def abandon(err):  # the watchdog's last resort: the process ends right after this
        finish_log()
        on_abandon(err)

    try:
        results = run(partial, None if on_abandon is None else abandon)
    finally:
        finish_log()
    results.network_events = network_summary.read_event_log(event_log)
    return results


def horizon(scenario, settings: RunSettings) -> tuple:
    """(stop time, step, master) of a run: the settings', else the scenario's ``[experiment]``."""
    exp = scenario.experiment
    stop_time = settings.stop_time if settings.stop_time is not None else exp.stop_time
    step_size = settings.step_size if settings.step_size is not None else exp.step_size
    return stop_time, step_size, settings.master or exp.master


def run_scenario(scenario, settings: RunSettings, out_dir: Path, fmu_dir: Path, progress=None, results_csv: bool = True, preflight=None,
                 claimed: bool = False):
    """Run, stream the results into ``out_dir``, write the summary; return (results, summary).

    ``preflight``: the findings of :func:`auvsync_orchestrator.scenario.preflight.analyse` for
    this run (computed here when None); the summary carries them, a failed
    or interrupted run's too.  The folder is claimed first
    (:func:`auvsync_orchestrator.results.folder.claim`: the files of an earlier run
    there removed, a foreign file refused with ``FolderError``, the new
    manifest written) unless the caller did (``claimed``).

    ``results`` is a :class:`auvsync_orchestrator.results.RunView` of what was written
    (columns load on demand), or with ``results_csv=False`` (no results file)
    the recorded rows, in memory.  If the run fails or is interrupted
    part-way, the rows computed so far are on disk, ``summary.json`` holds
    the figures of those rows and says how the run ended (:func:`write_stopped`),
    and the error is raised again.

    The summary's final values and formation phases are read at full rate;
    its figures over time (tail RMS and settling of the synchronisation
    error, age of information, separation, actuator use) are taken on the
    recorded rows (every ``--output-interval``).
    """
    stop_time, step_size, master = horizon(scenario, settings)
    out_dir = Path(out_dir)
    if settings.engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {settings.engine!r}")
    if settings.engine == "reference":  # honoured or refused, never ignored (the CLI refuses the options first)
        for name, given in (("master", settings.master is not None), ("jobs", settings.jobs != 1), ("fmu_timeout", settings.fmu_timeout is not None)):
            if given:
                raise ValueError(f"{name} is for the cosim engine: the reference engine integrates the closed loop as one ODE, without FMUs")
    every = output_every(settings.output_interval, step_size)
    findings = _preflight.analyse(scenario, stop_time) if preflight is None else list(preflight)
    if not claimed:
        claim(out_dir, files_of(scenario, settings, results_csv))
    writer = ResultWriter(out_dir, settings.format, every) if results_csv else None
    in_memory = None if results_csv else MemorySink(lambda times: output_steps(len(times) - 1, every))
    series_sink = writer if writer is not None else in_memory
    wall0 = time.perf_counter()

    def series():
        """The recorded rows: from disk (closing the writer first) or from memory."""
        if writer is not None:
            writer.close()
            return RunView(out_dir) if writer.rows_written else None
        if not in_memory.rows:
            return None
        t, v = in_memory.kept()
        return Results(in_memory.names, t, v)

    def keep(err, status):
        view = series()
        if view is not None:  # what the summary of the rows kept needs besides them
            view.steps = int(round((float(view.time[-1]) - float(view.time[0])) / step_size))
            view.wall_time_s = time.perf_counter() - wall0
            view.network_events = _events_so_far(err, scenario, out_dir)
        write_stopped(err, status, scenario, settings, stop_time, step_size, master, out_dir, view, findings)
        if isinstance(view, RunView):
            view.close()
        # what the error says was kept: the rows on disk (or in memory)
        err.partial = None if view is None else Results(view.names, np.asarray(view.time), None, steps=len(view.time) - 1)

    try:
        for_summary = _run_engine(scenario, settings, fmu_dir, progress, stop_time, step_size, master, out_dir, series_sink, keep)
    finally:
        if writer is not None:
            writer.close()
    view = series()
    summary = summarise(for_summary, scenario, settings, stop_time, step_size, master, series=view, preflight=findings)
    write_summary(summary, out_dir)
    if isinstance(view, RunView):
        view.close()  # (the columns read stay; a later read opens the part files again)
    if writer is None and view is not None and hasattr(for_summary, "network_events"):
        view.network_events = for_summary.network_events  # the recorded rows in memory: their packets too (figures)
    return view, summary


def _events_so_far(err, scenario, out_dir: Path):
    """The packet events of a run that stopped: those its error carries (the reference engine's), else its log's."""
    if not is_networked(scenario):
        return None
    events = getattr(getattr(err, "partial", None), "network_events", None)
    if events is not None:
        return events
    log = out_dir / EVENT_LOG
    return network_summary.read_event_log(log) if log.is_file() else None


def _run_engine(scenario, settings, fmu_dir, progress, stop_time, step_size, master, out_dir, series_sink, keep):
    """Run with the chosen engine, the recorded rows to ``series_sink``; the Results the summary reads at full rate."""
    if settings.engine == "cosim":
        at_full_rate = MemorySink(lambda times: summary_steps(scenario, times))

        def abandon(err):  # the watchdog's last resort: the process ends right after this
            keep(err, "failed")
            sys.stderr.write(f"auvsync: run failed: {err}\nauvsync: results so far and summary.json written to {out_dir}\n")
            sys.stderr.flush()

        try:
            run = run_cosim(scenario, fmu_dir, master, stop_time, step_size, progress, settings.fmu_timeout, abandon,
                            event_log=out_dir / EVENT_LOG, sink=Tee(series_sink, at_full_rate), jobs=settings.jobs, fmi=settings.fmi,
                            impl=settings.impl)
        except CoSimulationError as err:
            keep(err, "failed")
            raise
        except RunInterrupted as err:
            keep(err, "interrupted")
            raise
        t, v = at_full_rate.kept()
        for_summary = Results(at_full_rate.names, t, v, run.wall_time_s, run.fmu_time_s, run.steps, run.transfer_time_s,
                              run.record_time_s, run.loop_time_s)
        if hasattr(run, "network_events"):
            for_summary.network_events = run.network_events
    else:
        from .reference import simulate  # scipy: imported only when asked for (it costs a second or two)

        try:
            with stop_on_signals() as stop:
                for_summary = simulate(scenario, stop_time, step_size, progress=progress, stop=stop)
        except RunInterrupted as err:
            if err.partial is not None:
                _write_rows(series_sink, err.partial)
                if is_networked(scenario) and getattr(err.partial, "network_events", None) is not None:
                    network_summary.write_event_log(err.partial.network_events, out_dir / EVENT_LOG)
            keep(err, "interrupted")
            raise
        _write_rows(series_sink, for_summary)
        if is_networked(scenario):
            network_summary.write_event_log(for_summary.network_events, out_dir / EVENT_LOG)
    return for_summary


def _write_rows(sink, results: Results) -> None:
    """In-memory Results (the reference engine's) through a sink, the rows it wants."""
    rows = sink.open(results.names, results.time)
    for k in (range(len(results.time)) if rows is None else rows):
        sink.write(int(k), float(results.time[k]), results.values[k])
    if hasattr(sink, "close"):
        sink.close()


def write_stopped(err, status, scenario, settings, stop_time, step_size, master, out_dir: Path, series=None, findings=()) -> None:
    """``summary.json`` of a failed or interrupted run (its rows are written already: ``series`` views them).

    The summary is that of a completed run computed from the rows kept
    (``final`` from the last of them, the metrics over them), with
    ``status`` ("failed" or "interrupted"), the time reached, the rows
    kept, and for a failure ``error`` (kind, message, instance, variable,
    time); for an interrupt ``signal``.  ``series`` carries ``steps``,
    ``wall_time_s`` and (over a network) ``network_events`` for it.  A run
    that stopped before its first row has no ``final``.
    """
    summary = {}
    rows = 0 if series is None else len(series.time)
    if rows:
        try:
            summary = summarise(series, scenario, settings, stop_time, step_size, master, series=series, preflight=findings)
        except (ValueError, IndexError, KeyError, ZeroDivisionError, FloatingPointError) as why:
            summary = {"summary_error": f"the figures of the partial results could not be computed: {why}"}
        if settings.engine == "cosim":
            summary["fmu_step_time_s"] = None  # (measured over a whole run only)
    if "preflight" not in summary:
        add_preflight(summary, findings)
    summary.update({
        "status": status,
        "scenario": scenario.name,
        "source": scenario.source,
        "engine": settings.engine,
        "master": master if settings.engine == "cosim" else None,
        "n_vehicles": len(scenario.vehicles),
        "vehicles": [v.name for v in scenario.vehicles],
        "requested_stop_time": stop_time,
        "step_size": step_size,
        "time_reached": float(series.time[-1]) if rows else None,
        "rows": int(rows),
    })
    if status == "interrupted":
        summary["signal"] = signal_name(err.signum)
    else:
        summary["error"] = err.details()
    write_summary(summary, out_dir)


def ideal_network_run(scenario, settings: RunSettings, fmu_dir: Path, progress=None) -> Results:
    """The same fleet over the ideal network (``mac = "ideal"``, no trigger), for ``network_sync.png``'s overlay.

    One more run of the same system as :func:`run_scenario` makes with
    ``settings``: the same engine, master, stop time, step and ``jobs``; its
    rows are kept in memory at the run's output interval, nothing is
    written.  ``description`` says what it is, for a legend.
    """
    from dataclasses import replace

    stop_time, step_size, master = horizon(scenario, settings)
    ideal = replace(scenario, network=replace(scenario.network, mac="ideal", trigger=None))
    every = output_every(settings.output_interval, step_size)
    if settings.engine == "cosim":
        sink = MemorySink(lambda times: output_steps(len(times) - 1, every))
        run_cosim(ideal, fmu_dir, master, stop_time, step_size, progress, settings.fmu_timeout, sink=sink, jobs=settings.jobs,
                  fmi=settings.fmi, impl=settings.impl)
        res = Results(sink.names, *sink.kept())
        res.description = f"ideal network (the same co-simulation, {master})"
        return res
    from .reference import simulate

    with stop_on_signals() as stop:
        full = simulate(ideal, stop_time, step_size, progress=progress, stop=stop)
    keep = output_steps(len(full.time) - 1, every)
    res = Results(full.names, full.time[keep], full.values[keep])
    res.description = "ideal network (the reference engine)"
    return res
