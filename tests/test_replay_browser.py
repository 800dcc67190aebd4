"""The HTML replay in headless Chromium: a clean console, playing, the slider, the toggles, and its frame rate."""

from __future__ import annotations

import time

import pytest

from shepherding import Scenario, simulate
from shepherding.viz import write_replay

# Pixels of the canvas are snapshotted and compared inside the page (moving 1.7 MB of pixels out is slow).
SNAPSHOT = """() => { const c = document.getElementById("field");
  window.__snap = c.getContext("2d").getImageData(0, 0, c.width, c.height).data; }"""
CHANGED_PIXELS = """() => { const c = document.getElementById("field");
  const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data, s = window.__snap;
  let n = 0;
  for (let i = 0; i < d.length; i += 4) if (d[i] !== s[i] || d[i + 1] !== s[i + 1] || d[i + 2] !== s[i + 2]) n++;
  return n; }"""


@pytest.fixture(scope="module")
def short_replay(tmp_path_factory):
    """Three dogs, obstacles, a split flock: collecting and driving within 150 steps."""
    sc = Scenario(n_sheep=40, n_dogs=3, pattern="P6", density=0.01, dog_start="box", max_steps=150)
    traj = simulate(sc, [5], record=True).trajectories[0]
    return write_replay(traj, tmp_path_factory.mktemp("replay") / "short.html"), traj


def open_replay(browser_page, path):
    browser_page.page.goto(path.as_uri())
    browser_page.page.wait_for_function("window.replay !== undefined && window.replay.framesDrawn > 0")
    return browser_page.page


def test_replay_loads_plays_and_has_no_external_resources(browser_page, short_replay):
    path, traj = short_replay
    text = path.read_text(encoding="utf-8")
    assert "http://" not in text and "https://" not in text
    page = open_replay(browser_page, path)
    assert page.evaluate("replay.nSteps") == traj.steps
    assert page.evaluate("replay.currentStep") == 0
    page.click("#play")
    page.wait_for_function("replay.currentStep >= 10", timeout=10_000)
    page.click("#play")  # pause
    assert not page.evaluate("replay.playing")
    assert page.text_content("#stepLabel").startswith(f"step {page.evaluate('replay.currentStep')} / {traj.steps}")
    assert "seed" in page.text_content("#summary") and "collect steps" in page.text_content("#summary")
    browser_page.screenshot("replay.png")
    assert browser_page.errors == []


def test_slider_changes_the_drawn_frame(browser_page, short_replay):
    path, traj = short_replay
    page = open_replay(browser_page, path)
    page.evaluate(SNAPSHOT)
    page.locator("#step").fill(str(traj.steps // 2))
    assert page.evaluate("replay.currentStep") == traj.steps // 2
    assert page.evaluate(CHANGED_PIXELS) > 50
    assert browser_page.errors == []


@pytest.mark.parametrize("toggle", ["#showCircles", "#showTrails", "#showTargets"])
def test_toggles_change_what_is_drawn(browser_page, short_replay, toggle):
    path, traj = short_replay
    page = open_replay(browser_page, path)
    page.locator("#step").fill(str(traj.steps // 3))
    page.evaluate(SNAPSHOT)
    page.uncheck(toggle)
    assert page.evaluate(CHANGED_PIXELS) > 20
    page.check(toggle)
    assert page.evaluate(CHANGED_PIXELS) == 0  # back to the same picture
    assert browser_page.errors == []


def test_replay_of_2000_steps_frame_rate(browser_page, tmp_path):
    """2,000 steps of N = 100 (obstacles keep the flock from the goal): file size and frames drawn per second."""
    traj = simulate(Scenario(n_sheep=100, n_dogs=3, density=0.08, max_steps=2000), [0], record=True).trajectories[0]
    assert traj.steps == 2000
    path = write_replay(traj, tmp_path / "long.html")
    size_mb = path.stat().st_size / 1e6
    assert size_mb < 5
    page = open_replay(browser_page, path)
    page.click("#play")
    start_frames, start = page.evaluate("replay.framesDrawn"), time.perf_counter()
    page.wait_for_timeout(2000)
    frames, elapsed = page.evaluate("replay.framesDrawn") - start_frames, time.perf_counter() - start
    step, draw_ms = page.evaluate("replay.currentStep"), page.evaluate("replay.meanDrawMs")
    fps = frames / elapsed
    line = (
        f"replay 2000 steps N=100 M=3: {size_mb:.2f} MB, {fps:.1f} frames/s drawn while playing "
        f"(mean draw {draw_ms:.2f} ms, reached step {step})"
    )
    print(line)
    shot = browser_page.screenshot("replay_2000.png")
    (shot.parent / "replay_fps.txt").write_text(line + "\n")  # next to the screenshots, in the test output
    assert frames > 0 and step > 0
    assert browser_page.errors == []


def test_summary_shows_a_64_bit_seed_exactly(browser_page, short_replay, tmp_path):
    import dataclasses

    _, traj = short_replay
    big = dataclasses.replace(traj, seed=2**63 - 25)  # store seeds are SHA-256-derived 63-bit integers
    page = open_replay(browser_page, write_replay(big, tmp_path / "big.html"))
    assert str(2**63 - 25) in page.text_content("#summary")
    assert browser_page.errors == []
