"""Throughput of the environments: the native vector env against Gymnasium's SyncVectorEnv over the single env,
and against the closed-loop kernel (``simulate``), all measured in this one run.

    python benchmarks/bench_envs.py [--envs 1024] [--sheep 100] [--steps 40] [--repeats 3] [--threads 2]
                                    [--dtype float64]

Random velocity actions (one dog), ``features`` observations, the default reward, next-step autoreset. Each
figure is env-steps per second, the median of ``--repeats`` timed rounds of ``--steps`` vector steps, after one
warm-up round. A step's cost changes as an episode goes on (the flock gathers or scatters), so the closed loop
covers the same window: the same number of environments from the same start states, with the El-Fiqi dog, for
as many steps as the other side's rounds together (``simulate`` with that step cap; its kernel time).

Targets (docs/environments.md#performance): native >= 20x SyncVectorEnv, native >= 50% of the closed loop.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numba

import shepherding  # noqa: F401  (registers the id)
from shepherding import Scenario, simulate
from shepherding.envs import ENV_ID


def native_rate(args: argparse.Namespace) -> list[float]:
    env = gym.make_vec(
        ENV_ID, num_envs=args.envs, vectorization_mode="vector_entry_point", n_sheep=args.sheep, dtype=args.dtype
    )
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(args.steps)]
    rates = []
    for r in range(args.repeats + 1):
        start = time.perf_counter()
        for a in actions:
            env.step(a)
        if r:  # round 0 warms up
            rates.append(args.envs * args.steps / (time.perf_counter() - start))
    return rates


def sync_rate(args: argparse.Namespace) -> list[float]:
    n_envs = args.sync_envs
    env = gym.make_vec(ENV_ID, num_envs=n_envs, vectorization_mode="sync", n_sheep=args.sheep, dtype=args.dtype)
    env.reset(seed=0)
    env.action_space.seed(0)
    steps = max(2, args.steps // 4)
    actions = [env.action_space.sample() for _ in range(steps)]
    rates = []
    for r in range(args.repeats + 1):
        start = time.perf_counter()
        for a in actions:
            env.step(a)
        if r:
            rates.append(n_envs * steps / (time.perf_counter() - start))
    return rates


def closed_loop_rate(args: argparse.Namespace) -> list[float]:
    """The kernel's own time (``Results.wall_time``: the episode loop, not the initial states, which the other two
    sides do not time either: they are reset once before the timed rounds)."""
    sc = Scenario(n_sheep=args.sheep, max_steps=args.steps * (args.repeats + 1))
    seeds = range(args.envs)
    rates = []
    for r in range(args.repeats + 1):
        res = simulate(sc, seeds, dtype=args.dtype)
        if r:
            rates.append(int(res.steps.sum()) / float(res.wall_time.sum()))
    return rates


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--envs", type=int, default=1024, help="environments of the native env and the closed loop")
    p.add_argument("--sync-envs", type=int, default=1024, help="environments of the SyncVectorEnv")
    p.add_argument("--sheep", type=int, default=100)
    p.add_argument("--steps", type=int, default=40, help="vector steps per timed round")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=None, help="Numba threads (default: all cores)")
    p.add_argument("--dtype", choices=("float64", "float32"), default="float64", help="the kernels' float type")
    args = p.parse_args()
    if args.threads:
        numba.set_num_threads(args.threads)
    print(f"N={args.sheep}, one dog, random actions, features, {args.dtype}; {numba.get_num_threads()} threads")
    native = native_rate(args)
    sync = sync_rate(args)
    closed = closed_loop_rate(args)
    rows = [
        (f"native vector env ({args.envs} envs)", native),
        (f"SyncVectorEnv over HerdingEnv ({args.sync_envs} envs)", sync),
        (f"closed-loop kernel, simulate ({args.envs} runs)", closed),
    ]
    for name, rates in rows:
        print(f"{name:<48} {statistics.median(rates):>12,.0f} env-steps/s   (rounds: "
              + ", ".join(f"{r:,.0f}" for r in rates) + ")")  # fmt: skip
    n, s, c = (statistics.median(r) for r in (native, sync, closed))
    print(f"native / SyncVectorEnv: {n / s:.1f}x   (target >= 20x)")
    print(f"native / closed loop:   {n / c:.0%}   (target >= 50%)")


if __name__ == "__main__":
    main()
