"""Estimate the wall time of Exp 2 at paper scale (91,800 runs, cap 8000) from a random sample of its runs.

    python benchmarks/estimate_exp2.py [--sample 300] [--workers 2] [--seed 0]

Draws runs uniformly at random from the full design (every condition equally likely), times each on
one core, and projects the total as (mean run cost) x 91,800 / cores, with a bootstrap 90% interval.
"""

from __future__ import annotations

import argparse
import os
import random
import time

import numpy as np

from shepherding import simulate
from shepherding.experiments import experiment


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample", type=int, default=300)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scale", default="paper", choices=["quick", "paper"])
    args = ap.parse_args()
    spec = experiment("exp2", args.scale)
    runs = list(spec.runs())
    sample = random.Random(args.seed).sample(runs, min(args.sample, len(runs)))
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
    cost, steps = np.array(cost), np.array(steps, dtype=float)
    rng = np.random.default_rng(args.seed)
    boots = [rng.choice(cost, len(cost)).mean() for _ in range(2000)]
    total = len(runs) / args.workers
    lo, hi = np.quantile(boots, [0.05, 0.95]) * total
    est = cost.mean() * total
    print(f"sample: {len(sample)} of {len(runs)} runs, {wall:.1f} core-seconds; success {np.mean(success):.0%}, "
          f"mean steps {steps.mean():.0f}, capped {np.mean(steps == 8000):.0%}")  # fmt: skip
    print(f"Exp 2 ({args.scale}) projected: {est / 3600:.2f} h (90% interval {lo / 3600:.2f}-{hi / 3600:.2f} h) "
          f"on {args.workers} cores, kernel time only (a sweep adds ~4%)")  # fmt: skip


if __name__ == "__main__":
    main()
