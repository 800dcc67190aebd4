"""Dog strategies as plug-ins (docs/model.md#strategies): the contract, the registry, the examples, what runs
record, and what a bad plug-in does."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from shepherding import Scenario, Strategy, StrategyError, simulate
from shepherding.engine.reference import EnvState
from shepherding.experiments.definitions import experiment
from shepherding.experiments.spec import canonical_params, strategy_identity
from shepherding.simulate import initial_state

from helpers import kernel_steps, make_draws, reference_steps

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples" / "strategies"
ELFIQI_DOGS = f"{EXAMPLES / 'elfiqi_dogs.py'}:ElFiqiDogs"
CIRCULAR = f"{EXAMPLES / 'strombom_circular.py'}:StrombomCircular"
SRC = str(ROOT / "src")

# --- the example re-implementation is the built-in model, run for run ------------------------------------------


def _plan(name: str, keep=lambda sc: True, replicates: int | None = None):
    spec = experiment(name, "quick")
    if replicates is not None:
        spec = spec.replace(replicates=replicates)
    runs = [r for r in spec.runs() if keep(r.scenario)]
    return [r.scenario for r in runs], [r.seed for r in runs]


@pytest.mark.parametrize(
    ("name", "keep", "replicates"),
    [("exp1", lambda sc: True, None), ("exp2", lambda sc: sc.n_dogs == 3, 5)],
    ids=["exp1-quick", "exp2-quick-3-dogs"],
)
def test_example_reimplementation_is_identical_to_the_builtin(name, keep, replicates):
    scenarios, seeds = _plan(name, keep, replicates)
    assert len(scenarios) == (270 if name == "exp1" else 80)
    builtin = simulate(scenarios, seeds)
    example = simulate([sc.replace(strategy=ELFIQI_DOGS) for sc in scenarios], seeds)
    assert (example.success.any() and (~example.success).any()) or name == "exp1"
    np.testing.assert_array_equal(example.steps, builtin.steps)
    np.testing.assert_array_equal(example.success, builtin.success)
    np.testing.assert_array_equal(example.fraction_in_goal, builtin.fraction_in_goal)


# --- any strategy herds either flock ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("model", "strategy", "dogs"),
    [("strombom", "elfiqi", 3), ("elfiqi", "strombom", 1), ("strombom", "elfiqi", 1)],
)
def test_cross_pairs_match_the_numpy_reference(model, strategy, dogs):
    sc = Scenario(model=model, strategy=strategy, n_sheep=30, n_dogs=dogs, density=0.02, dog_start="box")
    sheep, dog_pos, obstacles, _, _ = initial_state(sc, 11)
    state = EnvState(sheep, np.zeros_like(sheep), dog_pos, obstacles)
    draws = make_draws(np.random.default_rng(3), 30, dogs, 6, model == "strombom")
    got = kernel_steps([sc], [state], [draws])[0]
    want = reference_steps(sc, state, draws)
    np.testing.assert_allclose(got.sheep, want.sheep, atol=1e-9)
    np.testing.assert_allclose(got.dogs, want.dogs, atol=1e-9)
    np.testing.assert_array_equal(got.modes, want.modes)


def test_a_plugin_herds_both_flocks_and_its_parameters_matter():
    for model in ("elfiqi", "strombom"):
        res = simulate(Scenario(model=model, strategy=CIRCULAR, n_sheep=30, max_steps=300), range(3))
        assert not any(res.errors) and (res.steps > 0).all()
    near = simulate(Scenario(n_sheep=30, strategy=CIRCULAR, strategy_params={"margin": 2.0}), range(4))
    far = simulate(Scenario(n_sheep=30, strategy=CIRCULAR, strategy_params={"margin": 12.0}), range(4))
    assert not np.array_equal(near.steps, far.steps)


def test_strombom_shepherd_herds_alone_and_other_strategies_take_several_dogs():
    with pytest.raises(ValueError, match="n_dogs=2 with strategy 'strombom'"):
        Scenario(model="strombom", n_dogs=2)
    sc = Scenario(model="strombom", strategy="elfiqi", n_dogs=3)
    assert sc.dog_strategy.name == "elfiqi" and not sc.strategy_is_native


# --- names, parameters, records --------------------------------------------------------------------------------


def test_auto_is_the_models_own_strategy_and_follows_the_model():
    assert Scenario().strategy == "elfiqi"
    assert Scenario(model="strombom").strategy == "strombom"
    assert Scenario().replace(model="strombom").strategy == "strombom"
    assert Scenario(strategy="elfiqi").replace(model="strombom", n_dogs=1).strategy == "strombom"
    assert Scenario(strategy=CIRCULAR).replace(model="strombom").strategy == CIRCULAR


def test_strategy_params_from_a_dict_a_set_and_their_errors():
    sc = Scenario(strategy=CIRCULAR, strategy_params={"margin": 3.0})
    assert sc.strategy_params.margin == 3.0
    assert sc.replace(**{"strategy_params.margin": 4.5}).strategy_params.margin == 4.5
    both = Scenario().replace(strategy=CIRCULAR, **{"strategy_params.tolerance": 0.1})
    assert both.strategy_params.tolerance == 0.1 and both.strategy_params.margin == 6.0
    with pytest.raises(ValueError, match=r"unknown parameter.*wobble"):
        Scenario(strategy=CIRCULAR, strategy_params={"wobble": 1})
    with pytest.raises(ValueError, match=r"margin=-1.*out of range"):
        Scenario(strategy=CIRCULAR, strategy_params={"margin": -1.0})
    with pytest.raises(ValueError, match="takes no strategy_params"):
        Scenario(strategy_params={"r2": 3.0})


def test_runs_record_the_strategy_and_native_runs_keep_their_ids():
    native = Scenario()
    assert "strategy" not in json.loads(canonical_params(native)) and strategy_identity(native) == ""
    plug = Scenario(strategy=CIRCULAR, strategy_params={"margin": 3.0})
    dogs = json.loads(strategy_identity(plug))
    assert dogs["strategy"] == "strombom-circular" and json.loads(dogs["strategy_params"])["margin"] == 3.0
    assert len(dogs["strategy_source"]) == 12
    df = simulate(plug, range(2)).to_pandas()
    assert set(df.strategy) == {CIRCULAR} and df.strategy_source.iloc[0] == dogs["strategy_source"]


def test_strategies_in_one_experiment_share_seeds_not_run_ids():
    from shepherding.experiments.spec import ExperimentSpec

    spec = ExperimentSpec(name="pair", replicates=2, axes=(("strategy", ("elfiqi", ELFIQI_DOGS, CIRCULAR)),))
    runs = list(spec.runs())
    assert len({r.run_id for r in runs}) == 6
    by_replicate = {}
    for r in runs:
        by_replicate.setdefault(r.replicate, set()).add(r.seed)
    assert all(len(seeds) == 1 for seeds in by_replicate.values())


def _write(path: Path, body: str) -> Path:
    path.write_text(textwrap.dedent(body))
    return path


STEP = """
from shepherding.strategies import Strategy, njit, unit, W_S_BETA

