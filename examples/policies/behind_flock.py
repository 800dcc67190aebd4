"""A hand-written policy, the simplest a learned one should beat: every dog heads for a point behind the flock,
away from the goal, and never collects a straggler (the `behind` strategy of examples/strategies, as a policy).

Evaluate it on a suite with ``shepherding suite run limits-v1 --policy behind-policy=examples/policies/
behind_flock.py:act --out lb``. A policy is a function of a batch of ``features`` observations (docs/environments.md
#observations): (B, F) for one dog, (B, M, F) for M dogs, returning velocity actions (B, 2) or (B, M, 2) in the
unit disc.
"""

import numpy as np

OFFSET = 6.0 / 50.0  # behind the flock centre, in field lengths (the observations are normalised to L = 50)


def act(obs: np.ndarray) -> np.ndarray:
    centre = obs[..., 4:6]  # the flock centre, relative to the dog
    to_goal = obs[..., 10:12]  # the goal relative to the flock centre
    away = -to_goal / np.maximum(np.linalg.norm(to_goal, axis=-1, keepdims=True), 1e-9)
    heading = centre + OFFSET * away  # the point behind the flock, relative to the dog
    return heading / np.maximum(np.linalg.norm(heading, axis=-1, keepdims=True), 1e-9)
