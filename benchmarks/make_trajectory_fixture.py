"""Record a hash of every position at every step of 30 Exp 2 runs (capped at 1,000 steps) as a fixture.

    python benchmarks/make_trajectory_fixture.py [--out tests/fixtures/exp2_trajectories.json]

``tests/test_identity_fixture.py`` checks steps and success against ``exp2_identity.json``; this fixture is the
stricter check beside it: the SHA-256 of each run's recorded float64 sheep and dog positions, step by step,
so a kernel change that moves any agent by one ulp at any step fails, even where the outcome survives. The
runs are three for each M = 1..10 (density and pattern drawn at random from the paper-scale grid, ``--seed``),
each the experiment's own run seed of replicate 0, so both the scalar and the vectorised sums over the dogs
(docs/performance.md#dogs-push) and the obstacles' push are covered.

Generate it with the tree whose results it pins (for example ``PYTHONPATH=OLD_TREE/src python
benchmarks/make_trajectory_fixture.py``), and only on purpose: for a change meant to alter the model, said so
in the commit.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import random
import subprocess
import time
from pathlib import Path

import numpy as np

import shepherding
from shepherding import simulate
from shepherding.experiments import experiment

ROOT = Path(__file__).resolve().parent.parent
CAP = 1000
PER_M = 3


def fixture_runs(seed: int = 0) -> list:
    """The runs: ``PER_M`` conditions for each number of dogs, replicate 0 of each."""
    by_m: dict[int, list] = {}
    for run in experiment("exp2", "paper").runs():
        if run.replicate == 0:
            by_m.setdefault(run.scenario.n_dogs, []).append(run)
    rng = random.Random(seed)
    return [r for m in sorted(by_m) for r in rng.sample(by_m[m], PER_M)]


def trajectory_hash(scenario, seed: int) -> tuple[int, bool, str]:
    """(steps, success, SHA-256 of the float64 sheep and dog positions at every recorded step)."""
    res = simulate(scenario, [seed], dtype="float64", threads=1, record=True)
    t = res.trajectories[0]
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(t.sheep, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(t.dogs, dtype=np.float64).tobytes())
    return int(res.steps[0]), bool(res.success[0]), h.hexdigest()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "tests" / "fixtures" / "exp2_trajectories.json")
    ap.add_argument("--seed", type=int, default=0, help="draw of the conditions")
    args = ap.parse_args()
    tree = Path(shepherding.__file__).resolve().parent.parent.parent
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=tree, capture_output=True, text=True).stdout.strip()
    start = time.perf_counter()
    rows = []
    for run in fixture_runs(args.seed):
        steps, success, digest = trajectory_hash(run.scenario.replace(max_steps=CAP), run.seed)
        rows.append({"condition": dict(run.condition), "seed": str(run.seed), "steps": steps, "success": success,
                     "sha256": digest})  # fmt: skip
    doc = {
        "what": f"Exp 2 (paper scale): {PER_M} conditions per M = 1..10, replicate 0, cap {CAP}, float64, "
        "SHA-256 of every sheep and dog position at every step",
        "generated_by": f"python benchmarks/make_trajectory_fixture.py --seed {args.seed}",
        "commit": commit,
        "draw_seed": args.seed,
        "cap": CAP,
        "runs": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    ok = sum(r["success"] for r in rows)
    print(f"{args.out}: {len(rows)} runs, {ok} successes, {time.perf_counter() - start:.1f} s (tree at {commit[:10]})")


if __name__ == "__main__":
    main()
