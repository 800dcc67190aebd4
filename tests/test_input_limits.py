"""Bad input and oversized work (issue 10, items 8-11): one clear line naming the option, file or key
(exit 2, no traceback), bounded parameters, work limits with an override, buffers that grow with the
steps actually run, non-finite states marked as errors, strict JSON and integer-like API arguments."""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import subprocess
import sys
import time
import tracemalloc

import numpy as np
import pytest

from shepherding import (
    ArenaParams,
    DispersionParams,
    DogParams,
    Scenario,
    SheepParams,
    StrombomParams,
    Switches,
    simulate,
)
from shepherding.limits import MAX_LENGTH, WORK_LIMITS, LimitError

simulate_module = importlib.import_module("shepherding.simulate")  # the module (the package exports the function)
GROUPS = (SheepParams, DogParams, StrombomParams, ArenaParams, DispersionParams, Switches)


def cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "shepherding", *args], capture_output=True, text=True, timeout=timeout)


def assert_one_line_error(out: subprocess.CompletedProcess, *names: str) -> str:
    assert out.returncode == 2, (out.returncode, out.stderr[-2000:])
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    for name in names:
        assert name in lines[0], lines[0]
    return lines[0]


# --- item 8: every parameter has a finite range; huge values are one line ------------------------------


@pytest.mark.parametrize("group", GROUPS, ids=lambda g: g.__name__)
def test_every_numeric_field_has_a_finite_range(group):
    for f in dataclasses.fields(group):
        if "range" not in f.metadata:
            assert "choices" in f.metadata, f.name
            continue
        lo, hi, _ = f.metadata["range"]
        assert math.isfinite(lo) and math.isfinite(hi), f"{group.__name__}.{f.name}: ({lo}, {hi})"
        with pytest.raises(ValueError, match=rf"{f.name}=.* out of range; allowed range"):
            group(**{f.name: type(f.default)(hi * 2 + 1) if type(f.default) is int else hi * 2 + 1})


def test_huge_max_steps_is_a_value_error_naming_the_field_and_range():
    with pytest.raises(ValueError, match=r"max_steps=1180591620717411303424 is out of range; allowed range \[1, "):
        Scenario(max_steps=2**70)
    for name in ("n_sheep", "n_dogs"):
        with pytest.raises(ValueError, match=rf"{name}=.* out of range"):
            Scenario(**{name: 2**64})


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (["--max-steps", "9223372036854775808"], ["--max-steps"]),
        (["--seeds", "9223372036854775808"], ["--seeds"]),
        (["--seed", "9223372036854775808"], ["--seed"]),
        (["--sheep", "99999999999999999999"], ["--sheep"]),
        (["--threads", "-1"], ["--threads"]),
        (["--set", "dispersion.every=99999999999999999999999"], ["--set", "dispersion.every"]),
        (["--set", "arena.size=1e308"], ["--set", "arena.size", "10,000"]),
        (["--set", "arena.size=nan"], ["--set", "arena.size"]),
        (["--set", "sheep.speed=1e308"], ["--set", "sheep.speed", "10,000"]),
        (["--set", "sheep.w_avoidance=1e308"], ["--set", "sheep.w_avoidance", "10,000"]),
        (["--set", "dispersion.n_quadrats=2.5"], ["--set", "dispersion.n_quadrats", "not an integer"]),
        (["--speed-ratio", "1e308"], ["--speed-ratio"]),
    ],
)
def test_cli_huge_or_meaningless_values_are_one_line(args, names):
    assert_one_line_error(cli("run", "--sheep", "5", "--seeds", "1", "--max-steps", "5", *args), *names)


def write(tmp_path, name: str, body: bytes | str):
    path = tmp_path / name
    path.write_bytes(body if isinstance(body, bytes) else body.encode())
    return path


HEAD = '[experiment]\nname = "t"\nreplicates = 1\nmax_steps = 20\n'