@njit
def step(world, params, flags, x, y, vx, vy, bx, by, ox, oy, cx, cy, far, spread, draws, scratch, iscratch,
         tx, ty, mode, chased, nbx, nby):
    for j in range(bx.shape[0]):
        tx[j] = cx
        ty[j] = cy
        mode[j] = 1
        chased[j] = -1
        ux, uy = unit(cx - bx[j], cy - by[j])
        nbx[j] = bx[j] + {speed} * world[W_S_BETA] * ux
        nby[j] = by[j] + {speed} * world[W_S_BETA] * uy

Walker = Strategy(name="walker", step=step)
"""


def test_two_files_with_one_name_never_share_runs(tmp_path):
    a = _write(tmp_path / "a.py", STEP.format(speed="1.0"))
    b = _write(tmp_path / "b.py", STEP.format(speed="0.5"))
    sa, sb = Scenario(strategy=f"{a}:Walker"), Scenario(strategy=f"{b}:Walker")
    assert sa.dog_strategy.name == sb.dog_strategy.name == "walker"
    assert strategy_identity(sa) != strategy_identity(sb)
    ra, rb = simulate(sa, range(3), record=True), simulate(sb, range(3), record=True)
    step_a = np.linalg.norm(np.diff(ra.trajectories[0].dogs[:3, 0], axis=0), axis=1)
    step_b = np.linalg.norm(np.diff(rb.trajectories[0].dogs[:3, 0], axis=0), axis=1)
    np.testing.assert_allclose(step_a, 2 * step_b)


def test_a_registered_strategy_runs_by_name(tmp_path):
    from shepherding.strategies import register

    path = _write(tmp_path / "walker_main.py", STEP.format(speed="1.0"))
    module = {"__name__": "__main__"}  # as in a script: no home a child process could import
    exec(compile(path.read_text(), str(path), "exec"), module)
    register(Strategy(name="walker-registered", step=module["step"]), replace_existing=True)
    with pytest.warns(RuntimeWarning, match="no importable home"):
        res = simulate(Scenario(strategy="walker-registered", n_sheep=20, max_steps=50), range(2))
    assert (res.steps == 50).all()


# --- bad plug-ins: one clear line naming the strategy, nothing stored as a valid run ---------------------------

BAD = {
    "missing": ("missing.py", None, "file .*missing.py' not found"),
    "no-such-name": ("ok.py", STEP.format(speed="1.0"), "ok.py has no 'Nope' \\(strategies there: Walker\\)"),
    "not-a-strategy": ("fn.py", STEP.format(speed="1.0") + "\nNope = step\n", "is a CPUDispatcher, not a"),
    "import-error": ("boom.py", "import math\n1 / 0\n", "importing boom.py failed: ZeroDivisionError"),
    "signature": (
        "sig.py",
        """
        from shepherding.strategies import Strategy, njit

        @njit
        def step(world, params, x, y):
            pass

        Nope = Strategy(name="sig", step=step)
        """,
        "strategy 'sig': step\\(world, params, x, y\\) has the wrong signature; it must take 24",
    ),
    "walk-signature": (
        "walksig.py",
        STEP.format(speed="1.0").replace(
            'Walker = Strategy(name="walker", step=step)',
            '@njit\ndef walk(world, tx, ty):\n    pass\n\nNope = Strategy(name="sig", step=step, walk=walk)',
        ),
        "strategy 'sig': walk\\(world, tx, ty\\) has the wrong signature; it must take 17",
    ),
    "raises": (
        "raises.py",
        STEP.format(speed="1.0").replace(
            "    for j in", "    if far >= 0:\n        raise ValueError('no herding today')\n    for j in"
        ),
        "strategy 'walker' \\(with the elfiqi flock\\) raised inside the kernel.*no herding today",
    ),
    "nan": (
        "nan.py",
        STEP.format(speed="1.0")
        .replace("nbx[j] = bx[j] +", "nbx[j] = np.nan + bx[j] +")
        .replace("from shepherding", "import numpy as np\nfrom shepherding"),
        "non-finite positions at step 1 \\(strategy 'walker'\\)",
    ),
    "does-not-compile": (
        "badtype.py",
        STEP.format(speed="1.0").replace("mode[j] = 1", "mode[j] = 'driving'"),
        "strategy 'walker' \\(with the elfiqi flock\\) does not compile: .*(Typing|typing|type)",
    ),
}


WALK = STEP.replace(
    'Walker = Strategy(name="walker", step=step)',
    """@njit
