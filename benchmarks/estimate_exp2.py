"""Estimate the wall time of Exp 2 at paper scale (91,800 runs, cap 8000) from a random sample of its runs.

    python benchmarks/estimate_exp2.py [--sample 900] [--workers 2] [--seed 1] [--against REV] [--chunks 6]

Draws runs uniformly at random from the full design (every condition equally likely) and projects the total two
ways:

- one run at a time: each run timed alone on one core, the total as (mean run cost) x 91,800 / cores, with a
  bootstrap 90% interval;
- as a sweep runs it (the headline): the same sample through the sweep's own runner (``--workers`` worker
  processes at once, chunks, shards into a temporary store), its wall time x 91,800 / sample. On this project's
  2-core machine two workers at once run each run 8-16% slower than one alone (shared caches, memory and
  clock), so the first projection is optimistic by that much. The workers' start (spawning processes, loading
  the kernels), which a sweep pays once, is timed apart on one-step runs and taken off. ``--no-sweep`` skips this one.

``--against REV`` times the same sample in this tree and in commit REV (checked out in a temporary worktree,
``benchmarks/compare.py``), in fresh processes that take turns chunk by chunk (before, after, before, ...),
each run in CPU time on one thread, and prints both projections and their ratio. Both trees must run the
same runs to the same ends: the script checks that every run's steps and success agree.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import random
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from shepherding import simulate
from shepherding.experiments import experiment

sys.path.insert(0, str(Path(__file__).resolve().parent))

# Runs in the measured tree: argv[1] is JSON {"scale", "seed", "sample", "indices"}; prints one JSON list of
# [cpu seconds, steps, success] per run. The sample is drawn again here, from the same design.
WORKER = r"""
import json, random, sys, time
from shepherding import simulate
from shepherding.experiments import experiment
job = json.loads(sys.argv[1])
runs = list(experiment("exp2", job["scale"]).runs())
sample = random.Random(job["seed"]).sample(runs, job["sample"])
simulate(sample[0].scenario.replace(max_steps=1), [0], threads=1)  # load (or compile) the kernels, untimed
out = []
for i in job["indices"]:
    r = sample[i]
    t = time.process_time()
    res = simulate(r.scenario, [r.seed], threads=1)
    out.append([time.process_time() - t, int(res.steps[0]), bool(res.success[0])])