@pytest.mark.parametrize(
    ("body", "names"),
    [
        (HEAD + "[axes]\nn_sheep = {start = 1, stop = inf, step = 1}\n", ["axes.n_sheep.stop", "finite"]),
        (HEAD + "[axes]\nspeed_ratio = {start = 1, stop = 2, step = nan}\n", ["axes.speed_ratio.step", "finite"]),
        ('[experiment]\nname = "t"\nmax_steps = 9223372036854775808\n', ["experiment.max_steps", "out of range"]),
        (HEAD + "[base]\n'arena.size' = 1e308\n", ["arena.size", "out of range"]),
        (b'[experiment]\nname = "caf\xe9"\n', ["not UTF-8", "byte 24"]),
        (b"\xff\xfe[\x00e\x00", ["not UTF-8"]),
    ],
)
def test_toml_errors_name_the_file_and_key_before_any_store_exists(tmp_path, body, names):
    path = write(tmp_path, "exp.toml", body)
    out = cli("sweep", str(path), "--out", str(tmp_path / "store"), "--workers", "1")
    line = assert_one_line_error(out, str(path), *names)
    assert "cannot convert" not in line
    assert not (tmp_path / "store").exists()  # refused while planning, not after creating the store


def test_toml_with_a_byte_order_mark_is_read(tmp_path):
    from shepherding.experiments import load_toml

    path = write(tmp_path, "bom.toml", b"\xef\xbb\xbf" + HEAD.encode())
    spec = load_toml(path)
    assert (spec.name, spec.n_runs, spec.base["max_steps"]) == ("t", 1, 20)


# --- item 9: oversized work refused quickly (override available) or bounded -------------------------------


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (["--sheep", "1000000", "--max-steps", "1"], ["--sheep", "10,000", "--no-limits"]),
        (["--sheep", "2", "--max-steps", "1000000000", "--seeds", "2560"], ["--max-steps", "--no-limits"]),
        (["--sheep", "2", "--max-steps", "100000000", "--seeds", "2560"], ["dispersion", "GiB", "--no-limits"]),
        (["--seeds", "1000000"], ["--seeds", "100,000", "--no-limits"]),
        (["--density", "1", "--set", "arena.size=1000"], ["--density", "n_obstacles", "--no-limits"]),
    ],
)
def test_cli_oversized_runs_are_refused_before_running(args, names):
    started = time.perf_counter()
    assert_one_line_error(cli("run", *args), *names)
    assert time.perf_counter() - started < 30  # refused before compiling or allocating


@pytest.mark.parametrize(
    ("extra", "names"),
    [
        ("[axes]\nspeed_ratio = {start = 1, stop = 1e8, step = 1}\n", ["axes.speed_ratio", "10,000,000"]),
        ("[axes]\nspeed_ratio = {start = 1, stop = 2e5, step = 1}\n", ["axes.speed_ratio", "allow_large"]),
        ("[axes]\nspeed_ratio = {start = 1, stop = 1000, step = 1}\n'sheep.speed' = {start = 1, stop = 100, step = 1}\n"
         "n_sheep = {start = 1, stop = 100, step = 1}\n", ["10,000,000 conditions", "allow_large"]),
    ],
)  # fmt: skip
def test_toml_oversized_plans_are_refused_quickly(tmp_path, extra, names):
    path = write(tmp_path, "big.toml", HEAD + extra)
    started = time.perf_counter()
    assert_one_line_error(cli("sweep", str(path), "--out", str(tmp_path / "s"), "--workers", "1"), *names)
    assert time.perf_counter() - started < 30
    assert not (tmp_path / "s").exists()


