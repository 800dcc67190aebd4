"""Record the steps and success of 40 random Exp 2 conditions (5 seeds each, capped at 2,000 steps) as a fixture.

    python benchmarks/make_identity_fixture.py [--out tests/fixtures/exp2_identity.json]
    python benchmarks/make_identity_fixture.py --dense [--out tests/fixtures/exp2_identity_dense.json]

``tests/test_identity_fixture.py`` re-runs every recorded run and asserts the same steps and success, run for
run, in float64. The fixture pins the kernel's results as they were when it was generated (its ``commit``),
so an optimisation of the kernel that changes any result fails that test. Regenerate it only on purpose, for
a change of the model that is meant to change results, and say so in the commit.

The conditions are drawn uniformly (``--seed``) from the paper-scale Exp 2 grid: M = 1..10, density 0..10% in
steps of 0.2%, P1..P6, N = 100, ratio 1.5, dogs in the dog box. The seeds are the experiment's own run
seeds of replicates 0..4, so each fixture run is the start of a paper-scale run, cut at 2,000 steps.

``--dense`` draws 30 conditions x 10 seeds from the corner where a last-bit change shows most: M >= 7 dogs and
densities of 6% or more. There a sheep has several obstacles and many neighbours in range, the dogs crowd the
flock, and about 1% of runs end otherwise after a one-ulp change in one sheep's obstacle push. The masked
obstacle scan of ``ef3847f`` and the inlined exp after it did that: at ``23db3a0``, 34 of 3,000 such runs moved
against 2 of 3,000 drawn from the whole grid, and the 200-run uniform fixture caught none of them
(docs/performance.md#exactness).

The fixture holds the results of the tree whose ``shepherding`` is imported: to record the pre-optimisation
kernel, run this script with ``PYTHONPATH=<worktree at 991ba7f>/src`` (and ``NUMBA_CPU_NAME=skylake-avx512``,
which that tree does not set itself); the commit written is that tree's.
"""

from __future__ import annotations

import argparse
import json
import random
import subprocess
import time
from pathlib import Path

import shepherding
from shepherding import simulate
from shepherding.experiments import experiment

ROOT = Path(__file__).resolve().parent.parent
CAP = 2000
CONDITIONS = 40
SEEDS = 5
DENSE_CONDITIONS = 30
DENSE_SEEDS = 10
DENSE_MIN_DOGS = 7
DENSE_MIN_DENSITY = 0.06


def dense(condition: dict) -> bool:
    """Whether a condition is in the ``--dense`` corner: M >= 7 and density >= 6%."""
    return condition["n_dogs"] >= DENSE_MIN_DOGS and condition["density"] >= DENSE_MIN_DENSITY - 1e-12


def fixture_runs(seed: int = 0, dense_only: bool = False) -> list[dict]:
    """The fixture's conditions: axis values, the scenario at the cap, and the seeds of replicates 0..4
    (0..9 with ``dense_only``, which draws from the dense corner only)."""
    spec = experiment("exp2", "paper")
    n_seeds, n_conditions = (DENSE_SEEDS, DENSE_CONDITIONS) if dense_only else (SEEDS, CONDITIONS)
    by_condition: dict[tuple, list] = {}
    for run in spec.runs():
        if run.replicate < n_seeds and (not dense_only or dense(dict(run.condition))):
            by_condition.setdefault(run.condition, []).append(run)
    chosen = random.Random(seed).sample(sorted(by_condition), n_conditions)
    out = []
    for condition in chosen:
        runs = sorted(by_condition[condition], key=lambda r: r.replicate)
        out.append({"condition": dict(condition), "scenario": runs[0].scenario.replace(max_steps=CAP),
                    "seeds": [r.seed for r in runs]})  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="default: tests/fixtures/exp2_identity[_dense].json")
    ap.add_argument("--seed", type=int, default=0, help="draw of the conditions")
    ap.add_argument("--dense", action="store_true", help=f"{DENSE_CONDITIONS} conditions x {DENSE_SEEDS} seeds "
                    f"with M >= {DENSE_MIN_DOGS} and density >= {DENSE_MIN_DENSITY:.0%}")  # fmt: skip
    args = ap.parse_args()
    if args.out is None:
        args.out = ROOT / "tests" / "fixtures" / ("exp2_identity_dense.json" if args.dense else "exp2_identity.json")
    tree = Path(shepherding.__file__).resolve().parents[2]  # the tree whose kernel is recorded
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=tree, capture_output=True, text=True).stdout.strip()
    start = time.perf_counter()
    rows = []
    for item in fixture_runs(args.seed, args.dense):
        res = simulate(item["scenario"], item["seeds"], dtype="float64")
        rows.append({
            "condition": item["condition"],
            "seeds": [str(s) for s in item["seeds"]],  # 63-bit seeds: exact as text in any JSON reader
            "steps": [int(s) for s in res.steps],
            "success": [bool(s) for s in res.success],
        })  # fmt: skip
    n_seeds, n_conditions = (DENSE_SEEDS, DENSE_CONDITIONS) if args.dense else (SEEDS, CONDITIONS)
    where = f" with M >= {DENSE_MIN_DOGS} and density >= {DENSE_MIN_DENSITY:.0%}" if args.dense else ""
    doc = {
        "what": f"Exp 2 (paper scale): {n_conditions} random conditions{where} x {n_seeds} run seeds, cap {CAP}, "
        "float64",
        "generated_by": "python benchmarks/make_identity_fixture.py"
        + (" --dense" if args.dense else "")
        + f" --seed {args.seed}",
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
