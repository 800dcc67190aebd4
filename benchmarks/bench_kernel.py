"""Throughput benchmark of the Numba kernel against the NumPy reference, in env-steps per second.

One env-step is one synchronous step of one environment (all N sheep and M dogs move once).  The goal
radius is shrunk to 0.01 so that no run can succeed: every run lasts exactly ``max_steps`` steps and
the numbers are steady-state throughput.  Dispersion sampling keeps its default (every 10 steps).

Tables printed:

1. N=100, M in {1, 5, 10}, K in {0, 40, 250} obstacles, float64: NumPy reference steps/s (one
   environment stepped with ``reference_step`` from an initial state, draws precomputed outside the
   timed loop), kernel env-steps/s on 1 thread, and the ratio kernel / reference.
2. Headline: N=100, M=1, K=0, float64 and float32 on 1 and 2 threads, the 2-thread / 1-thread
   scaling, and PASS/FAIL against the targets (float64 >= 9,000 and float32 >= 15,000 env-steps/s
   per core, 2-core scaling >= 1.7x).
3. N in {100, 300, 1000} at M=1, K=0, float64, 1 thread: env-steps/s and the cost growth exponent
   log(cost ratio) / log(N ratio) between successive N, which must be <= 2.
4. Strategies: the built-in El-Fiqi dogs against their re-implementation through the public contract
   (``examples/strategies/elfiqi_dogs.py``), in this process, taking turns: env-steps/s and the ratio,
   which must be >= 0.95.
5. With ``--against REV``: this tree against commit REV (checked out in a temporary worktree), each
   measurement in a fresh process, the two taking turns (``benchmarks/compare.py``): median CPU-time
   env-steps/s of each, and the ratio after / before, which must be >= 0.97 (no more than 3% slower) where the
   code did not mean to change the speed.

Kernel throughput is the total steps executed (sum of ``Results.steps``) over the wall time of the
``simulate`` call.  Each dtype is compiled (warmed up) once before it is timed; every timed
measurement is repeated (3 times by default) and the median is reported.

Run::

    python benchmarks/bench_kernel.py [--quick] [--repeats R] [--against REV] [--tables 1,2,3,4,5]

The default run takes about 2 minutes on a 2-core machine; ``--quick`` under a minute; ``--against`` adds
about 40 s per repeat, plus a minute or two while both trees compile their kernels into a temporary Numba cache.
Timings on a shared machine vary by several percent between processes: give ``--against`` 9 repeats or more.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numba
import numpy as np

from shepherding import ArenaParams, Results, Scenario, Switches, simulate
from shepherding.engine.reference import EnvState
from shepherding.reference import reference_step
from shepherding.simulate import initial_state

TARGET_F64 = 9_000.0  # env-steps/s per core
TARGET_F32 = 15_000.0  # env-steps/s per core
TARGET_SCALING = 1.7  # 2-thread / 1-thread
MAX_EXPONENT = 2.0  # cost per env-step must grow no faster than N^2

ARENA_SIZE = 50.0  # default ArenaParams.size: the count reading gives floor(size^2 * rho) obstacles


@dataclasses.dataclass(frozen=True)
class Config:
    """Sizes of one benchmark run."""

    ref_steps: int  # reference steps per timed measurement
    grid_steps: int  # kernel max_steps in table 1
    grid_runs: int
    head_steps: int  # kernel max_steps in table 2
    head_runs: int  # enough for two busy threads
    n_steps: dict[int, int]  # table 3: max_steps per N
    n_runs: dict[int, int]  # table 3: runs per N
    repeats: int


DEFAULT = Config(
    ref_steps=100,
    grid_steps=1000,
    grid_runs=8,
    head_steps=1000,
    head_runs=32,
    n_steps={100: 1000, 300: 500, 1000: 200},
    n_runs={100: 8, 300: 8, 1000: 2},
    repeats=3,
)
QUICK = Config(
    ref_steps=30,
    grid_steps=300,
    grid_runs=4,
    head_steps=500,
    head_runs=16,
    n_steps={100: 300, 300: 200, 1000: 50},
    n_runs={100: 4, 300: 4, 1000: 2},
    repeats=3,
)


def scenario(n_sheep: int, n_dogs: int, n_obstacles: int, max_steps: int) -> Scenario:
    """An El-Fiqi scenario with exactly ``n_obstacles`` obstacles and an unreachable goal."""
    sc = Scenario(
        model="elfiqi",
        n_sheep=n_sheep,
        n_dogs=n_dogs,
        density=n_obstacles / (ARENA_SIZE * ARENA_SIZE),
        max_steps=max_steps,
        arena=ArenaParams(size=ARENA_SIZE, goal_radius=0.01),
        switches=Switches(obstacle_density_reading="count"),
    )
    if sc.n_obstacles != n_obstacles:
        raise RuntimeError(f"asked for {n_obstacles} obstacles, the scenario has {sc.n_obstacles}")
    return sc


def median_of(repeats: int, measure: Callable[[], float]) -> float:
    return statistics.median(measure() for _ in range(repeats))


def reference_rate(sc: Scenario, n_steps: int, repeats: int, seed: int = 0) -> float:
    """Median steps/s of the NumPy reference stepping one environment ``n_steps`` times."""
    sheep, dogs, obstacles, _, _ = initial_state(sc, seed)
    start_state = EnvState(sheep=sheep, heading=np.zeros_like(sheep), dogs=dogs, obstacles=obstacles)
    rng = np.random.default_rng(seed)
    us = rng.random((n_steps, sc.n_sheep, 2))
    ud = rng.random((n_steps, sc.n_dogs, 2))
    reference_step(sc, start_state, us[0], ud[0])  # warm-up

    def measure() -> float:
        state = start_state
        t0 = time.perf_counter()
        for t in range(n_steps):
            state, _ = reference_step(sc, state, us[t], ud[t])
        return n_steps / (time.perf_counter() - t0)

    return median_of(repeats, measure)


def kernel_rate(sc: Scenario, runs: int, threads: int, dtype: str, repeats: int) -> float:
    """Median env-steps/s of ``simulate`` over ``runs`` seeds (total steps / wall time of the call)."""

    def measure() -> float:
        t0 = time.perf_counter()
        res: Results = simulate(sc, seeds=range(runs), dtype=dtype, threads=threads)
        wall = time.perf_counter() - t0
        total = int(np.sum(res.steps))
        if total != runs * sc.max_steps:
            raise RuntimeError(f"runs ended early ({total} of {runs * sc.max_steps} steps): goal reached?")
        return total / wall

    return median_of(repeats, measure)


def warm_up(dtype: str) -> float:
    """Compile (or load from cache) the kernel for ``dtype``; returns the seconds it took."""
    t0 = time.perf_counter()
    simulate(scenario(20, 2, 3, 5), seeds=range(2), dtype=dtype, threads=1)
    return time.perf_counter() - t0


def print_table(title: str, headers: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]
    rule = "  ".join("-" * w for w in widths)
    print(f"\n{title}")
    print("  ".join(h.rjust(w) for h, w in zip(headers, widths, strict=True)).rstrip())
    print(rule)
    for row in rows:
        print("  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)).rstrip())


def fmt_rate(value: float) -> str:
    return f"{value:,.0f}"


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def cpu_model() -> str:
    path = Path("/proc/cpuinfo")
    if path.exists():
        for line in path.read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown"


def print_machine() -> None:
    print("Machine")
    print(f"  CPU model           : {cpu_model()}")
    print(f"  os.cpu_count()      : {os.cpu_count()}")
    print(f"  python              : {platform.python_version()}")
    print(f"  numpy               : {np.__version__}")
    print(f"  numba               : {numba.__version__}")
    print(f"  NUMBA_NUM_THREADS   : {numba.config.NUMBA_NUM_THREADS}")
    print(f"  threading layer     : {numba.config.THREADING_LAYER}")
    if numba.config.NUMBA_NUM_THREADS < 2:
        print("  WARNING: NUMBA_NUM_THREADS < 2, the 2-thread measurements run on 1 thread")


def table_grid(cfg: Config) -> None:
    rows = []
    for k in (0, 40, 250):
        for m in (1, 5, 10):
            sc = scenario(100, m, k, cfg.grid_steps)
            ref = reference_rate(sc, cfg.ref_steps, cfg.repeats)
            ker = kernel_rate(sc, cfg.grid_runs, 1, "float64", cfg.repeats)
            rows.append([str(m), str(k), fmt_rate(ref), fmt_rate(ker), f"{ker / ref:,.1f}x"])
    print_table(
        f"1. Kernel vs NumPy reference: N=100, float64, 1 thread (reference {cfg.ref_steps} steps; kernel "
        f"{cfg.grid_runs} runs x {cfg.grid_steps} steps; median of {cfg.repeats})",
        ["M", "K", "reference steps/s", "kernel env-steps/s", "kernel/reference"],
        rows,
    )


def table_headline(cfg: Config) -> None:
    sc = scenario(100, 1, 0, cfg.head_steps)
    rows = []
    for dtype, target in (("float64", TARGET_F64), ("float32", TARGET_F32)):
        one = kernel_rate(sc, cfg.head_runs, 1, dtype, cfg.repeats)
        two = kernel_rate(sc, cfg.head_runs, 2, dtype, cfg.repeats)
        scaling = two / one
        rows.append(
            [
                dtype,
                fmt_rate(one),
                f">= {fmt_rate(target)}",
                verdict(one >= target),
                fmt_rate(two),
                fmt_rate(two / 2),
                f"{scaling:.2f}x",
                f">= {TARGET_SCALING:.1f}x",
                verdict(scaling >= TARGET_SCALING),
            ]
        )
    print_table(
        f"2. Headline: N=100, M=1, K=0 ({cfg.head_runs} runs x {cfg.head_steps} steps; median of {cfg.repeats})",
        ["dtype", "1 thread", "target/core", "check", "2 threads", "per core", "scaling", "target", "check"],
        rows,
    )


def table_sizes(cfg: Config) -> None:
    rows = []
    prev: tuple[int, float] | None = None
    for n in (100, 300, 1000):
        sc = scenario(n, 1, 0, cfg.n_steps[n])
        rate = kernel_rate(sc, cfg.n_runs[n], 1, "float64", cfg.repeats)
        growth, check = "-", "-"
        if prev is not None:
            n0, rate0 = prev
            exponent = math.log(rate0 / rate) / math.log(n / n0)  # cost per env-step is 1/rate
            growth = f"{exponent:.2f}"
            check = verdict(exponent <= MAX_EXPONENT)
        rows.append([str(n), f"{cfg.n_runs[n]} x {cfg.n_steps[n]}", fmt_rate(rate), growth, check])
        prev = (n, rate)
    print_table(
        f"3. Cost growth with N: M=1, K=0, float64, 1 thread (median of {cfg.repeats}); "
        f"exponent vs previous N must be <= {MAX_EXPONENT:g}",
        ["N", "runs x steps", "env-steps/s", "exponent", "check"],
        rows,
    )


EXAMPLE = str(Path(__file__).resolve().parent.parent / "examples" / "strategies" / "elfiqi_dogs.py") + ":ElFiqiDogs"
TARGET_PLUGIN = 0.95  # plug-in / built-in
TARGET_AGAINST = 0.97  # after / before


def table_strategies(cfg: Config) -> None:
    rows = []
    for n_dogs, n_obs in ((1, 0), (5, 40), (10, 250)):
        builtin = scenario(100, n_dogs, n_obs, cfg.grid_steps)
        plugin = builtin.replace(strategy=EXAMPLE)
        simulate(plugin.replace(max_steps=5), seeds=range(2), threads=1)  # compile or load, untimed
        a, b = [], []
        for _ in range(cfg.repeats):  # taking turns, so a slow spell of the machine hits both
            a.append(kernel_rate(builtin, cfg.grid_runs, 1, "float64", 1))
            b.append(kernel_rate(plugin, cfg.grid_runs, 1, "float64", 1))
        ratio = statistics.median(b) / statistics.median(a)
        rows.append(
            [str(n_dogs), str(n_obs), fmt_rate(statistics.median(a)), fmt_rate(statistics.median(b)),
             f"{ratio:.3f}", verdict(ratio >= TARGET_PLUGIN)]
        )  # fmt: skip
    print_table(
        f"4. Built-in El-Fiqi dogs vs their plug-in re-implementation (N=100, float64, 1 thread; >= {TARGET_PLUGIN})",
        ["M", "K", "built-in", "plug-in", "ratio", "verdict"],
        rows,
    )


AGAINST_CASES = [  # (label, scenario changes); every run lasts its cap (the goal is unreachable)
    ("elfiqi M=1 K=0", {"n_dogs": 1, "density": 0.0}),
    ("elfiqi M=5 K=40", {"n_dogs": 5, "density": 0.016, "dog_start": "box"}),
    ("elfiqi M=10 K=250", {"n_dogs": 10, "density": 0.1, "dog_start": "box"}),
    ("strombom M=1 K=0", {"model": "strombom", "n_dogs": 1, "density": 0.0}),
]


def table_against(rev: str, cfg: Config) -> None:
    from compare import side_by_side

    base = {"n_sheep": 100, "arena.goal_radius": 0.01, "switches.obstacle_density_reading": "count"}
    # twice the grid's steps: the slower cases (Strömbom's agents) need seconds per measurement to rise above noise
    steps = 2 * cfg.grid_steps
    cases = [{"scenario": {**base, "max_steps": steps, **c}, "runs": cfg.grid_runs} for _, c in AGAINST_CASES]
    commit, before, after = side_by_side(rev, cases, cfg.repeats)
    rows = []
    for (label, _), b, a in zip(AGAINST_CASES, before, after, strict=True):
        ratio = a / b
        rows.append([label, fmt_rate(b), fmt_rate(a), f"{ratio:.3f}", verdict(ratio >= TARGET_AGAINST)])
    print_table(
        f"5. This tree against {commit} (fresh process each, taking turns; N=100, float64, 1 thread; "
        f"ratio >= {TARGET_AGAINST})",
        ["case", f"before ({commit})", "after", "ratio", "verdict"],
        rows,
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short run with fewer steps and runs")
    parser.add_argument("--repeats", type=int, default=None, help="timed repeats per measurement (median)")
    parser.add_argument("--against", metavar="REV", default=None, help="also time this tree against commit REV")
    parser.add_argument("--tables", default="1,2,3,4,5", help="which tables to print (default: all)")
    args = parser.parse_args(argv)
    cfg = QUICK if args.quick else DEFAULT
    if args.repeats is not None:
        if args.repeats < 1:
            parser.error("--repeats must be >= 1")
        cfg = dataclasses.replace(cfg, repeats=args.repeats)

    t0 = time.perf_counter()
    print_machine()
    print(f"  mode                : {'quick' if args.quick else 'default'}")
    for dtype in ("float64", "float32"):
        print(f"  warm-up {dtype}     : {warm_up(dtype):.2f} s (compile or cache load)")
    tables = {t.strip() for t in args.tables.split(",")}
    for key, table in (("1", table_grid), ("2", table_headline), ("3", table_sizes), ("4", table_strategies)):
        if key in tables:
            table(cfg)
    if args.against and "5" in tables:
        table_against(args.against, cfg)
    print(f"\nTotal time: {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
