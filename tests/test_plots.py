"""The figures as a reader sees them (auvsync_orchestrator.results.figures.fleet, auvsync_orchestrator.results.figures.network, auvsync_orchestrator.results.figures.sea).

Each test looks at the artists of the figures, not at the files: what is
drawn, where, on top of what, and under which title.
"""

import csv
import gc
import math
import warnings
from collections import Counter
from dataclasses import replace
from importlib import resources

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from auvsync_core.network import Loss, Network  # noqa: E402
from auvsync_orchestrator.cli import main  # noqa: E402
from auvsync_orchestrator.results.figures import sea  # noqa: E402
from auvsync_orchestrator.results.figures.fleet import PATH_Z, SETTLED, TRACK_Z, WHOLE_GID, ZOOM_GID, figures, transient_end  # noqa: E402
from auvsync_orchestrator.results.figures.network import MAX_LINK_ROWS, OUTCOME_GID, OUTCOMES, SENT_GID, timeline_figure
from auvsync_orchestrator.results.store import RunView  # noqa: E402
from auvsync_orchestrator.results.summary import sync_errors
from auvsync_orchestrator.run import RunSettings, ideal_network_run, run_scenario
from auvsync_orchestrator.scenario import load_scenario, parse_scenario, ring_fleet  # noqa: E402


def _texts(fig) -> list:
    """Every title, suptitle, legend entry and free text of a figure."""
    out = [t.get_text() for t in fig.texts]
    for ax in fig.axes:
        out += [ax.get_title(), ax.get_title("left"), ax.get_title("right")] + [t.get_text() for t in ax.texts]
        if ax.get_legend() is not None:
            out += [t.get_text() for t in ax.get_legend().get_texts()]
    return [t for t in out if t]


def _titled(fig) -> bool:
    return bool(fig._suptitle is not None and fig._suptitle.get_text()) or any(ax.get_title() for ax in fig.axes)


def _by_gid(fig, gid):
    return [a for ax in fig.axes for a in ax.get_children() if a.get_gid() == gid]


def _all_figures(*args, **kwargs) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a matplotlib warning (empty legend, layout) fails the test
        return dict(figures(*args, **kwargs))


def _close(figs):
    for fig in figs.values():
        plt.close(fig)


# --- a networked run, end to end ----------------------------------------------------------------

def _fast_acoustic(tmp_path):
    """case1_acoustic with 1 s slots of 0.4 s packets and 40 % loss: ten broadcasts and some losses in 10 s."""
    text = (resources.files("auvsync_orchestrator.scenario") / "builtin" / "case1_acoustic.toml").read_text()
    for old, new in (("slot = 5.0", "slot = 1.0"), ("guard = 1.0", "guard = 0.3"), ("payload_bytes = 32", "payload_bytes = 4"),
                     ("p = 0.2 ", "p = 0.4 ")):
        assert old in text, old
        text = text.replace(old, new, 1)
    path = tmp_path / "fast_acoustic.toml"
    path.write_text(text)
    return path


