"""Test helpers: run one step through both the Numba kernel and the NumPy reference."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shepherding.engine.reference import EnvState
from shepherding.kernels import kernel, pack
from shepherding.reference import reference_step
from shepherding.scenario import Scenario


@dataclass
class Stepped:
    sheep: np.ndarray
    heading: np.ndarray
    dogs: np.ndarray
    targets: np.ndarray
    modes: np.ndarray


def kernel_steps(
    scenarios: list[Scenario],
    states: list[EnvState],
    draws: list[list[tuple[np.ndarray, np.ndarray, np.ndarray]]],
    dtype: type = np.float64,
) -> list[Stepped]:
    """Advance a batch with the kernel, feeding ``draws[e][t] = (us, ud, ug)`` at step t."""
    b = len(states)
    rows = pack(scenarios, dtype)
    step_batch = kernel(scenarios[0]).step_batch
    x = np.ascontiguousarray([s.sheep[:, 0] for s in states], dtype=dtype)
    y = np.ascontiguousarray([s.sheep[:, 1] for s in states], dtype=dtype)
    vx = np.ascontiguousarray([s.heading[:, 0] for s in states], dtype=dtype)
    vy = np.ascontiguousarray([s.heading[:, 1] for s in states], dtype=dtype)
    bx = np.ascontiguousarray([s.dogs[:, 0] for s in states], dtype=dtype)
    by = np.ascontiguousarray([s.dogs[:, 1] for s in states], dtype=dtype)
    k = states[0].obstacles.shape[0]
    ox = np.ascontiguousarray([s.obstacles[:, 0] for s in states], dtype=dtype).reshape(b, k)
    oy = np.ascontiguousarray([s.obstacles[:, 1] for s in states], dtype=dtype).reshape(b, k)
    m = states[0].dogs.shape[0]
    n = states[0].sheep.shape[0]
    tx = np.zeros((b, m), dtype=dtype)
    ty = np.zeros((b, m), dtype=dtype)
    mode = np.zeros((b, m), dtype=np.int64)
    for t in range(len(draws[0])):
        us = np.ascontiguousarray([d[t][0] for d in draws], dtype=dtype)
        ud = np.ascontiguousarray([d[t][1] for d in draws], dtype=dtype)
        ug = np.ascontiguousarray([np.reshape(d[t][2], (n, -1)) for d in draws], dtype=dtype)
        step_batch(*rows, x, y, vx, vy, bx, by, ox, oy, us, ud, ug, tx, ty, mode)
    return [
        Stepped(
            np.stack([x[e], y[e]], 1).astype(float),
            np.stack([vx[e], vy[e]], 1).astype(float),
            np.stack([bx[e], by[e]], 1).astype(float),
            np.stack([tx[e], ty[e]], 1).astype(float),
            mode[e].copy(),
        )
        for e in range(b)
    ]


def reference_steps(
    scenario: Scenario, state: EnvState, draws: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
) -> Stepped:
    st = state.copy()
    info = None
    for us, ud, ug in draws:
        st, info = reference_step(scenario, st, us, ud, ug)
    assert info is not None
    return Stepped(st.sheep, st.heading, st.dogs, info.targets, info.modes)


def make_draws(rng: np.random.Generator, n: int, m: int, steps: int, strombom: bool):
    return [(rng.random((n, 2)), rng.random((m, 2)), rng.random(n if strombom else 0)) for _ in range(steps)]


def one_step(
    scenario: Scenario,
    sheep,
    dogs,
    heading=None,
    obstacles=None,
    us=None,
    ud=None,
    ug=None,
    atol: float = 1e-12,
    compare: tuple[str, ...] = ("sheep", "heading", "dogs", "targets"),
) -> Stepped:
    """One step of a hand-made state through kernel and reference; asserts they agree; returns it."""
    sheep = np.asarray(sheep, dtype=float).reshape(-1, 2)
    dogs = np.asarray(dogs, dtype=float).reshape(-1, 2)
    n, m = len(sheep), len(dogs)
    heading = np.zeros((n, 2)) if heading is None else np.asarray(heading, dtype=float).reshape(n, 2)
    obstacles = np.zeros((0, 2)) if obstacles is None else np.asarray(obstacles, dtype=float).reshape(-1, 2)
    us = np.full((n, 2), 0.5) if us is None else np.asarray(us, dtype=float).reshape(n, 2)
    ud = np.full((m, 2), 0.5) if ud is None else np.asarray(ud, dtype=float).reshape(m, 2)
    strombom = scenario.model == "strombom"
    ug = (np.ones(n) if ug is None else np.asarray(ug, dtype=float)) if strombom else np.zeros(0)
    state = EnvState(sheep, heading, dogs, obstacles)
    draws = [(us, ud, ug)]
    ker = kernel_steps([scenario], [state], [draws])[0]
    ref = reference_steps(scenario, state, draws)
    for name in compare:
        np.testing.assert_allclose(getattr(ker, name), getattr(ref, name), atol=atol, rtol=0, err_msg=name)
    np.testing.assert_array_equal(ker.modes, ref.modes)
    return ker


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)
