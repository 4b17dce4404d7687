"""Run a scenario with either engine and write its results and ``summary.json``.

Results are streamed to the output folder while the run goes
(:mod:`orchestrator.results`: ``results.parquet/`` by default, ``results.csv``
on request), every ``output_interval`` seconds of simulated time; the
summary is computed from the communication points it needs at full rate
(the last one and the end of each formation phase), kept in memory.

* ``cosim``: the built FMUs wired by :mod:`orchestrator.master` - one vehicle
  FMU and one controller FMU per vehicle.
* ``reference``: the same closed loop as one ODE (:mod:`orchestrator.reference`).

Both write the same columns (``<vehicle>.<output>`` for the plant,
``<vehicle>_ctrl.<output>`` for the controller), so results compare directly.
"""

from __future__ import annotations

import math
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller_fmu.path_parameters import parameters_from_path
from sync_fmu.slave import link_capacity

from . import build, network_summary, network_table, sea
from . import preflight as _preflight
from .atomic import commit, temporary_path, write_json_atomic
from .faults import RunInterrupted, signal_name
from .interrupts import stop_on_signals
from .master import Connection, CoSimulation, CoSimulationError, Instance, Results
from .results import CSV_FILE, PARQUET_DIR, MemorySink, ResultWriter, RunView, Tee, output_every, output_steps
from .scenario import formation_offsets
from .separation import closest_approach, safety_warnings

ENGINES = ("cosim", "reference")
#: every file a run writes into its folder (results, summary, packet event log, the figures of --plot):
#: cleared there before the next run, so that nothing of an earlier run passes for this one's; other files stay
RUN_FILES = (PARQUET_DIR, CSV_FILE, "summary.json", "network_events.csv",
             "trajectories.png", "coordinates.png", "speeds.png", "sync_errors.png", "tracking_errors.png", "distances.png",
             "network_timeline.png", "network_age.png", "network_sync.png")
STATE = ("x", "y", "psi", "u", "v", "r")
COMMANDS = ("F", "Gamma", "F_dot", "Gamma_dot")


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
    #: "parquet" or "csv" (orchestrator.results.FORMATS)
    format: str = "parquet"
    #: processes of the co-simulation (orchestrator.parallel); 1: this process only
    jobs: int = 1


def _fmu_specs(n_vehicles: int | None) -> dict:
    specs = dict(build.SPECS)
    if n_vehicles is not None:
        specs["sync"] = build.sync_spec(n_vehicles)
    return specs


def stale_fmus(fmu_dir: Path, n_vehicles: int | None = None) -> list:
    """The specs of the FMUs a run needs that are missing in ``fmu_dir`` or were built from other sources."""
    fmu_dir = Path(fmu_dir)
    return [spec for spec in _fmu_specs(n_vehicles).values() if not build.is_current(spec, fmu_dir / f"{spec.model_identifier}.fmu")]


def fmu_paths(fmu_dir: Path, n_vehicles: int | None = None) -> dict:
    """Paths of the built FMUs in ``fmu_dir`` (and the sync FMU for a fleet).

    An FMU that is missing, or was built from other sources than the current
    ones, is built first (:func:`stale_fmus` tells which, for a caller that
    says so beforehand).
    """
    fmu_dir = Path(fmu_dir)
    for spec in stale_fmus(fmu_dir, n_vehicles):
        build.build_fmu(spec, fmu_dir)
    return {key: fmu_dir / f"{spec.model_identifier}.fmu" for key, spec in _fmu_specs(n_vehicles).items()}


def clear_run_files(out_dir: Path) -> None:
    """Remove what an earlier run wrote into ``out_dir`` (:data:`RUN_FILES`); nothing else there."""
    out_dir = Path(out_dir)
    for name in RUN_FILES:
        old = out_dir / name
        if old.is_dir() and not old.is_symlink():
            shutil.rmtree(old)
        elif old.exists() or old.is_symlink():
            old.unlink()


