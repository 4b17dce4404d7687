"""One run from Python: [`run`][auvsync.run], [`load`][auvsync.load] and the [`Run`][auvsync.Run] they return.

[`run`][auvsync.run] is the pipeline of ``auvsync run`` (`auvsync_orchestrator.run`):
the same checks of the options (`options`), the same pre-flight
analysis, the FMUs built when missing, the results streamed into the run's
folder and its ``summary.json``.  The command line calls `prepare` and
`execute`, the two halves of [`run`][auvsync.run], to print between them.
"""

from __future__ import annotations

import json
import os
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from ..common.errors import CoSimulationError, RunInterrupted
from ..fmus.impl import describe, parse_impl
from ..results.folder import ANIMATION, FIGURES, FolderError, claim, record, run_files
from ..results.folder import SCENARIO as SCENARIO_FILE
from ..results.folder import check as check_folder
from ..run import RunSettings, ideal_network_run, run_scenario
from ..scenario import is_networked
from ..scenario.preflight import analyse
from .callbacks import Guarded, Progress, ProgressCallbackError
from .options import (
    DEFAULT_FMU_TIMEOUT,
    RunOptionError,
    RunOptions,
    bad_horizon,
    build_missing_fmus,
    check_flags,
    check_options,
    default_fmu_dir,
    default_out,
    in_api_words,
    usable_folders,
)
from .scenarios import Scenario, as_spec, load_scenario

if TYPE_CHECKING:
    import pandas as pd

    from ..results.store import Results



class NotARunError(ValueError):
    """A folder is not one a run wrote (no readable ``summary.json``), or lacks what was asked of it."""


@dataclass
class Prepared:
    """A run checked and ready to go (`prepare`): what `execute` runs."""

    scenario: Any  # auvsync_orchestrator.scenario.Scenario
    document: Scenario | None
    options: RunOptions
    settings: RunSettings
    out: Path
    fmus: Path
    #: the pre-flight findings (auvsync_orchestrator.scenario.preflight.Finding), for the summary and the CLI
    findings: list
    #: the names the run writes into ``out`` (its manifest: auvsync_orchestrator.results.folder)
    files: list


def prepare(scenario, options: RunOptions, out: str | os.PathLike | None = None, *, cli: bool = False,
            fmus_default: Path | None = None, plot: bool = False, animate: bool = False) -> Prepared:
    """Check the options, load the scenario, check the output folder, analyse the scenario before its run.

    In the order of ``auvsync run``: types, numbers and refused options
    ([`RunOptionError`][auvsync.RunOptionError]), the scenario (`ScenarioError`),
    the stop time, step and ``jobs`` against the scenario, the folders (a file
    of the run's in ``out`` that no earlier run wrote is refused: `auvsync_orchestrator.results.folder`).
    Nothing in ``out`` is changed (a missing ``out`` is created).  ``cli``: name the
    options as the command line spells them.  ``plot``, ``animate``: the run's
    figures and animation will be written into ``out`` too.
    ``fmus_default``: the FMU folder when ``options.fmus`` is None (default: [`default_fmu_dir`][auvsync.default_fmu_dir]).
    """
    options = check_options(options, cli)
    spec, document = as_spec(scenario)
    refused = bad_horizon(spec, options, cli)
    if refused:
        raise RunOptionError(refused)
    files = run_files((options.format or "parquet") if options.results_file else None, is_networked(spec), plot, animate)
    out = default_out(spec.name) if out is None else Path(out)
    fmus = Path(options.fmus) if options.fmus is not None else (fmus_default or default_fmu_dir())
    usable_folders(out, fmus, cli, files)  # before the run, so that its results have somewhere to go
    fmu_timeout = DEFAULT_FMU_TIMEOUT if options.fmu_timeout is None else options.fmu_timeout
    settings = RunSettings(options.engine, options.master, options.stop_time, options.step_size,
                           fmu_timeout=(fmu_timeout or None) if options.engine == "cosim" else None,
                           output_interval=options.output_interval, format=options.format or "parquet",
                           jobs=1 if options.jobs is None else options.jobs, fmi=options.fmi or 2,
                           impl=describe(parse_impl(options.impl)))
    return Prepared(spec, document, options, settings, out, fmus, analyse(spec, options.stop_time), files)


