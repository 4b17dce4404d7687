"""The report of a run: one self-contained HTML page (:func:`write_report`).

Its parts, in order: the run in one line, the replay of the fleet (an SVG that
``replay.js`` draws from the embedded JSON of :func:`auvsync_orchestrator.report.replay.replay_data`:
a time slider, ``<input type="range">``, and a play button), ``summary.json`` as
tables, and the figures (the folder's PNG and GIF files as ``data:`` URIs; when the
run had no ``--plot``, made for the page, unsaved).  Everything is inlined: the
page opens offline from ``file://`` and names no external script, style, font or image.

The scenario is loaded again from the summary's ``source`` for the paths, the
formation links and the figures; when it cannot be (a file moved or changed
since), the page says so and shows what the folder alone holds.
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
import string
from importlib import resources
from io import BytesIO
from pathlib import Path

from .folder import ReportError, figure_files, inside, read_results, read_summary

#: the file written into the run's folder
REPORT_NAME = "report.html"
#: the order of the figures on the page (others found in the folder follow, by name)
FIGURE_ORDER = ("fleet.gif", "trajectories.png", "coordinates.png", "sync_errors.png", "speeds.png", "tracking_errors.png",
                "distances.png", "network_timeline.png", "network_age.png", "network_sync.png")
#: the summary's plain entries shown first, in the table "run"
RUN_KEYS = ("status", "scenario", "source", "engine", "master", "n_vehicles", "stop_time", "requested_stop_time", "step_size",
            "steps", "wall_time_s", "fmu_step_time_s")
#: units of the run table's entries
RUN_UNITS = {"stop_time": "s", "requested_stop_time": "s", "step_size": "s", "wall_time_s": "s", "fmu_step_time_s": "s"}


def run_scenario_of(summary: dict, run_dir: Path | None = None):
    """(scenario, note): the scenario the run kept in ``run_dir`` (``scenario.json``), else the one its ``source``
    names loaded again; or (None, why not)."""
    from ..results.folder import SCENARIO, kept_scenario
    from ..scenario import ScenarioError, load_scenario

    source = str(summary.get("source") or summary["scenario"])
    try:
        if run_dir is not None and (Path(run_dir) / SCENARIO).exists():
            source = str(Path(run_dir) / SCENARIO)
            scenario = kept_scenario(run_dir)
        else:
            scenario = load_scenario(source.removeprefix("built-in:"))
    except ScenarioError as err:
        return None, f"the scenario could not be loaded again ({err}): no paths, formation lines or figures made for the page"
    if [v.name for v in scenario.vehicles] != list(summary["vehicles"]):
        return None, f"the scenario {source} names other vehicles now than this run did: its paths and formation are left out"
    return scenario, ""


def text(value) -> str:
    """The one way a value from the run's folder enters the page's markup: as text, every ``& < > " '`` escaped."""
    return html.escape(str(value), quote=True)


def _cell(value) -> str:
    if isinstance(value, bool) or value is None:
        return text(str(value).lower() if isinstance(value, bool) else "-")
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list) and all(not isinstance(v, (dict, list)) for v in value):
        return ", ".join(_cell(v) for v in value)
    if isinstance(value, dict):
        return ", ".join(f"{text(k)}: {_cell(v)}" for k, v in value.items())
    return text(value)


