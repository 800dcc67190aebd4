"""MP4 and GIF animations of a recorded run (matplotlib Agg, frames piped to ffmpeg from imageio-ffmpeg).

Speed comes from blitting: the field, goal, obstacles and legend are drawn once, and each frame restores that
background, updates the moving artists in place and draws only them. The canvas buffer goes straight to
ffmpeg's stdin, so no frame is copied or re-encoded in Python. No display is needed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from shepherding.results import Trajectory
from shepherding.viz import palette as pal
from shepherding.viz.frames import (
    COLLECT_COLOUR,
    STEPS_PER_SECOND,
    TRAIL_STEPS,
    Frames,
    distinct_modes,
    frames,
    mode_colour,
    mode_label,
    scenario_of,
    status_text,
)

FORMATS = (".mp4", ".gif")
BASE_SIZE = (8.0, 6.4)  # inches; 800 x 640 pixels at dpi 100
CIRCLE_STYLES = ("-", "--", ":")  # R1, R1+R2, outer
GIF_MAX_FPS = 50  # a GIF frame lasts whole centiseconds, and browsers slow frames under 0.02 s to 0.1 s


def video_fps(every: int = 1, speed: float = 1.0, fps: float | None = None) -> float:
    """Frames per second that play a run at ``speed`` times real time when every ``every``-th step is drawn.

    Real time is ``STEPS_PER_SECOND`` steps a second (the HTML replay's 1x), so each frame lasts
    ``every / (STEPS_PER_SECOND * speed)`` seconds. An explicit ``fps`` overrides this (the video then plays
    ``fps * every`` steps a second), and excludes ``speed``."""
    if every < 1:
        raise ValueError(f"every={every} must be at least 1")
    if fps is not None:
        if speed != 1.0:
            raise ValueError("give fps or speed, not both: fps fixes the frame rate, speed derives it")
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps={fps} must be a positive number")
        return float(fps)
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed={speed} must be a positive number")
    return STEPS_PER_SECOND * speed / every


def _pixels(inches: float, dpi: int) -> int:
    # H.264 wants both sides a multiple of 16; rounding here avoids ffmpeg rescaling every frame
    return max(16, int(math.ceil(inches * dpi / 16) * 16))


def write_video(
    trajectory: Trajectory,
    path: str | Path,
    *,
    fps: float | None = None,
    every: int = 1,
    speed: float = 1.0,
    dpi: int = 100,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Render a recorded run to an MP4 or GIF (chosen by the suffix of ``path``).

    By default the video plays in real time, ``STEPS_PER_SECOND`` (30) steps a second like the replay's 1x,
    whatever ``every`` is: drawing every 5th step gives 6 frames a second, not a video 5 times as fast.

    Args:
        trajectory: the run, from ``simulate(..., record=True)`` or ``Trajectory.load``.
        path: output file, ``.mp4`` (H.264) or ``.gif``.
        fps: frames per second of the output, instead of the rate ``speed`` derives (see :func:`video_fps`).
        every: draw every k-th step (the final state is always drawn).
        speed: playback rate, as a multiple of real time (2 = twice as fast).
        dpi: resolution; the frame is 8 x 6.4 inches (800 x 640 pixels at dpi 100).
        progress: called as ``progress(frames_done, frames_total)`` after each frame.

    Returns:
        The path written.
    """
    import imageio_ffmpeg

    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise ValueError(f"{path}: unknown video format {path.suffix!r}; use .mp4 or .gif")
    fps = video_fps(every, speed, fps)
    if path.suffix.lower() == ".gif" and fps > GIF_MAX_FPS:
        raise ValueError(
            f"{fps:g} frames per second is too fast for a GIF (at most {GIF_MAX_FPS}: browsers slow shorter frames "
            f"to 0.1 s); draw fewer frames (every={math.ceil(every * fps / GIF_MAX_FPS)}) or write an .mp4"
        )
    f = frames(trajectory, every)
    width, height = _pixels(BASE_SIZE[0], dpi), _pixels(BASE_SIZE[1], dpi)
    painter = _Painter(f, trajectory, width, height, dpi)
    if path.suffix.lower() == ".gif":
        # one palette, from the first frame (its legend shows every dog colour of the run), so frames stream
        # through without buffering; a palette per frame would cost seven times as much
        palette = "split[a][b];[a]trim=end_frame=1,palettegen=reserve_transparent=0[p];[b][p]paletteuse=dither=none"
        options = dict(codec="gif", pix_fmt_out="pal8", quality=None, output_params=["-vf", palette])
    else:
        # crf 25 keeps thin lines clean: 2,000 frames make about 4.5 MB
        options = dict(codec="libx264", quality=5, output_params=["-preset", "veryfast"])
    writer = imageio_ffmpeg.write_frames(
        str(path), (width, height), fps=fps, pix_fmt_in="rgba", macro_block_size=16, ffmpeg_log_level="error",
        **options,
    )  # fmt: skip
    writer.send(None)  # start ffmpeg
    try:
        for i in range(f.n_frames):
            writer.send(painter.paint(i))
            if progress is not None:
                progress(i + 1, f.n_frames)
    finally:
        writer.close()
    return path


def frame_image(trajectory: Trajectory, index: int = -1, *, dpi: int = 100) -> np.ndarray:
    """One frame of a recorded run as an RGB image (H, W, 3) uint8, drawn as :func:`write_video` draws it
    (800 x 640 pixels at dpi 100): the environments' ``render()``."""
    f = frames(trajectory, 1)
    width, height = _pixels(BASE_SIZE[0], dpi), _pixels(BASE_SIZE[1], dpi)
    painter = _Painter(f, trajectory, width, height, dpi)
    i = index % f.n_frames
    rgba = np.asarray(painter.paint(i), dtype=np.uint8).reshape(height, width, 4)
    return rgba[..., :3].copy()


class _Painter:
    """A figure whose moving artists are updated in place for each frame."""

    def __init__(self, f: Frames, trajectory: Trajectory, width: int, height: int, dpi: int):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection, PatchCollection
        from matplotlib.figure import Figure
        from matplotlib.lines import Line2D
        from matplotlib.patches import Circle, Rectangle

        self.f = f
        self.paths = trajectory.dogs  # every step, for trails
        self.fig = fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, facecolor=pal.BACKGROUND)
        self.canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((0.01, 0.02, 0.66, 0.93))
        x0, x1, y0, y1 = f.view
        ax.set_xlim(x0, x1)
        ax.set_ylim(y1, y0)  # screen coordinates: +y points south, so the goal is at the bottom
        ax.set_aspect("equal")
        ax.apply_aspect()  # the box as drawn, for the label offsets below
        self.units_per_point = (x1 - x0) / (ax.get_position().width * width) * dpi / 72
        ax.set_xticks([])
        ax.set_yticks([])
        ax.add_patch(Rectangle((0, 0), f.field_size, f.field_size, facecolor=pal.FIELD, edgecolor=pal.FIELD_EDGE))
        ax.add_patch(Circle(f.goal, f.goal_radius, facecolor=pal.GOAL, edgecolor=pal.GOAL_EDGE, alpha=pal.GOAL_ALPHA))
        if len(f.obstacles):
            discs = [Circle(tuple(o), f.obstacle_radius) for o in f.obstacles]
            ax.add_collection(
                PatchCollection(discs, facecolor=pal.OBSTACLE, edgecolor=pal.OBSTACLE_EDGE, linewidth=0.5)
            )
        sc = scenario_of(trajectory)
        fig.text(
            0.01, 0.965, f"{sc.model}  N={sc.n_sheep}  M={sc.n_dogs}  ratio {sc.speed_ratio:g}  "
            f"{sc.pattern_name}  density {sc.density:g}  seed {trajectory.seed}", fontsize=10,
        )  # fmt: skip
        n_dogs = f.dogs.shape[1]

        def moving(artist):
            artist.set_animated(True)  # left out of the background; drawn per frame
            return artist

        self.circles = [
            moving(ax.add_patch(Circle((0, 0), 1, fill=False, edgecolor=pal.CIRCLE, linewidth=1, linestyle=ls)))
            for ls in CIRCLE_STYLES[: len(f.circles)]
        ]
        self.trails = moving(ax.add_collection(LineCollection([], linewidths=1.2, alpha=0.45)))
        self.aims = moving(ax.add_collection(LineCollection([], linewidths=0.8, linestyles="--", alpha=0.8)))
        self.targets = moving(ax.scatter(np.zeros(n_dogs), np.zeros(n_dogs), marker="x", s=40, linewidths=1.5))
        (self.sheep,) = ax.plot([], [], "o", color=pal.SHEEP, markersize=2.6, markeredgewidth=0)
        (self.chased,) = ax.plot([], [], "o", markerfacecolor="none", markeredgecolor=COLLECT_COLOUR, markersize=7)
        (self.centre,) = ax.plot([], [], "+", color=pal.CENTRE, markersize=11, markeredgewidth=2)
        for a in (self.sheep, self.chased, self.centre):
            moving(a)
        self.dogs = moving(ax.scatter(np.zeros(n_dogs), np.zeros(n_dogs), s=70, edgecolors=pal.DOG_EDGE, zorder=5))
        # dog ID and role as text markers: Agg caches a marker's raster, where a Text lays out glyphs every frame
        self.labels = [moving(ax.plot([], [], linestyle="", markersize=14, zorder=6)[0]) for _ in range(n_dogs)]
        self.label_text = [""] * n_dogs
        self.step_text = _PanelText(self.canvas, 0.70, 0.90, 16, "bold")
        self.status = _PanelText(self.canvas, 0.70, 0.86, 10)
        handles = [
            Line2D([], [], marker="o", linestyle="", markerfacecolor=mode_colour(m), markeredgecolor=pal.DOG_EDGE,
                   markersize=8, label=f"dog: {mode_label(m)}")
            for m in distinct_modes(f)
        ]  # fmt: skip
        handles += [
            Line2D([], [], marker="o", linestyle="", color=pal.SHEEP, markersize=4, label="sheep"),
            Line2D([], [], marker="+", linestyle="", color=pal.CENTRE, markersize=10, markeredgewidth=2, label="Γ"),
            Line2D([], [], marker="x", linestyle="", color=pal.CIRCLE, label="target"),
            Line2D([], [], marker="o", linestyle="", markerfacecolor="none", markeredgecolor=COLLECT_COLOUR,
                   markersize=7, label="chased sheep"),
        ]  # fmt: skip
        handles += [
            Line2D([], [], color=pal.CIRCLE, linestyle=ls, label=c.label)
            for c, ls in zip(f.circles, CIRCLE_STYLES, strict=False)
        ]
        fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.69, 0.82), frameon=False, fontsize=9)
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(fig.bbox)
        self.moving = [*self.circles, self.trails, self.aims, self.targets, self.sheep, self.chased, self.centre,
                       self.dogs, *self.labels]  # fmt: skip

    def paint(self, i: int) -> memoryview:
        """Draw frame i and return the canvas's RGBA buffer (valid until the next call)."""
        f = self.f
        t = int(f.steps[i])
        dogs, modes, targets = f.dogs[i], f.modes[i], f.targets[i]
        colours = [mode_colour(int(m)) for m in modes]
        cx, cy = f.centres[i]
        for patch, circle in zip(self.circles, f.circles, strict=True):
            patch.set_center((cx, cy))
            patch.set_radius(float(circle.radii[i]))
        lo = max(0, t - TRAIL_STEPS)
        self.trails.set_segments([self.paths[lo : t + 1, j] for j in range(dogs.shape[0])])
        self.trails.set_color(colours)
        self.aims.set_segments([np.stack([dogs[j], targets[j]]) for j in range(dogs.shape[0])])
        self.aims.set_color(colours)
        self.targets.set_offsets(targets)
        self.targets.set_color(colours)
        self.sheep.set_data(f.sheep[i, :, 0], f.sheep[i, :, 1])
        chased = f.chased[i][f.chased[i] >= 0]
        self.chased.set_data(f.sheep[i, chased, 0], f.sheep[i, chased, 1])
        self.centre.set_data([cx], [cy])
        self.dogs.set_offsets(dogs)
        self.dogs.set_facecolor(colours)
        for j, (label, (x, y), m, c) in enumerate(zip(self.labels, dogs, modes, colours, strict=True)):
            role = mode_label(int(m)) if m > 0 else ""
            text = f"{j + 1}\\,\\mathrm{{{role}}}" if role else f"{j + 1}"  # dog ID and formation role
            if text != self.label_text[j]:
                self.label_text[j] = text
                label.set_marker(f"${text}$")
                label.set_markersize(6 * (len(role) + 1.5) if role else 6)  # a text marker's size is its width
                label.set_color(c)
            # the marker is centred: shift it right by half its width, so it starts just beside the dog
            label.set_data([x + 1.0 + label.get_markersize() / 2 * self.units_per_point], [y - 1.3])
        self.canvas.restore_region(self.background)
        ax = self.sheep.axes
        for artist in self.moving:
            ax.draw_artist(artist)
        self.step_text.draw(f"step {t} / {f.n_steps}")
        self.status.draw(status_text(f, i))
        return self.canvas.buffer_rgba()


