"""The episode loop, written against two hooks: a flock step and a dog strategy step.

:mod:`shepherding.engine.compose` writes a copy of this module for each (flock, strategy) pair with the hooks
bound (``flock_step``, ``dogs_step`` and their sizes below), so Numba compiles each pair into its own kernel,
with both steps inlined, and caches it. This module itself is never compiled with the hooks unbound.

State is plain arrays with a leading batch axis: sheep ``x, y, vx, vy`` (B, N), dogs ``bx, by`` (B, M),
obstacles ``ox, oy`` (B, K); per-env parameter rows: ``world`` (B, N_WORLD) and ``wint`` (B, N_WORLD_INT)
(:mod:`shepherding.engine.world`), the flock's ``fprm``/``fint`` and the strategy's ``sprm``/``sint``.
``run_batch`` gives each environment to a thread (``prange``, chunk size 1), which loops until that
environment succeeds, hits its cap or reaches the call's ``t_end``: no lock-step waste between short and
long episodes. An episode can be run in pieces (``t_end`` = 100, 200, ...): every piece of state lives in
the arrays, so the pieces give the same results as one call, while the caller grows the output buffers
between pieces and reports progress. A state that turns non-finite stops its episode and records the step;
``bad[e]`` is -2 while environment e runs, so one whose step raised (Numba loses exceptions raised inside a
parallel loop) is seen afterwards.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from shepherding.engine.dispersion import dispersion_index
from shepherding.engine.geometry import flock_stats
from shepherding.engine.grid import build_grid, grid_row
from shepherding.engine.jit import fconst, njit
from shepherding.engine.observe import mean_goal_distance
from shepherding.engine.rng import fill_uniform
from shepherding.engine.world import (
    ACTION_TARGET,
    ACTION_WAYPOINT,
    MODE_COLLECT,
    MODE_EXTERNAL,
    W_CELL,
    W_DQ_R,
    W_GR,
    W_GX,
    W_GY,
    W_S_BETA,
    W_SIZE,
    WI_DEVERY,
    WI_DNQ,
    WI_MAXSTEPS,
)

# --- hooks, bound by engine.compose ------------------------------------------------------------------
flock_step = None  # the flock's step (engine.contract.FLOCK_ARGS)
dogs_step = None  # the strategy's step (engine.contract.STRATEGY_ARGS)
dogs_walk = None  # the strategy's walk (engine.contract.WALK_ARGS), or straight_walk for one without
FLOCK_DRAWS = 2  # U[0,1) draws per sheep before the dogs' draws
FLOCK_LATE_DRAWS = 0  # ... and after them
FLOCK_SCRATCH = 2  # float scratch rows of length N for the flock
FLOCK_ISCRATCH = 1  # int scratch rows of length N for the flock
DOG_DRAWS = 2  # U[0,1) draws per dog
DOG_SCRATCH = 2  # float scratch rows of length max(N, M) for the strategy
DOG_ISCRATCH = 2  # int scratch rows of length max(N, M) for the strategy


@njit(inline="always")
def _walk_to(bx, by, gx, gy, s_beta):
    """One dog's step straight towards (gx, gy) at S_beta, stopping on it."""
    dx = gx - bx
    dy = gy - by
    dist = math.sqrt(dx * dx + dy * dy)
    if dist <= s_beta:
        return gx, gy
    return bx + dx * (s_beta / dist), by + dy * (s_beta / dist)


@njit
def straight_walk(world, params, flags, x, y, bx, by, ox, oy, cx, cy, spread, draws, tx, ty, nbx, nby):
    """The walk of a strategy that defines none: straight to the target at S_beta, as a target action."""
    for j in range(bx.shape[0]):
        nbx[j], nby[j] = _walk_to(bx[j], by[j], tx[j], ty[j], world[W_S_BETA])