def controller_parameters(scenario, spec) -> dict:
    values = sea.controller_parameters(scenario, spec)
    values.update({k: getattr(scenario.gains, k) for k in ("k0", "k1", "k2", "k3", "k4")})
    values.update(parameters_from_path(spec.path))
    values["lambda0"] = spec.lambda0
    values["s0"] = 0.0
    values["xi0"] = spec.xi0
    values["speed_mode"] = 1 if scenario.speed_reference == "total" else 0
    return values


def sync_parameters(scenario) -> dict:
    """The sync FMU's parameters: bands, normalisation lengths, the edge list and the network."""
    n = len(scenario.vehicles)
    values = {}
    for i, (spec, band) in enumerate(zip(scenario.vehicles, scenario.sync.bands), start=1):
        values.update({f"rho_{i}": spec.rho, f"u_min_{i}": band.u_min, f"u_max_{i}": band.u_max})
    values.update(network_table.fmu_parameters(scenario.network, n, link_capacity(n)))
    return values


def vehicle_parameters(scenario, spec) -> dict:
    values = sea.vehicle_parameters(scenario, spec)
    values.update(x0=spec.x0, y0=spec.y0, psi0=spec.psi0, u0=spec.u0, v0=spec.v0, r0=spec.r0)
    return values


SYNC = "sync"


def system(scenario, fmus: dict):
    """Instances, connections, fixed inputs and time signals of the wired system.

    Per vehicle: a controller ``<name>_ctrl`` and a vehicle ``<name>``.  A
    fleet adds one sync instance ``sync``: controller i's xi, xi_dot,
    path_ratio, path_ratio_dot feed its inputs xi_i, ...; its u_d_i and
    u_d_dot_i feed controller i; the formation offsets are signals of time.
    Without a sync block each controller gets its constant u_d.
    """
    instances, connections, fixed, signals = [], [], {}, []
    for i, spec in enumerate(scenario.vehicles, start=1):
        veh, ctrl = spec.name, f"{spec.name}_ctrl"
        instances.append(Instance(ctrl, fmus["controller"], controller_parameters(scenario, spec)))
        instances.append(Instance(veh, fmus["vehicle"], vehicle_parameters(scenario, spec)))
        connections += [Connection(f"{veh}.{name}", f"{ctrl}.{name}") for name in STATE]
        connections += [Connection(f"{ctrl}.{name}", f"{veh}.{name}") for name in COMMANDS]
        connections += [Connection(f"{veh}.{a}", f"{ctrl}.{b}") for a, b in sea.CONNECTIONS]
        fixed.update({f"{veh}.{name}": value for name, value in sea.FIXED_VEHICLE_INPUTS.items()})
        if scenario.fleet:
            connections += [
                Connection(f"{ctrl}.xi", f"{SYNC}.xi_{i}"),
                Connection(f"{ctrl}.xi_dot", f"{SYNC}.xi_dot_{i}"),
                Connection(f"{ctrl}.path_ratio", f"{SYNC}.ratio_{i}"),
                Connection(f"{ctrl}.path_ratio_dot", f"{SYNC}.ratio_dot_{i}"),
                Connection(f"{veh}.x", f"{SYNC}.x_{i}"),
                Connection(f"{veh}.y", f"{SYNC}.y_{i}"),
                Connection(f"{SYNC}.u_d_{i}", f"{ctrl}.u_d"),
                Connection(f"{SYNC}.u_d_dot_{i}", f"{ctrl}.u_d_dot"),
            ]
        else:
            fixed[f"{ctrl}.u_d"] = spec.u_d
            fixed[f"{ctrl}.u_d_dot"] = 0.0
    if scenario.fleet:
        n = len(scenario.vehicles)
        instances.append(Instance(SYNC, fmus["sync"], sync_parameters(scenario)))
        refs = [f"{SYNC}.offset_{i}" for i in range(1, n + 1)] + [f"{SYNC}.offset_dot_{i}" for i in range(1, n + 1)]
        signals.append((refs, formation_offsets(scenario)))
    return instances, connections, fixed, signals


