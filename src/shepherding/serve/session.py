"""One live simulation: a run on the stepping core that the page starts, pauses, steps and changes as it goes.

:class:`LiveSession` knows nothing of the web: it takes messages (dicts, validated here) and gives back frames
(bytes, :mod:`shepherding.serve.protocol`) and replies (dicts). The server (:mod:`shepherding.serve.app`)
holds one per browser tab and decides when to step and when to send.

What a change does (docs/serve.md#changes):

- parameters that keep the state's shape (speed ratio, weights, ranges, switches, the goal, the step cap)
  apply from the next step (:meth:`HerdingCore.set_scenario`);
- model, strategy, N, M, pattern, density and the start fields start the run again from its seed;
- obstacles added or removed by a click apply from the next step;
- a dog taken over follows the page's arrow keys (a velocity in the unit disc times S_beta) or walks to the
  pointer at S_beta; the other dogs keep their strategy, and the flock's random draws are the same whoever
  drives.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any

import numpy as np

from shepherding.engine.contract import StrategyError
from shepherding.engine.dispersion import dispersion_index
from shepherding.engine.rng import seed_states
from shepherding.engine.world import MODE_EXTERNAL, role_name
from shepherding.envs.core import HerdingCore, check_seed
from shepherding.limits import check_scenario
from shepherding.results import Trajectory
from shepherding.scenario import Scenario
from shepherding.serve import schema
from shepherding.serve.protocol import (
    FLAG_ENDED,
    FLAG_OBSTACLES,
    FLAG_RECORDING_FULL,
    FLAG_RUNNING,
    FLAG_SUCCESS,
    FRAME,
    InputError,
    encode_frame,
    number,
    point,
)
from shepherding.viz import palette
from shepherding.viz.frames import flock_circles

MAX_STEPS_PER_CALL = 10_000  # one 'step' message
MAX_SPEED = 1e6  # steps per second; None means as fast as it goes
MAX_FPS = 120
RECORD_LIMIT = 16_000_000  # recorded values per session (float32: 64 MB); the download ends where it stops
MESSAGE_TYPES = ("run", "pause", "step", "reset", "set", "speed", "obstacle", "goal", "control", "drive",
                 "autoreset", "ack", "config")  # fmt: skip


def check_live(scenario: Scenario) -> None:
    """The package's work limits and the live simulator's own (docs/serve.md#limits); InputError if over."""
    try:
        check_scenario(scenario)
    except ValueError as e:
        raise InputError(str(e)) from None
    for name, value, most in (
        ("n_sheep", scenario.n_sheep, schema.LIVE_MAX_SHEEP),
        ("n_dogs", scenario.n_dogs, schema.LIVE_MAX_DOGS),
        ("obstacles", scenario.n_obstacles, schema.LIVE_MAX_OBSTACLES),
        ("max_steps", scenario.max_steps, schema.LIVE_MAX_STEPS),
    ):
        if value > most:
            raise InputError(f"{name}={value:,} is over the live simulator's limit of {most:,}")


class Recorder:
    """Every step since the last reset, as a :class:`Trajectory` on demand; stops at :data:`RECORD_LIMIT`."""

    def __init__(self, core: HerdingCore) -> None:
        self.core = core
        n, m = core.n_sheep, core.n_dogs
        self.per_step = 2 * n + 6 * m
        self.sheep = [core.sheep[0].astype(np.float32)]
        self.dogs = [core.dogs[0].astype(np.float32)]
        self.last: list[np.ndarray] = []
        self.full = False

    def add(self) -> None:
        if self.full:
            return
        if (len(self.sheep) + 1) * self.per_step > RECORD_LIMIT:
            self.full = True
            return
        c = self.core
        self.sheep.append(np.stack([c.x[0], c.y[0]], axis=-1).astype(np.float32))
        self.dogs.append(np.stack([c.bx[0], c.by[0]], axis=-1).astype(np.float32))
        self.last.append(c.last[0].astype(np.float32))

    def trajectory(self, scenario: Scenario, seed: int, obstacles: np.ndarray, success: bool) -> Trajectory:
        steps = len(self.last)
        last = np.stack(self.last) if steps else np.zeros((0, self.core.n_dogs, 4), np.float32)
        return Trajectory(
            sheep=np.stack(self.sheep).astype(np.float64),
            dogs=np.stack(self.dogs).astype(np.float64),
            modes=last[..., 2].astype(np.int8),
            targets=last[..., :2].astype(np.float64),
            chased=last[..., 3].astype(np.int32),
            obstacles=np.asarray(obstacles, dtype=np.float64).reshape(-1, 2),
            seed=int(seed),
            success=bool(success) and not self.full,
            steps=steps,
            scenario=scenario.to_dict(),
        )


class LiveSession:
    """A live run: the scenario, its seed, the core (B = 1), what the page drives, and the recording.

    Args:
        scenario: the start (default: ``Scenario()``, the paper's P1 with one dog).
        seed: the run seed.
    """

    def __init__(self, scenario: Scenario | None = None, seed: int = 0) -> None:
        scenario = Scenario() if scenario is None else scenario
        check_live(scenario)
        self.scenario = scenario
        self.seed = check_seed("seed", seed)
        self.running = False
        self.steps_per_second: float | None = 30.0  # 1x, the replay's real time
        self.fps = 60
        self.autoreset = False
        self.controlled: int | None = None
        self.direction = (0.0, 0.0)
        self.target: tuple[float, float] | None = None
        self.obstacle_version = 0
        self.frame_number = 0
        self.log: list[tuple[int, str]] = []
        self._sent_obstacles = -1
        self._times: deque[tuple[float, int]] = deque(maxlen=64)
        self._total_steps = 0
        self.core = HerdingCore(scenario, 1, threads=1)
        self.reset(self.seed)

    # --- state --------------------------------------------------------------------------------------

    @property
    def step_count(self) -> int:
        return int(self.core.steps[0])

    @property
    def ended(self) -> bool:
        return bool(self.core.ended[0])

    @property
    def success(self) -> bool:
        return bool(self.core.success[0])

    @property
    def obstacles(self) -> np.ndarray:
        return self.core.obstacles[0]

    def _view_limits(self) -> tuple[float, float]:
        size = self.scenario.arena.size
        return -size, 2 * size  # clicks and the goal stay within a field's width of the field

    # --- running ------------------------------------------------------------------------------------

    def reset(self, seed: int | None = None, *, keep_obstacles: bool = False) -> None:
        """Start the run again from ``seed`` (default: the session's), optionally keeping the obstacles."""
        kept = self.obstacles.copy() if keep_obstacles else None
        if seed is not None:
            self.seed = check_seed("seed", seed)
        self.core.reset(self.seed)
        if kept is not None:
            self.core.set_obstacles(kept)
        self.obstacle_version += 1
        self.recorder = Recorder(self.core)
        _, _, disp = seed_states(self.seed)
        self._disp_state = disp.copy()
        self._disp_cache: tuple[int, float] = (-1, float("nan"))
        self.log = [(0, f"reset: seed {self.seed}")]
        self.failure = ""

    def step(self, count: int = 1) -> int:
        """Advance up to ``count`` steps (fewer if the run ends); returns the steps taken."""
        taken = 0
        core = self.core
        for _ in range(count):
            if core.ended[0]:
                if not self.autoreset:
                    self.running = False
                    break
                self.reset(self.seed + 1, keep_obstacles=False)
            if self.failure:
                self.running = False
                raise InputError(self.failure)
            try:
                if self.controlled is None:
                    core.step()
                else:
                    actions = np.zeros((1, core.n_dogs, 2))
                    actions[0, self.controlled] = self._drive_action()
                    control = np.zeros((1, core.n_dogs), dtype=bool)
                    control[0, self.controlled] = True
                    core.step(actions, control)
            except (FloatingPointError, StrategyError) as e:  # the run cannot go on; the session can
                self.running = False
                self.failure = f"the run stopped: {e}; reset to start again"
                raise InputError(self.failure) from None
            self.recorder.add()
            taken += 1
        if taken:
            self._total_steps += taken
            self._times.append((time.perf_counter(), self._total_steps))
        return taken

    def _drive_action(self) -> np.ndarray:
        """The driven dog's velocity action: the arrow keys' direction, or towards the pointer at S_beta."""
        if self.target is not None:
            j = self.controlled
            d = np.array([self.target[0] - self.core.bx[0, j], self.target[1] - self.core.by[0, j]])
            v = d / self.core.dog_speed
        else:
            v = np.array(self.direction, dtype=float)
        norm = float(np.hypot(v[0], v[1]))
        return v / norm if norm > 1.0 else v

    def measured_speed(self) -> float:
        """Steps per second over (about) the last second."""
        now = time.perf_counter()
        recent = [(t, s) for t, s in self._times if now - t <= 1.0]
        if len(recent) < 2 or recent[-1][0] <= recent[0][0]:
            return 0.0
        (t0, s0), (t1, s1) = recent[0], recent[-1]
        return (s1 - s0) / (t1 - t0)

    # --- frames -------------------------------------------------------------------------------------

    def frame(self) -> bytes:
        """The present state as a binary frame (obstacles included if the page has not seen them yet)."""
        c = self.core
        sc = self.scenario
        sheep, dogs = c.sheep[0], c.dogs[0]
        centre = sheep.mean(axis=0)
        circles = np.array([ci.radii[0] for ci in flock_circles(sc, sheep[None], centre[None])], dtype=float)
        last = c.last[0]
        modes = np.where(np.isnan(last[:, 2]), 0, last[:, 2]).astype(np.int32)
        chased = np.where(np.isnan(last[:, 3]), -1, last[:, 3]).astype(np.int32)
        send_obstacles = self._sent_obstacles != self.obstacle_version
        obstacles = self.obstacles if send_obstacles else np.zeros((0, 2))
        flags = (
            FLAG_RUNNING * self.running
            | FLAG_ENDED * self.ended
            | FLAG_SUCCESS * self.success
            | FLAG_OBSTACLES * send_obstacles
            | FLAG_RECORDING_FULL * self.recorder.full
        )
        self.frame_number += 1
        header = {
            "kind": FRAME,
            "flags": flags,
            "n_circles": len(circles),
            "frame": self.frame_number,
            "step": self.step_count,
            "n_sheep": c.n_sheep,
            "n_dogs": c.n_dogs,
            "n_obstacles": len(obstacles),
            "in_goal": int(c.in_goal[0]),
            "max_steps": c.max_steps,
            "obstacle_version": self.obstacle_version,
            "controlled": -1 if self.controlled is None else self.controlled,
            "dispersion": self._dispersion(),
            "dog_step": float(np.hypot(c.bx[0] - c.prev_bx[0], c.by[0] - c.prev_by[0]).mean()),
            "goal_x": c.goal[0],
            "goal_y": c.goal[1],
            "goal_radius": c.goal_radius,
            "centre_x": centre[0],
            "centre_y": centre[1],
            "steps_per_second": self.measured_speed(),
        }
        self._sent_obstacles = self.obstacle_version
        return encode_frame(header, circles, [sheep, dogs, last[:, :2], modes, chased, obstacles])

    def _dispersion(self) -> float:
        t = self.step_count
        if self._disp_cache[0] != t:
            d = self.scenario.dispersion
            qx = np.empty(d.n_quadrats)
            qy = np.empty(d.n_quadrats)
            value = dispersion_index(self.core.x[0], self.core.y[0], d.n_quadrats, d.quadrat_radius,
                                     self._disp_state, qx, qy)  # fmt: skip
            self._disp_cache = (t, float(value))
        return self._disp_cache[1]

    def trajectory(self) -> Trajectory:
        """Every step since the last reset; the scenario, goal and obstacles are those of now (docs/serve.md)."""
        return self.recorder.trajectory(self.scenario, self.seed, self.obstacles, self.success)

    def config(self) -> dict[str, Any]:
        """The page's picture of the session: every control and its value, and the run's settings."""
        sheep = self.core.sheep[:1]
        return {
            "type": "config",
            "controls": [c.as_json() for c in schema.controls(self.scenario)],
            "values": schema.values(self.scenario),
            "seed": str(self.seed),
            "running": self.running,
            "stepsPerSecond": self.steps_per_second,
            "fps": self.fps,
            "autoreset": self.autoreset,
            "controlled": self.controlled,
            "field": self.scenario.arena.size,
            "obstacleRadius": self.scenario.arena.obstacle_radius,
            "dogSpeed": self.core.dog_speed,
            "palette": palette.as_dict(),
            "labels": {str(m): role_name(m) for m in range(MODE_EXTERNAL, self.scenario.n_dogs + 1)},
            "circleLabels": [ci.label for ci in flock_circles(self.scenario, sheep, sheep.mean(axis=1))],
            "limits": {
                "obstacles": schema.LIVE_MAX_OBSTACLES,
                "stepsPerCall": MAX_STEPS_PER_CALL,
                "fps": MAX_FPS,
                "speed": MAX_SPEED,
            },
            "log": [{"step": s, "text": t} for s, t in self.log[-50:]],
        }

    # --- messages -----------------------------------------------------------------------------------

    def handle(self, msg: dict[str, Any]) -> list[dict[str, Any]]:
        """Carry out one message (already parsed by :func:`~shepherding.serve.protocol.parse_message`); the
        replies to send. InputError (the page shows it) if the message is malformed or cannot be done; the
        session is then unchanged."""
        kind = msg["type"]
        if kind not in MESSAGE_TYPES:
            raise InputError(f"unknown message type {kind!r}; known: {', '.join(MESSAGE_TYPES)}")
        return getattr(self, f"_on_{kind}")(msg) or []

    def _on_run(self, msg: dict[str, Any]) -> None:
        if self.failure:
            raise InputError(self.failure)
        if self.ended and not self.autoreset:
            raise InputError("the run has ended: reset to start again")
        self.running = True

    def _on_pause(self, msg: dict[str, Any]) -> None:
        self.running = False

    def _on_step(self, msg: dict[str, Any]) -> None:
        count = number(msg, "count", 1, MAX_STEPS_PER_CALL, integer=True) if "count" in msg else 1
        if self.ended and not self.autoreset:
            raise InputError("the run has ended: reset to start again")
        self.running = False
        self.step(count)

    def _on_reset(self, msg: dict[str, Any]) -> list[dict[str, Any]]:
        seed = None
        if msg.get("seed") is not None:
            s = msg["seed"]
            if isinstance(s, str) and s.strip().isdigit():
                s = int(s.strip())  # the page sends seeds as text: a JavaScript number loses digits past 2**53
            if isinstance(s, float) and s.is_integer():
                s = int(s)
            try:
                seed = check_seed("seed", s)
            except ValueError as e:
                raise InputError(str(e)) from None
        keep = msg.get("keep_obstacles", False)
        if not isinstance(keep, bool):
            raise InputError("reset: 'keep_obstacles' must be true or false")
        self.running = False
        self.reset(seed, keep_obstacles=keep)
        return [self.config()]

    def _on_set(self, msg: dict[str, Any]) -> list[dict[str, Any]]:
        changes = msg.get("changes")
        if not isinstance(changes, dict) or not changes:
            raise InputError("set: 'changes' must be an object of {name: value}")
        known = {c.name: c for c in schema.controls(self.scenario)}
        checked: dict[str, Any] = {}
        for name, value in changes.items():
            if name not in known:
                raise InputError(f"set: {name!r} is not a parameter the page can set")
            try:
                checked[name] = known[name].check(value)
            except ValueError as e:
                raise InputError(f"set: {e}") from None
        try:
            new = self.scenario.replace(**checked)
        except ValueError as e:
            raise InputError(f"set: {e}") from None
        check_live(new)
        restart = any(name in schema.RESET_FIELDS for name in checked)
        self._adopt(new, restart)
        step = self.step_count
        text = ", ".join(f"{k}={v}" for k, v in checked.items())
        self.log.append((step, f"set {text}" + (" (the run started again)" if restart else "")))
        return [self.config()]

    def _adopt(self, new: Scenario, restart: bool) -> None:
        if self.core.shape_change(new) is None:
            self.core.set_scenario(new)
        else:
            self.core = HerdingCore(new, 1, threads=1)
            self.controlled = None
        self.scenario = new
        if restart:
            self.running = False
            self.reset(self.seed)

    def _on_speed(self, msg: dict[str, Any]) -> None:
        if "steps_per_second" in msg:
            if msg["steps_per_second"] == "max":
                self.steps_per_second = None
            else:
                self.steps_per_second = number(msg, "steps_per_second", 0.1, MAX_SPEED)
        if "fps" in msg:
            self.fps = number(msg, "fps", 1, MAX_FPS, integer=True)

    def _on_obstacle(self, msg: dict[str, Any]) -> None:
        action = msg.get("action")
        if action not in ("add", "remove", "clear"):
            raise InputError("obstacle: 'action' must be 'add', 'remove' or 'clear'")
        obstacles = self.obstacles
        if action == "clear":
            new = np.zeros((0, 2))
            text = "cleared the obstacles"
        else:
            lo, hi = self._view_limits()
            x, y = number(msg, "x", lo, hi), number(msg, "y", lo, hi)
            if action == "add":
                if len(obstacles) >= schema.LIVE_MAX_OBSTACLES:
                    raise InputError(f"obstacle: the limit is {schema.LIVE_MAX_OBSTACLES:,} obstacles")
                new = np.vstack([obstacles, [[x, y]]])
                text = f"obstacle added at ({x:.1f}, {y:.1f})"
            else:
                if not len(obstacles):
                    raise InputError("obstacle: there is no obstacle to remove")
                d = np.hypot(obstacles[:, 0] - x, obstacles[:, 1] - y)
                i = int(np.argmin(d))
                reach = self.scenario.arena.obstacle_radius + 1.0
                if d[i] > reach:
                    raise InputError(f"obstacle: none within {reach:g} of ({x:.1f}, {y:.1f})")
                new = np.delete(obstacles, i, axis=0)
                text = f"obstacle removed at ({obstacles[i, 0]:.1f}, {obstacles[i, 1]:.1f})"
        self.core.set_obstacles(new)
        self.obstacle_version += 1
        self.log.append((self.step_count, text))

    def _on_goal(self, msg: dict[str, Any]) -> list[dict[str, Any]]:
        lo, hi = self._view_limits()
        x, y = number(msg, "x", lo, hi), number(msg, "y", lo, hi)
        self._adopt(self.scenario.replace(**{"arena.goal_x": x, "arena.goal_y": y}), restart=False)
        self.log.append((self.step_count, f"goal moved to ({x:.1f}, {y:.1f})"))
        return [{"type": "values", "values": {"arena.goal_x": x, "arena.goal_y": y}}]

    def _on_control(self, msg: dict[str, Any]) -> list[dict[str, Any]]:
        dog = msg.get("dog")
        if dog is None:
            self.controlled = None
        else:
            self.controlled = number(msg, "dog", 0, self.core.n_dogs - 1, integer=True)
        self.direction = (0.0, 0.0)
        self.target = None
        who = "released the dogs" if dog is None else f"took over dog {self.controlled + 1}"
        self.log.append((self.step_count, who))
        return [self.config()]

    def _on_drive(self, msg: dict[str, Any]) -> None:
        if self.controlled is None:
            raise InputError("drive: take over a dog first")
        if "direction" in msg:
            d = point(msg, "direction", -1.0, 1.0)
            self.direction = d if d is not None else (0.0, 0.0)
            self.target = None
        elif "target" in msg:
            lo, hi = self._view_limits()
            self.target = point(msg, "target", lo, hi)
            self.direction = (0.0, 0.0)
        else:
            raise InputError("drive: give 'direction' [dx, dy] or 'target' [x, y] (or null)")

    def _on_autoreset(self, msg: dict[str, Any]) -> None:
        on = msg.get("on")
        if not isinstance(on, bool):
            raise InputError("autoreset: 'on' must be true or false")
        self.autoreset = on

    def _on_ack(self, msg: dict[str, Any]) -> None:
        number(msg, "frame", 0, 2**32 - 1, integer=True)  # the server counts acknowledgements

    def _on_config(self, msg: dict[str, Any]) -> list[dict[str, Any]]:
        return [self.config()]
