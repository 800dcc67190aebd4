"""The leaderboard's statistics on hand-made runs: Wilson and bootstrap intervals per task and tier, the ranking
(a task a strategy cannot run counts 0), the win/loss table (mirrored), and the calibration verdicts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from shepherding.analysis.summary import bootstrap_mean_interval, wilson_interval
from shepherding.suite.format import load_suite
from shepherding.suite.report import SuiteRun, calibration_table, ranking, task_table, tier_table, win_loss

TASK = """
[[tasks]]
name = "{name}"
tier = "{tier}"
family = "f"
description = "d"
target = {target}
axis = "speed_ratio"
value = 2.0

[tasks.settings]
n_sheep = 10
speed_ratio = 2.0
max_steps = 100

[tasks.reference]
strategy = "elfiqi"
success = {target}
runs = 10
seeds = "build"
interval = [{lo}, {hi}]
interval_kind = "test"
"""

HEAD = """
[suite]
name = "stats"
version = 1
description = "d"
reference = "elfiqi"
evaluation_runs = 10
interval_level = 0.95

[suite.built]
package_version = "t"
commit = ""
date = "2026-12-15"
how = "by hand"
build_runs = 10
"""


@pytest.fixture
def run(tmp_path: Path) -> SuiteRun:
    text = HEAD + "".join(
        TASK.format(name=n, tier=t, target=p, lo=lo, hi=hi)
        for n, t, p, lo, hi in [("a", "easy", 0.9, 0.7, 1.0), ("b", "hard", 0.1, 0.0, 0.3), ("c", "hard", 0.1, 0, 0.2)]
    )
    path = tmp_path / "stats.toml"
    path.write_text(text, encoding="utf-8")
    suite = load_suite(path)
    rng = np.random.default_rng(3)
    rows = []
    # elfiqi: 9/10 on a, 2/10 on b, 4/10 on c (outside c's stated [0, 0.2]); other: 10/10 on a, 2/10 on b (slower)
    plan = {("elfiqi", "a"): 9, ("elfiqi", "b"): 2, ("elfiqi", "c"): 4, ("other", "a"): 10, ("other", "b"): 2}
    for (strategy, task), wins in plan.items():
        for i in range(10):
            ok = i < wins
            steps = int(rng.integers(20, 60)) + (30 if strategy == "other" else 0) if ok else 100
            rows.append({"slug": strategy, "strategy": strategy, "task": task, "seed": i, "success": ok,
                         "steps": float(steps), "max_steps": 100, "error": None})  # fmt: skip
    strategies = {
        "elfiqi": {"strategy": "elfiqi", "load": "elfiqi", "policy": False, "description": "", "skipped": []},
        "other": {"strategy": "other", "load": "other", "policy": False, "description": "", "skipped": ["c"]},
    }
    return SuiteRun(tmp_path, suite, strategies, pd.DataFrame(rows))


def test_task_and_tier_tables_use_wilson_and_bootstrap(run):
    tasks = task_table(run)
    assert list(tasks.task) == ["a", "a", "b", "b", "c"]  # the suite's order
    row = tasks[(tasks.task == "c")].iloc[0]
    lo, hi = wilson_interval(4, 10)
    assert (row.successes, row.runs) == (4, 10) and row.sr_lo == pytest.approx(lo) and row.sr_hi == pytest.approx(hi)
    steps = run.runs[(run.runs.task == "c")].steps.to_numpy()
    assert (row.mean_lo, row.mean_hi) == pytest.approx(bootstrap_mean_interval(steps, n_boot=2000, seed=0))
    tiers = tier_table(run)
    hard = tiers[(tiers.tier == "hard") & (tiers.strategy == "elfiqi")].iloc[0]
    assert (hard.tasks, hard.runs, hard.success_rate) == (2, 20, pytest.approx(0.3))
    assert list(tiers.tier) == ["easy", "easy", "hard", "hard"]


def test_ranking_counts_a_task_not_run_as_zero_and_wins_outright(run):
    rank = ranking(run)
    # elfiqi: (0.9 + 0.2 + 0.4) / 3 = 0.5; other: (1.0 + 0.2 + 0) / 3 = 0.4
    assert list(rank.strategy) == ["elfiqi", "other"]
    assert rank.mean_success.tolist() == pytest.approx([0.5, 0.4])
    assert rank.tasks_run.tolist() == [3, 2]
    # a: other wins (1.0 > 0.9); b: level rates, elfiqi faster; c: elfiqi alone (not a win: nobody to beat)
    assert rank.tasks_won.tolist() == [1, 1]


def test_win_loss_is_mirrored(run):
    wl = win_loss(run)
    assert wl.loc["elfiqi", "other"] == "1-1-0" and wl.loc["other", "elfiqi"] == "1-1-0"
    assert wl.loc["elfiqi", "elfiqi"] == "-"


def test_calibration_says_which_tasks_lie_in_their_interval(run):
    cal = calibration_table(run)
    assert cal.set_index("task").within.to_dict() == {"a": True, "b": True, "c": False}
    assert cal.measured.tolist() == pytest.approx([0.9, 0.2, 0.4])
