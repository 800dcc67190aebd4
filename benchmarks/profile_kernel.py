"""Where a kernel step's time goes on the Exp 2 mix: the cost of each part of the El-Fiqi step, per env-step.

    python benchmarks/profile_kernel.py [--runs 40] [--every 250] [--repeats 20] [--seed 0] [--dogs M] [--density D]

Method. ``--runs`` runs are drawn at random from the paper-scale Exp 2 design (every condition equally likely,
as in ``estimate_exp2.py``) and run with the kernel, recording every step; the kernel's own cost per env-step
is their wall time over their steps (one thread). Every ``--every`` steps of each run, the state (sheep, their
headings from the last displacement, dogs, obstacles) is a snapshot: each part of the step is then timed on
every snapshot (``--repeats`` calls, the median), and a part's cost on the mix is its mean over the snapshots,
each standing for the same number of steps of its run, so the mean is weighted by steps as the wall time is.

The parts are the kernel's own functions where the step calls one (the flock statistics, the task manager and
formation ``targets``, the dogs' ``move`` and ``circular_path``, the goal test, the finiteness test, the draws)
and, for the sheep's Eq. 2, which is one function, its loops timed apart: the sheep-sheep pass (cohesion sum and
the count inside R^a_pi_pi), collision avoidance (M2, on the sheep that have a close neighbour), the dogs' push,
the obstacles' push (3x3 cells), imported from the flock module (``shepherding.models.elfiqi.flock``), so this
script times the code the kernel runs; and the jitter, heading and commit, written here as the step writes them.
Parts are timed alone, so the sum differs from the measured step by the loop's overhead and by what parts share
in cache; and a part timed on one state over and over learns its branches, so a branchy part looks cheaper here
than in the kernel (docs/performance.md#profile).
"""

from __future__ import annotations

import argparse
import math
import random
import statistics
import time

import numba
import numpy as np

from shepherding import simulate
from shepherding.engine.geometry import box_jitter, flock_stats, unit
from shepherding.engine.grid import build_grid
from shepherding.engine.jit import njit
from shepherding.engine.loop import _all_finite, _in_goal
from shepherding.engine.rng import fill_uniform
from shepherding.engine.world import W_CELL, W_GR, W_GX, W_GY, W_K, W_S_BETA, W_S_PI
from shepherding.experiments import experiment
from shepherding.kernels import pack
from shepherding.models.elfiqi import FLOCK
from shepherding.models.elfiqi import dogs as elfiqi_dogs
from shepherding.models.elfiqi import flock as elfiqi_flock

PARTS = {
    "sheep-sheep pass (cohesion, count)": "flock",
    "collision avoidance (M2)": "flock",  # timed with the pass, which it needs; the pass's time taken off
    "dogs' push on the sheep": "flock",
    "obstacles' push on the sheep": "flock",
    "jitter, heading, commit": "flock",
    "flock statistics (Gamma, furthest)": "loop",
    "task manager + formation (targets)": "dogs",
    "dog force, dog-dog repulsion (move)": "dogs",
    "circular path": "dogs",
    "goal test + finite test": "loop",
    "random draws": "loop",
}
WHOLE = {"the sheep's step (flock.step, whole)": "flock", "the dogs' step (dogs.step, whole)": "dogs"}


@njit
def _flock_part(part, world, fp, fi, x, y, vx, vy, bx, by, grid, us, scr, nx, ny, nvx, nvy):
    """One of the loops of the sheep's step, over every sheep (0: the sheep-sheep pass; 1: that pass and
    collision avoidance; 2: the dogs' push; 3: the obstacles' push; 4: jitter, heading and commit)."""
    f = elfiqi_flock
    k = world[W_K]
    rs2 = fp[f.R_S] * fp[f.R_S]
    ra = fp[f.R_A]
    ra2 = ra * ra
    rpb2 = fp[f.R_PB] * fp[f.R_PB]
    rpo = fp[f.R_PO]
    ratio = world[W_S_BETA] / world[W_S_PI]
    acc = 0.0
    d2s = scr[0]
    vector_dogs = bx.shape[0] < 8  # as the step decides (its exp test holds for the paper's parameters)
    if part == 2 and vector_dogs:
        f.dog_push_all(x, y, bx, by, rpb2, ratio, k, fp[f.R3], scr[4], scr[5])
        acc += scr[4][0] + scr[5][-1]
    for i in range(x.shape[0]):
        xi = x[i]
        yi = y[i]
        if part <= 1:
            sx, sy, close = f.neighbours(xi, yi, x, y, rs2, ra2, d2s)
            acc += sx + sy
            if part == 1 and close > 1.5:
                norm = math.sqrt(close - 1.0)
                avx, avy = f.avoidance(i, xi, yi, x, y, d2s, ra, ra2, k, norm, scr[1], scr[2], scr[3], True)
                acc += avx + avy
        elif part == 2:
            if not vector_dogs:
                dgx, dgy = f.dog_push(xi, yi, bx, by, rpb2, ratio, k, fp[f.R3], scr[1], True)
                acc += dgx + dgy
        elif part == 3:
            obx, oby = f.obstacle_push(xi, yi, grid, world[W_CELL], rpo, rpo * rpo, world[W_S_PI], k)
            acc += obx + oby
        else:
            jx, jy = box_jitter(us[i, 0], us[i, 1], fp[f.ETA_P], fi[f.JITTER] == 1)
            fx = fp[f.W_V] * vx[i] + fp[f.W_L] * jx + fp[f.W_EP] * jx
            fy = fp[f.W_V] * vy[i] + fp[f.W_L] * jy + fp[f.W_EP] * jy
            hx, hy = unit(fx, fy)
            nvx[i] = hx
            nvy[i] = hy
            nx[i] = xi + world[W_S_PI] * hx
            ny[i] = yi + world[W_S_PI] * hy
            acc += hx
    return acc


