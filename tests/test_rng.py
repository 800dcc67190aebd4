"""The random streams' draws are xoshiro256**'s, bit for bit, whatever the host compiles for.

The identity fixtures pin the draws only where the kernels compile for the reference target; these checks hold
on every host: the kernel's ``fill_uniform`` and ``uniform`` against a plain-Python xoshiro256** (Blackman and
Vigna), itself checked against the generator's known first outputs from the state (1, 2, 3, 4).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shepherding.engine.jit import njit
from shepherding.engine.rng import fill_uniform, next_u64, uniform

MASK = 2**64 - 1


def _rotl(x: int, k: int) -> int:
    return ((x << k) | (x >> (64 - k))) & MASK


def reference(state: list[int], n: int) -> tuple[list[int], list[int]]:
    """n xoshiro256** outputs from ``state``, and the state after them."""
    s = list(state)
    out = []
    for _ in range(n):
        out.append((_rotl((s[1] * 5) & MASK, 7) * 9) & MASK)
        t = (s[1] << 17) & MASK
        s[2] ^= s[0]
        s[3] ^= s[1]
        s[1] ^= s[2]
        s[0] ^= s[3]
        s[2] ^= t
        s[3] = _rotl(s[3], 45)
    return out, s


def as_unit(word: int) -> float:
    return (word >> 11) * 2.0**-53


@njit
def _words(s, n):
    out = np.empty(n, dtype=np.uint64)
    for i in range(n):
        out[i] = next_u64(s)
    return out


@njit
def _uniforms(s, n):
    out = np.empty(n)
    for i in range(n):
        out[i] = uniform(s)
    return out


def test_the_reference_is_xoshiro256starstar():
    words, _ = reference([1, 2, 3, 4], 3)
    assert words == [11520, 0, 1509978240]


states = st.lists(st.integers(0, MASK), min_size=4, max_size=4).filter(any)


@settings(max_examples=40, deadline=None)
@given(state=states, n=st.integers(1, 300))
def test_fill_uniform_draws_the_reference_stream(state, n):
    words, after = reference(state, n)
    s = np.array(state, dtype=np.uint64)
    out = np.empty((n, 1))
    fill_uniform(s, out)
    assert out[:, 0].tolist() == [as_unit(w) for w in words]
    assert s.tolist() == after  # the stream goes on from where the draws left it


@pytest.mark.parametrize("shape", [(7, 2), (1, 2), (0, 2), (5, 0), (13,)])
def test_fill_uniform_fills_any_shape_in_c_order_and_float32_rounds_the_same_numbers(shape):
    state = [0x9E3779B97F4A7C15, 7, 0xDEADBEEF, 1 << 63]
    n = int(np.prod(shape))
    words, after = reference(state, n)
    for dtype in (np.float64, np.float32):
        s = np.array(state, dtype=np.uint64)
        out = np.empty(shape, dtype=dtype)
        fill_uniform(s, out)
        assert out.reshape(-1).tolist() == [float(dtype(as_unit(w))) for w in words]
        assert s.tolist() == after


def test_one_draw_at_a_time_gives_the_same_stream():
    state = [3, 1 << 40, 12345, MASK]
    words, after = reference(state, 50)
    s = np.array(state, dtype=np.uint64)
    assert _words(s, 50).tolist() == words and s.tolist() == after
    s = np.array(state, dtype=np.uint64)
    assert _uniforms(s, 50).tolist() == [as_unit(w) for w in words]
    # the largest word maps below 1
    assert as_unit(MASK) < 1.0
