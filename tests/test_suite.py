"""The suite format, building (with a stand-in for find_instances), running strategies on a suite, and the CLI's
one-line errors (docs/suite.md). Small: N = 10, caps 200-400, 4 evaluation runs per task."""

from __future__ import annotations

import json
import sys
import types
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from shepherding.cli import main
from shepherding.experiments.spec import ExperimentSpec
from shepherding.experiments.store import Store
from shepherding.scenario import Scenario
from shepherding.suite.build import beta_binomial_pmf, build_suite, load_definition, prediction_interval
from shepherding.suite.format import TIERS, SuiteError, load_suite, parse_suite, resolve, tier_of
from shepherding.suite.run import plan_suite_run

ROOT = Path(__file__).resolve().parents[1]
BEHIND = f"{ROOT / 'examples' / 'strategies' / 'behind.py'}:Behind"

SUITE = """
[suite]
name = "tiny-v1"
version = 1
description = "three small tasks for the tests"
reference = "elfiqi"
evaluation_runs = 4
interval_level = 0.95

[suite.built]
package_version = "0.1.0"
how = "written by hand"
build_runs = 10

[[tasks]]
name = "open"
tier = "easy"
family = "open"
description = "ten sheep, no obstacles"
target = 0.9
axis = "speed_ratio"
value = 1.5

[tasks.settings]
n_sheep = 10
n_dogs = 1
speed_ratio = 1.5
pattern = "P1"
dog_start = "fixed"
max_steps = 200
"dispersion.every" = 0

[tasks.reference]
strategy = "elfiqi"
success = 0.9
runs = 10
seeds = "by hand"
interval = [0.5, 1.0]
interval_kind = "a guess"
mean_steps = 80.5

[[tasks]]
name = "obstacles"
tier = "medium"
family = "obstacles"
description = "ten sheep among obstacles"
target = 0.5
axis = "density"
value = 0.02

[tasks.settings]
n_sheep = 10
speed_ratio = 1.5
density = 0.02
max_steps = 300
dispersion = { every = 0 }

[[tasks]]
name = "three-dogs"
tier = "hard"
family = "dogs"
description = "three dogs"
target = 0.1
axis = "n_dogs"
value = 3

[tasks.settings]
n_sheep = 10
n_dogs = 3
dog_start = "box"
max_steps = 400
"dispersion.every" = 0
"""


@pytest.fixture
def suite_file(tmp_path: Path) -> Path:
    path = tmp_path / "tiny-v1.toml"
    path.write_text(SUITE)
    return path


def test_suite_loads_and_round_trips(suite_file: Path, tmp_path: Path) -> None:
    suite = load_suite(suite_file)
    assert [t.name for t in suite.tasks] == ["open", "obstacles", "three-dogs"]
    assert suite.task("obstacles").settings["dispersion.every"] == 0  # nested tables read as dotted keys
    assert suite.task("open").reference.interval == (0.5, 1.0)
    assert suite.task("obstacles").reference is None
    assert suite.task("three-dogs").scenario().n_dogs == 3
    again = tmp_path / "again.toml"
    again.write_text(suite.to_toml())
    assert load_suite(again) == suite
    assert load_suite(again).to_toml() == suite.to_toml()


def test_evaluation_seeds_are_shared_and_fresh(suite_file: Path) -> None:
    suite = load_suite(suite_file)
    for task in suite.tasks:
        by_strategy = [[r.seed for r in suite.evaluation_spec(s, [task.name]).runs()] for s in ("elfiqi", BEHIND)]
        assert by_strategy[0] == by_strategy[1] == suite.evaluation_seeds(task.name)
        build = ExperimentSpec(name=f"{suite.name}/build", base={"strategy": "elfiqi"},
                               variants=((task.name, task.settings),), replicates=10)  # fmt: skip
        assert not {r.seed for r in build.runs()} & set(suite.evaluation_seeds(task.name))
    assert len({s for t in suite.tasks for s in suite.evaluation_seeds(t.name)}) == 3 * suite.evaluation_runs