def _log(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_run_plot_draws_every_packet_of_the_event_log_without_a_warning(fmu_dir, tmp_path, capsys):
    scenario_file = _fast_acoustic(tmp_path)
    out = tmp_path / "run"
    with warnings.catch_warnings():  # the garbage of earlier tests in this process, collected now and not during the run
        warnings.simplefilter("ignore", ResourceWarning)  # (test-long: a file left by the notebook test's kernel, once)
        gc.collect()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code = main(["run", str(scenario_file), "--stop-time", "10", "--out", str(out), "--fmus", str(fmu_dir), "--plot"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert [str(w.message) for w in caught] == []
    assert "Warning" not in captured.err and "warning" not in captured.err, captured.err
    # the overlay's run is said, not silent
    assert "network_sync.png: the same fleet over an ideal network, for comparison (one more run)" in captured.err
    assert "figure: " + str(out / "network_timeline.png") in captured.out

    log = _log(out / "network_events.csv")
    kinds = Counter(row["event"] for row in log)
    assert kinds["sent"] == 10 and kinds["delivered"] >= 5 and kinds["lost_channel"] >= 2, kinds
    scenario = load_scenario(str(scenario_file))
    figs = _all_figures(RunView(out), scenario)  # the folder's view: the packets come from its event log
    try:
        timeline = figs["network_timeline.png"]
        sent, = _by_gid(timeline, SENT_GID)
        assert len(sent.get_paths()) == kinds["sent"]
        starts = sorted(float(p.vertices[:, 0].min()) for p in sent.get_paths())
        assert starts == pytest.approx(sorted(float(r["time"]) for r in log if r["event"] == "sent"), abs=1e-12)
        for kind in OUTCOMES:
            drawn = _by_gid(timeline, OUTCOME_GID + kind)
            assert sum(len(a.get_offsets()) for a in drawn) == kinds.get(kind, 0), kind
        ax = timeline.axes[0]
        labels = [t.get_text() for t in ax.get_yticklabels()]
        assert labels[:3] == ["auv1 sends", "  -> auv2", "auv2 sends"] and len(labels) == 4 + 8  # 4 senders, 8 directed links
        assert f"{kinds['sent']} broadcasts" in ax.get_title() and "Bernoulli loss p = 0.4" in ax.get_title()
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert legend[0].startswith("broadcast (0.4 s on the air)") and f"delivered ({kinds['delivered']})" in legend

        for name, fig in figs.items():
            assert _titled(fig), name
            assert not any("none loss" in t for t in _texts(fig)), name
        sync = figs["network_sync.png"].axes[0]
        # no overlay unless asked for: plotting alone never runs a simulation
        assert len(sync.get_lines()) == 1 and "no ideal-network overlay" in sync.get_title()
    finally:
        _close(figs)


def test_ideal_overlay_is_the_same_cosimulation_over_an_ideal_network(fmu_dir, tmp_path):
    scenario = load_scenario("case1_acoustic")
    settings = RunSettings(stop_time=6.0, output_interval=0.1)
    ideal = ideal_network_run(scenario, settings, fmu_dir)
    assert ideal.time[0] == 0.0 and ideal.time[-1] == pytest.approx(6.0, abs=1e-9) and len(ideal.time) == 61
    assert "co-simulation, gauss-seidel" in ideal.description
    # what the paper's exchange gives: the co-simulation of case1 (mac = "ideal" there), row for row
    _, summary = run_scenario(load_scenario("case1"), replace(settings, stop_time=6.0), tmp_path / "case1", fmu_dir)
    case1 = RunView(tmp_path / "case1")
    assert np.array_equal(case1.time, ideal.time)
    e_ideal, e_case1 = sync_errors(ideal, scenario), sync_errors(case1, scenario)
    assert np.max(np.abs(e_ideal - e_case1)) < 1e-12
    # and not the acoustic network: no packet has arrived at 1 s, so the two differ
    run_scenario(scenario, settings, tmp_path / "acoustic", fmu_dir)
    e_net = sync_errors(RunView(tmp_path / "acoustic"), scenario)
    assert np.max(np.abs(e_net - e_ideal)) > 1e-3
    figs = _all_figures(RunView(tmp_path / "acoustic"), scenario, ideal=ideal)
    try:
        ax = figs["network_sync.png"].axes[0]
        lines = ax.get_lines()
        assert len(lines) == 2 and np.array_equal(lines[1].get_xdata(), ideal.time)
        assert [t.get_text() for t in ax.get_legend().get_texts()] == ["this run (tdma network)", ideal.description]
    finally:
        _close(figs)


def test_without_a_results_file_the_figures_draw_the_recorded_rows_and_packets(fmu_dir, tmp_path):
    """``run --no-results-csv --plot``: run_scenario hands back every recorded row and the packets, in memory."""
    scenario = load_scenario(str(_fast_acoustic(tmp_path)))
    res, _ = run_scenario(scenario, RunSettings(stop_time=4.0, output_interval=0.1), tmp_path / "out", fmu_dir, results_csv=False)
    assert not (tmp_path / "out" / "results.parquet").exists()
    assert len(res.time) == 41 and res.time[-1] == pytest.approx(4.0, abs=1e-9)
    sent_in_log = sum(row["event"] == "sent" for row in _log(tmp_path / "out" / "network_events.csv"))
    assert sent_in_log == 4 and sum(e[1] == "sent" for e in res.network_events) == sent_in_log
    figs = _all_figures(res, scenario)
    try:
        sent, = _by_gid(figs["network_timeline.png"], SENT_GID)
        assert len(sent.get_paths()) == sent_in_log
        assert len(figs["speeds.png"].axes[-1].get_lines()[0].get_xdata()) == 41
    finally:
        _close(figs)


def test_timeline_has_one_row_per_sender_beyond_30_links():
    """A ring of 16 (32 directed links): each broadcast one bar, split by the share of its receptions per outcome."""
    sc = ring_fleet(16, 20.0)
    net = replace(sc.network, mac="periodic", period=2.0, payload_bytes=8, bit_rate=640.0, loss=Loss("bernoulli", p=0.3), seed=3)
    sc = replace(sc, network=net)
    assert 2 * len(net.links) > MAX_LINK_ROWS
    model = Network(net, 16, [1.0] * 16)
    x = [v.x0 for v in sc.vehicles]
    y = [v.y0 for v in sc.vehicles]
    for k in range(2001):
        model.deliver(0.01 * k)
        model.transmit(0.01 * k, [0.0] * 16, [0.0] * 16, x, y)
    events = model.drain()
    kinds = Counter(e[1] for e in events)
    assert kinds["sent"] > 100 and kinds["delivered"] > 50 and kinds["lost_channel"] > 10, kinds
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = timeline_figure(plt, sc, events, (0.0, 20.0))
    try:
        assert [t.get_text() for t in fig.axes[0].get_yticklabels()] == [v.name for v in sc.vehicles]
        sent, = _by_gid(fig, SENT_GID)
        assert len(sent.get_paths()) == kinds["sent"]
        # the share of each outcome: bar heights over the full bar height, summed over the packets
        per_packet = {}
        for _t, kind, s, _r, stamp in events:
            if kind != "sent":
                per_packet.setdefault((s, stamp), Counter())[kind] += 1
        for kind in OUTCOMES:
            expected = sum(c[kind] / sum(c.values()) for c in per_packet.values())
            drawn = _by_gid(fig, OUTCOME_GID + kind)
            heights = sum(float(np.ptp(p.vertices[:, 1])) for a in drawn for p in a.get_paths())
            assert heights / 0.64 == pytest.approx(expected, abs=1e-9), kind
        assert "one row per sender" in fig.axes[0].get_title()
        assert fig.get_size_inches()[1] <= 30.0
    finally:
        plt.close(fig)


# --- the other figures -------------------------------------------------------------------------

@pytest.fixture(scope="module")
def case1_run(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("case1")
    sc = load_scenario("case1")
    run_scenario(sc, RunSettings(stop_time=40.0, output_interval=0.05), out, fmu_dir)
    return sc, RunView(out)


def test_paths_are_drawn_over_the_tracks(case1_run):
    sc, res = case1_run
    figs = _all_figures(res, sc)
    try:
        fig = figs["trajectories.png"]
        for v in sc.vehicles:
            track, = _by_gid(fig, f"track {v.name}")
            path, = _by_gid(fig, f"path {v.name}")
            assert path.get_zorder() > track.get_zorder() and (TRACK_Z, PATH_Z) == (track.get_zorder(), path.get_zorder())
            assert path.get_linestyle() == "--" and path.get_linewidth() < track.get_linewidth()
            # one lap of the circle, not the laps drawn over each other
            arc = np.sum(np.hypot(np.diff(path.get_xdata()), np.diff(path.get_ydata())))
            assert arc == pytest.approx(2 * math.pi * v.path.R, rel=2e-3)
        title = fig.axes[0].get_title()
        assert "dashed: paths" in title and "the fleet at" in title
        assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()][-1] == "paths"
    finally:
        _close(figs)


def test_speeds_and_distances_have_a_panel_on_the_transient(case1_run):
    sc, res = case1_run
    t_end = transient_end(res, sc)
    worst = np.max([np.maximum(np.abs(res.column(f"{v.name}_ctrl.s_e")), np.abs(res.column(f"{v.name}_ctrl.y_e")))
                    for v in sc.vehicles], axis=0)
    # the path-following transient of case1 (docs/guides/sea-and-vehicles.md: |y_e| < 0.05 m after 5 s): settled at a third of t_end, not before
    assert 5.0 < t_end < 20.0
    settled = (res.time >= t_end / 3.0 + 0.05) & (res.time <= 2.0 * t_end / 3.0)
    assert worst[settled].max() <= SETTLED * worst.max() < worst[res.time < t_end / 3.0].max()
    figs = _all_figures(res, sc)
    try:
        for name in ("speeds.png", "distances.png"):
            fig = figs[name]
            zoom = [ax for ax in fig.axes if ax.get_gid() == ZOOM_GID]
            whole = [ax for ax in fig.axes if ax.get_gid() == WHOLE_GID]
            assert len(zoom) == 1 and len(whole) == 1, name
            assert zoom[0].get_xlim() == pytest.approx((0.0, t_end)), name
            assert whole[0].get_xlim() == pytest.approx((0.0, 40.0)), name
            assert len(zoom[0].get_lines()) >= len(sc.vehicles), name  # the curves are in the zoom too
            assert _titled(fig), name
        for name, fig in figs.items():
            assert _titled(fig), name
    finally:
        _close(figs)


class _Errors:
    """Tracking errors of one vehicle as a run's columns."""

    def __init__(self, t, y_e):
        self.time = t
        self._cols = {"v1_ctrl.s_e": np.zeros_like(t), "v1_ctrl.y_e": y_e}

    def column(self, name):
        return self._cols[name]


def test_the_transient_ends_when_the_errors_settle_not_at_the_last_turn():
    sc = ring_fleet(2, 200.0)
    sc = replace(sc, vehicles=sc.vehicles[:1])
    t = np.arange(0.0, 200.0 + 1e-9, 0.01)
    decay = 5.0 * np.exp(-t / 2.0)  # below 5 % of 5 m at 2 ln 20 = 5.99 s
    turns = sum(0.4 * np.exp(-((t - c) / 2.0) ** 2) for c in (40.0, 80.0, 120.0, 160.0))  # 8 % bumps in the turns
    assert transient_end(_Errors(t, decay + turns), sc) == pytest.approx(3 * 5.99, abs=0.05)
    assert transient_end(_Errors(t, decay), sc) == pytest.approx(3 * 5.99, abs=0.05)
    # a bump above the threshold before twice the settling time (8.6-9.4 s): settled only after it
    bump = 0.4 * np.exp(-((t - 9.0) / 0.5) ** 2)
    assert 3 * 9.3 < transient_end(_Errors(t, decay + bump), sc) < 3 * 9.5
    # never settled: the whole run
    assert transient_end(_Errors(t, 5.0 * np.ones_like(t) + np.sin(t)), sc) == 200.0


def test_one_vehicle_trajectory_speaks_of_its_path_not_a_fleet(fmu_dir, tmp_path):
    sc = load_scenario("circle")
    res, _ = run_scenario(sc, RunSettings(stop_time=10.0), tmp_path / "circle", fmu_dir)
    figs = _all_figures(res, sc)
    try:
        assert set(figs) == {"trajectories.png", "speeds.png", "tracking_errors.png"}
        ax = figs["trajectories.png"].axes[0]
        title = ax.get_title()
        assert "trajectory" in title and "dashed: path; dot: start" in title
        assert "fleet" not in title and "black" not in title and "trajectories" not in title
        assert [t.get_text() for t in ax.get_legend().get_texts()] == ["auv1", "path"]
    finally:
        _close(figs)


def test_current_arrows_stay_inside_the_axes(fmu_dir, tmp_path):
    from matplotlib.quiver import Quiver

    d = __import__("tomllib").loads((resources.files("auvsync_orchestrator.scenario") / "builtin" / "line.toml").read_text())
    # along the line, with the vehicle: the last arrows point out of the track's end, the edge of the data
    d["environment"] = {"current": {"speed": 0.2, "direction": 0.0}}
    sc = parse_scenario(d, "line")
    res, _ = run_scenario(sc, RunSettings(stop_time=20.0), tmp_path / "line", fmu_dir)
    figs = _all_figures(res, sc)
    try:
        fig = figs["trajectories.png"]
        fig.canvas.draw()  # the equal aspect and the arrows take their final shape here
        ax = fig.axes[0]
        q, = [c for c in ax.collections if isinstance(c, Quiver)]
        offsets = q.get_offset_transform().transform(q.get_offsets())
        tips = np.concatenate([q.get_transform().transform(p.vertices) + o for p, o in zip(q.get_paths(), offsets)])
        box = ax.bbox
        assert len(q.get_paths()) == 12
        assert tips[:, 0].min() >= box.x0 - 0.5 and tips[:, 0].max() <= box.x1 + 0.5
        assert tips[:, 1].min() >= box.y0 - 0.5 and tips[:, 1].max() <= box.y1 + 0.5
        # and they are arrows a reader sees: the largest one spans a few percent of the axes
        span = tips[:, 0].max() - offsets[:, 0].max()
        assert span > 0.02 * box.width
    finally:
        _close(figs)
    fig, ax = plt.subplots()
    sea.draw_current(ax, res, replace(sc, current=None))
    assert not ax.collections
    plt.close(fig)
