"""Train Stable-Baselines3 PPO (CPU) to herd 10 sheep with one dog, and compare it with the El-Fiqi dog.

    python examples/train_ppo.py                    # the full run (about 16 minutes on 2 cores)
    python examples/train_ppo.py --quick --out /tmp/ppo   # a smoke test (seconds)
    python examples/train_ppo.py --publish          # also copy the curve and results into docs/

The task is the paper's P1 condition with 10 sheep and speed ratio 1.5 (S_beta / S_pi). PPO steps the native
vector environment (``HerdingVectorEnv``: all environments in one kernel call) through
:class:`shepherding.envs.sb3.SB3VecEnv`; the observation is ``features`` with ``--k-nearest`` 10 (with 10
sheep the dog sees every one, relative to itself: 34 numbers; ``--frame-stack`` stacks the last few), the
action a waypoint (default: the point P* the dog heads for, moving as the paper's dog moves, by Eq. 3 and the
circular path; docs/environments.md#actions) or, with ``--action``, the dog's velocity or a target it walks to
straight (both held to S_beta), held for ``--action-repeat`` kernel steps. The reward is the library's
default with each sheep's distance to the goal counted at most ``--distance-cap`` times L (0.6: 30), so a
sheep that has walked off stops costing reward and a lost episode's return stays bounded. Training episodes are cut at
``--train-max-steps`` kernel steps and start from run seeds that the environments' own generators draw (seeded
from 10,000 on); the evaluation runs seeds 0..99 with the standard cap of 2,000 steps and the same action
repeat, for the trained policy (deterministic) and for the El-Fiqi dog (in the kernel, exactly as
``simulate``).

Outputs in ``--out`` (default examples/out/ppo/): ``learning_curve.png`` (success rate and mean return of
recent training episodes against timesteps), ``results.json``, ``progress.csv`` (the curve's numbers),
``evaluation.csv`` (one row per policy and seed) and ``model.zip`` (the trained PPO).
"""

from __future__ import annotations

import argparse
import collections
import json
import platform
import shlex
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TRAIN_SEED_BASE = 10_000  # training run seeds start here (the evaluation uses 0..99)
EVAL_SEEDS = range(100)
EVAL_MAX_STEPS = 2000  # the standard cap
TASK = {"n_sheep": 10, "speed_ratio": 1.5, "pattern": "P1", "n_dogs": 1}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--timesteps", type=int, default=None, help="PPO timesteps (decisions); default 5,000,000")
    p.add_argument("--envs", type=int, default=None, help="environments stepped together (default 32)")
    p.add_argument("--out", type=Path, default=ROOT / "examples" / "out" / "ppo", help="output folder")
    p.add_argument("--seed", type=int, default=0, help="seed of PPO's torch/numpy draws and of the training runs")
    p.add_argument("--quick", action="store_true", help="smoke test: a few hundred timesteps, small batches")
    p.add_argument("--publish", action="store_true", help="copy the curve and results.json into docs/")
    p.add_argument("--time-limit", type=float, default=15.0, help="stop training after this many minutes (default 15)")
    p.add_argument("--action-repeat", type=int, default=8, help="kernel steps per decision (default 8)")
    p.add_argument(
        "--action",
        choices=("waypoint", "velocity", "target"),
        default="waypoint",
        help="action kind (default waypoint)",
    )
    p.add_argument("--success-bonus", type=float, default=10.0, help="reward on success (default 10, the library's)")
    p.add_argument(
        "--distance-cap", type=float, default=0.6, help="reward: a sheep's distance counts at most this times L (0.6)"
    )
    p.add_argument("--frame-stack", type=int, default=1, help="observations stacked per decision (default 1)")
    p.add_argument("--k-nearest", type=int, default=10, help="features: nearest sheep the dog sees (default 10: all)")
    p.add_argument("--train-max-steps", type=int, default=1000, help="kernel-step cap of training episodes")
    p.add_argument("--n-steps", type=int, default=None, help="PPO rollout length per environment (default 128)")
    p.add_argument("--batch-size", type=int, default=None, help="PPO minibatch (default 512)")
    p.add_argument("--n-epochs", type=int, default=None, help="PPO epochs per rollout (default 5)")
    p.add_argument("--lr", type=float, default=3e-4, help="learning rate (default 3e-4)")
    p.add_argument("--gamma", type=float, default=0.995, help="discount per decision (default 0.995)")
    p.add_argument("--ent-coef", type=float, default=0.0, help="entropy coefficient (default 0)")
    p.add_argument("--normalize", action="store_true", help="VecNormalize observations and rewards")
    p.add_argument("--net", type=str, default="64,64", help="hidden layers of actor and critic (default 64,64)")
    p.add_argument("--torch-threads", type=int, default=1, help="torch.set_num_threads (default 1)")
    p.add_argument("--numba-threads", type=int, default=1, help="the environment's Numba threads (default 1)")
    p.add_argument(
        "--eval-every",
        type=int,
        default=None,
        help="evaluate on seeds 0..99 every N timesteps (default 250,000; 0: never)",
    )
    args = p.parse_args(argv)
    quick = args.quick
    if args.timesteps is None:
        args.timesteps = 512 if quick else 5_000_000
    if args.eval_every is None:
        args.eval_every = 0 if quick else 250_000
    if args.envs is None:
        args.envs = 4 if quick else 32
    if args.n_steps is None:
        args.n_steps = 64 if quick else 128
    if args.batch_size is None:
        args.batch_size = 64 if quick else 512
    if args.n_epochs is None:
        args.n_epochs = 2 if quick else 5
    return args