def test_toml_plan_limits_check_every_key_and_the_size_arithmetically():
    from shepherding.experiments import ExperimentError, ExperimentSpec

    spec = ExperimentSpec(name="x", replicates=100_000_000)
    with pytest.raises(ExperimentError, match="replicates"):
        spec.validate()
    big = ExperimentSpec(name="x", replicates=10**7, axes=(("speed_ratio", (1.0, 2.0)),))
    started = time.perf_counter()
    with pytest.raises(ExperimentError, match=r"20,000,000 runs .* over the limit of 1,000,000; .*allow_large"):
        big.validate()
    # an invalid key elsewhere is reported, not a hang over the size
    bad = big.replace(base={"n_sheep": 0})
    with pytest.raises(ExperimentError, match="n_sheep=0"):
        bad.validate()
    assert time.perf_counter() - started < 5
    ok = ExperimentSpec(name="x", replicates=WORK_LIMITS["runs"] + 1, allow_large=True)
    ok.validate()  # the override lifts the limit (and is part of the definition only when set)
    assert ok.to_dict()["allow_large"] is True and "allow_large" not in ExperimentSpec(name="x").to_dict()


def test_experiment_conditions_obey_the_scenario_limits():
    from shepherding.experiments import ExperimentError, ExperimentSpec

    spec = ExperimentSpec(name="x", replicates=1, base={"n_sheep": WORK_LIMITS["n_sheep"] + 1})
    with pytest.raises(ExperimentError, match=r"n_sheep=10001 exceeds the limit .*allow_large = true"):
        spec.validate()
    spec.replace(allow_large=True).validate()


def test_api_work_limits_and_override():
    with pytest.raises(LimitError, match=r"n_sheep=20000 exceeds the limit of 10,000; .*allow_large=True"):
        simulate(Scenario(n_sheep=20_000), seeds=[0])
    with pytest.raises(LimitError, match="max_steps"):
        simulate(Scenario(max_steps=10**9), seeds=[0])
    with pytest.raises(LimitError, match="seeds"):
        simulate(Scenario(), seeds=range(10**6))
    with pytest.raises(LimitError, match="seeds"):
        simulate(Scenario(), seeds=iter(range(10**6)))  # counted without expanding a generator
    with pytest.raises(ValueError, match="hard limit"):
        simulate(Scenario(), seeds=range(10**12), allow_large=True)
    with pytest.raises(ValueError, match="hard limit"):
        simulate(Scenario(), seeds=range(10**30), allow_large=True)
    with pytest.raises(LimitError, match=r"dispersion samples of 2560 runs .* GiB"):
        simulate(Scenario(n_sheep=2, max_steps=10**8), seeds=range(2560))
    with pytest.raises(LimitError, match="recording"):
        simulate(Scenario(n_sheep=5000, max_steps=10**5), seeds=range(2), record=True)


def quick_scenarios():
    """A few scenarios that succeed long before a huge cap, with several dogs, obstacles and Strömbom."""
    return [
        Scenario(n_sheep=12, speed_ratio=2.0, max_steps=400),
        Scenario(n_sheep=15, n_dogs=3, density=0.01, pattern="P4", max_steps=300).replace(**{"dispersion.every": 3}),
        Scenario(model="strombom", n_sheep=10, max_steps=250),
    ]


def outcome(res):
    out = dict(steps=res.steps.tolist(), success=res.success.tolist(), goal=res.fraction_in_goal.tolist(),
               collect=[c.tolist() for c in res.collect_steps], drive=[d.tolist() for d in res.drive_steps],
               disp=[np.nan_to_num(d, nan=-1.0).tolist() for d in res.dispersion], errors=res.errors)  # fmt: skip
    if res.trajectories is not None:
        out["traj"] = [(t.sheep.tolist(), t.dogs.tolist(), t.modes.tolist(), t.targets.tolist(), t.chased.tolist())
                       for t in res.trajectories]  # fmt: skip
    return out