def walk(world, params, flags, x, y, bx, by, ox, oy, cx, cy, spread, draws, tx, ty, nbx, nby):
    for j in range(bx.shape[0]):
        ux, uy = unit(tx[j] - bx[j], ty[j] - by[j])
        nbx[j] = bx[j] + 0.25 * world[W_S_BETA] * ux
        nby[j] = by[j] + 0.25 * world[W_S_BETA] * uy

Walker = Strategy(name="walker", step=step, walk=walk)
""",
)


def test_a_plugin_walk_moves_the_dogs_of_waypoint_actions(tmp_path):
    """A plug-in's walk is what waypoint actions run: here a quarter of S_beta towards the waypoint."""
    from shepherding.envs.core import HerdingCore

    path = _write(tmp_path / "walker.py", WALK.format(speed="1.0"))
    sc = Scenario(n_sheep=12, n_dogs=2, strategy=f"{path}:Walker", max_steps=50)
    core = HerdingCore(sc, 2, action="waypoint")
    core.reset([0, 1])
    start = core.dogs
    waypoints = np.array([[[0.4, 0.4], [-0.4, 0.2]], [[0.0, -0.4], [0.3, 0.3]]])
    core.step(waypoints)
    goal = (waypoints + 0.5) * sc.arena.size
    heading = (goal - start) / np.linalg.norm(goal - start, axis=-1, keepdims=True)
    np.testing.assert_allclose(core.dogs - start, 0.25 * sc.dog_speed * heading, atol=1e-9)
    np.testing.assert_allclose(core.last[..., :2], goal, atol=1e-9)


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = SRC + os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else SRC
    return subprocess.run(
        [sys.executable, "-m", "shepherding", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600
    )


@pytest.fixture(scope="module")
def plugins(tmp_path_factory) -> Path:
    """The bad plug-ins, written once: each compiles once for the module (Numba caches per file)."""
    folder = tmp_path_factory.mktemp("plugins")
    for filename, body, _ in BAD.values():
        if body is not None:
            _write(folder / filename, body)
    return folder


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_plugin_gives_one_clear_line(plugins, case):
    filename, _, message = BAD[case]
    attr = "Walker" if case in ("raises", "nan", "does-not-compile") else "Nope"
    ref = f"{filename}:{attr}"
    proc = _cli("run", "--strategy", ref, "--sheep", "20", "--seeds", "2", "--max-steps", "30", cwd=plugins)
    assert proc.returncode != 0, proc.stdout
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("shepherding: error:")]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    import re

    assert re.search(message, lines[0]), lines[0]
    assert "walker" in lines[0] or "sig" in lines[0] or filename in lines[0], lines[0]