def with_event_log(instances, scenario, event_log) -> list:
    """The instances of :func:`system`, the sync FMU of a networked fleet told to write its packet events to ``event_log``."""
    if event_log is None or not is_networked(scenario):
        return list(instances)
    return [Instance(i.name, i.fmu, {**i.parameters, "event_log": str(event_log)}) if i.name == SYNC else i for i in instances]


def is_networked(scenario) -> bool:
    """A fleet whose vehicles exchange packets (not the paper's ideal network)."""
    return scenario.fleet and scenario.network is not None and scenario.network.mac != "ideal"


def run_cosim(scenario, fmu_dir, master, stop_time, step_size, progress=None, fmu_timeout=None, on_abandon=None,
              event_log=None, sink=None, jobs=1) -> Results:
    """The co-simulation of ``scenario``; rows to ``sink`` if given (see CoSimulation.run), else in memory.

    ``event_log``: a file for the sync FMU's packet events (read back into
    ``network_events``).  ``jobs`` > 1: the fleet's vehicles spread over that
    many processes (:mod:`orchestrator.parallel`; Gauss-Seidel only), with
    the same results, event log included.
    """
    if jobs != 1 and master != "gauss-seidel":
        raise ValueError(f"--jobs runs the gauss-seidel master only, not {master!r}")
    fmus = fmu_paths(fmu_dir, len(scenario.vehicles) if scenario.fleet else None)
    if jobs != 1:
        from .parallel import run_parallel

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


def desired_speeds(results: Results, scenario) -> np.ndarray:
    """u_d of every vehicle at every recorded time, shape (T, N)."""
    cols = []
    for i, spec in enumerate(scenario.vehicles, start=1):
        if scenario.fleet:
            cols.append(results.column(f"{SYNC}.u_d_{i}"))
        else:
            cols.append(np.full(results.time.shape, spec.u_d))
    return np.column_stack(cols)


def _offsets_over_time(results: Results, scenario) -> np.ndarray:
    n = len(scenario.vehicles)
    f = formation_offsets(scenario)
    return np.array([f(float(t))[:n] for t in results.time])


def sync_errors(results: Results, scenario) -> np.ndarray:
    """max_ij |(s_hat_i - o_i) - (s_hat_j - o_j)| at every recorded time (virtual targets)."""
    n = len(scenario.vehicles)
    s_hat = np.column_stack([results.column(f"{SYNC}.s_hat_{i}") for i in range(1, n + 1)])
    e = s_hat - _offsets_over_time(results, scenario)
    return e.max(axis=1) - e.min(axis=1)


def along_path_positions(results: Results, scenario) -> np.ndarray:
    """Base-curve arc length of each vehicle's projection, xi + s_e / ratio [m], shape (T, N)."""
    cols = []
    for v in scenario.vehicles:
        c = f"{v.name}_ctrl."
        cols.append(results.column(c + "xi") + results.column(c + "s_e") / results.column(c + "path_ratio"))
    return np.column_stack(cols)


def formation_errors(results: Results, scenario) -> np.ndarray:
    """Largest deviation of the along-path inter-vehicle offsets from the commanded ones [m], per time."""
    rho = np.array([v.rho for v in scenario.vehicles])
    e = along_path_positions(results, scenario) - rho * _offsets_over_time(results, scenario)
    return e.max(axis=1) - e.min(axis=1)


def formation_phases(results: Results, scenario) -> list:
    phases = scenario.sync.schedule
    errors = formation_errors(results, scenario)
    t_stop = float(results.time[-1])
    out = []
    for k, ph in enumerate(phases):
        t_end = phases[k + 1].t_start if k + 1 < len(phases) else t_stop
        t_end = min(t_end, t_stop)
        if ph.t_start > t_stop:
            break
        row = _row_at(results.time, t_end)
        out.append({
            "t_start": ph.t_start,
            "t_end": t_end,
            "offsets": list(ph.offsets),
            "formation_error_abs_max": float(errors[row]),
        })
    return out


def _row_at(times, t) -> int:
    """The last row at or before t (to 1e-9 s; the first row if t is before it)."""
    return max(int(np.searchsorted(times, t + 1e-9, side="right")) - 1, 0)


