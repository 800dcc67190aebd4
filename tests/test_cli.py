"""The ``shepherding run`` command: JSON output and one-line errors for bad input (real subprocesses)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "shepherding", *args], capture_output=True, text=True, timeout=300)


def test_run_json_one_object_per_run():
    out = cli("run", "--sheep", "30", "--speed-ratio", "2", "--seeds", "3", "--max-steps", "500", "--json")
    assert out.returncode == 0, out.stderr
    rows = [json.loads(line) for line in out.stdout.splitlines()]
    assert [r["seed"] for r in rows] == [0, 1, 2]
    for r in rows:
        assert {"seed", "success", "steps", "fraction_in_goal"} <= r.keys()
        assert isinstance(r["success"], bool) and 1 <= r["steps"] <= 500 and 0 <= r["fraction_in_goal"] <= 1


def test_run_single_seed_matches_api():
    from shepherding import Scenario, simulate

    out = cli("run", "--model", "elfiqi", "--dogs", "3", "--density", "0.02", "--pattern", "p4", "--seed", "7",
              "--max-steps", "300", "--json")  # fmt: skip
    assert out.returncode == 0, out.stderr
    row = json.loads(out.stdout)
    res = simulate(Scenario(n_dogs=3, density=0.02, pattern="P4", max_steps=300), seeds=[7])
    assert (row["steps"], row["success"]) == (int(res.steps[0]), bool(res.success[0]))


def test_run_table_output():
    out = cli("run", "--sheep", "20", "--seeds", "2", "--max-steps", "200", "--set", "switches.decay_k=2")
    assert out.returncode == 0, out.stderr
    assert "success rate" in out.stdout


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (["--pattern", "P9"], "--pattern"),
        (["--sheep", "0"], "--sheep"),
        (["--density", "2"], "--density"),
        (["--dogs", "-1"], "--dogs"),
        (["--speed-ratio", "nan"], "--speed-ratio"),
        (["--model", "boids"], "--model"),
        (["--set", "switches.decay_k=abc"], "switches.decay_k"),
        (["--set", "switches.nonsense=1"], "switches.nonsense"),
        (["--cells", "1,x"], "--cells"),
        (["--cells", "30"], "pattern"),
        (["--model", "strombom", "--dogs", "2"], "n_dogs"),
    ],
)
def test_bad_input_is_one_line_naming_the_option(args, names):
    out = cli("run", *args)
    assert out.returncode != 0
    err = out.stderr.strip()
    assert "Traceback" not in out.stderr
    assert len(err.splitlines()) == 1, err
    assert names in err


def test_no_arguments_prints_help():
    out = cli()
    assert out.returncode == 0
    assert "run" in out.stdout
