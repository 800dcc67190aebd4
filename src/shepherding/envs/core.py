"""The stepping core: a batch of B herding environments advanced one step per call, the dogs driven from outside.

Everything that moves runs in the scenario's compiled kernel (:mod:`shepherding.kernels`): the flock
(El-Fiqi or Strömbom sheep), obstacles, the goal test, and the scenario's dog strategy for every dog that no
action drives. A step is ``run_env`` itself taken one step at a time, so with no actions (``step(None)``) a
core reproduces :func:`shepherding.simulate` run for run, bit for bit, from the same seeds
(docs/environments.md#the-stepping-core).

State is plain arrays with a batch axis (``x, y`` (B, N) sheep, ``bx, by`` (B, M) dogs, ...), as in the
kernel, and each environment's obstacle grid (``grid_*``), built from its obstacles where they change (reset,
:meth:`HerdingCore.set_obstacles`, :meth:`HerdingCore.set_scenario`) rather than at every step. The
Gymnasium and PettingZoo environments (:mod:`shepherding.envs.gym`, :mod:`shepherding.envs.parallel`) and the
live simulator are thin layers over it.
"""

from __future__ import annotations

import contextlib
import numbers
from collections.abc import Iterator, Sequence
from typing import Any

import numba
import numpy as np

from shepherding.engine.contract import StrategyError
from shepherding.engine.grid import grid_cells, store_grids
from shepherding.engine.observe import goal_distance
from shepherding.engine.world import ACTION_TARGET, ACTION_VELOCITY, ACTION_WAYPOINT, W_CELL, WI_DEVERY
from shepherding.kernels import pack, prepare
from shepherding.limits import MAX_COORDINATE, MAX_SEED, MAX_THREADS, check_scenario, check_work
from shepherding.params import check_choice, check_integer
from shepherding.scenario import Scenario
from shepherding.simulate import DTYPES, initial_state

ACTIONS = {"velocity": ACTION_VELOCITY, "target": ACTION_TARGET, "waypoint": ACTION_WAYPOINT}
MAX_ENVS = 1 << 20  # a hard limit: beyond it the state arrays alone pass gigabytes at N = 100
MAX_REPEAT = 10_000
SMALL_BATCH = 64  # below this many environments a core runs on one thread by default
MAX_KEPT_GRID_BYTES = 256 << 20  # kept obstacle grids' cell starts, all environments; beyond, each step builds them