@njit
def external_dogs(world, sprm, sint, x, y, bx, by, ox, oy, cx, cy, spread, ud, actions, control, kind,
                  nbx, nby, tx, ty, mode, chased):  # fmt: skip
    """Move the dogs under outside control (``control[j]``) by their actions (docs/environments.md#actions).

    ``kind`` 0 (velocity): ``actions[j]`` is a vector in the unit disc (a longer one is scaled back to length
    1) times S_beta. ``kind`` 1 (target): ``actions[j]`` is a point a, the position (a + 1/2) L (the field
    [0, L] is a in [-1/2, 1/2]); the dog walks to it at S_beta and stops on it. ``kind`` 2 (waypoint): the
    same point, which the dog heads for by the strategy's walk (``dogs_walk``: for the El-Fiqi dogs Eq. 3 and
    the circular path, with this step's draws ``ud``), as the strategy's own dogs head for their targets.
    Either way the dog stays within the field grown by L/2 on every side, [-L/2, 3L/2]^2: room to get behind
    a sheep that left the field (the goal lies on its edge). Its mode is ``MODE_EXTERNAL`` and its target the
    point it heads for.
    """
    s_beta = world[W_S_BETA]
    size = world[W_SIZE]
    half = fconst(size, 0.5) * size
    lo = -half
    hi = size + half
    n_dogs = bx.shape[0]
    if kind == ACTION_WAYPOINT:
        wtx = tx.copy()  # the other dogs keep the strategy's targets: the walk's dog-dog terms see them all
        wty = ty.copy()
        wbx = np.empty(n_dogs, dtype=bx.dtype)
        wby = np.empty(n_dogs, dtype=bx.dtype)
        for j in range(n_dogs):
            if control[j]:
                wtx[j] = actions[j, 0] * size + half
                wty[j] = actions[j, 1] * size + half
        dogs_walk(world, sprm, sint, x, y, bx, by, ox, oy, cx, cy, spread, ud, wtx, wty, wbx, wby)
    for j in range(n_dogs):
        if not control[j]:
            continue
        ax = actions[j, 0]
        ay = actions[j, 1]
        if kind == ACTION_WAYPOINT:
            gx, gy = wtx[j], wty[j]
            px, py = wbx[j], wby[j]
        elif kind == ACTION_TARGET:
            gx = ax * size + half
            gy = ay * size + half
            px, py = _walk_to(bx[j], by[j], gx, gy, s_beta)
        else:
            r2 = ax * ax + ay * ay
            if r2 > fconst(size, 1.0):
                inv = fconst(size, 1.0) / math.sqrt(r2)
                ax *= inv
                ay *= inv
            px = bx[j] + s_beta * ax
            py = by[j] + s_beta * ay
            gx, gy = px, py
        nbx[j] = min(max(px, lo), hi)
        nby[j] = min(max(py, lo), hi)
        tx[j] = gx
        ty[j] = gy
        mode[j] = MODE_EXTERNAL
        chased[j] = -1


@njit(inline="always")
def _all_controlled(control, n_dogs):
    """Whether every dog follows an action (``control`` of width 0: none does)."""
    if control.shape[0] == 0 or n_dogs == 0:
        return False
    for j in range(n_dogs):  # noqa: SIM110 (an explicit loop for Numba)
        if not control[j]:
            return False
    return True


@njit
def step_env(world, fprm, fint, sprm, sint, x, y, vx, vy, bx, by, ox, oy, grid, us, ud, ug,
             fscr, fiscr, sscr, siscr, pos, tx, ty, mode, chased, actions, control, kind):  # fmt: skip
    """Advance one environment by one synchronous step, in place (docs/model.md#step-summary, steps 1-6).

    ``grid`` is the obstacles' cell list (:func:`build_grid`); ``fscr``/``fiscr`` (rows, N) and
    ``sscr``/``siscr`` (rows, max(N, M)) are the flock's and the strategy's scratch; ``pos`` (6, max(N, M))
    receives the new state before it is committed; ``tx, ty, mode, chased`` (M,) receive each dog's target,
    mode and chased sheep for this step. The strategy moves every dog; then the dogs with ``control[j]``
    (empty: none) are moved by ``actions`` instead (:func:`external_dogs`). The step's draws were made before
    either, so the random streams advance the same whoever moves the dogs. When every dog follows an action,
    the strategy's step is skipped: a strategy only writes its outputs, and those would all be replaced.
    """
    n = x.shape[0]
    n_dogs = bx.shape[0]
    nx, ny, nvx, nvy = pos[0, :n], pos[1, :n], pos[2, :n], pos[3, :n]
    nbx, nby = pos[4, :n_dogs], pos[5, :n_dogs]
    flock_step(world, fprm, fint, x, y, vx, vy, bx, by, ox, oy, grid, us, ug, nx, ny, nvx, nvy, fscr, fiscr)
    cx, cy, far, spread = flock_stats(x, y)
    for j in range(n_dogs):  # a strategy that leaves a dog's position unwritten is caught as non-finite
        nbx[j] = np.nan
        nby[j] = np.nan
    if not _all_controlled(control, n_dogs):  # else external_dogs replaces all it would write
        dogs_step(world, sprm, sint, x, y, vx, vy, bx, by, ox, oy, cx, cy, far, spread, ud, sscr, siscr,
                  tx, ty, mode, chased, nbx, nby)  # fmt: skip
    if control.shape[0] > 0:
        external_dogs(world, sprm, sint, x, y, bx, by, ox, oy, cx, cy, spread, ud, actions, control, kind,
                      nbx, nby, tx, ty, mode, chased)  # fmt: skip
    for i in range(n):  # loops, not slice assignments: those compile a shape-mismatch error path (seconds)
        x[i] = nx[i]
        y[i] = ny[i]
        vx[i] = nvx[i]
        vy[i] = nvy[i]
    for j in range(n_dogs):
        bx[j] = nbx[j]
        by[j] = nby[j]


