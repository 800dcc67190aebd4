"""The kernel's speed-ups change no bit (docs/performance.md): the direct exp binding and the neighbour masks.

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
from shepherding.engine.bits import trailing_zeros
from shepherding.engine.jit import EXP_BINDING, njit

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
