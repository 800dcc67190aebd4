"""``shepherding animate``: a run as an MP4, a GIF or an HTML replay. The command only parses and calls the API."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import click

from shepherding.options import build_scenario, scenario_options
from shepherding.viz.frames import STEPS_PER_SECOND

VIDEO_SUFFIXES = (".mp4", ".gif")
TRAJECTORY_SUFFIXES = (".npz", ".parquet")


def _suffix(path: str, allowed: tuple[str, ...], hint: str) -> str:
    suffix = Path(path).suffix.lower()
    if suffix not in allowed:
        raise click.BadParameter(f"{path!r} must end in {', '.join(allowed)}", param_hint=hint)
    return suffix


@click.command()
@scenario_options
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Run seed.")
@click.option("--out", "out", required=True, metavar="FILE", help="Output: .mp4, .gif or .html (interactive replay).")
@click.option("--every", type=click.IntRange(min=1), default=1, show_default=True,
              help="Video: draw every k-th step (and the final state); a frame then lasts k steps, "
                   "so the playback speed is kept.")  # fmt: skip
@click.option("--speed", type=click.FloatRange(min=0.0, min_open=True), default=1.0, show_default=True,
              help=f"Video playback rate: 1 = real time ({STEPS_PER_SECOND} steps a second, the replay's 1x), 4 = "
                   f"four times as fast. Each frame lasts every / ({STEPS_PER_SECOND} x speed) seconds.")  # fmt: skip
@click.option("--fps", type=click.FloatRange(min=0.0, min_open=True), default=None,
              help="Video frames per second, instead of the rate --speed derives (the video then plays "
                   "fps x every steps a second).")  # fmt: skip
@click.option("--dpi", type=click.IntRange(min=20, max=600), default=100, show_default=True,
              help="Video resolution (800 x 640 pixels at 100).")  # fmt: skip
@click.option("--store", "store_dir", default=None, metavar="DIR",
              help="Re-simulate a run of this results store (with --run).")  # fmt: skip
@click.option("--run", "run_id", default=None, metavar="RUN_ID", help="Run ID (or a unique prefix) in --store.")
@click.option("--trajectory", "trajectory_file", default=None, metavar="FILE",
              help="Replay a saved trajectory (.npz or .parquet) instead of simulating.")  # fmt: skip
@click.option("--save-trajectory", "save_file", default=None, metavar="FILE",
              help="Also save the recorded trajectory (.npz or .parquet).")  # fmt: skip
@click.option("--title", default=None, help="Heading of the HTML replay (default: the scenario and seed).")
@click.option("--quiet", is_flag=True, help="No progress bar and no summary line.")
@click.pass_context
def animate(
    ctx, seed, out, every, speed, fps, dpi, store_dir, run_id, trajectory_file, save_file, title, quiet, **scenario_kw
) -> None:
    """Animate one run: the field, flock, dogs by mode and formation role, targets and the circular-path
    circles (docs/model.md#circular-path).

    The run is simulated from the scenario options and --seed, re-simulated from a results store
    (--store DIR --run RUN_ID), or read from a saved trajectory (--trajectory FILE).
    """
    out_suffix = _suffix(out, (*VIDEO_SUFFIXES, ".html"), "'--out'")
    if not Path(out).resolve().parent.is_dir():
        raise click.BadParameter(f"the folder of {out!r} does not exist", param_hint="'--out'")
    if save_file is not None:
        _suffix(save_file, TRAJECTORY_SUFFIXES, "'--save-trajectory'")
    if (store_dir is None) != (run_id is None):
        raise click.UsageError("--store and --run go together: --store DIR --run RUN_ID")
    if trajectory_file is not None and store_dir is not None:
        raise click.UsageError("give either --trajectory or --store/--run, not both")
    video_only = [name for name in ("every", "speed", "fps", "dpi") if _from_command_line(ctx, name)]
    if out_suffix == ".html" and video_only:
        raise click.UsageError(
            f"--{video_only[0]} applies to .mp4 and .gif only; the replay holds every step and has a speed control"
        )
    if _from_command_line(ctx, "fps") and _from_command_line(ctx, "speed"):
        raise click.UsageError("give --speed or --fps, not both: --fps fixes the frame rate, --speed derives it")
    if out_suffix != ".html" and title is not None:
        raise click.UsageError("--title applies to .html replays only")
    given = [name for name in ("seed", *scenario_kw) if _from_command_line(ctx, name)]
    if given and (trajectory_file or store_dir):
        option = next(p.opts[0] for p in ctx.command.params if p.name == given[0])
        source = "--trajectory" if trajectory_file else "--store/--run"
        raise click.UsageError(f"{option} does not apply with {source}: that run's own scenario and seed are used")
    if out_suffix != ".html":
        from shepherding.viz.video import GIF_MAX_FPS, video_fps

        rate = video_fps(every, speed, fps)
        if out_suffix == ".gif" and rate > GIF_MAX_FPS:  # said before simulating, not after
            raise click.BadParameter(
                f"{rate:g} frames a second is too fast for a GIF (at most {GIF_MAX_FPS}: browsers slow shorter "
                f"frames to 0.1 s); raise --every to {math.ceil(every * rate / GIF_MAX_FPS)} or write an .mp4",
                param_hint="'--fps'" if fps else "'--speed' / '--every'",
            )

    trajectory = _trajectory(seed, store_dir, run_id, trajectory_file, scenario_kw, quiet)
    if save_file is not None:
        trajectory.save(save_file)
    started = time.perf_counter()
    if out_suffix == ".html":
        from shepherding.viz.replay import write_replay

        path = write_replay(trajectory, out, title=title)
        size = path.stat().st_size
        shown = f"{size / 1e6:.1f} MB" if size >= 1e6 else f"{size / 1e3:.0f} kB"
        detail = f"replay of {trajectory.steps} steps, {shown}"
    else:
        from shepherding.viz.video import write_video

        with _FrameProgress(quiet) as progress:
            path = write_video(trajectory, out, fps=rate, every=every, dpi=dpi, progress=progress)
        playback = f"{rate * every:g} steps a second, {rate * every / STEPS_PER_SECOND:g}x real time"
        detail = f"{progress.total} frames at {rate:.3g} fps ({playback}) in {time.perf_counter() - started:.1f} s"
    if not quiet:
        outcome = f"success at step {trajectory.steps}" if trajectory.success else f"failed at {trajectory.steps} steps"
        print(f"{path}: seed {trajectory.seed}, {outcome}; {detail}")


def _from_command_line(ctx: click.Context, name: str) -> bool:
    return ctx.get_parameter_source(name) is click.core.ParameterSource.COMMANDLINE


def _trajectory(seed, store_dir, run_id, trajectory_file, scenario_kw, quiet):
    from shepherding.results import Trajectory

    if trajectory_file is not None:
        _suffix(trajectory_file, TRAJECTORY_SUFFIXES, "'--trajectory'")
        if not Path(trajectory_file).is_file():
            raise click.BadParameter(f"no such file {trajectory_file!r}", param_hint="'--trajectory'")
        return Trajectory.load(trajectory_file)
    if store_dir is not None:
        from shepherding.experiments.store import Store, StoreError

        store = Store(store_dir)
        if not store.exists():
            raise click.BadParameter(f"{store_dir!r} is not a results store (no manifest)", param_hint="'--store'")
        try:
            spec = store.run_spec(run_id)
        except StoreError as e:
            raise click.BadParameter(str(e), param_hint="'--run'") from None
        scenario, seed = spec.scenario, spec.seed
    else:
        scenario = build_scenario(**scenario_kw)
    return _simulate_one(scenario, seed, quiet)


def _simulate_one(scenario, seed: int, quiet: bool):
    from shepherding.kernels import cached
    from shepherding.simulate import simulate

    if not cached(scenario) and not quiet:
        print("compiling the kernels (once per model and strategy, about a minute)...", file=sys.stderr)
    return simulate(scenario, [seed], record=True).trajectories[0]


class _FrameProgress:
    """A rich progress bar over the frames on a terminal (nothing elsewhere); callable as write_video's progress."""

    def __init__(self, quiet: bool):
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        console = Console(stderr=True)
        self.bar = Progress(
            TextColumn("frames"), BarColumn(), MofNCompleteColumn(), TextColumn("ETA"), TimeRemainingColumn(),
            console=console, disable=quiet or not console.is_terminal, transient=True,
        )  # fmt: skip
        self.task = None
        self.total = 0

    def __enter__(self) -> _FrameProgress:
        self.bar.start()
        return self

    def __exit__(self, *exc) -> None:
        self.bar.stop()

    def __call__(self, done: int, total: int) -> None:
        if self.task is None:
            self.task = self.bar.add_task("frames", total=total)
        self.total = total
        self.bar.update(self.task, completed=done)
