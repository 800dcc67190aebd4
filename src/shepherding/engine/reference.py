"""What every NumPy reference step shares: the state of one environment and vectorised geometry.

Each model's reference (``models/<name>/reference.py``) reads the Scenario directly (not the kernels' packed
rows) and is written as a transcription of docs/model.md, so the tests can hold the Numba kernel against it;
:func:`shepherding.reference.reference_step` puts a flock's and a strategy's reference together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class EnvState:
    """One environment: ``sheep`` (N,2), ``heading`` (N,2), ``dogs`` (M,2), ``obstacles`` (K,2)."""

    sheep: np.ndarray
    heading: np.ndarray
    dogs: np.ndarray
    obstacles: np.ndarray

    def copy(self) -> EnvState:
        return EnvState(self.sheep.copy(), self.heading.copy(), self.dogs.copy(), self.obstacles.copy())


@dataclass
class StepInfo:
    targets: np.ndarray  # (M, 2) P*_j
    modes: np.ndarray  # (M,) 0 collect, 1 + m driving formation member d_m


def unit(v: np.ndarray) -> np.ndarray:
    """Row-wise v/|v|, zero rows stay zero."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def angdiff(a: np.ndarray | float, b: np.ndarray | float, wrap: bool) -> np.ndarray:
    d = np.abs(np.asarray(a) - np.asarray(b))
    if wrap:
        d = np.mod(d, 2 * math.pi)
        d = np.where(d > math.pi, 2 * math.pi - d, d)
    return d


def jitter(u: np.ndarray, eta: float, unit_noise: bool) -> np.ndarray:
    if unit_noise:
        a = 2 * math.pi * u[:, 0]
        return np.stack([np.cos(a), np.sin(a)], axis=1)
    return eta * (2 * u - 1)


def pairs(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """diff[i, j] = a_i - b_j and its length."""
    diff = a[:, None, :] - b[None, :, :]
    return diff, np.linalg.norm(diff, axis=-1)


def m1_sum(p: np.ndarray, others: np.ndarray, s: float, r_range: float, k: float, scale: float) -> np.ndarray:
    """sum over others within r_range of s * exp(-k d / scale) * unit(p - other)."""
    if others.shape[0] == 0:
        return np.zeros_like(p)
    diff, d = pairs(p, others)
    w = np.where(d < r_range, s * np.exp(-k * d / scale), 0.0)
    return (w[..., None] * unit(diff)).sum(axis=1)
