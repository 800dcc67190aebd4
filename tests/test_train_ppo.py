"""Smoke test of examples/train_ppo.py (PPO on the native vector env) and of the SB3 adapter; no learning
threshold. Skipped without the optional extra ``rl`` (Stable-Baselines3, torch)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[1]


def _load_example():
    spec = importlib.util.spec_from_file_location("train_ppo", ROOT / "examples" / "train_ppo.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_sb3_adapter_same_step_autoreset():
    import gymnasium
    from stable_baselines3.common.vec_env import VecEnv

    import shepherding  # noqa: F401
    from shepherding.envs.sb3 import SB3VecEnv

    def make(mode):
        return gymnasium.make_vec("shepherding/Herding-v0", num_envs=3, vectorization_mode="vector_entry_point",
                                  autoreset_mode=mode, n_sheep=10, speed_ratio=1.5, pattern="P1", max_steps=6,
                                  action_repeat=2)  # fmt: skip

    with pytest.raises(ValueError, match="same_step"):
        SB3VecEnv(make("next_step"))
    env = SB3VecEnv(make("same_step"))
    assert isinstance(env, VecEnv)
    assert env.num_envs == 3 and env.observation_space.shape == (24,) and env.action_space.shape == (2,)
    env.seed(10_000)
    obs = env.reset()
    assert obs.shape == (3, 24) and obs.dtype == np.float32
    seen_done = False
    for t in range(3):  # the cap (6 kernel steps) is reached at the third step of 2
        obs, rewards, dones, infos = env.step(np.zeros((3, 2), dtype=np.float32))
        assert obs.shape == (3, 24) and rewards.shape == (3,) and dones.shape == (3,) and len(infos) == 3
        if t < 2:
            assert not dones.any()
    for e in np.flatnonzero(dones):
        seen_done = True
        info = infos[e]
        assert info["TimeLimit.truncated"] is True and info["is_success"] is False
        assert info["steps"] == 6  # the ended episode's, not the fresh one's
        assert info["terminal_observation"].shape == (24,)
        assert not np.array_equal(info["terminal_observation"], obs[e])  # obs is the next episode's first
    assert seen_done
    assert env.get_attr("num_envs") == [3, 3, 3]
    env.close()


def test_train_ppo_quick(tmp_path):
    mod = _load_example()
    out = tmp_path / "ppo"
    results = mod.main(["--quick", "--timesteps", "256", "--envs", "2", "--out", str(out), "--train-max-steps", "40"])
    for name in ("learning_curve.png", "results.json", "model.zip", "progress.csv", "evaluation.csv"):
        assert (out / name).stat().st_size > 0, name
    saved = json.loads((out / "results.json").read_text())
    assert saved["timesteps"] == results["timesteps"] >= 256
    for who in ("trained", "elfiqi"):
        r = saved[who]
        assert r["episodes"] == 100
        assert 0.0 <= r["success_rate"] <= 1.0
        assert 0.0 < r["mean_steps_all_capped"] <= 2000.0
        assert r["mean_steps_successes"] is None or 0.0 < r["mean_steps_successes"] <= 2000.0
    assert saved["elfiqi"]["success_rate"] == pytest.approx(0.95)  # the paper's dog on seeds 0..99
    assert saved["training_episodes"] > 0  # 128 decisions of 4 kernel steps per env against a cap of 40
    assert saved["wall_time_s"]["total"] > 0 and saved["versions"]["stable_baselines3"]
    assert "--quick" in saved["command"]
