"""Orchestration overhead of a sweep: the same runs through ``shepherding sweep`` (planning, worker
processes, chunking, Parquet shards, manifest) versus direct kernel calls (``simulate`` on every run at
once with all cores), measured in one benchmark run.

Each measurement is a fresh Python process, so both sides pay the same start-up (imports, loading the
compiled kernels from the cache) and the difference is the orchestration alone. ``--in-process``
times the direct calls inside this process instead (no start-up at all on that side).

    python benchmarks/bench_sweep.py [--experiment exp1] [--scale paper|quick] [--workers 2] [--in-process]

Prints both wall times (median of --repeats, alternating) and the overhead; the target is at most 5%.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

DIRECT = """
import sys
from shepherding import simulate
from shepherding.experiments import experiment
runs = list(experiment(sys.argv[1], sys.argv[2]).runs())
simulate([r.scenario for r in runs], [r.seed for r in runs], threads=int(sys.argv[3]))
"""


def timed(cmd: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def direct_subprocess(args) -> float:
    return timed([sys.executable, "-c", DIRECT, args.experiment, args.scale, str(args.workers)])


def direct_in_process(args) -> float:
    from shepherding import simulate
    from shepherding.experiments import experiment

    runs = list(experiment(args.experiment, args.scale).runs())
    start = time.perf_counter()
    simulate([r.scenario for r in runs], [r.seed for r in runs], threads=args.workers)
    return time.perf_counter() - start


def sweep_subprocess(args) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "shepherding", "sweep", args.experiment, "--scale", args.scale,
               "--out", os.path.join(tmp, "store"), "--workers", str(args.workers)]  # fmt: skip
        return timed(cmd)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--experiment", default="exp1")
    ap.add_argument("--scale", default="paper", choices=["quick", "paper"])
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--in-process", action="store_true", help="time the direct calls inside this process")
    args = ap.parse_args()
    from shepherding.experiments import experiment

    n = experiment(args.experiment, args.scale).n_runs
    mode = "in this process" if args.in_process else "fresh process each"
    print(f"{args.experiment} ({args.scale}): {n} runs, {args.workers} workers/threads, direct calls {mode}, "
          f"median of {args.repeats}")  # fmt: skip
    subprocess.run(
        [sys.executable, "-m", "shepherding", "run", "--seed", "0", "--max-steps", "1", "--json"],
        check=True,
        stdout=subprocess.DEVNULL,
    )  # fmt: skip  (compile or load the kernels once)
    direct = direct_in_process if args.in_process else direct_subprocess
    d, s = [], []
    for i in range(args.repeats):  # alternate, so drifts in machine load hit both alike
        d.append(direct(args))
        s.append(sweep_subprocess(args))
        print(f"  repeat {i + 1}: direct {d[-1]:7.2f} s   sweep {s[-1]:7.2f} s")
    dm, sm = statistics.median(d), statistics.median(s)
    overhead = sm / dm - 1
    print(f"direct kernel calls: {dm:.2f} s   sweep: {sm:.2f} s   overhead: {overhead:+.1%}   (target <= +5%)")
    print("PASS" if overhead <= 0.05 else "FAIL")


if __name__ == "__main__":
    main()
