"""Rendering cost of watching a run: MP4 of 2,000 steps of N = 100, the HTML replay's size and its frame rate.

The run: N = 100, M = 3, 8% obstacles (200), seed 0, so the flock never reaches the goal and the run goes to the
2,000-step cap. The MP4 (every step, 800 x 640, 30 fps) is timed ``--repeats`` times; the replay page is opened
in headless Chromium (Debian ``chromium`` with Playwright, when installed) and played for ``--seconds``.

    python benchmarks/bench_viz.py [--repeats 3] [--seconds 3] [--chromium /usr/bin/chromium]

Targets: MP4 under 60 s; HTML under 5 MB and smooth playback (the browser's 60 frames/s).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from shepherding import Scenario, simulate
from shepherding.viz import write_replay, write_video

SCENARIO = Scenario(n_sheep=100, n_dogs=3, density=0.08, max_steps=2000)


def browser_fps(page_path: Path, chromium: str, seconds: float) -> tuple[float, float]:
    """(frames drawn per second while playing, mean milliseconds per drawn frame)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(
            executable_path=chromium, headless=True, args=["--headless=new", "--no-sandbox", "--disable-gpu"]
        )
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.goto(page_path.as_uri())
            page.wait_for_function("window.replay !== undefined && window.replay.framesDrawn > 0")
            page.click("#play")
            start_frames, start = page.evaluate("replay.framesDrawn"), time.perf_counter()
            page.wait_for_timeout(seconds * 1000)
            frames = page.evaluate("replay.framesDrawn") - start_frames
            fps = frames / (time.perf_counter() - start)
            return fps, page.evaluate("replay.meanDrawMs")
        finally:
            browser.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--chromium", default=os.environ.get("SHEPHERDING_CHROMIUM", "/usr/bin/chromium"))
    args = ap.parse_args()

    traj = simulate(SCENARIO, [0], record=True).trajectories[0]
    print(f"run: N={SCENARIO.n_sheep} M={SCENARIO.n_dogs} density {SCENARIO.density:g}, {traj.steps} steps")
    with tempfile.TemporaryDirectory() as tmp:
        times = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            video = write_video(traj, Path(tmp) / "run.mp4")
            times.append(time.perf_counter() - start)
        print(
            f"MP4, {traj.steps + 1} frames: median {statistics.median(times):.1f} s over {args.repeats} "
            f"({', '.join(f'{t:.1f}' for t in times)}), {video.stat().st_size / 1e6:.1f} MB"
        )
        page = write_replay(traj, Path(tmp) / "run.html")
        print(f"HTML replay: {page.stat().st_size / 1e6:.2f} MB")
        if Path(args.chromium).exists() or shutil.which(args.chromium):
            try:
                fps, draw_ms = browser_fps(page, args.chromium, args.seconds)
            except ImportError:
                print("browser: playwright is not installed")
            else:
                print(f"browser: {fps:.1f} frames/s while playing, {draw_ms:.2f} ms per frame drawn")
        else:
            print(f"browser: no Chromium at {args.chromium}")


if __name__ == "__main__":
    main()