def execute(prepared: Prepared, *, progress: Progress | None = None, announce: Callable[[str], None] | None = None) -> Run:
    """Run what `prepare` checked (the FMUs built first when missing); the [`Run`][auvsync.Run].

    ``announce(message)`` is told of each FMU built.  The folder is claimed
    (the files of an earlier run there removed, the manifest written), then
    the scenario as run is written into it (`SCENARIO_FILE`; not for a
    validated `auvsync_orchestrator.scenario.Scenario` given as such, which has no
    document), then the run goes.  A failed run raises `CoSimulationError`,
    an interrupted one `RunInterrupted`, each after writing the rows so
    far and ``summary.json``.  A progress callback that raises does not
    stop the run: [`ProgressCallbackError`][auvsync.ProgressCallbackError] is raised once its ``summary.json`` is written.
    """
    p = prepared
    if p.settings.engine == "cosim":
        build_missing_fmus(p.fmus, p.scenario, announce, p.settings.fmi, p.settings.impl)
    try:
        claim(p.out, p.files)
    except FolderError as err:  # (a file that appeared since prepare)
        raise RunOptionError(str(err)) from None
    if p.document is not None:
        p.document.to_json(p.out / SCENARIO_FILE)
    guarded = None if progress is None else Guarded(progress)
    view, summary = run_scenario(p.scenario, p.settings, p.out, p.fmus, progress=guarded, results_csv=p.options.results_file,
                                 preflight=p.findings, claimed=True)
    ran = Run(p.out, summary, view=view, scenario=p.document or p.scenario, settings=p.settings, fmus=p.fmus)
    if guarded is not None and guarded.error is not None:
        err = guarded.error
        raise ProgressCallbackError(f"the progress callback raised {type(err).__name__}: {err}; it was not called again, the run "
                                    f"went on to its end and its results and summary.json are in {p.out} (err.run)", ran) from err
    return ran