def summary_steps(scenario, times) -> np.ndarray:
    """The communication points :func:`summarise` reads: the last one and the end of each formation phase.

    Recorded at full rate whatever the output interval, so the summary of a
    run does not depend on it.
    """
    steps = {len(times) - 1}
    if scenario.fleet and scenario.sync.schedule:
        for ph in scenario.sync.schedule[1:]:  # a phase ends where the next starts; the last one at the stop time
            steps.add(_row_at(times, min(ph.t_start, float(times[-1]))))
    return np.array(sorted(steps))


def summarise(results: Results, scenario, settings: RunSettings, stop_time, step_size, master, series=None, preflight=()) -> dict:
    """The summary of a run: final values and phases from ``results`` (its last row is the stop time);
    figures over time from ``series``, the recorded rows (``results`` itself when None); ``preflight``:
    the findings of :func:`orchestrator.preflight.analyse`."""
    series = results if series is None else series
    last = -1
    names = [v.name for v in scenario.vehicles]
    u = [float(results.column(f"{n}.u")[last]) for n in names]
    u_d = [float(x) for x in desired_speeds(results, scenario)[last]]

    def absmax(var):
        return max(abs(float(results.column(f"{n}_ctrl.{var}")[last])) for n in names)

    summary = {
        "status": "completed",
        "scenario": scenario.name,
        "source": scenario.source,
        "engine": settings.engine,
        "master": master if settings.engine == "cosim" else None,
        "n_vehicles": len(names),
        "vehicles": names,
        "stop_time": float(results.time[last]),
        "requested_stop_time": stop_time,
        "step_size": step_size,
        "steps": int(results.steps),
        "wall_time_s": results.wall_time_s,
        "final": {
            "u": u,
            "u_d": u_d,
            "cross_track_abs_max": absmax("y_e"),
            "along_track_abs_max": absmax("s_e"),
            "heading_error_abs_max": absmax("psi_e"),
        },
        "units": {
            "u": "m/s",
            "u_d": "m/s",
            "cross_track_abs_max": "m",
            "along_track_abs_max": "m",
            "heading_error_abs_max": "rad",
            "wall_time_s": "s",
        },
    }
    if scenario.fleet:
        summary["final"]["sync_error_abs_max"] = float(sync_errors(results, scenario)[last])
        summary["final"].update(network_summary.sync_metrics(series.time, sync_errors(series, scenario)))
        summary["units"]["sync_error_abs_max"] = "normalised coordinate xi/rho (rad for rho = R on circles, m for rho = 1 m)"
        summary["units"]["sync_error_rms_tail"] = summary["units"]["sync_error_abs_max"]
        summary["units"]["sync_settling_time_s"] = "s"
        summary["consensus"] = network_summary.consensus_diagnostics(scenario)
        if is_networked(scenario):
            summary["network"] = network_summary.network_block(results, series, scenario, getattr(results, "network_events", None))
        if scenario.sync.schedule:
            summary["phases"] = formation_phases(results, scenario)
    _add_separation(summary, series, scenario)
    sea_figures = sea.summary(series, scenario)
    if sea_figures:
        summary["sea"] = sea_figures
        summary["units"].update(sea.UNITS)
    if settings.engine == "cosim":
        summary["fmu_step_time_s"] = getattr(results, "fmu_time_s", None)
    else:
        summary["rhs_evaluations"] = getattr(results, "rhs_evaluations", None)
    _add_preflight(summary, preflight)
    return summary


def _add_preflight(summary: dict, findings) -> None:
    """``preflight``: every finding; its warnings go first into ``warnings`` too."""
    summary["preflight"] = [f.as_dict() for f in findings]
    summary["warnings"] = _preflight.warnings(findings) + summary.get("warnings", [])


def _add_separation(summary: dict, results: Results, scenario) -> None:
    """final.min_separation_m (time, pair) for two or more vehicles; warnings below [sync] safety_distance."""
    closest = closest_approach(results, scenario)
    if closest is None:
        return
    summary["final"].update(closest)
    summary["units"].update(min_separation_m="m", min_separation_time_s="s")
    if scenario.sync is not None and scenario.sync.safety_distance is not None:
        summary["safety_distance_m"] = scenario.sync.safety_distance
    summary["warnings"] = safety_warnings(results, scenario)


