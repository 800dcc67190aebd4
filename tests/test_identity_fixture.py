"""The kernel's results are those recorded in tests/fixtures/exp2_identity.json, run for run, in float64.

The fixture holds 40 random Exp 2 conditions x 5 run seeds, capped at 2,000 steps, recorded by
``benchmarks/make_identity_fixture.py`` at the commit it names; ``exp2_identity_dense.json`` holds 30 more x 10
seeds from the corner with M >= 7 dogs and density >= 6%, where a one-ulp change shows most often. A change
that alters any run's steps or success (a kernel optimisation that is not exact, a reordered random draw) fails
here; a change meant to alter the model must regenerate the fixtures on purpose, and say so.

The bits belong to the code-generation target too: the fixtures hold what code compiled for
``skylake-avx512`` gives (src/shepherding/_target.py), so these checks skip on a host that compiles for
another target (docs/performance.md#one-code-generation-target).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from shepherding import simulate
from shepherding._target import REFERENCE_CPU, TARGET
from shepherding.experiments import experiment
from shepherding.experiments.spec import build

FIXTURE = Path(__file__).parent / "fixtures" / "exp2_identity.json"
DOC = json.loads(FIXTURE.read_text(encoding="utf-8"))
DENSE = json.loads((FIXTURE.parent / "exp2_identity_dense.json").read_text(encoding="utf-8"))
ROWS = [("uniform", i, row) for i, row in enumerate(DOC["runs"])] + [
    ("dense", i, row) for i, row in enumerate(DENSE["runs"])
]
TRAJECTORIES = json.loads((FIXTURE.parent / "exp2_trajectories.json").read_text(encoding="utf-8"))
exact = pytest.mark.skipif(
    TARGET != REFERENCE_CPU,
    reason=f"the kernels compile for {TARGET!r}, not {REFERENCE_CPU!r}: the recorded bits are {REFERENCE_CPU!r} code's",
)


def test_the_fixture_is_what_it_says():
    assert len(DOC["runs"]) == 40 and all(len(r["seeds"]) == 5 for r in DOC["runs"])
    successes = sum(sum(r["success"]) for r in DOC["runs"])
    assert 20 <= successes <= 180  # both outcomes, so both are pinned
    axes = dict(experiment("exp2", "paper").axes)
    for r in DOC["runs"]:
        c = r["condition"]
        assert c["n_dogs"] in axes["n_dogs"] and c["density"] in axes["density"] and c["pattern"] in axes["pattern"]


def test_the_dense_fixture_is_what_it_says():
    assert len(DENSE["runs"]) == 30 and all(len(r["seeds"]) == 10 for r in DENSE["runs"])
    assert DENSE["commit"] == DOC["commit"]  # both from the pre-optimisation kernel
    successes = sum(sum(r["success"]) for r in DENSE["runs"])
    assert 15 <= successes <= 285
    for r in DENSE["runs"]:
        assert r["condition"]["n_dogs"] >= 7 and r["condition"]["density"] >= 0.06 - 1e-12


@exact
@pytest.mark.parametrize("fixture,index,row", ROWS, ids=[f"{f}-{i}" for f, i, _ in ROWS])
def test_exp2_runs_are_identical_to_the_recorded_ones(fixture, index, row):
    spec = experiment("exp2", "paper")
    scenario = build({**spec.base, **row["condition"]}).replace(max_steps=DOC["cap"])
    res = simulate(scenario, [int(s) for s in row["seeds"]], dtype="float64")
    np.testing.assert_array_equal(res.steps, row["steps"], err_msg=f"{row['condition']}: steps")
    np.testing.assert_array_equal(res.success, row["success"], err_msg=f"{row['condition']}: success")


@exact
def test_exp2_trajectories_are_identical_bit_for_bit():
    """Every sheep and dog position at every step of 30 runs (3 per M = 1..10), against the hashes recorded by
    benchmarks/make_trajectory_fixture.py: stricter than steps and success, which survive most one-ulp changes."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    from make_trajectory_fixture import trajectory_hash

    spec = experiment("exp2", "paper")
    differ = []
    for row in TRAJECTORIES["runs"]:
        scenario = build({**spec.base, **row["condition"]}).replace(max_steps=TRAJECTORIES["cap"])
        steps, success, digest = trajectory_hash(scenario, int(row["seed"]))
        if (steps, success, digest) != (row["steps"], row["success"], row["sha256"]):
            differ.append(row["condition"])
    assert not differ, f"{len(differ)} of {len(TRAJECTORIES['runs'])} runs moved, e.g. {differ[0]}"
