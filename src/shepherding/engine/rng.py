"""Per-run random streams: xoshiro256** in Numba, seeded from ``numpy.random.SeedSequence``.

Each environment owns its streams, so a run's draws depend only on its seed, never on the batch it
is in, its position there, or the thread that runs it.
"""

from __future__ import annotations

import numpy as np

from shepherding.engine.jit import njit

STREAMS = ("init", "dynamics", "dispersion")


def seed_states(seed: int) -> tuple[np.random.Generator, np.ndarray, np.ndarray]:
    """(init generator, dynamics state[4], dispersion state[4]) for one run seed."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed={seed!r} must be a non-negative integer")
    init, dyn, disp = np.random.SeedSequence(int(seed)).spawn(len(STREAMS))
    return (
        np.random.Generator(np.random.PCG64(init)),
        _nonzero(dyn.generate_state(4, np.uint64)),
        _nonzero(disp.generate_state(4, np.uint64)),
    )


def _nonzero(state: np.ndarray) -> np.ndarray:
    if not state.any():  # xoshiro's one forbidden state
        state[0] = 1
    return state


@njit(inline="always")
def _rotl(x, k):
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@njit(inline="always")
def next_u64(s):
    result = _rotl(s[1] * np.uint64(5), 7) * np.uint64(9)
    t = s[1] << np.uint64(17)
    s[2] ^= s[0]
    s[3] ^= s[1]
    s[1] ^= s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = _rotl(s[3], 45)
    return result


@njit(inline="always")
def uniform(s):
    """A float64 in [0, 1) with 53 random bits."""
    return np.float64(next_u64(s) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit
def fill_uniform(s, out):
    """Fill a float array (any shape, C order) with U[0,1) draws from stream ``s``."""
    flat = out.reshape(-1)
    for i in range(flat.shape[0]):
        flat[i] = uniform(s)