def write_results(results: Results, out_dir: Path) -> Path:
    """All rows of in-memory Results as ``results.csv`` (run_scenario streams instead: orchestrator.results)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "results.csv"
    data = np.column_stack([results.time, results.values])
    np.savetxt(path, data, delimiter=",", header=",".join(["time"] + results.names), comments="", fmt="%.17g")
    return path


def write_summary(summary: dict, out_dir: Path) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "summary.json"

    def clean(x):
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, list):
            return [clean(v) for v in x]
        return x

    return write_json_atomic(path, clean(summary), indent=2)  # a crash or a reader never sees half a summary


def horizon(scenario, settings: RunSettings) -> tuple:
    """(stop time, step, master) of a run: the settings', else the scenario's ``[experiment]``."""
    exp = scenario.experiment
    stop_time = settings.stop_time if settings.stop_time is not None else exp.stop_time
    step_size = settings.step_size if settings.step_size is not None else exp.step_size
    return stop_time, step_size, settings.master or exp.master


def run_scenario(scenario, settings: RunSettings, out_dir: Path, fmu_dir: Path, progress=None, results_csv: bool = True, preflight=None):
    """Run, stream the results into ``out_dir``, write the summary; return (results, summary).

    ``preflight``: the findings of :func:`orchestrator.preflight.analyse` for
    this run (computed here when None); the summary carries them, a failed
    or interrupted run's too.  What an earlier run left in ``out_dir``
    (:data:`RUN_FILES`) is removed first.

    ``results`` is a :class:`orchestrator.results.RunView` of what was written
    (columns load on demand), or with ``results_csv=False`` (only
    ``summary.json`` is written) the recorded rows, in memory.  If the run fails or is
    interrupted part-way, the rows computed so far are on disk, ``summary.json``
    says so (:func:`write_stopped`) and the error is raised again.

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
    writer = ResultWriter(out_dir, settings.format, every) if results_csv else None
    in_memory = None if results_csv else MemorySink(lambda times: output_steps(len(times) - 1, every))
    series_sink = writer if writer is not None else in_memory
    out_dir.mkdir(parents=True, exist_ok=True)
    findings = _preflight.analyse(scenario, stop_time) if preflight is None else list(preflight)
    clear_run_files(out_dir)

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
        write_stopped(err, status, scenario, settings, stop_time, step_size, master, out_dir, view, findings)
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
    if writer is None and view is not None and hasattr(for_summary, "network_events"):
        view.network_events = for_summary.network_events  # the recorded rows in memory: their packets too (figures)
    return view, summary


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
                            event_log=out_dir / "network_events.csv", sink=Tee(series_sink, at_full_rate), jobs=settings.jobs)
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
            keep(err, "interrupted")
            raise
        _write_rows(series_sink, for_summary)
        if is_networked(scenario):
            network_summary.write_event_log(for_summary.network_events, out_dir / "network_events.csv")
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

    The summary has ``status`` ("failed" or "interrupted"), the time reached,
    the rows kept, and for a failure ``error`` (kind, message, instance,
    variable, time); for an interrupt ``signal``.  The figures of a completed
    run's summary follow when they can be computed from the rows kept.
    """
    summary = {}
    rows = 0 if series is None else len(series.time)
    if rows:
        try:
            summary = summarise(series, scenario, settings, stop_time, step_size, master, series=series, preflight=findings)
        except (ValueError, IndexError, KeyError, ZeroDivisionError, FloatingPointError, AttributeError) as why:
            summary = {"summary_error": f"the figures of the partial results could not be computed: {why}"}
    if "preflight" not in summary:
        _add_preflight(summary, findings)
    summary.update({
        "status": status,
        "scenario": scenario.name,
        "source": scenario.source,
        "engine": settings.engine,
        "master": master if settings.engine == "cosim" else None,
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
        run_cosim(ideal, fmu_dir, master, stop_time, step_size, progress, settings.fmu_timeout, sink=sink, jobs=settings.jobs)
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