@pytest.mark.parametrize("case", ["raises", "nan"])
def test_a_bad_plugin_stores_no_valid_run(plugins, tmp_path, case):
    filename = plugins / BAD[case][0]
    (tmp_path / "exp.toml").write_text(
        textwrap.dedent(f"""
        [experiment]
        name = "bad-plugin"
        replicates = 2
        [base]
        n_sheep = 20
        max_steps = 30
        strategy = "{filename}:Walker"
        """)
    )
    proc = _cli("sweep", "exp.toml", "--out", "out", "--workers", "1", cwd=tmp_path)
    from shepherding.experiments.store import Store

    df = Store(tmp_path / "out").read()
    assert len(df) == 2 and df.error.notna().all() and not df.success.any(), proc.stderr
    assert df.error.str.contains("walker").all()


def test_an_edited_plugin_does_not_resume_into_its_old_store(tmp_path):
    _write(tmp_path / "walk.py", STEP.format(speed="1.0"))
    (tmp_path / "exp.toml").write_text(
        '[experiment]\nname = "walk"\nreplicates = 2\n[base]\nn_sheep = 20\nmax_steps = 30\n'
        'strategy = "walk.py:Walker"\n[axes]\nspeed_ratio = [1.0, 2.0]\n'
    )
    first = _cli("sweep", "exp.toml", "--out", "out", "--workers", "1", cwd=tmp_path)
    assert first.returncode == 0 and "0 errors" in first.stderr, first.stderr
    _write(tmp_path / "walk.py", STEP.format(speed="0.5"))
    again = _cli("sweep", "exp.toml", "--out", "out", "--workers", "1", cwd=tmp_path)
    assert again.returncode == 2, again.stderr
    assert "different runs than the stored ones" in again.stderr and "strategy file was edited" in again.stderr


