"""Animations and replays: frame geometry by hand, trajectory files, GIF/MP4 frames, the animate command."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from shepherding import Scenario, Trajectory, simulate
from shepherding.engine.world import role_name
from shepherding.viz import frames, replay_html, write_replay, write_video
from shepherding.viz.frames import (
    COLLECT_COLOUR,
    ROLE_COLOURS,
    frame_steps,
    mode_colour,
    status_text,
    summary,
    view_box,
)


@pytest.fixture(scope="module")
def run() -> Trajectory:
    """Three dogs on a split flock: collecting and driving in formation, 60 steps."""
    sc = Scenario(n_sheep=30, n_dogs=3, pattern="P6", density=0.01, dog_start="box", max_steps=60)
    return simulate(sc, [5], record=True).trajectories[0]


def hand_trajectory(**scenario_changes) -> Trajectory:
    """Two sheep and one dog over two steps, placed so every circle can be computed by hand."""
    sheep = np.array([[[10.0, 10.0], [14.0, 10.0]], [[10.0, 10.0], [10.4, 10.0]], [[25.0, 45.0], [30.0, 30.0]]])
    return Trajectory(
        sheep=sheep,
        dogs=np.array([[[20.0, 20.0]], [[21.0, 20.0]], [[22.0, 20.0]]]),
        modes=np.array([[0], [1]], dtype=np.int8),
        targets=np.array([[[16.0, 10.0]], [[12.0, 3.0]]]),
        chased=np.array([[1], [-1]], dtype=np.int32),
        obstacles=np.array([[5.0, 5.0]]),
        seed=3,
        success=False,
        steps=2,
        scenario=Scenario(n_sheep=2, max_steps=2).replace(**scenario_changes).to_dict(),
    )


def test_frame_steps_include_the_final_state():
    assert frame_steps(50, 4).tolist() == [*range(0, 49, 4), 50]
    assert frame_steps(48, 4).tolist() == list(range(0, 49, 4))
    assert frame_steps(7).tolist() == list(range(8))
    with pytest.raises(ValueError):
        frame_steps(10, 0)


def test_frames_geometry_by_hand():
    f = frames(hand_trajectory())
    r1 = 0.4 * math.sqrt(2 * 2)  # R1 = R^a sqrt(2N) = 0.8
    np.testing.assert_allclose(f.centres, [[12.0, 10.0], [10.2, 10.0], [27.5, 37.5]])
    labels = [c.label for c in f.circles]
    assert labels == ["R1", "R1+R2", "outer"]
    np.testing.assert_allclose(f.circles[0].radii, [r1] * 3)
    np.testing.assert_allclose(f.circles[1].radii, [r1 + 4] * 3)
    # outer = max(furthest sheep from Gamma, R1) + R2 + R3: 2 at t=0; 0.2 < R1 at t=1; |(2.5,7.5)| at t=2
    np.testing.assert_allclose(f.circles[2].radii, [2 + 14, r1 + 14, math.hypot(2.5, 7.5) + 14])
    # the decision taken from each state; the final state repeats the last one
    assert f.modes[:, 0].tolist() == [0, 1, 1]
    np.testing.assert_allclose(f.targets[:, 0], [[16, 10], [12, 3], [12, 3]])
    assert f.chased[:, 0].tolist() == [1, -1, -1]
    assert f.in_goal.tolist() == [0, 0, 1]  # (25,45) is 5 from the goal (25,50); (30,30) is 20.6 away
    assert [mode_colour(m) for m in (0, 1, 2, 3)] == [COLLECT_COLOUR, *ROLE_COLOURS[:3]]
    assert [status_text(f, i) for i in range(3)] == ["in goal 0/2", "in goal 0/2", "failed: 1/2 in goal"]

    assert f.view == (-2.0, 52.0, -2.0, 62.0)  # the field and the goal disc, which reaches y = 60

    fixed = frames(hand_trajectory(**{"switches.outer_circle": "fixed"}))
    np.testing.assert_allclose(fixed.circles[2].radii, [r1 + 14] * 3)  # R1 + R2 + R3
    strombom = frames(hand_trajectory(model="strombom"))
    assert [c.label for c in strombom.circles] == ["f(N)", "drive offset"]
    np.testing.assert_allclose([c.radii[0] for c in strombom.circles], [2 * 2 ** (2 / 3), 2 * math.sqrt(2)])


def test_view_follows_the_flock_out_of_the_field():
    sheep = np.zeros((2, 3, 2)) + 25
    sheep[1, 0] = (-10.0, 5.0)
    assert view_box(sheep, np.zeros((2, 1, 2)) + 25, 50.0, (25.0, 50.0), 10.0)[0] == -12.0
    sheep[1, 0] = (-300.0, 5.0)  # one lost sheep: at most one field width beyond the field
    assert view_box(sheep, np.zeros((2, 1, 2)) + 25, 50.0, (25.0, 50.0), 10.0)[0] == -52.0


def test_frames_every_and_summary(run):
    f = frames(run, every=7)
    assert f.steps.tolist() == frame_steps(run.steps, 7).tolist()
    np.testing.assert_allclose(f.centres, run.sheep[f.steps].mean(axis=1))
    s = summary(run)
    assert (s["N"], s["M"], s["pattern"], s["seed"], s["steps"]) == (30, 3, "P6", 5, run.steps)
    assert s["collect steps"] + s["drive steps"] == run.steps * 3
    assert s["collect steps"] == int((run.modes == 0).sum()) and s["drive steps"] > 0 and s["collect steps"] > 0


@pytest.mark.parametrize("suffix", [".npz", ".parquet"])
def test_trajectory_round_trip(run, tmp_path, suffix):
    path = run.save(tmp_path / f"run{suffix}")
    back = Trajectory.load(path)
    for name in ("sheep", "dogs", "modes", "targets", "chased", "obstacles"):
        a, b = getattr(run, name), getattr(back, name)
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b), name
    assert (back.seed, back.success, back.steps, back.scenario) == (run.seed, run.success, run.steps, run.scenario)
    assert frames(back).steps.tolist() == frames(run).steps.tolist()


def test_parquet_trajectory_is_one_row_per_frame(run, tmp_path):
    df = pd.read_parquet(run.save(tmp_path / "run.parquet"))
    assert df.t.tolist() == list(range(run.steps + 1))
    assert len(df.sheep[0]) == 30 * 2 and df["mode"].iloc[-1] is None  # nothing is decided from the last frame


def _check_frames(video: np.ndarray, expected: int) -> None:
    assert len(video) == expected
    field = video[:, 40:600, 20:520].astype(float)  # the field, left of the legend
    for frame in field:
        assert frame.std() > 10, "blank frame"
    assert np.abs(field[0] - field[-1]).mean() > 0.5, "frames do not change over time"
    assert np.abs(field[len(field) // 2] - field[len(field) // 2 + 1]).sum() > 0


def test_gif_frames(run, tmp_path):
    import imageio.v3 as iio

    path = write_video(run, tmp_path / "run.gif", fps=10, every=4)
    video = iio.imread(path, index=None)
    assert video.shape[1:3] == (640, 800)
    _check_frames(video, len(frame_steps(run.steps, 4)))


def test_mp4_frames_and_progress(run, tmp_path):
    import imageio_ffmpeg

    calls = []
    path = write_video(run, tmp_path / "run.mp4", every=3, progress=lambda done, total: calls.append((done, total)))
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    video = np.stack([np.frombuffer(b, dtype=np.uint8).reshape(h, w, 3) for b in reader])
    expected = len(frame_steps(run.steps, 3))
    assert (w, h) == (800, 640)
    _check_frames(video, expected)
    assert calls == [(i, expected) for i in range(1, expected + 1)]


def gif_durations_ms(path) -> list[int]:
    from PIL import Image

    with Image.open(path) as im:
        out = []
        for i in range(im.n_frames):
            im.seek(i)
            out.append(im.info["duration"])
    return out


@pytest.mark.parametrize(
    ("kwargs", "steps_per_second"),
    [({"every": 5}, 30), ({"every": 1}, 30), ({"every": 4, "speed": 2.0}, 60), ({"every": 4, "fps": 10}, 40)],
)
def test_gif_plays_in_real_time_unless_asked(run, tmp_path, kwargs, steps_per_second):
    """Each frame lasts `every` steps at 30 steps a second (the replay's 1x) times speed; GIF delays are whole
    centiseconds, which ffmpeg alternates so that the total stays right."""
    every = kwargs["every"]
    path = write_video(run, tmp_path / "run.gif", dpi=40, **kwargs)
    durations = gif_durations_ms(path)
    assert len(durations) == len(frame_steps(run.steps, every))
    expected = 1000 * every / steps_per_second
    assert abs(sum(durations) - expected * len(durations)) <= 10
    assert all(abs(d - expected) <= 10 for d in durations)


def test_mp4_frame_rate_follows_every_and_speed(run, tmp_path):
    import imageio_ffmpeg

    for every, speed, fps in ((5, 1.0, 6.0), (3, 2.0, 20.0)):
        path = write_video(run, tmp_path / f"run{every}.mp4", every=every, speed=speed, dpi=40)
        assert next(imageio_ffmpeg.read_frames(str(path)))["fps"] == pytest.approx(fps)


def test_video_speed_errors(run, tmp_path):
    with pytest.raises(ValueError, match="too fast for a GIF"):
        write_video(run, tmp_path / "run.gif", speed=4)  # 120 frames a second: browsers would slow it down
    with pytest.raises(ValueError, match="not both"):
        write_video(run, tmp_path / "run.mp4", fps=10, speed=2)
    with pytest.raises(ValueError, match="speed=0"):
        write_video(run, tmp_path / "run.mp4", speed=0)


def test_video_rejects_unknown_format(run, tmp_path):
    with pytest.raises(ValueError, match=r"use \.mp4 or \.gif"):
        write_video(run, tmp_path / "run.avi")


def test_replay_is_self_contained(run, tmp_path):
    page = replay_html(run, title="a <b> title")
    assert "http://" not in page and "https://" not in page
    assert "a &lt;b&gt; title" in page and "window.replay" in page
    path = write_replay(run, tmp_path / "run.html")
    assert path.read_text(encoding="utf-8") == replay_html(run)


# The animate command, as a user runs it ------------------------------------------------------------------------


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "shepherding", *args], capture_output=True, text=True, timeout=300)


def test_animate_simulates_saves_and_replays(tmp_path):
    gif, saved, page = tmp_path / "a.gif", tmp_path / "a.parquet", tmp_path / "a.html"
    out = cli("animate", "--sheep", "20", "--dogs", "2", "--max-steps", "40", "--seed", "4", "--every", "5",
              "--out", str(gif), "--save-trajectory", str(saved))  # fmt: skip
    assert out.returncode == 0, out.stderr
    traj = Trajectory.load(saved)
    expected = simulate(Scenario(n_sheep=20, n_dogs=2, max_steps=40), [4], record=True).trajectories[0]
    assert np.array_equal(traj.sheep, expected.sheep) and traj.seed == 4
    assert gif.stat().st_size > 0 and str(gif) in out.stdout
    # --every 5 keeps real time: frames of 5 steps at 30 steps a second, not a video 5 times as fast
    durations = gif_durations_ms(gif)
    assert len(durations) == len(frame_steps(traj.steps, 5)) and abs(sum(durations) - 1000 * len(durations) / 6) <= 10
    assert "6 fps (30 steps a second, 1x real time)" in out.stdout
    out = cli("animate", "--trajectory", str(saved), "--out", str(page), "--quiet")
    assert out.returncode == 0, out.stderr
    assert out.stdout == "" and page.read_text(encoding="utf-8") == replay_html(traj)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    from shepherding.experiments.spec import ExperimentSpec
    from shepherding.experiments.sweep import run_sweep

    folder = tmp_path_factory.mktemp("store") / "s"
    run_sweep(ExperimentSpec(name="anim", base={"n_sheep": 20, "max_steps": 80}, replicates=2), folder, workers=1)
    return folder


def test_animate_resimulates_a_stored_run(store, tmp_path):
    row = pd.read_parquet(store).iloc[0]
    saved = tmp_path / "r.npz"
    out = cli("animate", "--store", str(store), "--run", row.run_id[:10], "--out", str(tmp_path / "r.html"),
              "--save-trajectory", str(saved))  # fmt: skip
    assert out.returncode == 0, out.stderr
    traj = Trajectory.load(saved)
    assert (traj.seed, traj.steps, traj.success) == (int(row.seed), int(row.steps), bool(row.success))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--out", "run.avi"], "'--out'"),
        (["--out", "x.mp4", "--save-trajectory", "t.csv"], "'--save-trajectory'"),
        (["--out", "x.html", "--store", "{tmp}/nowhere", "--run", "ab"], "not a results store"),
        (["--out", "x.html", "--store", "{store}", "--run", "zzzz"], "no run 'zzzz'"),
        (["--out", "x.html", "--store", "{store}", "--run", "ab", "--trajectory", "t.npz"], "not both"),
        (["--out", "x.html", "--trajectory", "{tmp}/missing.npz"], "no such file"),
        (["--out", "x.html", "--trajectory", "t.npz", "--sheep", "20"], "--sheep does not apply"),
        (["--out", "x.html", "--every", "5"], "--every applies to .mp4 and .gif only"),
        (["--out", "x.html", "--speed", "2"], "--speed applies to .mp4 and .gif only"),
        (["--out", "x.mp4", "--speed", "2", "--fps", "10"], "not both"),
        (["--out", "x.gif", "--speed", "4"], "too fast for a GIF"),
        (["--out", "x.gif", "--speed", "0"], "'--speed'"),
    ],
)
def test_animate_bad_input_is_one_line_and_exit_2(store, tmp_path, args, message):
    args = [a.format(tmp=tmp_path, store=store) for a in args]
    out = cli("animate", *args)
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and out.stderr.startswith("shepherding: error:") and message in out.stderr


# One palette for the videos, the replay and the report's Fig. 7 -------------------------------------------------


def test_replay_draws_with_the_shared_palette(run):
    import json
    import re
    from importlib.resources import files

    from shepherding.viz import palette

    page = replay_html(run)
    data = json.loads(re.search(r'id="run-data">(.*?)</script>', page, re.S).group(1).replace("<\\/", "</"))
    assert data["palette"] == palette.as_dict()
    template = files("shepherding.viz").joinpath("replay.html").read_text(encoding="utf-8")
    script = template[template.index("<script>") :]
    assert re.findall(r"(?:fillStyle|strokeStyle) = [\"'][^;]*", script) == []  # the canvas draws with P's colours
    assert "P.goal" in script and "P.collect" in script


def test_fig7_draws_palette_colours_and_its_key_names_them(run):
    import matplotlib.colors as mc

    from shepherding.report import figures as F
    from shepherding.viz import palette

    fig = F.fig7([run, run], ["a", "b"], ncols=2)
    drawn = set()
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        drawn |= {mc.to_hex(line.get_color()) for line in ax.lines}
        for c in ax.collections:
            drawn |= {mc.to_hex(x) for x in [*c.get_facecolors(), *c.get_edgecolors()]}
        for p in ax.patches:
            drawn |= {mc.to_hex(p.get_facecolor(), keep_alpha=False), mc.to_hex(p.get_edgecolor(), keep_alpha=False)}
    used = {palette.GOAL, palette.GOAL_EDGE, palette.SHEEP_PATH, palette.SHEEP, palette.CENTRE, palette.COLLECT,
            palette.OBSTACLE, palette.ROLES[0]}  # fmt: skip
    assert used <= drawn and drawn <= set(palette.NAMES), drawn - set(palette.NAMES)
    key = F.fig7_key([run])
    assert "goal light blue" in key and "red while collecting" in key and "blue as C" in key
    for m in sorted(set(np.unique(run.modes)) - {0}):  # every formation role driven in the run, by its colour
        assert f"{palette.name(mode_colour(int(m)))} as {role_name(int(m))}" in key


def test_replay_summary_says_collect_and_drive_are_summed_over_dogs(run):
    import json
    import re

    page = replay_html(run)
    shown = json.loads(re.search(r'id="run-data">(.*?)</script>', page, re.S).group(1).replace("<\\/", "</"))["summary"]
    s = summary(run)
    for what in ("collect", "drive"):
        assert shown[f"{what} steps, sum of 3 dogs"] == s[f"{what} steps"]
        assert sum(int(v) for v in shown[f"{what} steps per dog"].split(" / ")) == s[f"{what} steps"]
    assert "collect steps" not in shown  # not without saying what it is
