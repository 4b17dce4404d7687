"""``run --animate`` (auvsync_orchestrator.results.figures.animate): fleet.gif as a slide shows it, and fleet.mp4 through ffmpeg.

The GIFs are read back with Pillow: their frames, their durations, their
pixels.  The geometry (headings, packets in flight, interpolation between
rows) is checked on the functions that compute it.
"""

import math
import sys

import numpy as np
import pytest
from PIL import Image, ImageChops

from auvsync_orchestrator.cli import main
from auvsync_orchestrator.results.figures.animate import DURATION_S, FPS, Flight, animate_run, flights, in_flight, sample_fleet, triangles
from auvsync_orchestrator.results.store import Results, RunView
from auvsync_orchestrator.scenario import load_scenario


def _frames(path):
    """(number of frames, total duration [s], the frames as RGB arrays) of a GIF."""
    im = Image.open(path)
    durations, frames = [], []
    for k in range(im.n_frames):
        im.seek(k)
        durations.append(im.info["duration"])
        frames.append(np.asarray(im.convert("RGB")))
    return im.n_frames, sum(durations) / 1000.0, frames


@pytest.fixture(scope="module")
def case2_run(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("case2")
    assert main(["run", "case2", "--stop-time", "20", "--quiet", "--out", str(out), "--fmus", str(fmu_dir), "--animate"]) == 0
    return out


def test_case2_gif_lasts_a_slide_and_moves(case2_run):
    n, duration, frames = _frames(case2_run / "fleet.gif")
    assert n == round(DURATION_S * FPS) and n >= 150
    assert 10.0 <= duration <= 20.0
    assert abs(duration - n / FPS) < 0.02  # 1000/FPS ms each, exactly (a GIF counts in 1/100 s)
    # the vehicles move in every frame: each differs from the one before it, and the last from the first by more (trails)
    changed = [np.count_nonzero(np.any(a != b, axis=-1)) for a, b in zip(frames, frames[1:])]
    assert min(changed) > 20
    assert np.count_nonzero(np.any(frames[0] != frames[-1], axis=-1)) > 3 * np.median(changed)


def test_frames_sample_the_run_evenly_between_rows():
    """Frame times fall between recorded rows: positions linear between them, headings unwrapped (no spin through +-pi)."""
    t = np.array([0.0, 1.0, 2.0])
    names = ["a.x", "a.y", "a.psi"]
    values = np.array([[0.0, 0.0, math.pi - 0.1], [2.0, 4.0, -math.pi + 0.1], [4.0, 8.0, -math.pi + 0.3]])
    x, y, psi = sample_fleet(Results(names, t, values), ["a"], np.array([0.5, 1.5]))
    assert np.allclose(x[:, 0], [1.0, 3.0]) and np.allclose(y[:, 0], [2.0, 6.0])
    assert psi[0, 0] == pytest.approx(math.pi)  # halfway across the wrap, not through 0
    assert psi[1, 0] == pytest.approx(math.pi + 0.2)


def test_the_triangles_point_along_psi():
    tri = triangles(np.array([1.0, 0.0]), np.array([2.0, 0.0]), np.array([math.pi / 2, math.pi]), 2.0)
    assert np.allclose(tri[0, 0], [1.0, 4.0])  # nose 2 m north of (1, 2)
    assert np.allclose(tri[1, 0], [-2.0, 0.0])  # nose 2 m west of the origin
    assert np.allclose(tri[0, 1:, 1], [2.0 - 1.1, 2.0 - 1.1])  # the tail behind the centre


def test_packets_are_in_flight_from_sending_to_arrival():
    events = [(0.0, "sent", 0, -1, 0.0), (3.2, "delivered", 0, 1, 0.0), (3.3, "lost_channel", 0, 2, 0.0), (5.0, "sent", 1, -1, 5.0),
              (8.2, "delivered", 1, 0, 5.0)]
    packets = flights(events)
    assert packets == [Flight(0.0, 3.2, 0, 1, "delivered"), Flight(0.0, 3.3, 0, 2, "lost_channel"), Flight(5.0, 8.2, 1, 0, "delivered")]
    assert [(f.sender, f.receiver) for f in in_flight(packets, 3.25)] == [(0, 2)]
    assert in_flight(packets, 4.0) == []
    assert len(in_flight(packets, 0.0)) == 2 and len(in_flight(packets, 6.0)) == 1


def test_networked_run_in_two_processes_animates_with_its_packets(fmu_dir, tmp_path, capsys):
    out = tmp_path / "net"
    assert main(["run", "case1_acoustic", "--stop-time", "6", "--jobs", "2", "--quiet", "--plot", "--animate", "--out", str(out),
                 "--fmus", str(fmu_dir)]) == 0
    assert f"animation: {out / 'fleet.gif'}" in capsys.readouterr().out
    n, duration, frames = _frames(out / "fleet.gif")
    assert n == round(DURATION_S * FPS) and 10.0 <= duration <= 20.0
    # the first packet (auv1's, at t = 0, to auv2) is on the air for 3.2 s of the 6: its line, in the colour of its
    # outcome in the run's packet log (no vehicle's), is in the frame at t = 1.6 s and gone at t = 4 s, when none flies
    # (slots of 5 s)
    from matplotlib.colors import to_rgb

    from auvsync_orchestrator.results.figures.animate import PACKET_COLOURS

    rows = (out / "network_events.csv").read_text().splitlines()[1:]
    first = next(row.split(",") for row in rows if row.split(",")[1] != "sent")
    assert first[2:4] == ["1", "2"] and 3.0 < float(first[0]) < 3.4, first  # auv1's packet to auv2 ends at 3.2 s
    colour = np.array([round(255 * c) for c in to_rgb(PACKET_COLOURS[first[1]])])

    def packet_pixels(frame):
        return np.count_nonzero(np.all(np.abs(frame.astype(int) - colour) < 30, axis=-1))
    at = {t: round(t / 6.0 * (n - 1)) for t in (1.6, 4.0)}
    assert packet_pixels(frames[at[1.6]]) > 10  # (19 here: a line of 4.5 m, its ends under the two triangles)
    assert packet_pixels(frames[at[4.0]]) == 0


def test_reference_engine_and_a_single_vehicle_in_a_current_animate(tmp_path):
    """The reference engine's run of one vehicle in a current: the current's arrows drawn, the strip its |y_e|."""
    from auvsync_orchestrator.results.figures.animate import CURRENT_COLOUR
    from auvsync_orchestrator.scenario import builtin_text

    toml = tmp_path / "circle_current.toml"
    toml.write_text(builtin_text("circle") + "\n[environment.current]\nspeed = 0.2\ndirection = 1.5707963\n")
    out = tmp_path / "ref"
    assert main(["run", str(toml), "--engine", "reference", "--stop-time", "5", "--quiet", "--no-results-csv", "--animate",
                 "--out", str(out)]) == 0
    n, duration, frames = _frames(out / "fleet.gif")
    assert n >= 150 and 10.0 <= duration <= 20.0
    assert ImageChops.difference(Image.fromarray(frames[0]), Image.fromarray(frames[-1])).getbbox() is not None
    cyan = np.array([int(CURRENT_COLOUR[k:k + 2], 16) for k in (1, 3, 5)])
    assert all(np.count_nonzero(np.all(np.abs(f.astype(int) - cyan) < 30, axis=-1)) > 15 for f in frames[::40])


def _fake_ffmpeg(tmp_path, monkeypatch, body: str) -> None:
    """An ``ffmpeg`` first on the PATH: a Python script of ``body`` (sys imported)."""
    fake = tmp_path / "bin" / "ffmpeg"
    fake.parent.mkdir()
    fake.write_text(f"#!{sys.executable}\nimport sys\n{body}\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}:/usr/bin:/bin")


def test_mp4_goes_through_ffmpeg_when_there_is_one(case2_run, tmp_path, monkeypatch):
    """A stand-in ffmpeg on the PATH receives every frame, raw RGBA, and names the file to write last."""
    _fake_ffmpeg(tmp_path, monkeypatch, "data = sys.stdin.buffer.read()\nopen(sys.argv[-1], 'w').write(str(len(data)))")
    scenario = load_scenario("case2")
    written = animate_run(RunView(case2_run), scenario, tmp_path / "anim", duration=2.0)
    assert [p.name for p in written] == ["fleet.gif", "fleet.mp4"]
    width, height = Image.open(written[0]).size
    assert int(written[1].read_text()) == 2.0 * FPS * width * height * 4
    assert animate_run(RunView(case2_run), scenario, tmp_path / "none", duration=2.0, mp4=False)[-1].name == "fleet.gif"


def test_a_failing_ffmpeg_leaves_the_gif_and_says_why(case2_run, tmp_path, monkeypatch):
    _fake_ffmpeg(tmp_path, monkeypatch, "sys.stderr.write(\"Unknown encoder 'libx264'\\n\")\nsys.exit(1)")
    problems = []
    written = animate_run(RunView(case2_run), load_scenario("case2"), tmp_path / "anim", duration=2.0, problems=problems)
    assert [p.name for p in written] == ["fleet.gif"] and Image.open(written[0]).n_frames == 2.0 * FPS
    assert problems == ["fleet.mp4 not written: ffmpeg exited with 1: Unknown encoder 'libx264'"]
    assert not (tmp_path / "anim" / "fleet.mp4").exists()
