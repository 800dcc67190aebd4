"""The live simulator in headless Chromium: a clean console, start/step, a live change of the speed ratio, an
obstacle the flock avoids, dragging the goal, driving a dog with the keyboard, a malformed message, downloads."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from shepherding import Scenario
from shepherding.results import Trajectory

from serve_helpers import running_server

pytest.importorskip("starlette")
pytest.importorskip("uvicorn")

# Each frame the page receives, kept in the page: step, dogs, sheep, obstacles seen, goal.
RECORD = """() => { window.__frames = [];
  live.listeners.push((f) => window.__frames.push({ step: f.step, dogs: Array.from(f.dogs), sheep: Array.from(f.sheep),
    k: live.obstacles.length / 2, goal: [f.goalX, f.goalY], running: f.running, controlled: f.controlled })); }"""


@pytest.fixture(scope="module")
def server():
    # 50 sheep, a long cap: no run ends while a test watches it
    with running_server(Scenario(n_sheep=50, max_steps=20_000)) as (url, _):
        yield url


def open_live(browser_page, url):
    page = browser_page.page
    page.goto(url)
    page.wait_for_function("window.live !== undefined && live.frame !== null && live.config !== null")
    page.evaluate(RECORD)
    return page


def frames(page):
    return page.evaluate("window.__frames")


def send(page, message):
    page.evaluate("(m) => live.send(m)", message)


def set_control(page, name, value):
    box = page.locator(f'[data-name="{name}"]')
    box.fill(str(value))
    box.dispatch_event("change")


def wait_config(page, name, value):
    page.wait_for_function(f"live.config.values[{name!r}] === {value!r}")


def test_page_loads_starts_and_steps(browser_page, server):
    url = server
    page = open_live(browser_page, url)
    assert page.evaluate("live.frame.step") == 0
    page.click("#stepOnce")
    page.wait_for_function("live.frame.step === 1")
    page.click("#run")
    page.wait_for_function("live.frame.step >= 30", timeout=15_000)
    assert page.text_content("#run") == "pause"
    page.click("#run")
    page.wait_for_function("!live.frame.running")
    step = page.evaluate("live.frame.step")
    assert page.text_content("#stepLabel") == f"step {step} / 20000"
    assert "in goal" in page.text_content("#status")
    assert page.evaluate("live.framesDrawn") > 5
    browser_page.screenshot("serve-running.png")
    assert browser_page.errors == []


# How many of the recorded frames follow the one before by a single step, from a given step on: a busy machine
# drops frames (the page draws the newest), so a test waits for enough of them rather than for a step count.
SINGLE_STEPS = """(from) => { const f = window.__frames; let n = 0;
  for (let i = 1; i < f.length; i++) if (f[i].step === f[i - 1].step + 1 && f[i - 1].step >= from) n++;
  return n; }"""


def wait_single_steps(page, after_step, count, min_step=0):
    page.wait_for_function(
        f"live.frame.step >= {min_step} && ({SINGLE_STEPS})({after_step}) >= {count}", timeout=60_000
    )


def dog_step_lengths(recorded, after_step=-1):
    """Lengths of the dogs' single steps (consecutive frames one step apart), after a given step."""
    out = []
    for a, b in itertools.pairwise(recorded):
        if b["step"] == a["step"] + 1 and a["step"] >= after_step:
            d = np.asarray(b["dogs"]) - np.asarray(a["dogs"])
            out.extend(np.hypot(d[0::2], d[1::2]))
    return np.asarray(out)


