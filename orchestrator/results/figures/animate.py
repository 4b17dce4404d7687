"""The fleet in motion (``run --animate``): ``fleet.gif``, and ``fleet.mp4`` when an ffmpeg binary is found.

One figure, two panels:

* the map: each vehicle a triangle at (x, y) pointing along its heading psi
  (inertial frame, psi from the x axis, as the vehicle FMU outputs it), its
  trail since the start, its path (dashed, drawn whole from the first
  frame), the formation lines between the vehicles the synchronisation
  graph joins (over an acoustic network: the links on at that time), the
  packets on the air (a line from sender to receiver while in flight:
  green when it will be delivered, magenta when it will be lost) and the
  current's arrows at the vehicles, when the scenario has one;
* a strip at the bottom: the synchronisation error max_ij |e_i - e_j|
  drawn up to the frame's time (logarithmic); without a fleet, the worst
  cross-track error |y_e|.

Whatever the run's length the animation lasts :data:`DURATION_S` at
:data:`FPS` (a slide): frame k shows the run at t0 + k (t1 - t0) / (F - 1),
the vehicles' positions interpolated between the recorded rows.

Rendering is blitted: the static part (paths, axes, labels) is drawn once,
each frame restores it and draws only the artists that move, and the
canvas's pixels go straight to Pillow (GIF, one palette for every frame)
and to ffmpeg's standard input (MP4).  matplotlib's own writers redraw
the whole figure for every frame, several times slower.
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..summary import sync_errors
from .fleet import _path_points, _pyplot

#: length of the animation [s] and its frame rate [1/s] (a GIF counts time in 1/100 s: 1000/FPS ms is exact)
DURATION_S = 12.0
FPS = 20
#: the figure's size [inch] and resolution [dpi]: 512 x 448 pixels
FIGSIZE = (6.4, 5.6)
DPI = 80
#: trail points per frame (the trails are sampled finer than the frames)
TRAIL_OVERSAMPLE = 4
#: a vehicle's triangle is this share of the map's larger extent long
MARKER_SHARE = 0.03
#: the current's largest arrow is this share of the map's larger extent long
ARROW_SHARE = 0.12
#: colours of a packet in flight by what becomes of it at its receiver (none of them a vehicle's colour)
PACKET_COLOURS = {"delivered": "#00e000", "lost_channel": "#ff00ff", "lost_collision": "#7000ff", "lost_half_duplex": "#ffb000"}
#: colour of the current's arrows
CURRENT_COLOUR = "#00c8ff"
GIF_NAME, MP4_NAME = "fleet.gif", "fleet.mp4"


@dataclass(frozen=True)
class Flight:
    """A packet on the air from ``sender`` to ``receiver`` (0-based) from ``t_sent`` to ``t_end`` [s]; ``outcome`` at the receiver."""

    t_sent: float
    t_end: float
    sender: int
    receiver: int
    outcome: str


def flights(events) -> list:
    """Every reception of the packet log as a :class:`Flight` (the log's outcome rows: stamp = time sent, time = arrival or loss)."""
    return [Flight(float(stamp), float(t), int(s), int(r), kind) for t, kind, s, r, stamp in (events or []) if kind != "sent" and r >= 0]


def in_flight(packets, t: float) -> list:
    """The :class:`Flight` s on the air at ``t`` (sent at or before, not yet arrived or lost)."""
    return [f for f in packets if f.t_sent <= t < f.t_end]


def sample_fleet(results, names, times):
    """x, y [m] and psi [rad] of each vehicle at ``times``, linear between the recorded rows: three arrays (len(times), N)."""
    t = results.time
    x = np.column_stack([np.interp(times, t, results.column(f"{n}.x")) for n in names])
    y = np.column_stack([np.interp(times, t, results.column(f"{n}.y")) for n in names])
    psi = np.column_stack([np.interp(times, t, np.unwrap(results.column(f"{n}.psi"))) for n in names])
    return x, y, psi


def error_strip(results, scenario):
    """(label, error per recorded row) of the bottom strip: the synchronisation error of a fleet, else the worst |y_e| [m]."""
    if scenario.fleet:
        return "sync error max_ij |e_i - e_j|", sync_errors(results, scenario)
    worst = np.max(np.column_stack([np.abs(results.column(f"{v.name}_ctrl.y_e")) for v in scenario.vehicles]), axis=1)
    return "cross-track error |y_e| [m]", worst


def formation_links(scenario):
    """The pairs (i, j, t_on, t_off) the formation lines join: the network's links over a network, else the graph's edges."""
    from ...scenario import is_networked

    if not scenario.fleet:
        return []
    if is_networked(scenario):
        return [(lk.i, lk.j, lk.t_on, lk.t_off) for lk in scenario.network.links]
    return [(i, j, -np.inf, np.inf) for i, j, _w in scenario.sync.graph.weights]


def path_points(spec, results, n: int = 400):
    """x, y [m] of ``n`` points of the vehicle's path: the stretch its virtual target covered in the run, a closed path one whole lap."""
    lam = results.column(f"{spec.name}_ctrl.lam")
    lam0, lam1 = min(float(lam.min()), spec.lambda0), float(lam.max())
    if spec.path.period:  # ahead of the vehicle too
        lam1 = lam0 + spec.path.period
    return _path_points(spec, lam0, lam1, n)


def triangles(x, y, psi, length):
    """The corners of each vehicle's triangle (nose along psi), shape (N, 3, 2)."""
    shape = np.array([[1.0, 0.0], [-0.55, 0.4], [-0.55, -0.4]]) * length
    c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]
    return np.stack([x[:, None] + c * shape[:, 0] - s * shape[:, 1], y[:, None] + s * shape[:, 0] + c * shape[:, 1]], axis=-1)