def versions() -> dict[str, str]:
    import gymnasium
    import numba
    import stable_baselines3
    import torch

    import shepherding

    return {
        "python": platform.python_version(),
        "shepherding": getattr(shepherding, "__version__", "?"),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "gymnasium": gymnasium.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
    }


def reward_of(args: argparse.Namespace) -> dict[str, float]:
    """The library's default reward (progress of the sheep's mean distance to the goal, bonus on success, cost
    per step) with each sheep's distance capped at ``distance_cap * L``: a sheep that has run off stops costing
    reward, so a lost episode's return stays bounded."""
    return {"distance_cap": args.distance_cap, "success_bonus": args.success_bonus}


def make_env(args: argparse.Namespace) -> Any:
    import gymnasium

    import shepherding  # noqa: F401  (registers shepherding/Herding-v0)
    from shepherding.envs.sb3 import SB3VecEnv

    venv = gymnasium.make_vec(
        "shepherding/Herding-v0",
        num_envs=args.envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode="same_step",
        action=args.action,
        action_repeat=args.action_repeat,
        reward=reward_of(args),
        max_steps=args.train_max_steps,
        k_nearest=args.k_nearest,
        threads=args.numba_threads,
        **TASK,
    )
    env = SB3VecEnv(venv)
    env.seed(TRAIN_SEED_BASE + 1000 * args.seed)  # environment i starts from run seed 10,000 + 1,000 * seed + i
    if args.frame_stack > 1:  # the sheep's headings (they keep walking) show only across observations
        from stable_baselines3.common.vec_env import VecFrameStack

        env = VecFrameStack(env, args.frame_stack)
    return env


def summarise(df: Any) -> dict[str, Any]:
    ok = df["success"].to_numpy(bool)
    steps = df["steps"].to_numpy(float)
    capped = np.where(ok, steps, EVAL_MAX_STEPS)
    return {
        "episodes": len(df),
        "success_rate": float(ok.mean()),
        "mean_steps_successes": float(steps[ok].mean()) if ok.any() else None,
        "mean_steps_all_capped": float(capped.mean()),
        "median_steps_successes": float(np.median(steps[ok])) if ok.any() else None,
        "mean_fraction_in_goal": float(df["fraction_in_goal"].mean()),
    }


class Stacked:
    """A policy on stacked observations as ``evaluate`` takes it (a callable on batches): keeps the last
    ``n_stack - 1`` observations of every environment, oldest first, zeros before the first, as VecFrameStack
    does (``evaluate`` hands over the whole batch at every step, so no episode restarts within one call)."""

    def __init__(self, predict: Any, n_stack: int) -> None:
        self._predict, self.n_stack, self.frames = predict, n_stack, None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.frames is None or self.frames[0].shape != obs.shape:
            self.frames = [np.zeros_like(obs) for _ in range(self.n_stack)]
        self.frames = [*self.frames[1:], obs]
        return self._predict(np.concatenate(self.frames, axis=-1))


def as_policy(model: Any, n_stack: int = 1) -> Any:
    """The trained model as ``evaluate`` takes it: a callable on batches of observations that stacks the last
    ``n_stack`` and, with VecNormalize, normalises them."""
    norm = model.get_vec_normalize_env()

    def predict(obs: np.ndarray) -> np.ndarray:
        return model.predict(norm.normalize_obs(obs) if norm is not None else obs, deterministic=True)[0]

    return Stacked(predict, n_stack)


def evaluate_policy(policy: Any, args: argparse.Namespace) -> Any:
    from shepherding.envs.policy import evaluate

    return evaluate(
        policy,
        seeds=EVAL_SEEDS,
        k_nearest=args.k_nearest,
        action=args.action,
        action_repeat=args.action_repeat,
        max_steps=EVAL_MAX_STEPS,
        **TASK,
    )