def run(scenario: str | os.PathLike | Scenario, *, stop_time: float | None = None, step_size: float | None = None,
        engine: str = "cosim", master: str | None = None, out: str | os.PathLike | None = None, jobs: int | None = None,
        output_interval: float | None = None, format: str | None = None, fmu_timeout: float | None = None,
        fmus: str | os.PathLike | None = None, results_file: bool = True, plot: bool = False, animate: bool = False,
        fmi: int | None = None, impl: str | None = None, progress: Progress | None = None) -> Run:
    """Run a scenario, as ``auvsync run`` does, and return its [`Run`][auvsync.Run].

    Args:
        scenario: a built-in scenario's name (``"circle"``), the path of a scenario TOML file, or a
            [`Scenario`][auvsync.Scenario] (from [`load_scenario`][auvsync.load_scenario], changed with [`Scenario.replace`][auvsync.Scenario.replace]).
        stop_time: simulated time to stop at [s] (default: the scenario's ``experiment.stop_time``).
        step_size: communication step [s] (default: the scenario's ``experiment.step_size``).
        engine: ``"cosim"``, the FMUs run by auvsync's FMI master, or ``"reference"``, the same
            closed loop as one ODE (scipy's DOP853, no FMUs).
        master: ``"gauss-seidel"`` or ``"jacobi"`` (cosim only; default: the scenario's
            ``experiment.master``, gauss-seidel unless it says otherwise).
        out: the run's folder (created; the files an earlier run wrote there, as its ``manifest.json`` names them,
            are removed first, nothing else; a file the run would write that no earlier run wrote is refused with a
            RunOptionError naming it). Default: a new folder ``runs/<scenario>-<YYYYmmdd-HHMMSS>``, never an earlier
            run's; `Run.out` says which (``auvsync run`` writes into ``out/`` each time, as a shell user expects).
        jobs: co-simulate a fleet in this many processes, with the same results (cosim,
            gauss-seidel; default 1).
        output_interval: record every this many seconds of simulated time [s], a multiple of the
            step (default: every step).
        format: the results file, ``"parquet"`` (``results.parquet/``, the default) or ``"csv"``.
        fmu_timeout: end the run when one FMU call takes longer [s] (cosim only; default 600; 0: no watchdog).
        fmus: folder of the built FMUs (cosim only). Default: [`default_fmu_dir`][auvsync.default_fmu_dir]
            (``AUVSYNC_FMU_DIR``, else a checkout's ``fmus/``, else ``~/.cache/auvsync/fmus``); a
            missing or stale FMU is built there first.
        results_file: False: write only ``summary.json`` and keep the recorded rows in memory.
        plot: also write the figures of ``auvsync run --plot`` into ``out`` (see [`Run.plot`][auvsync.Run.plot]).
        animate: also write ``fleet.gif`` of ``auvsync run --animate`` into ``out`` (see [`Run.animate`][auvsync.Run.animate]).
        fmi: FMI version of the FMUs to co-simulate (cosim only): 2 (default) or 3, the FMI 3.0 builds in the
            ``fmi3/`` subfolder of ``fmus`` (built there when missing); the results are the same.
        impl: the FMUs' implementation (cosim only): ``"python"`` (default), ``"c"`` (the C twin, built into the
            ``c/`` subfolder of ``fmus`` when missing; the same results within 1e-12), or per role
            ``"vehicle=c,controller=python,sync=c"``.
        progress: called as ``progress(done, total)`` while the run goes.

    Returns:
        The [`Run`][auvsync.Run]: its results, summary and folder.

    Raises:
        RunOptionError: a bad or refused option, such as an ``output_interval`` that is not a
            multiple of the step (a ValueError; the message names it).
        ScenarioError: an unknown scenario or an invalid field (the message names it).
        BuildError: an FMU could not be built.
        CoSimulationError: the run failed (an FMU call failed, an output diverged, a call outlived
            ``fmu_timeout``); the rows so far and ``summary.json`` are written, ``err.partial`` holds them.
        RunInterrupted: the run was stopped by SIGINT or SIGTERM (the same is kept).
        ProgressCallbackError: ``progress`` raised; the run went on without it, and its folder and
            summary are complete (``err.run`` is the [`Run`][auvsync.Run]).

    Examples:
        >>> r = auvsync.run("case1_acoustic", stop_time=60, output_interval=0.5, out="runs/acoustic")
        >>> r.summary["network"]["delivery_ratio"], r.sync_error().iloc[-1]

    A run that stopped early still has its folder: ``auvsync.load(out)`` reads what it kept.
    """
    flag = check_flags(plot=plot, animate=animate, results_file=results_file)
    if flag:
        raise RunOptionError(flag)
    if progress is not None and not callable(progress):
        raise RunOptionError(f"progress must be a function progress(done, total), got {progress!r}")
    options = RunOptions(engine, master, stop_time, step_size, jobs, output_interval, format, fmu_timeout,
                         None if fmus is None else Path(fmus), results_file, fmi, impl)
    try:
        result = execute(prepare(scenario, options, out, plot=bool(plot), animate=bool(animate)), progress=progress)
    except RunOptionError:
        raise
    except ValueError as err:  # a setting refused by the pipeline (output_interval, jobs), worded for the CLI
        reworded = in_api_words(str(err))
        if reworded is None:
            raise
        raise RunOptionError(reworded) from err
    if plot:
        result.plot()
    if animate:
        result.animate()
    return result