def test_strategy_file_paths_in_toml_are_relative_to_the_file(tmp_path):
    from shepherding.experiments.spec import load_toml

    (tmp_path / "sub").mkdir()
    _write(tmp_path / "sub" / "walk.py", STEP.format(speed="1.0"))
    (tmp_path / "sub" / "exp.toml").write_text(
        '[experiment]\nname = "walk"\nreplicates = 1\n[axes]\nstrategy = ["elfiqi", "walk.py:Walker"]\n'
    )
    spec = load_toml(tmp_path / "sub" / "exp.toml")
    strategies = [r.scenario.dog_strategy.name for r in spec.runs()]
    assert strategies == ["elfiqi", "walker"]


def test_strategy_errors_are_value_errors():
    assert issubclass(StrategyError, ValueError)
    with pytest.raises(StrategyError, match="step must be an @njit function"):
        Strategy(name="x", step=lambda *a: None)


def test_the_readme_shows_behind_py_as_it_is():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    text = (EXAMPLES / "behind.py").read_text(encoding="utf-8")
    assert f"```python\n{text}```" in readme


def test_behind_runs_as_the_readme_says():
    res = simulate(Scenario(strategy=f"{EXAMPLES / 'behind.py'}:Behind", strategy_params={"offset": 8.0}), range(3))
    assert not any(res.errors) and res.steps.min() > 0


def test_an_installed_package_provides_a_strategy_by_entry_point(tmp_path):
    site = tmp_path / "site"
    site.mkdir()
    (site / "behindpkg.py").write_text((EXAMPLES / "behind.py").read_text(encoding="utf-8"))
    info = site / "behindpkg-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: behindpkg\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[shepherding.strategies]\nbehind-ep = behindpkg:Behind\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([SRC, str(site)]))
    listing = subprocess.run(
        [sys.executable, "-m", "shepherding", "strategies"], env=env, capture_output=True, text=True, timeout=120
    )
    assert "behind-ep" in listing.stdout, listing.stderr
    run = subprocess.run(
        [sys.executable, "-m", "shepherding", "run", "--strategy", "behind-ep", "--sheep", "20", "--seeds", "2",
         "--max-steps", "20", "--json"],
        env=env, capture_output=True, text=True, timeout=600, cwd=tmp_path,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    rows = [json.loads(line) for line in run.stdout.splitlines()]
    assert [r["strategy"] for r in rows] == ["behind-ep", "behind-ep"] and all(r["steps"] == 20 for r in rows)


def test_a_sweep_runs_plugins_with_parameters_in_worker_processes(tmp_path):
    """Workers are other processes: the plug-in's parameter class must reach them (it pickles as JSON)."""
    import pickle

    sc = Scenario(strategy=CIRCULAR, strategy_params={"margin": 3.5})
    again = pickle.loads(pickle.dumps(sc))
    assert again == sc and again.strategy_params.margin == 3.5
    (tmp_path / "exp.toml").write_text(
        textwrap.dedent(f"""
        [experiment]
        name = "two-strategies"
        replicates = 3
        [base]
        n_sheep = 20
        max_steps = 200
        [axes]
        strategy = ["elfiqi", "{CIRCULAR}"]
        speed_ratio = [1.5, 2.0]
        """)
    )
    proc = _cli("sweep", "exp.toml", "--out", "out", "--workers", "2", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    from shepherding.experiments.store import Store

    df = Store(tmp_path / "out").read()
    assert len(df) == 12 and df.error.isna().all(), df.error.dropna().head().tolist()
    assert sorted(set(df.strategy)) == sorted({"elfiqi", CIRCULAR})
    plug = df[df.strategy == CIRCULAR]
    assert json.loads(plug.strategy_params.iloc[0])["margin"] == 6.0 and (plug.strategy_source.str.len() == 12).all()