print(json.dumps(out))
"""


def project(cost: np.ndarray, total_runs: int, workers: int, seed: int) -> tuple[float, float, float]:
    """(estimate, 5%, 95%) hours: mean cost per run x runs / workers, bootstrap interval."""
    rng = np.random.default_rng(seed)
    boots = [rng.choice(cost, len(cost)).mean() for _ in range(2000)]
    lo, hi = np.quantile(boots, [0.05, 0.95]) * total_runs / workers
    return cost.mean() * total_runs / workers / 3600, lo / 3600, hi / 3600


def against(rev: str, args: argparse.Namespace, total_runs: int, n: int) -> None:
    from compare import git, measure, snapshot, worktree

    commit = git("rev-parse", "--short", rev)
    chunks = np.array_split(np.arange(n), max(1, min(args.chunks, n)))
    before: list[list] = []
    after: list[list] = []
    started = time.perf_counter()
    with (
        worktree(rev) as old,
        snapshot() as new,  # the tree as it is now: edits while this runs do not reach the measurement
        tempfile.TemporaryDirectory(prefix="shepherding-estimate-numba-") as cache,
    ):
        for k, idx in enumerate(chunks):
            job = {"scale": args.scale, "seed": args.seed, "sample": n, "indices": [int(i) for i in idx]}
            before += measure(old, job, Path(cache) / "before", WORKER)
            after += measure(new, job, Path(cache) / "after", WORKER)
            print(f"  chunk {k + 1}/{len(chunks)} done ({time.perf_counter() - started:.0f} s)", flush=True)
    differ = sum(b[1:] != a[1:] for b, a in zip(before, after, strict=True))
    cb = np.array([b[0] for b in before])
    ca = np.array([a[0] for a in after])
    eb, lb, hb = project(cb, total_runs, args.workers, args.seed)
    ea, la, ha = project(ca, total_runs, args.workers, args.seed)
    steps = np.array([a[1] for a in after], dtype=float)
    print(f"sample: {n} of {total_runs} runs (seed {args.seed}); success {np.mean([a[2] for a in after]):.0%}, "
          f"mean steps {steps.mean():.0f}, capped {np.mean(steps == 8000):.0%}")  # fmt: skip
    print(f"runs whose steps or success differ between the trees: {differ} of {n}")
    print(f"before ({commit}): {eb:.2f} h (90% interval {lb:.2f}-{hb:.2f} h), {cb.sum():.1f} CPU-seconds")
    print(f"after (this tree): {ea:.2f} h (90% interval {la:.2f}-{ha:.2f} h), {ca.sum():.1f} CPU-seconds")
    print(f"speed-up before / after: {cb.sum() / ca.sum():.3f}x  (Exp 2 ({args.scale}) on {args.workers} cores, "
          "one run at a time; without --against the script also measures the sample as a sweep runs it)")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample", type=int, default=300)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scale", default="paper", choices=["quick", "paper"])
    ap.add_argument("--against", metavar="REV", default=None, help="also time commit REV on the same sample")
    ap.add_argument("--chunks", type=int, default=6, help="turns per tree with --against")
    ap.add_argument("--no-sweep", action="store_true", help="skip the measurement through the sweep's runner")
    args = ap.parse_args()
    if args.sample < 1 or args.workers < 1 or args.chunks < 1:
        ap.error("--sample, --workers and --chunks must be >= 1")
    spec = experiment("exp2", args.scale)
    runs = list(spec.runs())
    n = min(args.sample, len(runs))
    if args.against:
        against(args.against, args, len(runs), n)
        return
    sample = random.Random(args.seed).sample(runs, n)
    simulate(sample[0].scenario.replace(max_steps=1), [0])  # load the kernels
    cost, steps, success = [], [], []
    start = time.perf_counter()
    for r in sample:  # one at a time on one core: each run's own cost in core-seconds
        t = time.perf_counter()
        res = simulate(r.scenario, [r.seed], threads=1)
        cost.append(time.perf_counter() - t)
        steps.append(int(res.steps[0]))
        success.append(bool(res.success[0]))
    wall = time.perf_counter() - start
    est, lo, hi = project(np.array(cost), len(runs), args.workers, args.seed)
    steps_a = np.array(steps, dtype=float)
    print(f"sample: {len(sample)} of {len(runs)} runs, {wall:.1f} core-seconds; success {np.mean(success):.0%}, "
          f"mean steps {steps_a.mean():.0f}, capped {np.mean(steps_a == 8000):.0%}")  # fmt: skip
    print(f"one run at a time: {est:.2f} h (90% interval {lo:.2f}-{hi:.2f} h) = the runs' cost on one core "
          f"/ {args.workers} cores")  # fmt: skip
    if args.no_sweep:
        return
    swept, n_chunks = sweep_wall(sample, args.workers)
    hours = swept * len(runs) / len(sample) / 3600
    print(f"as a sweep runs it: {hours:.2f} h = {swept:.1f} s of wall for the sample through the sweep's runner "
          f"({args.workers} worker processes at once, {n_chunks} chunks) x {len(runs)} / {len(sample)}")  # fmt: skip
    print(
        f"Exp 2 ({args.scale}) projected on {args.workers} cores: {hours:.2f} h "
        f"(two workers at once run {swept * args.workers / wall:.2f}x slower per run than one alone)"
    )


def sweep_wall(sample, workers: int) -> tuple[float, int]:
    """Wall seconds to run ``sample`` as ``shepherding sweep`` does (its local runner: worker processes, chunks,
    shards into a temporary store), and the number of chunks. Chunks hold at most 10 runs, and only runs of one
    shape (N, M, obstacle count) share one, so a random sample makes chunks of 1-3 runs: one kernel call each,
    about 0.35 ms of call overhead per run (under 1% of its cost), and a short tail at the end."""
    from shepherding.experiments.interrupt import SignalGuard
    from shepherding.experiments.store import Store
    from shepherding.experiments.sweep import _Counter, _run_local, make_chunks

    def timed(chunks) -> float:
        with tempfile.TemporaryDirectory(prefix="shepherding-estimate-") as tmp:
            store = Store(tmp)
            guard = SignalGuard()
            with store.locked(), guard:
                counter = _Counter(None, store, guard)
                t = time.perf_counter()
                _run_local("exp2", chunks, workers, 1, counter)
                return time.perf_counter() - t

    # the worker processes' start (a sweep pays it once, not once per 900 runs): one-step runs, timed apart
    start = timed([[dataclasses.replace(r, scenario=r.scenario.replace(max_steps=1))] for r in sample[:workers]])
    chunks = make_chunks(sample, workers, 10)
    return max(timed(chunks) - start, 0.0), len(chunks)


if __name__ == "__main__":
    main()