def check_seed(name: str, seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or not 0 <= seed <= MAX_SEED:
        raise ValueError(f"{name}={seed!r} is not a seed: seeds are integers in [0, 2**63-1]")
    return int(seed)


class HerdingCore:
    """B environments of one scenario, stepped together; the dogs follow actions or the scenario's strategy.

    Args:
        scenario: the condition (model, N, M, speed ratio, pattern, density, profile, switches, strategy, ...),
            exactly as for :func:`shepherding.simulate`; its step cap ``max_steps`` truncates an episode.
        num_envs: B.
        action: ``"velocity"`` (an action is a vector in the unit disc, times S_beta), ``"target"`` (a point
            of the field, normalised to [-1, 1], that the dog walks to at S_beta) or ``"waypoint"`` (the same
            point, which the dog heads for as the strategy's dogs head for theirs: the El-Fiqi dog's Eq. 3 and
            circular path); docs/environments.md#actions.
        dtype: the kernel's float type, ``"float64"`` (default) or ``"float32"``.
        threads: Numba threads for this core's calls (default: all cores; 1 below 64 environments, where
            waking the thread pool for every step costs more than it saves, and far more on a busy machine).
        allow_large: lift the work limits on N, M, obstacles and the step cap (shepherding.limits).

    Every environment must be :meth:`reset` (with its seed) before it is stepped. An environment that ended
    (success or its cap) stays as it is until it is reset.
    """

    def __init__(
        self,
        scenario: Scenario | None = None,
        num_envs: int = 1,
        *,
        action: str = "velocity",
        dtype: str = "float64",
        threads: int | None = None,
        allow_large: bool = False,
    ) -> None:
        scenario = Scenario() if scenario is None else scenario
        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        self.num_envs = check_integer("num_envs", num_envs, 1, MAX_ENVS)
        check_choice("action", action, tuple(ACTIONS))
        check_choice("dtype", dtype, tuple(DTYPES))
        self.threads = None if threads is None else check_integer("threads", threads, 1, MAX_THREADS)
        if self.threads is None and self.num_envs < SMALL_BATCH:
            self.threads = 1
        if not allow_large:
            check_scenario(scenario)
            check_work("seeds", self.num_envs)
        self.action = action
        self.kind = ACTIONS[action]
        self.dtype = DTYPES[dtype]
        self.module = prepare(scenario, dtype, entries=("advance_batch", "expert_batch"))
        b, n, m, k = self.num_envs, scenario.n_sheep, scenario.n_dogs, scenario.n_obstacles
        self.n_sheep, self.n_dogs, self.n_obstacles = n, m, k
        self._take_parameters(scenario)
        f = self.dtype
        self.x, self.y, self.vx, self.vy = (np.zeros((b, n), dtype=f) for _ in range(4))
        self.bx, self.by = np.zeros((b, m), dtype=f), np.zeros((b, m), dtype=f)
        self.prev_bx, self.prev_by = np.zeros((b, m), dtype=f), np.zeros((b, m), dtype=f)
        self.prev_x, self.prev_y = np.zeros((b, n), dtype=f), np.zeros((b, n), dtype=f)
        self.ox, self.oy = np.zeros((b, k), dtype=f), np.zeros((b, k), dtype=f)
        self.rng_dynamics = np.zeros((b, 4), dtype=np.uint64)
        self.rng_dispersion = np.zeros((b, 4), dtype=np.uint64)
        self.steps = np.zeros(b, dtype=np.int64)
        self.success = np.zeros(b, dtype=np.bool_)
        self.in_goal = np.zeros(b, dtype=np.int64)
        self.bad = np.full(b, -1, dtype=np.int64)
        self.collect = np.zeros((b, m), dtype=np.int64)
        self.drive = np.zeros((b, m), dtype=np.int64)
        self._disp = np.full((b, 1), np.nan)
        self.last = np.full((b, m, 4), np.nan)  # per dog: target x, y, mode, chased sheep of the last step
        self.seeds = np.full(b, -1, dtype=np.int64)  # each environment's run seed (-1: never reset)
        self.goal_distance = np.zeros(b)  # mean distance of the sheep to the goal's edge, now ...
        self.prev_goal_distance = np.zeros(b)  # ... and before the last step
        self._block = max(1, b // (8 * numba.config.NUMBA_NUM_THREADS))
        self._all_external = np.ones((b, m), dtype=np.bool_)
        self._no_external = np.zeros((b, 0), dtype=np.bool_)
        self._no_actions = np.zeros((b, 0, 2), dtype=f)
        self._new_grids()

    # --- the obstacles' grids, kept per environment -------------------------------------------------------

    def _new_grids(self) -> None:
        """Empty grids for the obstacles' current shape (B, K): each environment's is stored at its reset."""
        b, k = self.ox.shape
        self.kept_grids = True
        self.grid_origin = np.zeros((b, 2), dtype=self.dtype)
        self.grid_shape = np.zeros((b, 2), dtype=np.int64)
        self.grid_start = np.zeros((b, 1), dtype=np.int64)
        self.grid_x = np.zeros((b, k), dtype=self.dtype)
        self.grid_y = np.zeros((b, k), dtype=self.dtype)

    def _store_grids(self, idx: np.ndarray) -> None:
        """Build the obstacle grids of the environments ``idx`` from their obstacles (as ``run_env`` builds one
        per episode), widening the cell starts when one needs more cells than the others had.

        Grids are dense over their obstacles' extent: a wide field with a small obstacle range (L = 10^4, R^a_pi_o
        = 5: 4 million cells) times many environments would not fit in memory. Beyond ``MAX_KEPT_GRID_BYTES`` of
        cell starts the core keeps none, and each step builds its environment's grid, as it did before."""
        if self.grid_x.shape != self.ox.shape:
            self._new_grids()
        cells = np.ascontiguousarray(self.rows.world[:, W_CELL])
        if not self.kept_grids:  # none kept: start again from every environment's obstacles
            idx = np.arange(self.num_envs)
        idx = np.asarray(idx, dtype=np.int64)
        need = grid_cells(self.ox, self.oy, cells, idx) + 1
        if self.num_envs * max(need, self.grid_start.shape[1]) * 8 > MAX_KEPT_GRID_BYTES:
            self.kept_grids = False
            self.grid_start = np.zeros((self.num_envs, 1), dtype=np.int64)
            return
        self.kept_grids = True
        if need > self.grid_start.shape[1]:
            wider = np.zeros((self.num_envs, need), dtype=np.int64)  # a grid reads only its own cells' starts
            wider[:, : self.grid_start.shape[1]] = self.grid_start
            self.grid_start = wider
        store_grids(self.ox, self.oy, cells, idx, self.grid_origin, self.grid_shape, self.grid_start, self.grid_x,
                    self.grid_y)  # fmt: skip

    def _take_parameters(self, scenario: Scenario) -> None:
        rows = pack([scenario] * self.num_envs, self.dtype)
        rows.wint[:, WI_DEVERY] = 0  # no dispersion samples: the core has no buffer for them (own stream: no effect)
        self.rows = rows
        self.scenario = scenario
        self.size = float(scenario.arena.size)
        self.goal = (float(scenario.arena.goal[0]), float(scenario.arena.goal[1]))
        self.goal_radius = float(scenario.arena.goal_radius)
        self._goal = np.array([*self.goal, self.goal_radius], dtype=np.float64)  # for the kernel
        self.dog_speed = float(scenario.dog_speed)
        self.sheep_speed = float(scenario.sheep.speed)
        self.max_steps = int(scenario.max_steps)

    # --- changing the world between steps ---------------------------------------------------------------

    def set_scenario(self, scenario: Scenario) -> None:
        """Take ``scenario``'s parameters from the next step on, keeping every environment's state: speeds,
        weights, ranges, switches, the goal, the step cap, a strategy's parameters.

        The new scenario must keep the state's shape and the compiled kernel: the same model (flock),
        strategy, N and M (ValueError otherwise; build a new core for those). Its start fields (pattern,
        density, dog start) take effect at the next :meth:`reset`. A new step cap applies at once: an episode
        already past it ends (truncated) and is not stepped again. The goal distances are measured anew.
        """
        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        why = self.shape_change(scenario)
        if why is not None:
            raise ValueError(f"{why}; make a new HerdingCore")
        self._take_parameters(scenario)
        self._count_in_goal(np.flatnonzero(self.seeds >= 0))
        self._store_grids(np.arange(self.num_envs))  # the grid's cell is R^a_pi_o, which may have changed
        with self.using_threads():
            self._update_goal_distance()

    def shape_change(self, scenario: Scenario) -> str | None:
        """Why ``scenario`` cannot be taken by :meth:`set_scenario` (another model, strategy, N or M: another
        state shape or kernel), or None if it can."""
        old = self.scenario
        for name in ("model", "strategy", "n_sheep", "n_dogs"):
            was, now = getattr(old, name), getattr(scenario, name)
            if now != was:
                return f"{name}: {was!r} -> {now!r} changes the state's shape or the kernel"
        if scenario.dog_strategy.ref != old.dog_strategy.ref:
            return "the strategy's code changed"
        return None

    def _count_in_goal(self, idx: np.ndarray) -> None:
        gx, gy = self.goal
        inside = (self.x[idx] - gx) ** 2 + (self.y[idx] - gy) ** 2 <= self.goal_radius**2
        self.in_goal[idx] = inside.sum(axis=1)

    def set_obstacles(self, obstacles: Any) -> None:
        """Replace the obstacles from the next step on: ``obstacles`` (K, 2) for every environment, or (B, K, 2)
        one set each (K may be 0 and may differ from the scenario's count; the next :meth:`reset` of every
        environment draws the scenario's again)."""
        try:
            o = np.asarray(obstacles, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError("obstacles must be an array of numbers of shape (K, 2) or (B, K, 2)") from None
        if o.ndim == 2 and o.shape[1] == 2:
            o = np.broadcast_to(o, (self.num_envs, *o.shape))
        if o.ndim != 3 or o.shape[0] != self.num_envs or o.shape[2] != 2:
            raise ValueError(f"obstacles has shape {o.shape}; expected (K, 2) or ({self.num_envs}, K, 2)")
        if not np.isfinite(o).all():
            raise ValueError("obstacles holds a value that is not finite (NaN or infinite)")
        if np.abs(o).max(initial=0.0) > MAX_COORDINATE:
            raise ValueError(f"obstacles: coordinates must lie within +-{MAX_COORDINATE:g}")
        self.ox = np.ascontiguousarray(o[..., 0], dtype=self.dtype)
        self.oy = np.ascontiguousarray(o[..., 1], dtype=self.dtype)
        self.n_obstacles = o.shape[1]
        self._store_grids(np.arange(self.num_envs))

    # --- state, as (B, ., 2) arrays ---------------------------------------------------------------------

    @property
    def sheep(self) -> np.ndarray:
        """Sheep positions (B, N, 2), float64 (a copy)."""
        return np.stack([self.x, self.y], axis=-1).astype(np.float64)

    @property
    def dogs(self) -> np.ndarray:
        """Dog positions (B, M, 2), float64 (a copy)."""
        return np.stack([self.bx, self.by], axis=-1).astype(np.float64)

    @property
    def obstacles(self) -> np.ndarray:
        """Obstacle positions (B, K, 2), float64 (a copy)."""
        return np.stack([self.ox, self.oy], axis=-1).astype(np.float64)

    @property
    def terminated(self) -> np.ndarray:
        """(B,) bool: the episode succeeded (every sheep within the goal radius)."""
        return self.success.copy()

    @property
    def truncated(self) -> np.ndarray:
        """(B,) bool: the episode reached the step cap without success."""
        return (self.steps >= self.max_steps) & ~self.success

    @property
    def ended(self) -> np.ndarray:
        """(B,) bool: terminated or truncated (or never reset)."""
        return self.success | (self.steps >= self.max_steps) | (self.seeds < 0)

    @property
    def fraction_in_goal(self) -> np.ndarray:
        return self.in_goal / self.n_sheep

    # --- reset and step ---------------------------------------------------------------------------------

    def reset(self, seeds: int | Sequence[int] | np.ndarray, mask: Sequence[bool] | np.ndarray | None = None) -> None:
        """Start new episodes: every environment (``mask`` None) or those where ``mask`` (B,) is True, from
        ``seeds`` (one run seed per environment reset, in order; an int for a single one). The start state is
        :func:`shepherding.simulate.initial_state` of the scenario and seed, as in ``simulate``."""
        idx = self._mask_indices(mask)
        seed_list = [seeds] if isinstance(seeds, numbers.Integral) else list(np.asarray(seeds).reshape(-1))
        if len(seed_list) != len(idx):
            raise ValueError(f"seeds: {len(seed_list)} seeds for {len(idx)} environments to reset; give one each")
        seed_list = [check_seed("seeds", int(s) if isinstance(s, np.integer) else s) for s in seed_list]
        k = self.scenario.n_obstacles
        if self.ox.shape[1] != k:  # set_obstacles changed the count: every environment must start again
            if len(idx) != self.num_envs:
                raise ValueError(
                    f"the obstacles were replaced ({self.ox.shape[1]} for the scenario's {k}): reset every "
                    "environment at once, or set_obstacles() again after this reset"
                )
            self.ox = np.zeros((self.num_envs, k), dtype=self.dtype)
            self.oy = np.zeros((self.num_envs, k), dtype=self.dtype)
            self.n_obstacles = k
        for e, seed in zip(idx, seed_list, strict=True):
            sheep, dogs, obstacles, dyn, disp = initial_state(self.scenario, seed)
            self.x[e], self.y[e] = sheep[:, 0], sheep[:, 1]
            self.vx[e] = 0.0
            self.vy[e] = 0.0
            self.bx[e], self.by[e] = dogs[:, 0], dogs[:, 1]
            self.prev_bx[e], self.prev_by[e] = self.bx[e], self.by[e]
            self.prev_x[e], self.prev_y[e] = self.x[e], self.y[e]
            if self.n_obstacles:
                self.ox[e], self.oy[e] = obstacles[:, 0], obstacles[:, 1]
            self.rng_dynamics[e] = dyn
            self.rng_dispersion[e] = disp
            self.steps[e] = 0
            self.success[e] = False
            self.bad[e] = -1
            self.collect[e] = 0
            self.drive[e] = 0
            self.last[e] = np.nan
            self.seeds[e] = seed
        self._count_in_goal(idx)
        self._store_grids(idx)
        with self.using_threads():
            self._update_goal_distance()
        self.prev_goal_distance[idx] = self.goal_distance[idx]

    def _mask_indices(self, mask: Any) -> np.ndarray:
        if mask is None:
            return np.arange(self.num_envs)
        m = np.asarray(mask)
        if m.shape != (self.num_envs,) or m.dtype != np.bool_:
            raise ValueError(f"mask must be a bool array of shape ({self.num_envs},), got {m.dtype} {m.shape}")
        return np.flatnonzero(m)

    def check_actions(self, actions: Any, name: str = "actions") -> np.ndarray:
        """``actions`` as a contiguous (B, M, 2) array of the kernel's float type; ValueError naming ``name``
        for a wrong shape or a value that is not finite."""
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be an array of numbers of shape {(self.num_envs, self.n_dogs, 2)}") from None
        want = (self.num_envs, self.n_dogs, 2)
        if a.shape != want:
            raise ValueError(f"{name} has shape {a.shape}; expected {want} (environments, dogs, 2)")
        if not np.isfinite(a).all():
            bad = np.argwhere(~np.isfinite(a))[0]
            raise ValueError(f"{name} holds a value that is not finite (NaN or infinite) at index {tuple(bad)}")
        return np.ascontiguousarray(a, dtype=self.dtype)

    def step(self, actions: Any = None, control: Any = None, *, repeat: int = 1, active: Any = None) -> np.ndarray:
        """Advance every environment that has not ended (and is in ``active``, (B,) bool, if given) by
        ``repeat`` steps (fewer where an episode ends), holding the actions.

        Args:
            actions: (B, M, 2) actions of the core's kind (docs/environments.md#actions), or None: the scenario's
                strategy moves every dog.
            control: (B, M) bool, which dogs follow ``actions`` (the others follow the strategy); default all.
            repeat: steps per call (action repeat), at least 1.
            active: (B,) bool, the environments to step (default: all that have not ended).

        Returns:
            (B,) int64: the steps each environment took in this call (0 for those that had ended).
        """
        repeat = check_integer("repeat", repeat, 1, MAX_REPEAT)
        if actions is None:
            if control is not None:
                raise ValueError("control without actions: give the actions of the dogs it selects")
            acts, ctrl = self._no_actions, self._no_external
        else:
            acts = self.check_actions(actions)
            if control is None:
                ctrl = self._all_external
            else:
                ctrl = np.asarray(control)
                if ctrl.shape != (self.num_envs, self.n_dogs) or ctrl.dtype != np.bool_:
                    raise ValueError(
                        f"control must be a bool array of shape ({self.num_envs}, {self.n_dogs}), "
                        f"got {ctrl.dtype} {ctrl.shape}"
                    )
                ctrl = np.ascontiguousarray(ctrl)
        go = ~self.ended
        if active is not None:
            a = np.asarray(active)
            if a.shape != (self.num_envs,) or a.dtype != np.bool_:
                raise ValueError(f"active must be a bool array of shape ({self.num_envs},), got {a.dtype} {a.shape}")
            go &= a
        start = self.steps.copy()
        self.prev_goal_distance[:] = self.goal_distance
        with self.using_threads():
            for r in range(repeat):
                np.copyto(self.prev_bx, self.bx)
                np.copyto(self.prev_by, self.by)
                self._advance(acts, ctrl, go, keep_prev=r == 0)  # also prev_x, prev_y and the goal distances
                go &= ~self.ended
                if not go.any():
                    break
        return self.steps - start

    @contextlib.contextmanager
    def using_threads(self) -> Iterator[None]:
        """Run the enclosed kernel calls on this core's ``threads``."""
        if self.threads is None:
            yield
            return
        old = numba.get_num_threads()
        numba.set_num_threads(max(1, min(self.threads, numba.config.NUMBA_NUM_THREADS)))
        try:
            yield
        finally:
            numba.set_num_threads(old)

    def _advance(self, acts: np.ndarray, ctrl: np.ndarray, go: np.ndarray, keep_prev: bool) -> None:
        """One kernel step of the environments ``go``; with ``keep_prev`` the kernel first copies every
        environment's sheep to ``prev_x, prev_y``, and it measures the stepped ones' ``goal_distance`` after it."""
        r = self.rows
        # blocks of a few environments, handed out as threads free up: a step waits for its slowest thread,
        # so on a busy machine equal static shares would wait for the thread that lost its core
        with numba.parallel_chunksize(1):
            self.module.advance_batch(
                r.world, r.wint, r.fprm, r.fint, r.sprm, r.sint,
                self.x, self.y, self.vx, self.vy, self.bx, self.by, self.ox, self.oy,
                self.rng_dynamics, self.rng_dispersion, self.steps, self.success, self.in_goal, self.bad,
                self.collect, self.drive, self._disp, acts, ctrl, self.kind, go, self.last, self._block,
                self.kept_grids, self.grid_origin, self.grid_shape, self.grid_start, self.grid_x, self.grid_y,
                keep_prev, self.prev_x, self.prev_y, self._goal, self.goal_distance,
            )  # fmt: skip
        if (self.bad == -2).any():
            e = int(np.flatnonzero(self.bad == -2)[0])
            raise StrategyError(
                f"strategy {self.scenario.dog_strategy.name!r} raised inside the kernel (environment {e}, seed "
                f"{self.seeds[e]}, step {self.steps[e]}); run that seed with shepherding.simulate to see the error"
            )
        if (self.bad >= 0).any():
            e = int(np.flatnonzero(self.bad >= 0)[0])
            raise FloatingPointError(
                f"environment {e} (seed {self.seeds[e]}): positions turned non-finite at step {self.bad[e]}"
            )

    def _update_goal_distance(self) -> None:
        gx, gy = self.goal
        goal_distance(self.x, self.y, gx, gy, self.goal_radius, np.inf, self.goal_distance)

    # --- the strategy as an expert ----------------------------------------------------------------------

    def _expert(self) -> tuple[np.ndarray, np.ndarray]:
        b, m = self.num_envs, self.n_dogs
        nbx = np.zeros((b, m), dtype=self.dtype)
        nby = np.zeros((b, m), dtype=self.dtype)
        last = np.zeros((b, m, 4))
        r = self.rows
        with self.using_threads():
            self.module.expert_batch(
                r.world, r.fprm, r.fint, r.sprm, r.sint, self.x, self.y, self.vx, self.vy, self.bx, self.by,
                self.ox, self.oy, self.rng_dynamics, nbx, nby, last,
            )  # fmt: skip
        return np.stack([nbx, nby], axis=-1).astype(np.float64), last

    def expert_positions(self) -> np.ndarray:
        """(B, M, 2) where the scenario's strategy would move each dog in the next step (with the very random
        draws that step will make), without taking the step."""
        return self._expert()[0]

    def expert_targets(self) -> np.ndarray:
        """(B, M, 2) float64: the target P* the scenario's strategy heads each dog for in the next step."""
        return self._expert()[1][..., :2].copy()

    def expert_actions(self) -> np.ndarray:
        """(B, M, 2) float32: the strategy's next move as an action of the core's kind. A velocity action is the
        step over S_beta, scaled back into the unit disc if longer (the El-Fiqi dog can step further than S_beta
        when pushed or put back on its circular path); a target action is the position it moves to; a waypoint
        action is its target P* (both normalised, clipped to [-1, 1])."""
        if self.kind == ACTION_WAYPOINT:
            return np.clip(self.expert_targets() / self.size - 0.5, -1.0, 1.0).astype(np.float32)
        nxt = self.expert_positions()
        if self.kind == ACTION_TARGET:
            return np.clip(nxt / self.size - 0.5, -1.0, 1.0).astype(np.float32)
        v = (nxt - self.dogs) / self.dog_speed
        norm = np.linalg.norm(v, axis=-1, keepdims=True)
        return (v / np.maximum(norm, 1.0)).astype(np.float32)