@njit
def _in_goal(x, y, gx, gy, gr):
    r2 = gr * gr
    count = 0
    for i in range(x.shape[0]):
        count += (x[i] - gx) ** 2 + (y[i] - gy) ** 2 <= r2
    return count


@njit(fastmath=False)  # fastmath lets LLVM assume there are no NaNs or infinities, and drop this test
def _all_finite(x, y, bx, by):
    for i in range(x.shape[0]):
        if not (math.isfinite(x[i]) and math.isfinite(y[i])):
            return False
    for j in range(bx.shape[0]):  # noqa: SIM110 (an explicit loop for Numba)
        if not (math.isfinite(bx[j]) and math.isfinite(by[j])):
            return False
    return True


@njit
def new_work(x, bx):
    """The buffers one environment's episode works in (:func:`run_env_in`), for the state's N and M."""
    n = x.shape[1]
    n_dogs = bx.shape[1]
    width = max(n, n_dogs)
    return (
        np.empty((6, width), dtype=x.dtype),  # pos
        np.zeros((FLOCK_SCRATCH, n), dtype=x.dtype),
        np.zeros((FLOCK_ISCRATCH, n), dtype=np.int64),
        np.zeros((DOG_SCRATCH, width), dtype=x.dtype),
        np.zeros((DOG_ISCRATCH, width), dtype=np.int64),
        np.empty(n_dogs, dtype=x.dtype),  # tx
        np.empty(n_dogs, dtype=x.dtype),  # ty
        np.zeros(n_dogs, dtype=np.int64),  # mode
        np.zeros(n_dogs, dtype=np.int64),  # chased
        np.empty((n, FLOCK_DRAWS), dtype=x.dtype),  # us
        np.empty((n_dogs, DOG_DRAWS), dtype=x.dtype),  # ud
        np.empty((n, FLOCK_LATE_DRAWS), dtype=x.dtype),  # ug
        np.empty(0, dtype=np.float64),  # no dispersion samples' buffer
    )


@njit
def clear_work(work):
    """Zero what :func:`new_work` zeroes, so an episode in reused buffers starts as in new ones."""
    _, fscr, fiscr, sscr, siscr, _, _, mode, chased, _, _, _, _ = work
    fscr.fill(0)
    fiscr.fill(0)
    sscr.fill(0)
    siscr.fill(0)
    mode.fill(0)
    chased.fill(0)


@njit
def run_env(e, t_end, world, wint, fprm, fint, sprm, sint, x, y, vx, vy, bx, by, ox, oy, rng_dyn, rng_disp,
            steps, success, in_goal, bad, collect, drive, disp,
            record, rec_sheep, rec_dogs, rec_mode, rec_target, rec_chased, actions, control, kind, last):  # fmt: skip
    """Run environment ``e`` from step ``steps[e]`` until success, its step cap, step ``t_end`` or a
    non-finite state (``bad[e]`` = that step, else -1); write its results into the out arrays.

    ``disp`` must hold ``min(t_end, cap) // every + 1`` samples and the ``rec_*`` buffers ``t_end`` steps.
    ``actions`` (B, M, 2), ``control`` (B, M) and ``kind`` drive dogs from outside (:func:`external_dogs`;
    ``control`` of width 0: the strategy moves every dog); ``last`` (B, M, 4), unless of width 0, receives
    each dog's target, mode and chased sheep of the last step.
    """
    run_env_in(e, t_end, world, wint, fprm, fint, sprm, sint, x, y, vx, vy, bx, by, ox, oy, rng_dyn, rng_disp,
               steps, success, in_goal, bad, collect, drive, disp,
               record, rec_sheep, rec_dogs, rec_mode, rec_target, rec_chased, actions, control, kind, last,
               new_work(x, bx), build_grid(ox[e], oy[e], world[e, W_CELL]))  # fmt: skip


