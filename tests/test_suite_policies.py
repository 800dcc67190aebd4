"""Policies on a suite: dogs moved by a function of the observations (or a trained model), on the evaluation seeds,
into a store like a strategy's; resumable; failures stored as errors; bad input one line, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest

from shepherding.cli import main
from shepherding.envs.policy import evaluate
from shepherding.experiments.store import Store
from shepherding.suite.format import SuiteError, load_suite
from shepherding.suite.policies import load_policy, parse_policy
from shepherding.suite.report import ranking, read_suite_run, write_suite_report
from shepherding.suite.run import run_suite

ROOT = Path(__file__).resolve().parents[1]
POLICY = f"{ROOT / 'examples' / 'policies' / 'behind_flock.py'}:act"

SUITE = """
[suite]
name = "policy-test"
version = 1
description = "two small tasks"
reference = "elfiqi"
evaluation_runs = 3
interval_level = 0.95

[suite.built]
package_version = "test"
commit = ""
date = "2026-12-15"
how = "by hand"
build_runs = 3

[[tasks]]
name = "one-dog"
tier = "easy"
family = "ratio"
description = "one dog"
target = 0.9
axis = "speed_ratio"
value = 2.0

[tasks.settings]
n_sheep = 8
speed_ratio = 2.0
max_steps = 150
"dispersion.every" = 0

[[tasks]]
name = "two-dogs"
tier = "hard"
family = "dogs"
description = "two dogs"
target = 0.1
axis = "n_dogs"
value = 2

[tasks.settings]
n_sheep = 8
n_dogs = 2
dog_start = "box"
max_steps = 150
"dispersion.every" = 0
"""


@pytest.fixture
def suite_file(tmp_path: Path) -> Path:
    path = tmp_path / "policy-test.toml"
    path.write_text(SUITE, encoding="utf-8")
    return path


def test_a_policy_runs_on_the_evaluation_seeds_exactly_as_evaluate_runs_it(tmp_path, suite_file):
    suite = load_suite(suite_file)
    out = tmp_path / "run"
    summary = run_suite(suite, ["elfiqi"], out, workers=1, policies=[f"behind={POLICY}"])
    assert summary.sweeps["behind"].done == 6 and summary.sweeps["behind"].errors == 0
    df = Store(out / "behind").read(columns=["variant", "seed", "strategy", "steps", "success", "error"])
    ref = Store(out / "elfiqi").read(columns=["variant", "seed"])
    assert len(df) == 6 and set(df.strategy) == {"behind"} and df.error.isna().all()
    # the same runs (seeds) as every strategy's
    assert sorted(zip(df.variant, df.seed, strict=True)) == sorted(zip(ref.variant, ref.seed, strict=True))
    act = load_policy(parse_policy(f"b={POLICY}"))
    for task in suite.tasks:
        want = evaluate(act, task.scenario(), suite.evaluation_seeds(task.name))
        got = df[df.variant == task.name].set_index("seed").loc[want.seed]
        assert list(got.steps) == list(want.steps) and list(got.success) == list(want.success)
    # a resume runs nothing; the report ranks the policy beside the strategy
    again = run_suite(suite, ["elfiqi"], out, workers=1, policies=[f"behind={POLICY}"])
    assert again.sweeps["behind"].done == 0 and again.sweeps["behind"].skipped == 6
    assert sorted(ranking(read_suite_run(out)).strategy) == ["behind", "elfiqi"]
    page = write_suite_report(out).read_text(encoding="utf-8")
    assert "behind" in page and "policies' runs are not replayed" in page


def test_a_failing_policy_has_its_runs_stored_as_errors(tmp_path, suite_file):
    bad = tmp_path / "bad.py"
    bad.write_text("def act(obs):\n    raise RuntimeError('no idea what to do')\n", encoding="utf-8")
    out = tmp_path / "run"
    summary = run_suite(load_suite(suite_file), [], out, policies=[f"bad={bad}:act"])
    assert summary.sweeps["bad"].errors == 6
    df = Store(out / "bad").read(columns=["error", "success"])
    assert (~df.success).all() and df.error.str.contains("RuntimeError: no idea what to do").all()
    assert read_suite_run(out).runs.error.notna().sum() == 6


@pytest.mark.parametrize(
    ("policy", "words"),
    [
        ("nameless", "expected NAME=SOURCE"),
        ("b=missing.py:act", "no such file"),
        ("bad name=x.py:act", "may hold letters"),
        ("b={readme}", "neither a model file"),
        ("b={policy_dir}/behind_flock.py:nothing", "has no function 'nothing'"),
        ("b={broken}:act", "failed to import: SyntaxError"),
    ],
)
def test_bad_policies_are_one_line_and_write_nothing(tmp_path, suite_file, capsys, policy, words):
    broken = tmp_path / "broken.py"
    broken.write_text("def act(obs:\n", encoding="utf-8")
    policy = policy.format(readme=ROOT / "README.md", policy_dir=ROOT / "examples" / "policies", broken=broken)
    out = tmp_path / "run"
    code = main(["suite", "run", str(suite_file), "--strategy", "elfiqi", "--policy", policy, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and words in err[0], err
    assert not out.exists()


def test_a_model_file_needs_the_rl_extra(tmp_path):
    model = tmp_path / "model.zip"
    model.write_bytes(b"PK\x05\x06" + b"\0" * 18)  # an empty zip
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        with pytest.raises(SuiteError, match=r"needs Stable-Baselines3: pip install 'shepherding\[rl\]'"):
            load_policy(parse_policy(f"m={model}"))
    else:
        with pytest.raises(SuiteError, match="not a loadable PPO model"):
            load_policy(parse_policy(f"m={model}"))


def test_policy_and_strategy_names_must_differ(tmp_path, suite_file):
    with pytest.raises(SuiteError, match="taken by another strategy or policy"):
        run_suite(load_suite(suite_file), ["elfiqi"], tmp_path / "run", policies=[f"elfiqi={POLICY}"])
    assert not (tmp_path / "run").exists()
