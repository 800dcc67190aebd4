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


def test_pattern_choices_show_as_written_and_accept_any_case():
    out = cli("run", "--help")
    assert out.returncode == 0
    assert "[P1|P2|P3|P4|P5|P6]" in out.stdout and "p1|" not in out.stdout
    bad = cli("run", "--pattern", "p9")
    assert bad.returncode == 2 and "'P1', 'P2', 'P3', 'P4', 'P5', 'P6'" in bad.stderr


def test_every_run_option_has_help():
    import click

    from shepherding.cli import run

    ctx = click.Context(run)
    missing = [p.opts[0] for p in run.params if isinstance(p, click.Option) and not p.help]
    assert missing == [], missing
    assert "precision" in run.get_help(ctx)  # --dtype says what it chooses


@pytest.mark.parametrize(
    ("item", "not_named"),
    [("profile=x", "'--profile'"), ("n_sheep=0", "'--sheep'"), ("decay_k=abc", None), ("dog.r2=-1", None)],
)
def test_set_errors_name_the_key_as_typed(item, not_named):
    out = cli("run", "--set", item, "--seeds", "1")
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1
    assert f"'--set {item}'" in out.stderr, out.stderr
    if not_named:
        assert not_named not in out.stderr


@pytest.mark.parametrize("dogs", [1, 2])
def test_run_table_says_collect_and_drive_sum_over_dogs(dogs):
    args = ("run", "--sheep", "20", "--dogs", str(dogs), "--dog-start", "box", "--seeds", "2", "--max-steps", "150")
    table = cli(*args)
    assert table.returncode == 0, table.stderr
    rows = [json.loads(line) for line in cli(*args, "--json").stdout.splitlines()]
    assert all(r["collect_steps"] == sum(r["collect_steps_per_dog"]) for r in rows)
    text = " ".join(table.stdout.split())  # the caption may wrap
    if dogs == 1:
        assert "collect / drive: steps the dog spent collecting / driving" in text
    else:
        assert "collect Σ" in text and f"summed over the {dogs} dogs" in text
        # the table's numbers are those sums (seed, success, steps, in goal, collect, drive, ...)
        cells = [line.split("│")[1:-1] for line in table.stdout.splitlines() if line.count("│") == 8]
        assert [(int(c[4]), int(c[5])) for c in cells] == [(r["collect_steps"], r["drive_steps"]) for r in rows]


def test_sweep_eta_leaves_out_the_compile_and_says_compiling(monkeypatch, capsys):
    """A compile of 3 s, then 50 of 100 runs in ~0.2 s: the ETA is ~0.2 s, not (3 + 0.2) s as when the clock
    starts before the compile; while compiling it says so."""
    import importlib
    import re
    import time

    from shepherding import cli as cli_module

    seen = []

    def slow_compile(dtype="float64", scenarios=None):
        seen.append(cli_module._SweepProgress.eta.text(0, 100))
        time.sleep(3.0)

    monkeypatch.setattr("shepherding.kernels.cached", lambda scenario, dtype="float64": False)
    monkeypatch.setattr(importlib.import_module("shepherding.simulate"), "prepare_kernels", slow_compile)
    cli_module._SweepProgress.start(100, 0)
    time.sleep(0.2)
    cli_module._SweepProgress.last_line = -100.0  # print the line now, not 10 s after the last
    cli_module._SweepProgress.current(50, 0)
    cli_module._SweepProgress.stop()
    err = capsys.readouterr().err
    assert seen == ["compiling"] and "compiling the kernels" in err
    minutes, seconds = map(int, re.search(r"ETA (\d+):(\d\d)", err).groups())
    assert 60 * minutes + seconds < 3, err