class Run:
    """One run: its folder, its ``summary.json`` and its results; from [`run`][auvsync.run] or [`load`][auvsync.load].

    Attributes:
        out: the run's folder (results, ``summary.json``, ``network_events.csv`` over a network, figures).
        summary: the content of ``summary.json`` (``summary["final"]["sync_error_abs_max"]``, ...).
    """

    def __init__(self, out: Path, summary: dict, *, view=None, scenario=None, settings: RunSettings | None = None,
                 fmus: Path | None = None):
        self.out = Path(out)
        self.summary = summary
        self._view = view  # a RunView of the folder, in-memory Results, or None (read from the folder)
        self._scenario = scenario
        self._settings = settings
        self._fmus = fmus
        self._frame = None

    @property
    def status(self) -> str:
        """``"completed"``, ``"failed"`` or ``"interrupted"`` (the summary's ``status``)."""
        return self.summary.get("status", "completed")

    @property
    def results(self) -> pd.DataFrame:
        """The recorded rows as a pandas DataFrame indexed by ``time`` [s], one column per ``instance.variable``.

        Columns such as ``auv1.x`` (the plant), ``auv1_ctrl.y_e`` (the controller), ``sync.u_d_1``
        (the consensus).  Read once from the folder (Parquet or CSV), then kept.
        """
        if self._frame is None:
            self._frame = self._load_frame()
        return self._frame

    def _load_frame(self):
        import pandas as pd

        from ..results.store import Results, load_results

        if isinstance(self._view, Results) and self._view.values is not None:
            frame = pd.DataFrame(self._view.values, columns=list(self._view.names))
            frame.insert(0, "time", self._view.time)
        else:
            try:
                frame = load_results(self.out)
            except FileNotFoundError as err:
                raise NotARunError(f"{err}: the run kept no results file (results_file=False / --no-results-file)") from None
        return frame.set_index("time")

    def sync_error(self) -> pd.Series:
        """The fleet's synchronisation error at every recorded time: a pandas Series indexed by ``time`` [s].

        ``max_ij |(s_hat_i - o_i) - (s_hat_j - o_j)|`` over the vehicles' normalised virtual-target
        coordinates ``s_hat`` less their formation offsets ``o`` (the summary's
        ``final.sync_error_abs_max`` is its last value); NotARunError for a run without synchronisation.
        """
        import pandas as pd

        from ..results.store import RunView
        from ..results.summary import sync_errors

        if not self.scenario_spec.fleet:
            raise NotARunError(f"{self.summary.get('scenario')}: not a fleet, so no synchronisation error")
        view = self._view if self._view is not None else RunView(self.out)
        errors = sync_errors(view, self.scenario_spec)  # type: ignore[arg-type]  # (a RunView reads as Results do)
        return pd.Series(errors, index=pd.Index(view.time, name="time"), name="sync_error")

    @property
    def scenario(self) -> Scenario:
        """The scenario of the run: the one run, or for a loaded run its ``scenario.json``, else its summary's ``source``."""
        if isinstance(self._scenario, Scenario):
            return self._scenario
        if self._scenario is not None:
            raise NotARunError("this run was given a validated scenario object, not a document: use run.scenario_spec")
        self._scenario = _scenario_of(self.out, self.summary)
        return self._scenario

    @property
    def scenario_spec(self):
        """The validated scenario the engines ran (`auvsync_orchestrator.scenario.Scenario`)."""
        if self._scenario is not None and not isinstance(self._scenario, Scenario):
            return self._scenario
        return self.scenario.spec

    def plot(self, out_dir: str | os.PathLike | None = None, *, ideal: bool | Results | None = None,
             progress: Progress | None = None) -> list[Path]:
        """Write the figures of ``auvsync run --plot`` and return their paths.

        Args:
            out_dir: folder to write them into (default: `out`).
            ideal: over an acoustic network, True: run the same fleet once more over the ideal
                network for the overlay of ``network_sync.png`` (a failed ideal run is left out,
                with a ``RuntimeWarning``); False: no overlay; or the results of
                `ideal_network` made before. Default: True for a run made in this process,
                False for a loaded one.
            progress: the ideal run's progress callback.
        """
        from ..results.figures.fleet import plot_run

        spec = self.scenario_spec
        if ideal is None:
            ideal = self._settings is not None
        overlay = None
        if not isinstance(ideal, bool):
            overlay = ideal
        elif ideal and is_networked(spec):
            overlay = self.ideal_network(progress=progress, warn=True)
        view = self._view if self._view is not None else self.out
        target = Path(out_dir) if out_dir is not None else self.out
        with self._writing(target, FIGURES):
            return plot_run(view, spec, target, ideal=overlay)

    @contextmanager
    def _writing(self, target: Path, names):
        """Into the run's own folder: refuse a file of ``names`` there that no manifest names, then add what was written."""
        own = target.resolve() == self.out.resolve()
        if own:
            try:
                check_folder(target, names, "this figure or animation")
            except FolderError as err:
                raise NotARunError(str(err)) from None
        yield
        if own:
            record(target, [n for n in names if (target / n).exists()])

    def animate(self, out_dir: str | os.PathLike | None = None, *, mp4: bool = True) -> list[Path]:
        """Write the animation of ``auvsync run --animate`` and return its paths.

        ``fleet.gif``: the run replayed in 12 s at 20 frames/s whatever its length (the vehicles
        along their heading, trails, paths, formation links, packets in flight, the current, the
        synchronisation error along a strip); ``fleet.mp4`` too when an ``ffmpeg`` binary is on
        the PATH. An ffmpeg that fails leaves the MP4 out, with a ``RuntimeWarning`` saying why.

        Args:
            out_dir: folder to write them into (default: `out`).
            mp4: False writes no MP4 even with ffmpeg.
        """
        import warnings

        from ..results.figures.animate import animate_run
        from ..results.store import RunView

        problems: list[str] = []
        view = self._view if self._view is not None else RunView(self.out)
        target = Path(out_dir) if out_dir is not None else self.out
        with self._writing(target, ANIMATION):
            written = animate_run(view, self.scenario_spec, target, mp4=mp4, problems=problems)
        for problem in problems:
            warnings.warn(problem, RuntimeWarning, stacklevel=2)
        return [Path(path) for path in written]

    def ideal_network(self, progress: Progress | None = None, warn: bool = False):
        """The same fleet over the ideal network, in memory (`auvsync_orchestrator.run.ideal_network_run`).

        With ``warn``, a run that stops gives a ``RuntimeWarning`` and None instead of its error.
        """
        settings = self._settings or _settings_of(self.summary, self.results.index.to_numpy())
        fmus = self._fmus or default_fmu_dir()
        try:
            if settings.engine == "cosim":
                build_missing_fmus(fmus, self.scenario_spec)
            return ideal_network_run(self.scenario_spec, settings, fmus, progress=progress)
        except (CoSimulationError, RunInterrupted) as err:
            if not warn:
                raise
            import warnings

            warnings.warn(f"network_sync.png without the ideal network: its run stopped ({err})", RuntimeWarning, stacklevel=3)
            return None

    def __repr__(self) -> str:
        s = self.summary
        how = s.get("engine", "?") + (f", {s['master']}" if s.get("master") else "")
        reached = s.get("stop_time", s.get("time_reached"))
        t = f"t = {reached:g} s" if isinstance(reached, (int, float)) else "no rows"
        final = s.get("final", {})
        sync = f", final sync error {final['sync_error_abs_max']:.2e}" if "sync_error_abs_max" in final else ""
        return f"<Run {s.get('scenario', '?')} [{how}] {self.status}, {t}{sync}; out={str(self.out)!r}>"