@pytest.mark.parametrize("index", range(3))
def test_episode_pieces_do_not_change_results(monkeypatch, index):
    sc = quick_scenarios()[index]
    seeds = [0, 1, 2]
    monkeypatch.setattr(simulate_module, "FIRST_PIECE_STEPS", 10**9)
    whole = outcome(simulate(sc, seeds, record=True))
    calls = []
    monkeypatch.setattr(simulate_module, "FIRST_PIECE_STEPS", 1)
    monkeypatch.setattr(simulate_module, "PIECE_SECONDS", 0.0)  # one step per piece
    pieces = outcome(simulate(sc, seeds, record=True, progress=lambda *a: calls.append(a)))
    assert pieces == whole
    steps = [t for t, _, _ in calls]
    assert steps == list(range(1, len(steps) + 1)) and len(steps) == max(whole["steps"])
    assert all(cap == sc.max_steps for _, cap, _ in calls) and calls[-1][2] == 0


def test_buffers_grow_with_the_steps_run_not_the_cap():
    # a cap of 10^9 would need 800 MB of dispersion samples per run if allocated up front
    sc = Scenario(n_sheep=12, speed_ratio=2.0, max_steps=10**9)
    tracemalloc.start()
    try:
        res = simulate(sc, seeds=[0, 1, 2], record=True, allow_large=True)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert res.success.all() and res.steps.max() < 1000
    assert peak < 50 * 2**20, peak
    small = simulate(sc.replace(max_steps=1000), seeds=[0, 1, 2], record=True)
    assert outcome(res) == outcome(small)


# --- item 10: a non-finite state is an error, not a failure ----------------------------------------------


def test_kernel_finite_check_stops_the_run_at_the_step():
    scenarios = [Scenario(n_sheep=10, max_steps=50)] * 2
    args, _ = simulate_module._kernel_args(scenarios, [0, 1], np.float64, False)
    args.x[0, 3] = np.inf  # every later position of that run is inf or NaN
    module = simulate_module.prepare(scenarios[0])
    args = simulate_module._run_pieces(module, args, scenarios, [0, 1], None)
    assert args.bad.tolist()[0] == 1 and args.bad[1] == -1
    assert not args.success[0] and args.steps[0] == 1 and args.steps[1] > 1


def test_non_finite_runs_carry_an_error_through_results_and_the_store(monkeypatch):
    from shepherding.experiments.spec import ExperimentSpec
    from shepherding.experiments.sweep import run_chunk

    real = simulate_module.initial_batch

    def poisoned(scenarios, seeds):
        init = real(scenarios, seeds)
        init.dogs[0, 0, 0] = np.nan  # the first run's dog
        return init

    monkeypatch.setattr(simulate_module, "initial_batch", poisoned)
    res = simulate(Scenario(n_sheep=10, max_steps=50), seeds=[0, 1])
    assert res.errors == ["non-finite positions at step 1 (strategy 'elfiqi')", None]
    rows = res.records()
    assert rows[0]["error"] == "non-finite positions at step 1 (strategy 'elfiqi')" and not rows[0]["success"]
    assert rows[1]["error"] is None
    spec = ExperimentSpec(name="x", replicates=2, base={"n_sheep": 10, "max_steps": 50})
    stored = run_chunk(spec.name, list(spec.runs()))
    assert [r["error"] for r in stored] == ["non-finite positions at step 1 (strategy 'elfiqi')", None]


def test_strong_parameters_at_their_bounds_stay_finite():
    # the largest weights and speeds the ranges allow: the positions stay finite
    big = ("sheep.w_avoidance", "sheep.w_dog", "sheep.w_cohesion", "sheep.w_jitter", "sheep.speed", "dog.w_avoidance")
    sc = Scenario(n_sheep=20, speed_ratio=MAX_LENGTH, max_steps=200).replace(**dict.fromkeys(big, MAX_LENGTH))
    res = simulate(sc, seeds=[0, 1])
    assert res.errors == [None, None]
    assert res.steps.tolist() == [200, 200]  # the sheep fly off: failures at the cap, not errors


# --- item 11: strict JSON and integer-like API arguments ---------------------------------------------------


def strict_json(line: str):
    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(line, parse_constant=refuse)