@njit
def _repeat_part(part, reps, world, fp, fi, sp, si, x, y, vx, vy, bx, by, ox, oy, grid, us, ud, scr, iscr,
                 sscr, siscr, tx, ty, mode, chased, nx, ny, nvx, nvy, nbx, nby, stream):  # fmt: skip
    """Run one part ``reps`` times on one state; returns a checksum so nothing is optimised away."""
    acc = 0.0
    for _ in range(reps):
        if part <= 4:
            acc += _flock_part(part, world, fp, fi, x, y, vx, vy, bx, by, grid, us, scr, nx, ny, nvx, nvy)
        elif part == 5:
            cx, cy, far, spread = flock_stats(x, y)
            acc += cx + spread
        elif part == 6:
            cx, cy, far, spread = flock_stats(x, y)
            elfiqi_dogs.targets(world, sp, si, x, y, bx, by, cx, cy, far, siscr[0], siscr[1], tx, ty, mode, chased)
            acc += tx[0]
        elif part == 7:
            elfiqi_dogs.move(world, sp, si, bx, by, ox, oy, ud, tx, ty, nbx, nby)
            acc += nbx[0]
        elif part == 8:
            cx, cy, far, spread = flock_stats(x, y)
            elfiqi_dogs.circular_path(world, sp, si, bx, by, nbx, nby, tx, ty, cx, cy, spread)
            acc += nbx[0]
        elif part == 9:
            acc += _in_goal(x, y, world[W_GX], world[W_GY], world[W_GR]) + _all_finite(x, y, bx, by)
        elif part == 10:
            fill_uniform(stream, us)
            fill_uniform(stream, ud)
            acc += us[0, 0]
        elif part == 11:
            elfiqi_flock.step(world, fp, fi, x, y, vx, vy, bx, by, ox, oy, grid, us, us[:, :0], nx, ny, nvx, nvy,
                              scr, iscr)  # fmt: skip
            acc += nx[0]
        else:
            cx, cy, far, spread = flock_stats(x, y)
            elfiqi_dogs.step(world, sp, si, x, y, vx, vy, bx, by, ox, oy, cx, cy, far, spread, ud, sscr, siscr,
                             tx, ty, mode, chased, nbx, nby)  # fmt: skip
            acc += nbx[0]
    return acc


def time_part(part: int, reps: int, repeats: int, args: tuple) -> float:
    """Median seconds per call of one part."""
    _repeat_part(part, 1, *args)
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        _repeat_part(part, reps, *args)
        samples.append((time.perf_counter() - t0) / reps)
    return statistics.median(samples)