def make_callback(args: argparse.Namespace, started: float, history: list[dict[str, Any]], evals: list[dict]) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class Progress(BaseCallback):
        """Collects every finished training episode; prints and records a point of the curve per rollout."""

        def __init__(self) -> None:
            super().__init__()
            self.returns = np.zeros(args.envs)
            self.recent: collections.deque = collections.deque(maxlen=max(20, 4 * args.envs))
            self.episodes = 0
            self.deadline = started + 60.0 * args.time_limit
            self.next_eval = args.eval_every if args.eval_every > 0 else None
            self.kernel_time = 0.0

        def _on_step(self) -> bool:
            norm = self.model.get_vec_normalize_env()
            rewards = norm.get_original_reward() if norm is not None else self.locals["rewards"]
            dones = self.locals["dones"]
            infos = self.locals["infos"]
            self.returns += rewards
            for e in np.flatnonzero(dones):
                info = infos[e]
                self.recent.append((self.returns[e], bool(info.get("is_success", False)), info.get("steps", 0)))
                self.returns[e] = 0.0
                self.episodes += 1
            if time.perf_counter() > self.deadline:
                print(f"time limit of {args.time_limit:g} min reached: training stops", flush=True)
                return False
            return True

        def _on_rollout_end(self) -> None:
            t = self.num_timesteps
            point = {"timesteps": t, "elapsed_s": time.perf_counter() - started, "episodes": self.episodes}
            if self.recent:
                r = np.array([x[0] for x in self.recent])
                s = np.array([x[1] for x in self.recent])
                k = np.array([x[2] for x in self.recent], float)
                point |= {
                    "mean_return": float(r.mean()),
                    "success_rate": float(s.mean()),
                    "mean_kernel_steps": float(k.mean()),
                    "window": len(self.recent),
                }
            history.append(point)
            print(
                f"timesteps {t:>9,}  episodes {self.episodes:>6}  "
                f"return {point.get('mean_return', float('nan')):7.2f}  "
                f"success {point.get('success_rate', float('nan')):5.2f}  "
                f"steps {point.get('mean_kernel_steps', float('nan')):6.0f}  "
                f"elapsed {point['elapsed_s']:6.0f}s",
                flush=True,
            )
            if self.next_eval is not None and t >= self.next_eval:
                self.next_eval += args.eval_every
                summary = summarise(evaluate_policy(as_policy(self.model, args.frame_stack), args))
                evals.append({"timesteps": t, "elapsed_s": time.perf_counter() - started, **summary})
                print(f"  evaluation on seeds 0..99: success {summary['success_rate']:.2f}", flush=True)

    return Progress()