def _scenario_of(out: Path, summary: dict) -> Scenario:
    """The scenario of a run folder: its ``scenario.json``, else its summary's source (a built-in or a file)."""
    kept = out / SCENARIO_FILE
    if kept.is_file():
        return load_scenario(kept)
    source = summary.get("source", "")
    if " + replace(" in source:
        raise NotARunError(f"{out}: the scenario was changed in code ({source}) and {SCENARIO_FILE} is missing")
    return load_scenario(source.removeprefix("built-in:"))


def _settings_of(summary: dict, times) -> RunSettings:
    """The settings of a loaded run, from its summary (the output interval from its recorded times)."""
    interval = float(times[1] - times[0]) if len(times) > 1 else None
    step = summary.get("step_size")
    if interval is not None and step and round(interval / step) <= 1:
        interval = None
    elif interval is not None and step:
        interval = round(interval / step) * step
    return RunSettings(summary.get("engine", "cosim"), summary.get("master"), summary.get("requested_stop_time"), step,
                       output_interval=interval)


def load(run_dir: str | os.PathLike) -> Run:
    """The run a CLI or API run wrote into ``run_dir`` (``summary.json`` and ``results.parquet/`` or ``results.csv``).

    Raises:
        NotARunError: the folder does not exist, or has no readable ``summary.json``.
    """
    out = Path(run_dir)
    if not out.is_dir():
        raise NotARunError(f"{out}: no such folder" if not out.exists() else f"{out}: not a folder, so not a run")
    path = out / "summary.json"
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise NotARunError(f"{out}: not a run folder (no summary.json; auvsync run writes summary.json and "
                           "results.parquet/ or results.csv)") from None
    except (OSError, ValueError) as err:
        raise NotARunError(f"{path}: not a readable summary ({err})") from None
    if not isinstance(summary, dict) or "engine" not in summary or "scenario" not in summary:
        raise NotARunError(f"{path}: not the summary of a run (no 'engine' and 'scenario')")
    return Run(out, summary)