def snapshot_args(sc, traj, t: int) -> tuple:
    rows = pack([sc], np.float64)
    world, _, fp, fi, sp, si = (r[0] for r in rows)
    s_pi = world[0]
    x = np.ascontiguousarray(traj.sheep[t, :, 0])
    y = np.ascontiguousarray(traj.sheep[t, :, 1])
    prev = traj.sheep[max(t - 1, 0)]
    vx = np.ascontiguousarray((traj.sheep[t, :, 0] - prev[:, 0]) / s_pi)
    vy = np.ascontiguousarray((traj.sheep[t, :, 1] - prev[:, 1]) / s_pi)
    bx = np.ascontiguousarray(traj.dogs[t, :, 0])
    by = np.ascontiguousarray(traj.dogs[t, :, 1])
    obs = traj.obstacles.reshape(-1, 2)
    ox = np.ascontiguousarray(obs[:, 0])
    oy = np.ascontiguousarray(obs[:, 1])
    n, m = x.shape[0], bx.shape[0]
    width = max(n, m)
    grid = build_grid(ox, oy, world[8])
    rng = np.random.default_rng(t)
    us = rng.random((n, 2))
    ud = rng.random((m, 2))
    scr = np.zeros((FLOCK.scratch, n))
    iscr = np.zeros((1, n), dtype=np.int64)
    sscr = np.zeros((2, width))
    siscr = np.zeros((2, width), dtype=np.int64)
    tx, ty = traj.targets[min(t, len(traj.targets) - 1)].T.copy()
    mode = np.zeros(m, dtype=np.int64)
    chased = np.zeros(m, dtype=np.int64)
    out = [np.zeros(n) for _ in range(4)] + [np.zeros(m) for _ in range(2)]
    stream = np.array([1, 2, 3, 4], dtype=np.uint64)
    return (world, fp, fi, sp, si, x, y, vx, vy, bx, by, ox, oy, grid, us, ud, scr, iscr,
            sscr, siscr, tx, ty, mode, chased, *out, stream)  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--every", type=int, default=250)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--reps", type=int, default=20, help="calls per timed repeat")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--dogs", type=int, default=None, help="only conditions with this many dogs")
    ap.add_argument("--density", type=float, default=None, help="only conditions of this obstacle density")
    args = ap.parse_args()
    numba.set_num_threads(1)
    spec = experiment("exp2", "paper")
    design = [
        r
        for r in spec.runs()
        if (args.dogs is None or r.scenario.n_dogs == args.dogs)
        and (args.density is None or math.isclose(r.scenario.density, args.density))
    ]
    if len(design) < args.runs:
        ap.error(f"only {len(design)} runs match --dogs/--density, fewer than --runs {args.runs}")
    sample = random.Random(args.seed).sample(design, args.runs)
    simulate(sample[0].scenario.replace(max_steps=1), [0], threads=1)  # load the kernels
    total_steps, total_wall = 0, 0.0
    costs = {name: [] for name in [*PARTS, *WHOLE]}
    n_snap = 0
    started = time.perf_counter()
    for k, r in enumerate(sample):
        t0 = time.perf_counter()
        res = simulate(r.scenario, [r.seed], threads=1)
        total_wall += time.perf_counter() - t0
        total_steps += int(res.steps[0])
        traj = simulate(r.scenario, [r.seed], threads=1, record=True).trajectories[0]
        for t in range(1, traj.steps, args.every):
            snap = snapshot_args(r.scenario, traj, t)
            timed = [time_part(part, args.reps, args.repeats, snap) for part in range(len(PARTS) + len(WHOLE))]
            timed[1] = max(timed[1] - timed[0], 0.0)  # avoidance alone: (pass + avoidance) - pass
            for name, cost in zip([*PARTS, *WHOLE], timed, strict=True):
                costs[name].append(cost)
            n_snap += 1
        sc = r.scenario
        print(f"  run {k + 1}/{len(sample)}: M={sc.n_dogs} K={sc.n_obstacles} {sc.pattern} steps={traj.steps} "
              f"({time.perf_counter() - started:.0f} s)", flush=True)  # fmt: skip
    step_us = total_wall / total_steps * 1e6
    parts_us = {name: float(np.mean(v)) * 1e6 for name, v in costs.items()}
    whole_us = {name: parts_us.pop(name) for name in WHOLE}
    summed = sum(parts_us.values())
    print(f"\n{len(sample)} Exp 2 runs (seed {args.seed}), {total_steps:,} steps, {n_snap} snapshots every "
          f"{args.every} steps; medians of {args.repeats} x {args.reps} calls")  # fmt: skip
    print(f"measured kernel step (wall / steps, 1 thread): {step_us:.1f} us\n")
    print(f"{'part':40s} {'where':>6s} {'us/step':>8s} {'share':>7s}")
    for name, us in sorted(parts_us.items(), key=lambda kv: -kv[1]):
        print(f"{name:40s} {PARTS[name]:>6s} {us:8.2f} {us / step_us:7.1%}")
    print(f"{'sum of parts':40s} {'':>6s} {summed:8.2f} {summed / step_us:7.1%}")
    print(f"{'rest (loop, state copies, cache effects)':40s} {'':>6s} {step_us - summed:8.2f} "
          f"{(step_us - summed) / step_us:7.1%}")  # fmt: skip
    print("\nthe two steps timed whole, on the same snapshots:")
    for name, us in whole_us.items():
        print(f"{name:40s} {WHOLE[name]:>6s} {us:8.2f} {us / step_us:7.1%}")


if __name__ == "__main__":
    main()
