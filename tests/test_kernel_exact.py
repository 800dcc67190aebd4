"""The kernel's speed-ups change no bit (docs/performance.md): the direct exp binding, the neighbour masks, exp64
(glibc's exp as vectorisable code) and the loops that use it.

The whole-run check is tests/test_identity_fixture.py (200 Exp 2 runs against values recorded before any
optimisation); these tests pin the two mechanisms themselves.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shepherding import Scenario, simulate
from shepherding.engine.bits import less_mask8, trailing_zeros
from shepherding.engine.exp64 import TABLE, exp64, kernel_exp
from shepherding.engine.jit import EXP_BINDING, njit
from shepherding.models.elfiqi.flock import avoidance

SRC = str(Path(__file__).resolve().parent.parent / "src")


@njit
def _kernel_exp(values, out):
    for i in range(values.shape[0]):
        out[i] = math.exp(values[i])


def test_the_kernels_exp_is_the_c_librarys_bit_for_bit():
    rng = np.random.default_rng(7)
    values = np.concatenate(
        [
            -rng.random(400_000) * 40.0,  # the model's arguments: -k d / R, d within range
            rng.normal(0.0, 5.0, 300_000),
            rng.uniform(-745.0, 709.0, 300_000),  # down to the smallest subnormal result, up to overflow
            [0.0, -0.0, 1e-300, -1e-300, 709.78, -745.2, 710.0, -746.0],
        ]
    )
    out = np.empty_like(values)
    _kernel_exp(values, out)
    expected = np.array([math.exp(v) if v < 709.8 else math.inf for v in values.tolist()])
    np.testing.assert_array_equal(out, expected)


@pytest.mark.skipif(
    not sys.platform.startswith("linux") or os.environ.get("SHEPHERDING_DIRECT_EXP") == "0",
    reason="the direct binding is made with glibc only, unless switched off",
)
def test_the_binding_is_the_glibc_kernel_on_linux():
    assert EXP_BINDING.startswith("glibc ") and EXP_BINDING.endswith("__exp_finite")


_RUN = r"""
import json
from shepherding import Scenario, simulate
from shepherding.engine.jit import EXP_BINDING
sc = Scenario(n_sheep=40, n_dogs=3, density=0.02, max_steps=300)
res = simulate(sc, [3, 4], record=True, threads=1)
print(json.dumps([EXP_BINDING, [t.sheep.tolist() for t in res.trajectories], res.steps.tolist()]))
"""


def _run_with(direct: str) -> list:
    env = dict(os.environ, PYTHONPATH=SRC, SHEPHERDING_DIRECT_EXP=direct)
    proc = subprocess.run([sys.executable, "-c", _RUN], env=env, capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_numbas_own_exp_binding_gives_the_same_runs():
    simulate(Scenario(n_sheep=40, n_dogs=3, density=0.02, max_steps=5), [0], threads=1)  # compiled once, here
    direct, numba_own = _run_with("1"), _run_with("0")
    assert numba_own[0] == "numba_exp"
    assert direct[1:] == numba_own[1:]  # every position of every step, bit for bit (JSON keeps doubles exact)


@njit
def _tz(word):
    return trailing_zeros(word)


@settings(max_examples=300, deadline=None)
@given(st.integers(min_value=0, max_value=2**64 - 1))
def test_trailing_zeros_counts_the_low_zero_bits(word):
    expected = 64 if word == 0 else (word & -word).bit_length() - 1
    assert _tz(np.uint64(word)) == expected


@njit
def _masks8(values, bound, out):
    for s in range(out.shape[0]):
        out[s] = less_mask8(values, s, bound)


@settings(max_examples=200, deadline=None)
@given(
    st.integers(min_value=8, max_value=40),
    st.sampled_from(["float64", "float32"]),
    st.integers(min_value=0, max_value=2**32 - 1),
)
def test_less_mask8_sets_bit_b_where_value_start_plus_b_is_below_the_bound(n, dtype, seed):
    """Every start the kernels may use (start + 8 <= n), values on both sides of the bound, ties and NaNs."""
    rng = np.random.default_rng(seed)
    values = rng.choice([0.0, 0.15, 0.16, 0.17, np.nan, -1.0, np.inf], size=n).astype(dtype)
    values[rng.random(n) < 0.5] = rng.random() * 0.32
    bound = values.dtype.type(0.16)
    got = np.zeros(n - 7, dtype=np.uint64)
    _masks8(values, bound, got)
    below = values < bound
    expected = [sum(int(below[s + b]) << b for b in range(8)) for s in range(n - 7)]
    assert got.tolist() == expected


@njit
def _neighbours_found(i, d2s, ra, near_x):
    """The avoidance of sheep ``i`` with sheep j at (j, 0): ``near_x`` receives the indices of the neighbours it
    found, in the order it found them."""
    n = d2s.shape[0]
    x = np.arange(n).astype(np.float64)
    y = np.zeros(n)
    near_w = np.full(n, np.nan)
    near_y = np.full(n, np.nan)
    avoidance(i, x[i], y[i], x, y, d2s, ra, ra * ra, 3.0, 1.0, near_w, near_x, near_y, True)


def test_the_avoidance_finds_each_neighbour_once_in_order_for_every_block_shape():
    """Every (lo, hi) of the 64-sheep blocks for N = 1..130 (the full vectors, the shifted last 8 and the
    one-at-a-time tail of a flock under 8 sheep), with the sheep itself at the start, the middle and the end."""
    rng = np.random.default_rng(11)
    for n in range(1, 131):
        d2s = rng.random(n) * 0.32
        for i in sorted({0, n // 2, n - 1}):
            d2s[i] = 0.0  # the sheep itself: inside R^a, and never its own neighbour
            near_x = np.full(n, np.nan)
            _neighbours_found(i, d2s, 0.4, near_x)
            expected = [j for j in range(n) if d2s[j] < 0.16 and j != i]
            assert near_x[: len(expected)].tolist() == expected, (n, i)
            assert np.isnan(near_x[len(expected) :]).all(), (n, i)


# --- exp64: glibc's exp, written out so that loops of it vectorise (docs/performance.md#vectorised-exp) -------


def _cpu_has_fma() -> bool:
    try:
        flags = Path("/proc/cpuinfo").read_text().split("flags", 2)[1].split("\n", 1)[0].split()
    except (OSError, IndexError):
        return False
    return "fma" in flags


GLIBC_FMA = pytest.mark.skipif(
    not (EXP_BINDING.startswith("glibc") and _cpu_has_fma()),
    reason="exp64 reproduces glibc's exp as built for CPUs with FMA; math.exp is another library's here",
)


@njit
def _exp64_all(values, out):
    for i in range(values.shape[0]):
        out[i] = exp64(values[i])


@njit
def _kernel_exp_loop(values, out):
    for i in range(values.shape[0]):
        out[i] = kernel_exp(values[i])


def _glibc_exp(v: float) -> float:
    try:
        return math.exp(v)  # CPython's math.exp is the C library's
    except OverflowError:
        return math.inf


def _same_bits(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a.view(np.uint64) == b.view(np.uint64)) | (np.isnan(a) & np.isnan(b))


def test_the_exp_table_is_two_to_the_k_over_128():
    assert TABLE[0] == 0 and TABLE[1] == 0x3FF0000000000000  # 2^0 = 1, no tail
    for k in range(128):
        scale = (int(TABLE[2 * k + 1]) + (k << 45)) & 0xFFFFFFFFFFFFFFFF
        value = np.uint64(scale).view(np.float64) * (1.0 + np.uint64(TABLE[2 * k]).view(np.float64))
        assert value == pytest.approx(2.0 ** (k / 128), rel=2e-16)
    # two entries as glibc (and Arm's optimized-routines) print them
    assert (int(TABLE[2]), int(TABLE[3])) == (0x3C9B3B4F1A88BF6E, 0x3FEFF63DA9FB3335)
    assert (int(TABLE[254]), int(TABLE[255])) == (0x3C5305C14160CC89, 0x3FEFF3C22B8F71F1)


@GLIBC_FMA
def test_exp64_is_glibcs_exp_bit_for_bit():
    rng = np.random.default_rng(11)
    values = np.concatenate(
        [
            -rng.random(1_000_000) * 7.0,  # the kernels' arguments: -k d / R, d within range
            -np.exp(rng.uniform(np.log(1e-20), np.log(745.0), 500_000)) * rng.choice([-1.0, 1.0], 500_000),
            rng.uniform(-746.0, 710.0, 300_000),  # underflow, subnormal results, overflow
            rng.integers(0, 2**64, 200_000, dtype=np.uint64).view(np.float64),  # every exponent, NaNs
            [0.0, -0.0, 5e-324, -5e-324, 2.0**-54, -(2.0**-54), 2.0**-55, 512.0, -512.0, 709.78, -745.2],
            [math.inf, -math.inf, math.nan, 1e-300, -1e-300, 1023.9, -1075.0],
        ]
    )
    out = np.empty_like(values)
    _exp64_all(values, out)
    expected = np.array([_glibc_exp(v) for v in values.tolist()])
    bad = ~_same_bits(out, expected)
    assert not bad.any(), f"{int(bad.sum())} differ, e.g. exp({values[bad][0]!r})"


@GLIBC_FMA
def test_kernel_exp_in_a_vectorised_loop_is_glibcs_exp():
    rng = np.random.default_rng(12)
    values = np.concatenate([-rng.random(300_000) * 6.5, rng.uniform(-511.0, 511.0, 100_000), [0.0, -0.0]])
    out = np.empty_like(values)
    _kernel_exp_loop(values, out)
    expected = np.array([math.exp(v) for v in values.tolist()])
    assert _same_bits(out, expected).all()
