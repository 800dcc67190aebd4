"""Throughput of the environments: the native vector env against Gymnasium's SyncVectorEnv over the single env,
and against the closed-loop kernel (``simulate``), all measured in this one run.

    python benchmarks/bench_envs.py [--envs 1024] [--sheep 100] [--steps 40] [--repeats 7] [--threads 2]
                                    [--dtype float64]

Random velocity actions (one dog), ``features`` observations, the default reward, next-step autoreset. Each
figure is env-steps per second, the median of ``--repeats`` timed rounds of ``--steps`` vector steps, after one
warm-up round (7 by default: on a shared machine one round's ratio moves by a quarter from the next, and a
median of 3 moved by a tenth from run to run). The three sides take turns, a round each, so that a slow spell
of a shared machine falls on all of them; each ratio is the median of the rounds' ratios. A step's cost changes
as an episode goes on (the flock gathers or scatters), so the closed loop covers the same window: the same
number of environments from the same start states, with the El-Fiqi dog, for as many steps as the other side's
rounds together (``simulate`` with that step cap; its kernel time).

Targets (docs/environments.md#performance): native >= 20x SyncVectorEnv, native >= 50% of the closed loop. The
last line, the closed loop over SyncVectorEnv, is what the kernel alone makes of the same window. The native env
steps the same kernel, one step a call, and adds its observation and reward, so its ratio stays below that one.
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


class VectorEnv:
    """A Gymnasium vector env of ``n`` environments, ``mode`` "vector_entry_point" (the native env) or "sync"
    (SyncVectorEnv over the single env); one round is ``steps`` vector steps of random actions."""

    def __init__(self, args: argparse.Namespace, mode: str, n: int, steps: int) -> None:
        self.env = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode=mode, n_sheep=args.sheep, dtype=args.dtype)
        self.env.reset(seed=0)
        self.env.action_space.seed(0)
        self.actions = [self.env.action_space.sample() for _ in range(steps)]
        self.n = n

    def round(self) -> float:
        start = time.perf_counter()
        for a in self.actions:
            self.env.step(a)
        return self.n * len(self.actions) / (time.perf_counter() - start)


class ClosedLoop:
    """The kernel's own time (``Results.wall_time``: the episode loop, not the initial states, which the other two
    sides do not time either: they are reset once before the timed rounds)."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.scenario = Scenario(n_sheep=args.sheep, max_steps=args.steps * (args.repeats + 1))
        self.seeds = range(args.envs)
        self.dtype = args.dtype

    def round(self) -> float:
        res = simulate(self.scenario, self.seeds, dtype=self.dtype)
        return int(res.steps.sum()) / float(res.wall_time.sum())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--envs", type=int, default=1024, help="environments of the native env and the closed loop")
    p.add_argument("--sync-envs", type=int, default=1024, help="environments of the SyncVectorEnv")
    p.add_argument("--sheep", type=int, default=100)
    p.add_argument("--steps", type=int, default=40, help="vector steps per timed round")
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--threads", type=int, default=None, help="Numba threads (default: all cores)")
    p.add_argument("--dtype", choices=("float64", "float32"), default="float64", help="the kernels' float type")
    args = p.parse_args()
    if args.threads:
        numba.set_num_threads(args.threads)
    print(f"N={args.sheep}, one dog, random actions, features, {args.dtype}; {numba.get_num_threads()} threads")
    sides = {
        f"native vector env ({args.envs} envs)": VectorEnv(args, "vector_entry_point", args.envs, args.steps),
        # a quarter as many steps a round: it is that much slower
        f"SyncVectorEnv over HerdingEnv ({args.sync_envs} envs)": VectorEnv(
            args, "sync", args.sync_envs, max(2, args.steps // 4)
        ),
        f"closed-loop kernel, simulate ({args.envs} runs)": ClosedLoop(args),
    }
    rates: dict[str, list[float]] = {name: [] for name in sides}
    for r in range(args.repeats + 1):  # the sides take turns, so a slow spell of the machine hits all three
        for name, side in sides.items():
            rate = side.round()
            if r:  # round 0 warms up
                rates[name].append(rate)
    for name, got in rates.items():
        print(f"{name:<48} {statistics.median(got):>12,.0f} env-steps/s   (rounds: "
              + ", ".join(f"{v:,.0f}" for v in got) + ")")  # fmt: skip
    native, sync, closed = rates.values()
    ratio("native / SyncVectorEnv:", native, sync, "{:.1f}x", "target >= 20x; ")
    ratio("native / closed loop:  ", native, closed, "{:.0%}", "target >= 50%; ")
    ratio("closed loop / SyncVectorEnv:", closed, sync, "{:.1f}x")


def ratio(label: str, top: list[float], bottom: list[float], fmt: str, target: str = "") -> None:
    """The median of the rounds' ratios, then each round's."""
    each = [t / b for t, b in zip(top, bottom, strict=True)]
    print(f"{label} {fmt.format(statistics.median(each))}   ({target}rounds: " + ", ".join(map(fmt.format, each)) + ")")


if __name__ == "__main__":
    main()