def plot_curve(history: list[dict[str, Any]], evals: list[dict], trained: dict, expert: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = [h for h in history if "success_rate" in h]
    t = np.array([h["timesteps"] for h in pts])
    fig, ax1 = plt.subplots(figsize=(8, 4.5), dpi=110)
    ax1.plot(t, [h["success_rate"] for h in pts], color="tab:blue", label="success, recent training episodes")
    if evals:
        ax1.plot(
            [e["timesteps"] for e in evals],
            [e["success_rate"] for e in evals],
            "o-",
            color="tab:purple",
            label="success, evaluation seeds 0..99",
        )
    if len(t):
        ax1.scatter(
            [t[-1]],
            [trained["success_rate"]],
            marker="*",
            s=160,
            color="tab:blue",
            zorder=5,
            label=f"trained PPO, seeds 0..99: {trained['success_rate']:.2f}",
        )
    ax1.axhline(
        expert["success_rate"],
        color="tab:green",
        ls="--",
        label=f"El-Fiqi dog, seeds 0..99: {expert['success_rate']:.2f}",
    )
    ax1.set_xlabel("timesteps (decisions)")
    ax1.set_ylabel("success rate")
    ax1.set_ylim(-0.02, 1.02)
    ax2 = ax1.twinx()
    ax2.plot(t, [h["mean_return"] for h in pts], color="tab:orange", alpha=0.7, label="mean return (right axis)")
    ax2.set_ylabel("mean episode return", color="tab:orange")
    lines = ax1.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax1.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="lower right", fontsize=8)
    ax1.set_title("PPO herding 10 sheep (P1, speed ratio 1.5, one dog)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    started = time.perf_counter()
    args = parse_args(argv)
    import numba
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    # one Numba thread: the environment's kernels are small per call, and on shared cores Numba's thread pool
    # costs far more than it saves (tens of milliseconds per call)
    numba.set_num_threads(args.numba_threads)
    torch.set_num_threads(args.torch_threads)
    set_random_seed(args.seed)
    args.out.mkdir(parents=True, exist_ok=True)

    env = make_env(args)
    if args.normalize:
        from stable_baselines3.common.vec_env import VecNormalize

        env = VecNormalize(env, gamma=args.gamma)
    net = [int(x) for x in args.net.split(",") if x]
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        n_epochs=args.n_epochs,
        learning_rate=args.lr,
        gamma=args.gamma,
        gae_lambda=0.95,
        clip_range=0.2,
        ent_coef=args.ent_coef,
        policy_kwargs={"net_arch": {"pi": net, "vf": net}},
        device="cpu",
        verbose=0,
    )
    history: list[dict[str, Any]] = []
    evals: list[dict[str, Any]] = []
    callback = make_callback(args, started, history, evals)
    print(
        f"PPO on {args.envs} environments, {args.timesteps:,} timesteps, action repeat {args.action_repeat}", flush=True
    )
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=callback)
    train_s = time.perf_counter() - t0
    model.save(args.out / "model.zip")
    if args.normalize:
        model.get_vec_normalize_env().save(str(args.out / "vecnormalize.pkl"))

    t0 = time.perf_counter()
    trained_df = evaluate_policy(as_policy(model, args.frame_stack), args)
    expert_df = evaluate_policy("expert", args)
    eval_s = time.perf_counter() - t0
    trained, expert = summarise(trained_df), summarise(expert_df)
    trained_df["policy"], expert_df["policy"] = "ppo", "elfiqi"
    import pandas as pd

    pd.concat([trained_df, expert_df]).to_csv(args.out / "evaluation.csv", index=False)
    pd.DataFrame(history).to_csv(args.out / "progress.csv", index=False)
    plot_curve(history, evals, trained, expert, args.out / "learning_curve.png")

    results = {
        "task": {
            **TASK,
            "max_steps": EVAL_MAX_STEPS,
            "evaluation_seeds": "0..99",
            "training_seeds": f"drawn by the environments' generators, seeded {TRAIN_SEED_BASE + 1000 * args.seed}+i",
        },
        "trained": trained,
        "elfiqi": expert,
        "mean_steps_note": "steps are kernel steps; mean_steps_successes averages the successful episodes, "
        f"mean_steps_all_capped all 100 with each failure counted at the cap ({EVAL_MAX_STEPS})",
        "timesteps": int(model.num_timesteps),
        "kernel_steps_per_timestep": args.action_repeat,
        "training_episodes": callback.episodes,
        "wall_time_s": {"train": train_s, "evaluate": eval_s, "total": time.perf_counter() - started},
        "hyperparameters": {
            "n_envs": args.envs,
            "n_steps": args.n_steps,
            "batch_size": args.batch_size,
            "n_epochs": args.n_epochs,
            "learning_rate": args.lr,
            "gamma": args.gamma,
            "gae_lambda": 0.95,
            "clip_range": 0.2,
            "ent_coef": args.ent_coef,
            "vec_normalize": args.normalize,
            "net_arch": net,
            "action": args.action,
            "action_repeat": args.action_repeat,
            "observation": "features",
            "k_nearest": args.k_nearest,
            "frame_stack": args.frame_stack,
            "train_max_steps": args.train_max_steps,
            "reward": "library default with options",
            "reward_distance_cap": args.distance_cap,
            "reward_success_bonus": args.success_bonus,
            "reward_step_cost": 0.01,
            "torch_threads": args.torch_threads,
            "numba_threads": args.numba_threads,
        },
        "evaluations_during_training": evals,
        "command": shlex.join([Path(sys.executable).name, *sys.argv]) if argv is None else shlex.join(argv),
        "versions": versions(),
        "machine": {"platform": platform.platform(), "cpus": __import__("os").cpu_count()},
    }
    results["wall_time_s"]["total"] = time.perf_counter() - started
    (args.out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    print(
        f"\ntrained PPO: success {trained['success_rate']:.2f}, mean steps {trained['mean_steps_successes'] or 0:.0f}"
        f" (successes) / {trained['mean_steps_all_capped']:.0f} (all, failures at {EVAL_MAX_STEPS})\n"
        f"El-Fiqi dog: success {expert['success_rate']:.2f}, mean steps {expert['mean_steps_successes'] or 0:.0f}"
        f" (successes) / {expert['mean_steps_all_capped']:.0f} (all)\n"
        f"wall time {results['wall_time_s']['total']:.0f} s (training {train_s:.0f} s); outputs in {args.out}",
        flush=True,
    )
    if args.publish:
        (ROOT / "docs" / "images").mkdir(parents=True, exist_ok=True)
        shutil.copyfile(args.out / "learning_curve.png", ROOT / "docs" / "images" / "ppo-learning-curve.png")
        shutil.copyfile(args.out / "results.json", ROOT / "docs" / "ppo-results.json")
        print("published docs/images/ppo-learning-curve.png and docs/ppo-results.json", flush=True)
    return results


if __name__ == "__main__":
    main()