def _rows_table(rows: list) -> str:
    """A list of dicts as a table, one column per key met."""
    keys = list(dict.fromkeys(k for row in rows for k in row))
    head = "".join(f"<th>{text(k)}</th>" for k in keys)
    body = "".join("<tr>" + "".join(f"<td>{_cell(row.get(k))}</td>" for k in keys) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _table(entries: dict, units: dict) -> str:
    """A dict as a table of name, value, unit; its lists of dicts as tables of their own under it."""
    rows, subtables = [], []
    for key, value in entries.items():
        if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            subtables.append(f"<h4>{text(key)}</h4>{_rows_table(value)}")
            continue
        unit = units.get(key, "")
        rows.append(f"<tr><th>{text(key)}</th><td>{_cell(value)}</td><td class='unit'>{text(unit)}</td></tr>")
    table = f"<table><thead><tr><th>name</th><th>value</th><th>unit</th></tr></thead><tbody>{''.join(rows)}</tbody></table>" if rows else ""
    return table + "".join(subtables)


def summary_html(summary: dict) -> str:
    """``summary.json`` as tables: the run, then one per block (final, consensus, network, ...), the findings, the warnings."""
    units = summary.get("units", {})
    parts = ["<h3>run</h3>" + _table({k: summary[k] for k in RUN_KEYS if k in summary}, RUN_UNITS)]
    if summary.get("vehicles"):
        parts.append(f"<p>vehicles: {_cell(summary['vehicles'])}</p>")
    for key, value in summary.items():
        if key in RUN_KEYS or key in ("units", "vehicles", "warnings"):
            continue
        if isinstance(value, dict):
            parts.append(f"<h3>{text(key)}</h3>" + _table(value, units))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            parts.append(f"<h3>{text(key)}</h3>" + _rows_table(value))
        elif key not in RUN_KEYS:
            parts.append(f"<h3>{text(key)}</h3>" + _table({key: value}, units))
    warnings = summary.get("warnings") or []
    parts.append("<h3>warnings</h3>" + ("<ul>" + "".join(f"<li>{text(w)}</li>" for w in warnings) + "</ul>"
                                        if warnings else "<p>none</p>"))
    return "\n".join(parts)


def _data_uri(name: str, data: bytes) -> str:
    kind = "image/gif" if name.endswith(".gif") else "image/png"
    return f"data:{kind};base64,{base64.b64encode(data).decode('ascii')}"


def _figure(name: str, data: bytes) -> str:
    return f"<figure><img alt='{text(name)}' src='{_data_uri(name, data)}'><figcaption>{text(name)}</figcaption></figure>"


def figures_html(run_dir: Path, results, scenario, events) -> str:
    """The folder's figures inlined (:func:`.folder.figure_files`); without any PNG (no ``--plot``), the figures made for
    the page, or why there are none."""
    found, left_out = figure_files(run_dir, FIGURE_ORDER)
    parts = [_figure(name, data) for name, data in found] + [f"<p class='note'>{text(n)}</p>" for n in left_out]
    if any(name.endswith(".png") for name, _ in found):
        return "\n".join(parts)
    if results is None or scenario is None:
        why = "no results file" if results is None else "the scenario could not be loaded again"
        return "\n".join(parts + [f"<p class='note'>The run was made without --plot, and its figures cannot be made here ({why}).</p>"])
    from ..results.figures.fleet import _pyplot, figures, tight

    plt = _pyplot()
    parts.append("<p class='note'>The run was made without --plot: these figures were made for this page from its results "
                 "(network_sync.png without the ideal-network overlay, which needs a run of its own: auvsync run ... --plot).</p>")
    for name, fig in figures(results, scenario, events=events if events is not None else []):
        buf = BytesIO()
        try:
            tight(fig)
            fig.savefig(buf, format="png", dpi=90)
        finally:
            plt.close(fig)
        parts.append(_figure(name, buf.getvalue()))
    return "\n".join(parts)


def _asset(name: str) -> str:
    return (resources.files("auvsync_orchestrator.report") / name).read_text(encoding="utf-8")


#: what the JSON inside a <script> element never holds as itself: no '</script>', '<!--' or '-->' can end or turn
#: the element into something else, and no line separator breaks an old parser; JSON reads each escape back as the character
_SCRIPT_ESCAPES = {ord("<"): "\\u003c", ord(">"): "\\u003e", ord("&"): "\\u0026", 0x2028: "\\u2028", 0x2029: "\\u2029"}


def script_json(data) -> str:
    """``data`` as JSON safe inside a ``<script>`` element (:data:`_SCRIPT_ESCAPES`)."""
    return json.dumps(data, separators=(",", ":"), allow_nan=False).translate(_SCRIPT_ESCAPES)


def _csp(script: str | None, style: str) -> str:
    """The page's Content-Security-Policy: nothing from anywhere, but its own script and style (by their SHA-256) and
    ``data:`` images; so an inline handler or a script that got in some other way does not run either."""

    def digest(body: str) -> str:
        return "'sha256-" + base64.b64encode(hashlib.sha256(body.encode("utf-8")).digest()).decode("ascii") + "'"

    scripts = digest(script) if script is not None else "'none'"
    return (f"default-src 'none'; script-src {scripts}; style-src {digest(style)}; img-src data:; "
            "base-uri 'none'; form-action 'none'")


def page_html(summary: dict, replay, figures: str, notes: list) -> str:
    """The page's text: ``replay`` the replay's data (None: the run kept no results), ``figures`` their HTML."""
    title = f"auvsync report: {summary['scenario']} ({summary['status']})"
    final = summary.get("final", {})
    line = (f"{summary['scenario']} [{summary.get('engine', '?')}{', ' + summary['master'] if summary.get('master') else ''}]: "
            f"{summary['status']}, t = {_cell(summary.get('stop_time'))} s, {len(summary['vehicles'])} vehicle(s)"
            + (f"; final synchronisation error {_cell(final['sync_error_abs_max'])}" if "sync_error_abs_max" in final else ""))
    style = "\n" + _asset("report.css") + "\n"  # (the element's text, as the template places it)
    if replay is None:
        script = None
        replay_part = "<p class='note'>No results file in this folder (the run was made with --no-results-csv): nothing to replay.</p>"
    else:
        script = "\n" + _asset("replay.js") + "\n"
        replay_part = string.Template(_asset("replay.html")).substitute(data=script_json(replay), script=script)
    return string.Template(_asset("report.html")).substitute(
        csp=text(_csp(script, style)), title=text(title), style=style, line=text(line),
        notes="".join(f"<p class='note'>{text(n)}</p>" for n in notes), replay=replay_part,
        summary=summary_html(summary), figures=figures)


def write_report(run_dir, out=None) -> Path:
    """Write the report of the run in ``run_dir`` into ``out`` (default: ``run_dir/report.html``); returns its path.

    A :class:`ReportError` when ``run_dir`` is not a run's folder, or holds what no run writes.
    """
    from ..common.atomic import write_text_atomic
    from .events import LogError, read_log
    from .replay import replay_data

    run_dir = Path(run_dir)
    summary = read_summary(run_dir)
    scenario, note = run_scenario_of(summary, run_dir)
    notes = [note] if note else []
    results, more = read_results(run_dir, summary)
    notes += more
    events = None
    log_path = run_dir / "network_events.csv"
    if results is not None and log_path.is_file():
        if not inside(run_dir, log_path):
            raise ReportError(f"{log_path}: a link out of the run's folder, not read")
        try:
            log = read_log(log_path, len(summary["vehicles"]))
        except LogError as err:
            raise ReportError(str(err)) from None
        events = log.events
        if log.thinned:
            notes.append(f"The packet log holds {log.total} events, more than a page draws: one in {log.stride} is drawn "
                         f"({len(events)}), in the replay and in the figures made for this page.")
    replay = replay_data(results, list(summary["vehicles"]), scenario, events) if results is not None else None
    page = page_html(summary, replay, figures_html(run_dir, results, scenario, events), notes)
    return write_text_atomic(Path(out) if out is not None else run_dir / REPORT_NAME, page)
