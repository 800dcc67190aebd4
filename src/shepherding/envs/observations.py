"""Observation kinds, chosen by name (docs/environments.md#observations).

- ``features`` (M, F) float32, fixed size whatever N: per dog its position and velocity, the flock centre, the
  furthest sheep, the goal, the goal seen from the flock centre, the flock's spread and the fraction in the
  goal, the ``k_nearest`` sheep and the other dogs, each relative to the dog and normalised to the field.
- ``positions`` (N + M + 1, 4) float32: every sheep, every dog and the goal (for a fixed N).
- ``grid`` (H, W, 4) uint8: a top-down image with channels sheep, dogs, obstacles and goal.

An :class:`Observation` computes the kind for the whole batch of a :class:`~shepherding.envs.core.HerdingCore`
in one kernel call; the environments cut it per dog or per environment.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from shepherding.engine import observe
from shepherding.envs.core import HerdingCore
from shepherding.params import check_choice, check_integer

KINDS = ("features", "positions", "grid")
MAX_K = 64
MAX_GRID = 512


@dataclass(frozen=True)
class Observation:
    """One observation kind with its settings: ``kind`` (``features``, ``positions`` or ``grid``),
    ``k_nearest`` (features: how many nearest sheep, default 5) and ``grid_size`` (grid: H = W, default 64)."""

    kind: str = "features"
    k_nearest: int = 5
    grid_size: int = 64

    def __post_init__(self) -> None:
        check_choice("observation", self.kind, KINDS)
        object.__setattr__(self, "k_nearest", check_integer("k_nearest", self.k_nearest, 1, MAX_K))
        object.__setattr__(self, "grid_size", check_integer("grid_size", self.grid_size, 4, MAX_GRID))

    @property
    def per_dog(self) -> bool:
        """Whether each dog sees its own row (features) or every dog sees the same (positions, grid)."""
        return self.kind == "features"

    def shape(self, core: HerdingCore) -> tuple[int, ...]:
        """The shape of one environment's observation (features: one dog's row is ``shape[1:]``)."""
        if self.kind == "features":
            return (core.n_dogs, observe.feature_size(self.k_nearest, core.n_dogs))
        if self.kind == "positions":
            return (core.n_sheep + core.n_dogs + 1, 4)
        return (self.grid_size, self.grid_size, observe.N_CHANNELS)

    @property
    def dtype(self) -> Any:
        return np.uint8 if self.kind == "grid" else np.float32

    @property
    def bounds(self) -> tuple[float, float]:
        return (0, 255) if self.kind == "grid" else (-1.0, 1.0)

    def compute(self, core: HerdingCore, out: np.ndarray | None = None) -> np.ndarray:
        """The batch's observations, (B, *shape), into ``out`` if given."""
        if out is None:
            out = np.zeros((core.num_envs, *self.shape(core)), dtype=self.dtype)
        with core.using_threads():
            self._compute(core, out)
        return out

    def _compute(self, core: HerdingCore, out: np.ndarray) -> None:
        gx, gy = core.goal
        if self.kind == "features":
            observe.features(core.x, core.y, core.bx, core.by, core.prev_bx, core.prev_by, core.size,
                             core.dog_speed, gx, gy, core.goal_radius, self.k_nearest, out)  # fmt: skip
        elif self.kind == "positions":
            observe.positions(core.x, core.y, core.vx, core.vy, core.bx, core.by, core.prev_bx, core.prev_by,
                              core.size, core.dog_speed, gx, gy, core.goal_radius, out)  # fmt: skip
        else:
            observe.grid(core.x, core.y, core.bx, core.by, core.ox, core.oy, core.size, gx, gy, core.goal_radius, out)


def observation(kind: Any = "features", **options: Any) -> Observation:
    """An :class:`Observation` from a name (with ``k_nearest``/``grid_size``) or an instance."""
    if isinstance(kind, Observation):
        if options:
            raise ValueError(f"observation: give either an Observation or options, not both ({sorted(options)})")
        return kind
    if not isinstance(kind, str):
        raise ValueError(f"observation must be one of {', '.join(KINDS)}, got {kind!r}")
    return Observation(kind, **{k: v for k, v in options.items() if v is not None})
