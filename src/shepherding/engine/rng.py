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


class SharedStream:
    """One run's start draws as the authors' code makes them (``Switches.init_stream="shared"``).

    Their ``Simulation::init`` seeds one ``std::mt19937`` with the run's seed and passes it *by value* to the
    dog, sheep and obstacle generators, so each works on its own copy and all three read the same words from
    the first. Here the words come from the run's init generator (our engine, not theirs: the numbers differ,
    the coupling does not); every :meth:`reader` starts at word 0 of one sequence, generated on demand.
    """

    def __init__(self, gen: np.random.Generator) -> None:
        self._gen = gen
        self._words: list[int] = []

    def word(self, i: int) -> int:
        """The i-th 32-bit word of the sequence."""
        while i >= len(self._words):
            self._words.extend(int(w) for w in self._gen.integers(0, 2**32, size=256, dtype=np.uint64))
        return self._words[i]

    def reader(self) -> StreamReader:
        return StreamReader(self)


class StreamReader:
    """A cursor over a :class:`SharedStream`, with the two distributions the code uses (MSVC's STL, one
    32-bit word per draw): ``uniform_real_distribution<float>(a, b)`` is a + (b - a) w / 2^32, and
    ``uniform_int_distribution<int>(a, b)`` is a + w mod n (n = b - a + 1), drawing again when w falls in the
    incomplete last block of 2^32 (MSVC's ``_Rng_from_urng``; probability under n / 2^32)."""

    _MASK = 2**32 - 1

    def __init__(self, stream: SharedStream) -> None:
        self._stream = stream
        self.position = 0

    def word(self) -> int:
        w = self._stream.word(self.position)
        self.position += 1
        return w

    def real(self, lo: float, hi: float) -> float:
        return lo + (hi - lo) * (self.word() / 2**32)

    def integer(self, lo: int, hi: int) -> int:
        n = hi - lo + 1
        while True:
            w = self.word()
            if w // n < self._MASK // n or self._MASK % n == n - 1:
                return lo + w % n


def _nonzero(state: np.ndarray) -> np.ndarray:
    if not state.any():  # xoshiro's one forbidden state
        state[0] = 1
    return state


@njit(inline="always")
def _rotl(x, k):
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@njit(inline="always")
def _advance(s0, s1, s2, s3):
    """One xoshiro256** output and the state after it, as values."""
    result = _rotl(s1 * np.uint64(5), 7) * np.uint64(9)
    t = s1 << np.uint64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = _rotl(s3, 45)
    return result, s0, s1, s2, s3


@njit(inline="always")
def _unit(word):
    """The top 53 bits of a 64-bit word as a float64 in [0, 1)."""
    return np.float64(word >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(inline="always")
def next_u64(s):
    result, s[0], s[1], s[2], s[3] = _advance(s[0], s[1], s[2], s[3])
    return result


@njit(inline="always")
def uniform(s):
    """A float64 in [0, 1) with 53 random bits."""
    return _unit(next_u64(s))


@njit
def fill_uniform(s, out):
    """Fill a float array (any shape, C order) with U[0,1) draws from stream ``s``.

    The state is held in locals for the loop and written back once: read and written through ``s`` at every
    draw (which LLVM must assume the output may alias) it cost twice as much; the draws are the same."""
    flat = out.reshape(-1)
    s0, s1, s2, s3 = s[0], s[1], s[2], s[3]
    for i in range(flat.shape[0]):
        word, s0, s1, s2, s3 = _advance(s0, s1, s2, s3)
        flat[i] = _unit(word)
    s[0], s[1], s[2], s[3] = s0, s1, s2, s3