def test_run_json_is_strict_json_with_null_for_nan():
    # quadrats too small to hold a sheep give an undefined (NaN) dispersion index: written as null
    out = cli("run", "--sheep", "3", "--seeds", "2", "--max-steps", "30", "--json",
              "--set", "dispersion.quadrat_radius=0.001", "--set", "dispersion.every=5")  # fmt: skip
    assert out.returncode == 0, out.stderr
    rows = [strict_json(line) for line in out.stdout.splitlines()]
    assert len(rows) == 2
    assert any(v is None for r in rows for v in r["dispersion"])
    assert all(r["dispersion_mean"] is None for r in rows)
    assert all(r["error"] is None for r in rows)


def test_json_safe_nested():
    from shepherding.results import json_safe

    value = {"a": [1.0, math.nan, [math.inf, {"b": -math.inf}]], "c": "x", "d": 2}
    assert json_safe(value) == {"a": [1.0, None, [None, {"b": None}]], "c": "x", "d": 2}


@pytest.mark.parametrize("seeds", [[1.5], ["3"], [True], None, "3", [-1], [2**63], 2.0, True, [None]])
def test_api_rejects_seeds_that_are_not_integers(seeds):
    with pytest.raises(ValueError, match="seeds"):
        simulate(Scenario(n_sheep=5, max_steps=5), seeds=seeds)


@pytest.mark.parametrize("threads", [-1, 0, 1.5, "2", True])
def test_api_rejects_bad_threads(threads):
    with pytest.raises(ValueError, match="threads"):
        simulate(Scenario(n_sheep=5, max_steps=5), seeds=[0], threads=threads)


def test_integer_like_numbers_are_accepted_everywhere():
    sc = Scenario(n_sheep=np.int64(10), n_dogs=np.int32(2), max_steps=np.uint16(40), pattern=[np.int64(3), 4])
    assert (sc.n_sheep, sc.n_dogs, sc.max_steps, sc.pattern) == (10, 2, 40, (3, 4))
    assert all(type(v) is int for v in (sc.n_sheep, sc.n_dogs, sc.max_steps, *sc.pattern))
    sc = sc.replace(**{"dispersion.every": np.int64(5), "strombom.n_neighbours": np.int8(3)})
    assert type(sc.dispersion.every) is int and type(sc.strombom.n_neighbours) is int
    json.dumps(sc.to_dict())  # plain numbers, so JSON and run IDs see ints
    res = simulate(sc, seeds=np.arange(2), threads=np.int64(1))
    assert res.seeds.tolist() == [0, 1] and all(type(s) is int for s in res.seeds)


@pytest.mark.parametrize("value", [True, 10.0, "10", None, 1e3])
@pytest.mark.parametrize("name", ["n_sheep", "n_dogs", "max_steps"])
def test_integer_fields_reject_non_integers(name, value):
    with pytest.raises(ValueError, match=rf"{name}=.* not an integer"):
        Scenario(**{name: value})


@pytest.mark.parametrize("name", ["dispersion.every", "dispersion.n_quadrats", "strombom.n_neighbours"])
def test_integer_parameters_reject_non_integers(name):
    for value in (True, 5.0, "5"):
        with pytest.raises(ValueError, match="not an integer"):
            Scenario().replace(**{name: value})


# --- item 9: progress on long single runs ----------------------------------------------------------------


def test_long_single_run_reports_progress_off_a_terminal():
    # the goal out of reach: the run goes on to its cap of 3e6 steps (about 3 s), reporting as it goes
    out = cli("run", "--sheep", "2", "--seeds", "1", "--max-steps", "3000000", "--threads", "1",
              "--set", "dispersion.every=0", "--set", "arena.goal_x=100000", timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.startswith("runs 0/1 done; step ")]
    assert lines, out.stderr
    assert "/3,000,000 with 1 still going; at most " in lines[0] and "left in this batch" in lines[0]
    assert "success rate 0%" in out.stdout