def test_raising_the_speed_ratio_mid_run_lengthens_the_dogs_steps(browser_page, server):
    """With the dog's step clipped to S_beta (``switches.dog_step_clip``, and no circular path, which otherwise
    puts the dog back on its circle in steps longer than S_beta), and the goal far off so the run lasts."""
    url = server
    page = open_live(browser_page, url)
    clip = {"switches.dog_step_clip": True, "switches.circular_path": False, "arena.goal_y": 100}
    send(page, {"type": "set", "changes": clip})
    page.wait_for_function("live.config.values['switches.dog_step_clip'] === true")
    set_control(page, "speed_ratio", 1)  # through the page's own input
    wait_config(page, "speed_ratio", 1)
    page.select_option("#speed", "60")
    page.click("#run")
    wait_single_steps(page, 0, 25, min_step=50)  # the slow steps below leave out the last few before the change
    set_control(page, "speed_ratio", 3)
    wait_config(page, "speed_ratio", 3)
    changed_at = page.evaluate("live.frame.step")  # the change applies from the next step the server takes
    wait_single_steps(page, changed_at, 20, min_step=changed_at + 40)
    send(page, {"type": "pause"})
    recorded = frames(page)
    slow = dog_step_lengths([f for f in recorded if f["step"] < changed_at - 2])
    fast = dog_step_lengths([f for f in recorded if f["step"] >= changed_at])
    assert len(slow) >= 20 and len(fast) >= 20, (len(slow), len(fast))
    assert slow.max() <= 1.0 + 1e-4  # S_beta = 1 S_pi
    assert np.median(fast) > 2.5 and fast.max() <= 3.0 + 1e-4, fast  # S_beta = 3 S_pi
    assert np.median(fast[:5]) > 2.0  # from the next frames on
    assert "speed_ratio=3" in page.text_content("#log")
    assert browser_page.errors == []


def near(sheep, point, radius):
    s = np.asarray(sheep).reshape(-1, 2)
    return int((np.hypot(s[:, 0] - point[0], s[:, 1] - point[1]) < radius).sum())


def test_a_click_adds_an_obstacle_that_the_sheep_avoid(browser_page, server):
    """The same seed twice, 10 steps: without and with an obstacle clicked onto the flock's centre. The sheep
    keep R^a_pi_o = 5 from an obstacle's centre; without it, most of the flock is still within 4 of the point."""
    url = server
    page = open_live(browser_page, url)
    send(page, {"type": "reset", "seed": "0"})
    page.wait_for_function("live.frame.step === 0 && live.config.seed === '0'")
    centre = page.evaluate("[live.frame.centreX, live.frame.centreY]")
    send(page, {"type": "step", "count": 10})
    page.wait_for_function("live.frame.step === 10")
    without = near(page.evaluate("Array.from(live.frame.sheep)"), centre, 4.0)

    send(page, {"type": "reset", "seed": "0"})
    page.wait_for_function("live.frame.step === 0")
    x, y = page.evaluate(f"live.fieldToClient({centre[0]}, {centre[1]})")
    page.mouse.click(x, y)
    page.wait_for_function("live.obstacles.length === 2 || live.errors.length > 0")
    assert page.evaluate("live.errors") == []
    placed = page.evaluate("Array.from(live.obstacles)")
    assert math.dist(placed, centre) < 0.3  # where the click was
    send(page, {"type": "step", "count": 10})
    page.wait_for_function("live.frame.step === 10")
    sheep = np.asarray(page.evaluate("Array.from(live.frame.sheep)")).reshape(-1, 2)
    assert without >= 25, without  # the flock is still there without the obstacle ...
    assert near(sheep, placed, 4.0) == 0  # ... and has left the obstacle's surroundings with it
    browser_page.screenshot("serve-obstacle.png")
    page.mouse.click(x, y)  # clicking it again removes it
    page.wait_for_function("live.obstacles.length === 0")
    assert browser_page.errors == []


def test_dragging_the_goal_moves_it(browser_page, server):
    url = server
    page = open_live(browser_page, url)
    gx, gy = page.evaluate("[live.frame.goalX, live.frame.goalY]")
    x0, y0 = page.evaluate(f"live.fieldToClient({gx}, {gy})")
    x1, y1 = page.evaluate("live.fieldToClient(40, 35)")
    page.mouse.move(x0, y0)
    page.mouse.down()
    for k in range(1, 11):
        page.mouse.move(x0 + (x1 - x0) * k / 10, y0 + (y1 - y0) * k / 10)
    page.mouse.up()
    page.wait_for_function("Math.abs(live.frame.goalX - 40) < 0.3 && Math.abs(live.frame.goalY - 35) < 0.3")
    assert abs(page.evaluate("live.config.values['arena.goal_x']") - 40) < 0.3
    assert browser_page.errors == []


def take_over_the_first_dog(browser_page, url, seed):
    """A fresh page, reset to ``seed``, with dog 1 taken over through the page's select box."""
    page = open_live(browser_page, url)
    send(page, {"type": "reset", "seed": str(seed)})
    page.wait_for_function(f"live.frame.step === 0 && live.config.seed === '{seed}'")
    page.select_option("#dog", "0")
    page.wait_for_function("live.config.controlled === 0 && live.frame.controlled === 0")
    return page