class _PanelText:
    """A line of text in the plain side panel, pasted from cached glyph cells of a monospace font.

    Laying out and rasterising text each frame would cost more than everything else in a frame together;
    the panel's background is uniform, so each character's cell is cut out once and pasted where it recurs."""

    def __init__(self, canvas, x: float, y: float, size: float, weight: str = "normal"):
        from matplotlib.font_manager import FontProperties

        self.canvas = canvas
        prop = FontProperties(family="DejaVu Sans Mono", size=size, weight=weight)
        self.artist = canvas.figure.text(x, y, "", fontproperties=prop, animated=True)
        renderer = canvas.get_renderer()
        width, _, _ = renderer.get_text_width_height_descent("0" * 10, prop, ismath=False)
        _, height, descent = renderer.get_text_width_height_descent("Ág|", prop, ismath=False)
        w, h = canvas.get_width_height()
        self.advance = width / 10
        self.cell_width = int(math.ceil(self.advance)) + 2  # room for bold overhang; the next cell covers it
        self.left = int(round(x * w))
        baseline = int(round(h * (1 - y)))
        self.rows = slice(max(0, baseline - int(height - descent) - 2), baseline + int(descent) + 3)
        self.cells: dict[str, np.ndarray] = {}
        self.blank: np.ndarray | None = None

    def draw(self, text: str) -> None:
        buf = np.asarray(self.canvas.buffer_rgba())
        home = (self.rows, slice(self.left, self.left + self.cell_width))
        if self.blank is None:
            self.blank = buf[home].copy()  # the panel as restored, before anything is pasted
        for ch in set(text) - self.cells.keys():
            buf[home] = self.blank
            self.artist.set_text(ch)
            self.canvas.figure.draw_artist(self.artist)
            self.cells[ch] = buf[home].copy()
        for k, ch in enumerate(text):
            x = self.left + int(round(k * self.advance))
            if x >= buf.shape[1]:
                break  # clipped at the right edge, like a Text
            cell = self.cells[ch][:, : buf.shape[1] - x]
            buf[self.rows, x : x + cell.shape[1]] = cell