def _ffmpeg() -> str | None:
    import matplotlib

    configured = matplotlib.rcParams.get("animation.ffmpeg_path", "ffmpeg")
    return shutil.which(configured) or shutil.which("ffmpeg")


class _Mp4:
    """Frames piped to ffmpeg as raw RGBA (H.264, yuv420p: what slide software plays)."""

    def __init__(self, ffmpeg, path, width, height, fps):
        self.path = path
        self.proc = subprocess.Popen(
            [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba", "-s", f"{width}x{height}", "-r", str(fps),
             "-i", "-", "-c:v", "libx264", "-pix_fmt", "yuv420p", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", str(path)],
            stdin=subprocess.PIPE, stderr=subprocess.PIPE)

        self.broken = False

    def write(self, rgba):
        if not self.broken:
            try:
                self.proc.stdin.write(rgba.tobytes())
            except BrokenPipeError:  # ffmpeg stopped (its error is read by close)
                self.broken = True

    def close(self) -> str | None:
        """None when the MP4 is written, else ffmpeg's complaint (the partial file removed)."""
        try:
            self.proc.stdin.close()
        except BrokenPipeError:
            self.broken = True
        err = self.proc.stderr.read().decode(errors="replace").strip()
        if self.proc.wait() == 0 and not self.broken:
            return None
        self.path.unlink(missing_ok=True)
        return f"ffmpeg exited with {self.proc.returncode}" + (f": {err.splitlines()[-1]}" if err else "")


class _Scene:
    """The figure and its moving artists; :meth:`update` sets them to frame k, :meth:`artists` lists them to draw."""

    def __init__(self, plt, results, scenario, times, events):
        self.names = [v.name for v in scenario.vehicles]
        self.times = times
        n_f = len(times)
        self.trail_t = np.linspace(times[0], times[-1], (n_f - 1) * TRAIL_OVERSAMPLE + 1)
        self.x, self.y, self.psi = sample_fleet(results, self.names, times)
        self.tx, self.ty, _ = sample_fleet(results, self.names, self.trail_t)
        self.links = formation_links(scenario)
        self.packets = flights(events)
        self.label, err = error_strip(results, scenario)
        self.err = np.interp(times, results.time, err)
        colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        self.colours = [colours[k % len(colours)] for k in range(len(self.names))]
        self.fig = plt.figure(figsize=FIGSIZE, dpi=DPI)
        grid = self.fig.add_gridspec(2, 1, height_ratios=(4.2, 1.0), hspace=0.32, left=0.11, right=0.97, top=0.93, bottom=0.09)
        self.ax = self.fig.add_subplot(grid[0])
        self.strip = self.fig.add_subplot(grid[1])
        self._map(plt, results, scenario)
        self._strip()

    def _map(self, plt, results, scenario):
        from matplotlib.collections import LineCollection, PolyCollection

        ax = self.ax
        xs, ys = [self.tx.ravel(), self.x.ravel()], [self.ty.ravel(), self.y.ravel()]
        for k, v in enumerate(scenario.vehicles):
            px, py = path_points(v, results)
            ax.plot(px, py, color=self.colours[k], lw=0.8, ls=(0, (4, 3)), alpha=0.6)
            xs.append(px)
            ys.append(py)
        xs, ys = np.concatenate(xs), np.concatenate(ys)
        extent = max(float(np.ptp(xs)), float(np.ptp(ys)), 1.0)
        pad = (0.04 + MARKER_SHARE) * extent  # a triangle at the edge stays whole
        ax.set_xlim(xs.min() - pad, xs.max() + pad)
        ax.set_ylim(ys.min() - pad, ys.max() + pad)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x [m]", fontsize=8)
        ax.set_ylabel("y [m]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.25)
        ax.set_title(f"{scenario.name}: {len(self.names)} vehicle(s)", fontsize=9)
        self.length = MARKER_SHARE * extent
        self.trails = [ax.plot([], [], color=c, lw=1.4, animated=True)[0] for c in self.colours]
        self.formation = LineCollection([], colors="0.45", linewidths=1.0, animated=True)
        self.in_air = LineCollection([], linewidths=2.4, animated=True)
        self.hulls = PolyCollection([], facecolors=self.colours, edgecolors="k", linewidths=0.6, animated=True, zorder=5)
        for art in (self.formation, self.in_air, self.hulls):
            ax.add_collection(art)
        self.clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, ha="left", va="top", fontsize=9, animated=True,
                             bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none"})
        self.current = None
        if scenario.current is not None and not scenario.current.still and f"{self.names[0]}.Vc_x" in results.names:
            t = results.time
            self.cu = np.column_stack([np.interp(self.times, t, results.column(f"{n}.Vc_x")) for n in self.names])
            self.cv = np.column_stack([np.interp(self.times, t, results.column(f"{n}.Vc_y")) for n in self.names])
            peak = float(np.max(np.hypot(self.cu, self.cv)))
            if peak > 0.0:
                self.current = ax.quiver(self.x[0], self.y[0], self.cu[0], self.cv[0], color=CURRENT_COLOUR, angles="xy", scale_units="xy",
                                         scale=peak / (ARROW_SHARE * extent), width=0.009, animated=True, zorder=4)
                ax.text(0.02, 0.03, f"current (cyan), up to {peak:.2f} m/s", transform=ax.transAxes, ha="left", va="bottom", fontsize=7)
        if self.packets:
            ax.text(0.98, 0.03, "packets in flight: green delivered, magenta lost", transform=ax.transAxes, ha="right", va="bottom", fontsize=7)

    def _strip(self):
        from matplotlib.ticker import NullFormatter

        s = self.strip
        positive = self.err[self.err > 0]
        top = float(positive.max()) if positive.size else 1.0
        s.set_yscale("log")
        s.set_ylim(max(float(positive.min()) if positive.size else 1e-6, top * 1e-8) / 2, top * 2)
        s.set_xlim(self.times[0], self.times[-1])
        s.set_xlabel("t [s]", fontsize=8)
        s.set_title(self.label, fontsize=8, loc="left")
        s.tick_params(which="both", labelsize=7)
        s.yaxis.set_minor_formatter(NullFormatter())
        s.grid(True, alpha=0.25, which="major")
        self.err_line, = s.plot([], [], color="k", lw=1.2, animated=True)
        self.err_dot, = s.plot([], [], "o", color="tab:red", ms=4, animated=True)

    def artists(self):
        arts = [self.formation, *self.trails, self.in_air, self.hulls, self.clock, self.err_line, self.err_dot]
        return arts + ([self.current] if self.current is not None else [])

    def update(self, k: int) -> None:
        t = float(self.times[k])
        x, y = self.x[k], self.y[k]
        end = k * TRAIL_OVERSAMPLE + 1
        for i, line in enumerate(self.trails):
            line.set_data(self.tx[:end, i], self.ty[:end, i])
        self.hulls.set_verts(triangles(x, y, self.psi[k], self.length))
        self.formation.set_segments([[(x[i], y[i]), (x[j], y[j])] for i, j, on, off in self.links if on <= t < off])
        flying = in_flight(self.packets, t)
        self.in_air.set_segments([[(x[f.sender], y[f.sender]), (x[f.receiver], y[f.receiver])] for f in flying])
        self.in_air.set_color([PACKET_COLOURS.get(f.outcome, PACKET_COLOURS["lost_channel"]) for f in flying])
        if self.current is not None:
            self.current.set_offsets(np.column_stack([x, y]))
            self.current.set_UVC(self.cu[k], self.cv[k])
        self.clock.set_text(f"t = {t:.1f} s")
        self.err_line.set_data(self.times[: k + 1], self.err[: k + 1])
        self.err_dot.set_data([t], [self.err[k]])


def _palette(Image, first, colours):
    """One palette for every frame: the colours of the first frame (every path, vehicle and label in it) and of what appears later."""
    from matplotlib.colors import to_rgb

    later = [to_rgb(c) for c in (*colours, *PACKET_COLOURS.values(), CURRENT_COLOUR, "tab:red", "k")]
    swatch = np.repeat(np.repeat((np.array(later) * 255).astype(np.uint8)[None], 16, axis=0), 16, axis=1)
    sample = Image.new("RGB", (max(first.width, swatch.shape[1]), first.height + 16), "white")
    sample.paste(first, (0, 0))
    sample.paste(Image.fromarray(swatch), (0, first.height))
    return sample.quantize(colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)


def animate_run(results, scenario, out_dir, events=None, duration: float = DURATION_S, fps: int = FPS, mp4: bool = True,
                problems: list | None = None) -> list:
    """Write ``fleet.gif`` (and ``fleet.mp4`` when ffmpeg is found) into ``out_dir``; returns the paths written.

    ``results``: anything with ``time``, ``names`` and ``column(name)`` (in-memory
    Results, a :class:`auvsync_orchestrator.results.RunView`); ``events``: the packet log
    (None: from ``results`` or its folder, see :func:`auvsync_orchestrator.results.figures.network.read_events`).
    ``mp4``: False writes no MP4 even with ffmpeg.  When ffmpeg fails, the MP4 is
    left out and a line saying why is appended to ``problems`` (when given).
    """
    from PIL import Image

    from .network import read_events

    plt = _pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    n_frames = max(2, int(round(duration * fps)))
    times = np.linspace(float(results.time[0]), float(results.time[-1]), n_frames)
    scene = _Scene(plt, results, scenario, times, read_events(results) if events is None else events)
    ffmpeg = _ffmpeg() if mp4 else None
    movie = None
    try:
        canvas = scene.fig.canvas
        canvas.draw()
        background = canvas.copy_from_bbox(scene.fig.bbox)
        width, height = canvas.get_width_height()
        if ffmpeg:
            movie = _Mp4(ffmpeg, out_dir / MP4_NAME, width, height, fps)
        frames, palette = [], None
        for k in range(n_frames):
            canvas.restore_region(background)
            scene.update(k)
            for art in scene.artists():
                art.axes.draw_artist(art)
            rgba = np.asarray(canvas.buffer_rgba())
            if movie is not None:
                movie.write(rgba)
            image = Image.fromarray(rgba[..., :3])
            if palette is None:
                palette = _palette(Image, image, scene.colours)
            frames.append(image.quantize(palette=palette, dither=Image.Dither.NONE))
    finally:
        plt.close(scene.fig)
    gif = out_dir / GIF_NAME
    frames[0].save(gif, save_all=True, append_images=frames[1:], duration=int(round(1000 / fps)), loop=0)
    written = [gif]
    if movie is not None:
        failed = movie.close()
        if failed is None:
            written.append(movie.path)
        elif problems is not None:
            problems.append(f"{MP4_NAME} not written: {failed}")
    return written
