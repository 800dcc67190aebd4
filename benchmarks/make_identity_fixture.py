"""Record the steps and success of 40 random Exp 2 conditions (5 seeds each, capped at 2,000 steps) as a fixture.

    python benchmarks/make_identity_fixture.py [--out tests/fixtures/exp2_identity.json]

``tests/test_identity_fixture.py`` re-runs every recorded run and asserts the same steps and success, run for
run, in float64. The fixture pins the kernel's results as they were when it was generated (its ``commit``),
so an optimisation of the kernel that changes any result fails that test. Regenerate it only on purpose, for
a change of the model that is meant to change results, and say so in the commit.

The conditions are drawn uniformly (``--seed``) from the paper-scale Exp 2 grid: M = 1..10, density 0..10% in
steps of 0.2%, P1..P6, N = 100, ratio 1.5, dogs in the dog box. The seeds are the experiment's own run
seeds of replicates 0..4, so each fixture run is the start of a paper-scale run, cut at 2,000 steps.
"""

from __future__ import annotations

import argparse
import json
import random
import subprocess
import time
from pathlib import Path

from shepherding import simulate
from shepherding.experiments import experiment

ROOT = Path(__file__).resolve().parent.parent
CAP = 2000
CONDITIONS = 40
SEEDS = 5


def fixture_runs(seed: int = 0) -> list[dict]:
    """The fixture's conditions: axis values, the scenario at the cap, and the seeds of replicates 0..4."""
    spec = experiment("exp2", "paper")
    by_condition: dict[tuple, list] = {}
    for run in spec.runs():
        if run.replicate < SEEDS:
            by_condition.setdefault(run.condition, []).append(run)
    chosen = random.Random(seed).sample(sorted(by_condition), CONDITIONS)
    out = []
    for condition in chosen:
        runs = sorted(by_condition[condition], key=lambda r: r.replicate)
        out.append({"condition": dict(condition), "scenario": runs[0].scenario.replace(max_steps=CAP),
                    "seeds": [r.seed for r in runs]})  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "tests" / "fixtures" / "exp2_identity.json")
    ap.add_argument("--seed", type=int, default=0, help="draw of the conditions")
    args = ap.parse_args()
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    start = time.perf_counter()
    rows = []
    for item in fixture_runs(args.seed):
        res = simulate(item["scenario"], item["seeds"], dtype="float64")
        rows.append({
            "condition": item["condition"],
            "seeds": [str(s) for s in item["seeds"]],  # 63-bit seeds: exact as text in any JSON reader
            "steps": [int(s) for s in res.steps],
            "success": [bool(s) for s in res.success],
        })  # fmt: skip
    doc = {
        "what": f"Exp 2 (paper scale): {CONDITIONS} random conditions x {SEEDS} run seeds, cap {CAP}, float64",
        "generated_by": f"python benchmarks/make_identity_fixture.py --seed {args.seed}",
        "commit": commit,
        "draw_seed": args.seed,
        "cap": CAP,
        "runs": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    n = sum(len(r["steps"]) for r in rows)
    ok = sum(sum(r["success"]) for r in rows)
    print(f"{args.out}: {n} runs, {ok} successes, {time.perf_counter() - start:.1f} s (commit {commit[:10]})")


if __name__ == "__main__":
    main()