@njit
def run_env_in(e, t_end, world, wint, fprm, fint, sprm, sint, x, y, vx, vy, bx, by, ox, oy, rng_dyn, rng_disp,
               steps, success, in_goal, bad, collect, drive, disp,
               record, rec_sheep, rec_dogs, rec_mode, rec_target, rec_chased, actions, control, kind, last,
               work, grid):  # fmt: skip
    """:func:`run_env` in the buffers ``work`` (:func:`new_work`, as they come from it or :func:`clear_work`), with
    the obstacles' cell list ``grid`` (:func:`build_grid` of ``ox[e], oy[e]``)."""
    t = steps[e]
    if success[e] or bad[e] >= 0:
        return
    bad[e] = -2
    n = x.shape[1]
    n_dogs = bx.shape[1]
    w = world[e]
    wi = wint[e]
    fp, fi, sp, si = fprm[e], fint[e], sprm[e], sint[e]
    xe, ye, vxe, vye, bxe, bye = x[e], y[e], vx[e], vy[e], bx[e], by[e]
    oxe, oye = ox[e], oy[e]
    pos, fscr, fiscr, sscr, siscr, tx, ty, mode, chased, us, ud, ug, no_samples = work
    every = wi[WI_DEVERY]
    n_q = wi[WI_DNQ]
    # no dispersion samples (the stepping core): no buffers to allocate
    qx = np.empty(n_q, dtype=np.float64) if every > 0 else no_samples
    qy = np.empty(n_q, dtype=np.float64) if every > 0 else no_samples
    gx, gy, gr = w[W_GX], w[W_GY], w[W_GR]
    max_steps = min(wi[WI_MAXSTEPS], t_end)
    if every > 0 and t == 0:
        disp[e, 0] = dispersion_index(xe, ye, n_q, w[W_DQ_R], rng_disp[e], qx, qy)
    if record and t == 0:
        for i in range(n):
            rec_sheep[e, 0, i, 0] = xe[i]
            rec_sheep[e, 0, i, 1] = ye[i]
        for j in range(n_dogs):
            rec_dogs[e, 0, j, 0] = bxe[j]
            rec_dogs[e, 0, j, 1] = bye[j]
    done = False
    count = in_goal[e]
    finite = True
    while t < max_steps and not done:
        fill_uniform(rng_dyn[e], us)
        fill_uniform(rng_dyn[e], ud)
        fill_uniform(rng_dyn[e], ug)
        step_env(w, fp, fi, sp, si, xe, ye, vxe, vye, bxe, bye, oxe, oye, grid, us, ud, ug,
                 fscr, fiscr, sscr, siscr, pos, tx, ty, mode, chased, actions[e], control[e], kind)  # fmt: skip
        for j in range(n_dogs):
            if mode[j] == MODE_COLLECT:
                collect[e, j] += 1
            elif mode[j] > MODE_COLLECT:
                drive[e, j] += 1
        if record:
            for i in range(n):
                rec_sheep[e, t + 1, i, 0] = xe[i]
                rec_sheep[e, t + 1, i, 1] = ye[i]
            for j in range(n_dogs):
                rec_dogs[e, t + 1, j, 0] = bxe[j]
                rec_dogs[e, t + 1, j, 1] = bye[j]
                rec_target[e, t, j, 0] = tx[j]
                rec_target[e, t, j, 1] = ty[j]
                rec_mode[e, t, j] = mode[j]
                rec_chased[e, t, j] = chased[j]
        t += 1
        count = _in_goal(xe, ye, gx, gy, gr)
        if not _all_finite(xe, ye, bxe, bye):
            finite = False
            break
        if every > 0 and t % every == 0:
            disp[e, t // every] = dispersion_index(xe, ye, n_q, w[W_DQ_R], rng_disp[e], qx, qy)
        done = count == n
    if last.shape[1] > 0 and t > steps[e]:
        for j in range(n_dogs):
            last[e, j, 0] = tx[j]
            last[e, j, 1] = ty[j]
            last[e, j, 2] = mode[j]
            last[e, j, 3] = chased[j]
    steps[e] = t
    success[e] = done
    in_goal[e] = count
    bad[e] = -1 if finite else t


@njit
def _closed_loop(x):
    """No dogs driven from outside: actions and control of width 0, no last-step output."""
    b = x.shape[0]
    return np.zeros((b, 0, 2), dtype=x.dtype), np.zeros((b, 0), dtype=np.bool_), np.zeros((b, 0, 4), dtype=np.float64)


@njit(parallel=True)
def run_batch(t_end, world, wint, fprm, fint, sprm, sint, x, y, vx, vy, bx, by, ox, oy, rng_dyn, rng_disp,
              steps, success, in_goal, bad, collect, drive, disp,
              record, rec_sheep, rec_dogs, rec_mode, rec_target, rec_chased):  # fmt: skip
    """Run every environment of the batch up to step ``t_end`` (or its end), in parallel over environments."""
    actions, control, last = _closed_loop(x)
    for e in nb.prange(x.shape[0]):
        # np.int64(e): the parallel loop's index is unsigned, the typing pass's signed, and Numba would compile
        # run_env (seconds) once for each
        run_env(np.int64(e), t_end, world, wint, fprm, fint, sprm, sint, x, y, vx, vy, bx, by, ox, oy,
                rng_dyn, rng_disp, steps, success, in_goal, bad, collect, drive, disp,
                record, rec_sheep, rec_dogs, rec_mode, rec_target, rec_chased, actions, control, 0, last)  # fmt: skip


@njit
def run_serial(t_end, world, wint, fprm, fint, sprm, sint, x, y, vx, vy, bx, by, ox, oy, rng_dyn, rng_disp,
               steps, success, in_goal, bad, collect, drive, disp,
               record, rec_sheep, rec_dogs, rec_mode, rec_target, rec_chased):  # fmt: skip
    """``run_batch`` on one thread, where an exception raised by a step reaches the caller (diagnosis only)."""
    actions, control, last = _closed_loop(x)
    for e in range(x.shape[0]):
        run_env(e, t_end, world, wint, fprm, fint, sprm, sint, x, y, vx, vy, bx, by, ox, oy, rng_dyn, rng_disp,
                steps, success, in_goal, bad, collect, drive, disp,
                record, rec_sheep, rec_dogs, rec_mode, rec_target, rec_chased, actions, control, 0, last)  # fmt: skip


@njit
def step_batch(world, wint, fprm, fint, sprm, sint, x, y, vx, vy, bx, by, ox, oy, us, ud, ug, tx, ty, mode):
    """One step of every environment with given draws (``us`` (B,N,FLOCK_DRAWS), ``ud`` (B,M,DOG_DRAWS),
    ``ug`` (B,N,FLOCK_LATE_DRAWS)): the entry point the tests compare with the NumPy reference."""
    pos, fscr, fiscr, sscr, siscr, _, _, _, chased, _, _, _, _ = new_work(x, bx)
    actions, control, _ = _closed_loop(x)
    for e in range(x.shape[0]):
        grid = build_grid(ox[e], oy[e], world[e, W_CELL])
        step_env(world[e], fprm[e], fint[e], sprm[e], sint[e], x[e], y[e], vx[e], vy[e], bx[e], by[e], ox[e], oy[e],
                 grid, us[e], ud[e], ug[e], fscr, fiscr, sscr, siscr, pos, tx[e], ty[e], mode[e], chased,
                 actions[e], control[e], 0)  # fmt: skip


# --- the stepping core: one step per call, dogs driven from outside ---------------------------------------


@njit(parallel=True)
def advance_batch(world, wint, fprm, fint, sprm, sint, x, y, vx, vy, bx, by, ox, oy, rng_dyn, rng_disp,
                  steps, success, in_goal, bad, collect, drive, disp,
                  actions, control, kind, active, last, block,
                  kept_grids, grid_origin, grid_shape, grid_start, grid_x, grid_y,
                  keep_prev, prev_x, prev_y, goal, goal_d):  # fmt: skip
    """One step of every ``active`` environment that has not ended: :func:`run_env` itself, to ``steps[e] + 1``,
    so a step here is the very step of ``run_batch`` (same code, same draws, same bits); the dogs with
    ``control[e, j]`` follow ``actions[e, j]`` (``kind``: 0 velocity, 1 target), the others the strategy.

    With ``keep_prev`` the sheep's positions before the step are copied to ``prev_x, prev_y`` (B, N) first, for
    every environment, stepped or not; after the step ``goal_d`` (B,) float64 receives each stepped
    environment's mean distance of the sheep to the goal's edge
    (:func:`~shepherding.engine.observe.mean_goal_distance`; ``goal`` = (x, y, radius), float64; the others did
    not move, so theirs stands). Both are done here, while the environment's state is in its thread's cache,
    rather than in passes of their own over the batch.

    With ``kept_grids``, ``grid_*`` hold each environment's obstacle grid, as
    :func:`~shepherding.engine.grid.store_grids` kept it from its obstacles: the grid ``run_env`` builds once per
    episode, kept rather than rebuilt at every step. Without, each step builds its environment's grid.

    The environments go in blocks of ``block``, which the threads take as they free up (give the loop a
    chunk size of 1); a block's buffers are allocated once, and cleared for each environment."""
    n = x.shape[1]
    n_dogs = bx.shape[1]
    rec_sheep = np.zeros((0, 1, n, 2), dtype=x.dtype)
    rec_dogs = np.zeros((0, 1, n_dogs, 2), dtype=x.dtype)
    rec_mode = np.zeros((0, 0, n_dogs), dtype=np.int8)
    rec_target = np.zeros((0, 0, n_dogs, 2), dtype=x.dtype)
    rec_chased = np.zeros((0, 0, n_dogs), dtype=np.int32)
    b = x.shape[0]
    for blk in nb.prange((b + block - 1) // block):
        work = new_work(x, bx)  # once per block, not per environment and step: a dozen arrays each time
        first = np.int64(blk) * block  # np.int64: the parallel loop's index is unsigned (see run_batch)
        for e in range(first, min(b, first + block)):
            if keep_prev:
                for i in range(n):
                    prev_x[e, i] = x[e, i]
                    prev_y[e, i] = y[e, i]
            if active[e]:
                clear_work(work)
                if kept_grids:
                    grid = grid_row(e, grid_origin, grid_shape, grid_start, grid_x, grid_y)
                else:
                    grid = build_grid(ox[e], oy[e], world[e, W_CELL])
                run_env_in(e, steps[e] + 1, world, wint, fprm, fint, sprm, sint, x, y, vx, vy, bx, by, ox, oy,
                           rng_dyn, rng_disp, steps, success, in_goal, bad, collect, drive, disp,
                           False, rec_sheep, rec_dogs, rec_mode, rec_target, rec_chased,
                           actions, control, kind, last, work, grid)  # fmt: skip
                goal_d[e] = mean_goal_distance(x[e], y[e], goal[0], goal[1], goal[2], math.inf)


@njit(parallel=True)
def expert_batch(world, fprm, fint, sprm, sint, x, y, vx, vy, bx, by, ox, oy, rng_dyn, nbx, nby, last):
    """Where the strategy would move every dog in the next step, without taking it: the strategy's step on the
    current state with the very draws that step will make (taken from a copy of each stream), into ``nbx,
    nby`` (B, M); ``last`` (B, M, 4) receives its targets, modes and chased sheep."""
    n = x.shape[1]
    n_dogs = bx.shape[1]
    width = max(n, n_dogs)
    for e in nb.prange(x.shape[0]):
        stream = rng_dyn[e].copy()
        us = np.empty((n, FLOCK_DRAWS), dtype=x.dtype)
        ud = np.empty((n_dogs, DOG_DRAWS), dtype=x.dtype)
        fill_uniform(stream, us)
        fill_uniform(stream, ud)
        sscr = np.zeros((DOG_SCRATCH, width), dtype=x.dtype)
        siscr = np.zeros((DOG_ISCRATCH, width), dtype=np.int64)
        tx = np.empty(n_dogs, dtype=x.dtype)
        ty = np.empty(n_dogs, dtype=x.dtype)
        mode = np.zeros(n_dogs, dtype=np.int64)
        chased = np.zeros(n_dogs, dtype=np.int64)
        cx, cy, far, spread = flock_stats(x[e], y[e])
        dogs_step(world[e], sprm[e], sint[e], x[e], y[e], vx[e], vy[e], bx[e], by[e], ox[e], oy[e], cx, cy, far,
                  spread, ud, sscr, siscr, tx, ty, mode, chased, nbx[e], nby[e])  # fmt: skip
        for j in range(n_dogs):
            last[e, j, 0] = tx[j]
            last[e, j, 1] = ty[j]
            last[e, j, 2] = mode[j]
            last[e, j, 3] = chased[j]