def test_suite_run_stores_resumes_and_skips(suite_file: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    args = ["suite", "run", str(suite_file), "--strategy", "elfiqi", "--strategy", "strombom",
            "--strategy", BEHIND, "--out", str(out), "--workers", "1"]  # fmt: skip
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "note: strombom skips 1 task(s) it cannot herd: three-dogs" in err
    index = json.loads((out / "_strategies.json").read_text())["strategies"]
    assert sorted(index) == ["behind", "elfiqi", "strombom"]
    assert index["strombom"]["skipped"][0]["task"] == "three-dogs"
    assert index["behind"]["strategy"] == BEHIND
    assert load_suite(out / "_suite.toml") == load_suite(suite_file)
    rows = {slug: Store(out / slug).read(columns=["variant", "seed", "success", "error"]) for slug in index}
    assert {slug: len(df) for slug, df in rows.items()} == {"elfiqi": 12, "strombom": 8, "behind": 12}
    suite = load_suite(suite_file)
    for df in rows.values():
        assert df.error.isna().all()
        for task, g in df.groupby("variant"):
            assert sorted(g.seed) == sorted(suite.evaluation_seeds(task))
    shards = {slug: sorted(p.name for p in Store(out / slug).shards()) for slug in index}
    assert main(args) == 0  # resumes: nothing left to run
    assert "0 this session" in capsys.readouterr().err
    assert {slug: sorted(p.name for p in Store(out / slug).shards()) for slug in index} == shards
    other = tmp_path / "other.toml"
    other.write_text(SUITE.replace('name = "tiny-v1"', 'name = "tiny-v2"'))
    assert main(["suite", "run", str(other), "--strategy", "elfiqi", "--out", str(out)]) == 2
    assert "holds an evaluation of suite tiny-v1 v1, not tiny-v2 v1" in capsys.readouterr().err


def _bad(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


RAISING = "raise RuntimeError('broken on purpose')\n"

BAD_SUITES = {
    "malformed TOML": (_bad(SUITE, "version = 1", "version = = 1"), "invalid TOML"),
    "missing key": (_bad(SUITE, 'tier = "easy"\n', ""), "key 'tasks[0] (open).tier': missing"),
    "unknown key": (_bad(SUITE, "version = 1", "version = 1\ncolour = 2"), "key 'suite.colour': unknown"),
    "bad tier": (_bad(SUITE, 'tier = "easy"', 'tier = "trivial"'), "is not a tier"),
    "target 1": (_bad(SUITE, "target = 0.9", "target = 1.0"), "must be in (0, 1)"),
    "target 0": (_bad(SUITE, "target = 0.9", "target = 0"), "must be in (0, 1)"),
    "duplicate": (_bad(SUITE, 'name = "obstacles"', 'name = "open"'), "duplicate task name 'open'"),
    "bad settings": (_bad(SUITE, "n_sheep = 10", "n_sheep = -3"), "n_sheep"),
    "strategy in task": (_bad(SUITE, "n_sheep = 10", 'n_sheep = 10\nstrategy = "strombom"'), "not the dogs"),
    "interval order": (_bad(SUITE, "interval = [0.5, 1.0]", "interval = [0.9, 0.5]"), "low 0.9 > high 0.5"),
    "interval range": (_bad(SUITE, "interval = [0.5, 1.0]", "interval = [0.5, 1.2]"), "not within [0, 1]"),
    "value mismatch": (_bad(SUITE, "value = 1.5", "value = 2.5"), "differs from settings.speed_ratio"),
}


@pytest.mark.parametrize("case", list(BAD_SUITES))
def test_bad_suite_files_are_one_line(case: str, tmp_path: Path, capsys) -> None:
    text, expected = BAD_SUITES[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["suite", "run", str(path), "--strategy", "elfiqi", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and expected in err and str(path) in err, err
    assert not out.exists()


@pytest.mark.parametrize(
    "strategy, expected",
    [
        ("no-such-dogs", "strategy 'no-such-dogs' is unknown"),
        ("missing/file.py:Dogs", "not found"),
        ("RAISING:Dogs", "importing raising.py failed: RuntimeError: broken on purpose"),
    ],
)
def test_bad_strategies_are_one_line(strategy: str, expected: str, suite_file: Path, tmp_path: Path, capsys) -> None:
    plugin = tmp_path / "raising.py"
    plugin.write_text(RAISING)
    strategy = strategy.replace("RAISING", str(plugin))
    out = tmp_path / "out"
    args = ["suite", "run", str(suite_file), "--strategy", "elfiqi", "--strategy", strategy, "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and expected in err, err
    assert not out.exists()


def test_unknown_suite_names_the_builtins(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert main(["suite", "run", "no-such-suite", "--strategy", "elfiqi", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "suite 'no-such-suite' is unknown; built-in suites:" in err, err
    assert not out.exists()
    assert main(["suite", "show", "no-such-suite"]) == 2


def test_show_and_list(suite_file: Path, capsys) -> None:
    assert main(["suite", "show", str(suite_file)]) == 0
    shown = capsys.readouterr().out
    assert "three-dogs" in shown and "[0.50, 1.00]" in shown
    assert main(["suite", "list"]) == 0
    assert "limits-v1" in capsys.readouterr().out


# --- the reference interval and the build ---------------------------------------------------------------------


def test_prediction_interval_matches_monte_carlo() -> None:
    s, runs, n, level = 7, 10, 20, 0.9
    rng = np.random.default_rng(12345)
    draws = 400_000
    k = rng.binomial(n, rng.beta(s + 0.5, runs - s + 0.5, size=draws))
    freq = np.bincount(k, minlength=n + 1) / draws
    # the pmf: each frequency has sd <= sqrt(0.25 / 400k) = 0.0008; 0.004 is five of them
    assert np.abs(beta_binomial_pmf(n, s + 0.5, runs - s + 0.5) - freq).max() < 0.004
    lo, hi = prediction_interval(s, runs, n, level)
    a, b = round(lo * n), round(hi * n)
    tail, tol = (1 - level) / 2, 0.004
    assert (k < a).mean() <= tail + tol and (k > b).mean() <= tail + tol  # each tail outside holds <= 5%
    assert (k <= a).mean() > tail - tol and (k >= b).mean() > tail - tol  # and the interval is no wider than needed
    assert prediction_interval(0, 100, 100, 0.95)[0] == 0.0 and prediction_interval(100, 100, 100, 0.95)[1] == 1.0


@dataclass(frozen=True)
class FakeEstimate:
    target: float
    value: float | None
    low: float | None
    high: float | None
    converged: bool
    bracketed: bool


def test_build_with_a_fake_find(tmp_path: Path, monkeypatch) -> None:
    calls = []

    def find_instances(base, axis, targets, lo, hi, **kw):
        calls.append((base, axis, tuple(targets), lo, hi, kw))
        # target: (value, converged, bracketed); 0.5's interval is open (None), so it cannot be used
        values = {0.9: (1.234567, True, True), 0.5: (2.0, False, True), 0.1: (2.71828, True, False)}
        closed = {0.9: (1.0, 3.0), 0.5: (None, None), 0.1: (1.0, 3.0)}
        estimates = [FakeEstimate(t, values[t][0], *closed[t], values[t][1], values[t][2]) for t in targets]
        return types.SimpleNamespace(estimates=estimates, n_runs=40)

    monkeypatch.setitem(sys.modules, "shepherding.instances", types.SimpleNamespace(find_instances=find_instances))
    base = {"n_sheep": 10, "pattern": "P1", "dog_start": "fixed", "max_steps": 200, "dispersion": {"every": 0}}
    definition = {
        "suite": {"name": "fake-v1", "version": 2, "description": "built on a fake find", "evaluation_runs": 50,
                  "build_runs": 6, "interval_level": 0.9, "seeds_per_point": 5, "max_runs": 40},
        "families": [
            {"name": "ratio", "description": "a ratio family.", "base": base, "axis": "speed_ratio", "lo": 1.0,
             "hi": 3.0, "targets": {"easy": 0.9, "medium": 0.5, "hard": 0.1}},
            {"name": "dogs", "base": {**base, "dog_start": "box"}, "axis": "n_dogs", "lo": 1, "hi": 3,
             "targets": {"easy": 0.9}},
        ],
    }  # fmt: skip
    lines: list[str] = []
    out = tmp_path / "build"
    suite = build_suite(definition, out=out, workers=1, progress=lines.append)
    assert [c[2] for c in calls] == [(0.9, 0.5, 0.1), (0.9,)]
    assert calls[0][0].strategy == "elfiqi" and calls[0][5]["out"] == out / "find" / "ratio"
    assert [t.name for t in suite.tasks] == ["ratio-90", "dogs-90"]  # family and the rate aimed at
    for task in suite.tasks:  # the tier is where the measured rate lies
        assert task.tier == tier_of(task.reference.success) and task.target == 0.9
    assert suite.task("ratio-90").value == 1.235  # 4 significant digits
    assert suite.task("dogs-90").value == 1 and isinstance(suite.task("dogs-90").value, int)  # an integer field
    assert any("skipping medium" in line and "no closed interval" in line for line in lines)
    assert any("skipping hard" in line and "not bracketed" in line for line in lines)
    assert len(suite.built["skipped"]) == 2
    loaded = load_suite(out / "fake-v1.toml")
    assert loaded == suite
    store = Store(out / "measure" / "ratio" / "easy").read(columns=["variant", "seed", "success"])
    assert len(store) == 6 and set(store.seed).isdisjoint(suite.evaluation_seeds("ratio-90"))
    level = 1 - (1 - 0.9) / 2  # Bonferroni over the two tasks found
    for task in loaded.tasks:
        r = task.reference
        successes = round(r.success * r.runs)
        assert r.runs == 6 and r.interval == prediction_interval(successes, 6, 50, level)
        assert f"{level:.6g}" in r.interval_kind and "Bonferroni" in r.interval_kind
    again = build_suite(definition, out=out, workers=1)  # resumes: the same suite (but its date)
    assert again.tasks == suite.tasks


def test_bad_definitions() -> None:
    base = {"n_sheep": 10}
    fam = {"name": "f", "base": base, "axis": "density", "lo": 0.0, "hi": 0.1, "targets": {"easy": 0.9}}
    good = {"suite": {"name": "d", "version": 1}, "families": [fam]}
    assert load_definition(good).families[0].seeds_per_point == 20
    cases = {
        "'families[0] (f).targets.trivial': not a tier": {**fam, "targets": {"trivial": 0.5}},
        "'families[0] (f).targets.easy': 1.5 must be in (0, 1)": {**fam, "targets": {"easy": 1.5}},
        "'families[0] (f).lo': 0.2 must be below hi": {**fam, "lo": 0.2},
        "'families[0] (f).base': n_sheep=0": {**fam, "base": {"n_sheep": 0}},
    }
    for expected, family in cases.items():
        with pytest.raises(SuiteError, match=None) as e:
            load_definition({**good, "families": [family]})
        assert expected in str(e.value), str(e.value)


def test_shipped_definition() -> None:
    if "instance" not in {f for f in Scenario.__dataclass_fields__}:
        pytest.skip("Scenario.instance (the richer instance families) is not here yet")
    d = load_definition("limits-v1")
    assert d.name == "limits-v1" and len(d.families) == 8
    assert all(set(f.targets) <= set(TIERS) for f in d.families)


def test_parse_requires_tasks() -> None:
    with pytest.raises(SuiteError, match="key 'tasks': missing"):
        parse_suite({"suite": {}}, "x.toml")
    with pytest.raises(SuiteError, match="no such file"):
        load_suite("nowhere/x.toml")
    with pytest.raises(SuiteError, match="no such file"):
        plan_suite_run("nowhere/x.toml", ["elfiqi"], "out")


def test_tier_bands_cover_every_rate() -> None:
    assert [tier_of(p) for p in (1.0, 0.7, 0.69, 0.3, 0.29, 0.05, 0.049, 0.0)] == [
        "easy", "easy", "medium", "medium", "hard", "hard", "beyond", "beyond"
    ]  # fmt: skip


def test_the_shipped_suite_evaluates_the_episodes_it_was_built_with(tmp_path: Path) -> None:
    suite = load_suite("limits-v1")
    assert len(suite.tasks) == 26 and all(t.seeds_hash for t in suite.tasks)
    assert suite.seed_problems() == []  # a changed parameter or default would change the seeds: caught here
    assert suite.evaluation_seeds("density-m1-50")[:2] != suite.evaluation_seeds("density-m1-10")[:2]
    # a suite whose recorded digest no longer matches is refused before anything is written
    text = resolve("limits-v1").read_text(encoding="utf-8")
    first = suite.tasks[0].seeds_hash
    tampered = tmp_path / "tampered.toml"
    tampered.write_text(text.replace(first, "0" * 16, 1), encoding="utf-8")
    with pytest.raises(SuiteError, match="computes other evaluation seeds for 1 task"):
        plan_suite_run(load_suite(tampered), ["elfiqi"], tmp_path / "out")
    assert not (tmp_path / "out").exists()