def test_keyboard_drives_the_taken_over_dog(browser_page, server):
    page = take_over_the_first_dog(browser_page, server, 1)
    start = page.evaluate("Array.from(live.frame.dogs)")
    page.locator("#field").focus()
    page.keyboard.down("ArrowRight")
    send(page, {"type": "step", "count": 10})
    page.wait_for_function("live.frame.step === 10")
    page.keyboard.up("ArrowRight")
    moved = page.evaluate("Array.from(live.frame.dogs)")
    s_beta = page.evaluate("live.config.dogSpeed")
    assert moved[0] - start[0] == pytest.approx(10 * s_beta, abs=1e-3)  # due east at S_beta, exactly
    assert moved[1] == pytest.approx(start[1], abs=1e-3)
    assert page.evaluate("live.frame.modes[0]") == -1  # drawn as 'external'
    send(page, {"type": "step", "count": 5})  # keys released: the dog stands
    page.wait_for_function("live.frame.step === 15")
    assert page.evaluate("Array.from(live.frame.dogs)") == pytest.approx(moved, abs=1e-4)
    browser_page.screenshot("serve-keyboard.png")
    assert browser_page.errors == []


def test_the_mouse_steers_the_taken_over_dog_to_the_pointer(browser_page, server):
    page = take_over_the_first_dog(browser_page, server, 2)
    page.check("#toolSteer")
    x, y = page.evaluate("live.fieldToClient(40, 30)")
    page.mouse.move(x, y)
    page.mouse.down()
    send(page, {"type": "step", "count": 40})  # far more steps than the walk takes at S_beta
    page.wait_for_function("live.frame.step === 40")
    page.mouse.up()
    dog = page.evaluate("Array.from(live.frame.dogs)")
    assert math.dist(dog, (40, 30)) < 0.2  # it walked to the pointer and stopped there
    assert browser_page.errors == []


def test_malformed_messages_get_an_error_and_the_session_goes_on(browser_page, server):
    url = server
    page = open_live(browser_page, url)
    page.evaluate("live.socket.send('{not json')")
    page.wait_for_function("live.errors.length === 1")
    assert page.is_visible("#error") and "not JSON" in page.text_content("#error")
    for bad in ({"type": "warp"}, {"type": "set", "changes": {"speed_ratio": -1}},
                {"type": "obstacle", "action": "add", "x": "a", "y": 1}, {"type": "step", "count": 1e9}):  # fmt: skip
        send(page, bad)
    page.wait_for_function("live.errors.length === 5")
    errors = page.evaluate("live.errors")
    assert "unknown message type 'warp'" in errors[1] and "speed_ratio" in errors[2] and "'x'" in errors[3]
    page.evaluate("live.socket.send(new Uint8Array([1, 2, 3]))")
    page.wait_for_function("live.errors.length === 6")
    step = page.evaluate("live.frame.step")
    page.click("#run")
    page.wait_for_function(f"live.frame.step >= {step + 10}", timeout=15_000)  # the session goes on
    page.click("#run")
    browser_page.screenshot("serve-error.png")
    assert browser_page.errors == []


def test_changing_n_restarts_and_downloads_hold_the_run(browser_page, server, tmp_path):
    url = server
    page = open_live(browser_page, url)
    set_control(page, "n_sheep", 30)
    page.wait_for_function("live.frame.n === 30 && live.frame.step === 0")
    send(page, {"type": "step", "count": 40})
    page.wait_for_function("live.frame.step === 40")
    with page.expect_download() as info:
        page.click("#downloadTrajectory")
    path = tmp_path / "run.parquet"
    info.value.save_as(path)
    traj = Trajectory.load(path)
    assert traj.steps == 40 and traj.sheep.shape == (41, 30, 2)
    last = np.asarray(page.evaluate("Array.from(live.frame.sheep)")).reshape(-1, 2)
    assert np.allclose(traj.sheep[-1], last, atol=1e-4)
    with page.expect_download() as info:
        page.click("#downloadReplay")
    html = tmp_path / "replay.html"
    info.value.save_as(html)
    page.goto(html.as_uri())
    page.wait_for_function("window.replay !== undefined && replay.nSteps === 40")
    assert browser_page.errors == []
