"""Policies on a suite (docs/suite.md#policies): dogs moved from outside, by a trained model or any function of the
observations, evaluated on the suite's evaluation seeds through the environments' stepping core.

``--policy NAME=SOURCE`` names one: ``SOURCE`` is a Stable-Baselines3 model file (``model.zip``, loaded with
``PPO.load``; needs the ``rl`` extra) or ``path/file.py:function``, a function ``observations (B, ...) -> actions
(B, 2)`` (one dog) or ``(B, M, 2)``, in the unit disc (velocity actions) or the normalised field (target actions).
A policy sees the observation kind and uses the action kind it was trained with (``features`` and ``velocity``
by default), for ``action_repeat`` steps per decision.

Its runs go to a results store like a strategy's (``OUT/<slug>/``, the same columns; ``strategy`` holds the
policy's name), planned on the same evaluation seeds, so every row is comparable run for run with the
strategies'. The store is written one task at a time, resumable and Ctrl-C safe: a task already stored is not
run again. A policy that raises on a task (say, a model trained for one dog given three) has that task's runs
stored as errors, as a failing strategy's are.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.util
import json
import os
import re
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from shepherding.experiments.spec import ExperimentSpec
from shepherding.suite.format import Suite, SuiteError

OBSERVATIONS = ("features", "positions", "grid")
ACTIONS = ("velocity", "target", "waypoint")  # docs/environments.md#actions
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")


@dataclass(frozen=True)
class PolicySpec:
    """A policy as given on the command line: ``NAME=SOURCE``, with the settings it was trained with."""

    name: str
    source: str  # a model file (.zip) or path/file.py:function, as given
    observation: str = "features"
    action: str = "velocity"
    action_repeat: int = 1

    @property
    def path(self) -> Path:
        return Path(self.source.rpartition(":")[0] if self._is_function else self.source).resolve()

    @property
    def _is_function(self) -> bool:
        head, sep, attr = self.source.rpartition(":")
        return bool(sep) and head.endswith(".py") and bool(attr)

    @functools.cached_property
    def source_hash(self) -> str:
        """12 hex digits of a hash of the policy's file: a retrained model or an edited function is another policy."""
        return hashlib.sha256(self.path.read_bytes()).hexdigest()[:12]

    def identity(self) -> str:
        values = {"policy": self.name, "source": self.source_hash, "observation": self.observation,
                  "action": self.action, "action_repeat": self.action_repeat}  # fmt: skip
        return json.dumps(values, sort_keys=True)


def parse_policy(text: str, observation: str = "features", action: str = "velocity", action_repeat: int = 1):
    """``NAME=SOURCE`` -> :class:`PolicySpec`, checked (the file exists; the kinds are known); SuiteError if not."""
    name, sep, source = text.partition("=")
    if not sep or not name or not source:
        raise SuiteError(f"--policy {text!r}: expected NAME=SOURCE (SOURCE: model.zip or path/file.py:function)")
    if not _NAME.fullmatch(name):
        raise SuiteError(f"--policy {text!r}: the name {name!r} may hold letters, digits, '.', '_' and '-' only")
    if observation not in OBSERVATIONS:
        raise SuiteError(f"observation={observation!r} is unknown; choose one of {', '.join(OBSERVATIONS)}")
    if action not in ACTIONS:
        raise SuiteError(f"action={action!r} is unknown; choose one of {', '.join(ACTIONS)}")
    if isinstance(action_repeat, bool) or not isinstance(action_repeat, int) or not 1 <= action_repeat <= 1000:
        raise SuiteError(f"action_repeat={action_repeat!r} is out of range; allowed range [1, 1,000]")
    spec = PolicySpec(name, source, observation, action, action_repeat)
    if not spec.path.is_file():
        raise SuiteError(f"--policy {name}: no such file: {spec.path}")
    if not spec._is_function and spec.path.suffix != ".zip":
        raise SuiteError(f"--policy {name}: {source!r} is neither a model file (.zip) nor path/file.py:function")
    return spec


def load_policy(spec: PolicySpec) -> Any:
    """The callable or model of a policy; SuiteError (one line) when it cannot be loaded."""
    if spec._is_function:
        attr = spec.source.rpartition(":")[2]
        module_name = f"shepherding_policy_{spec.source_hash}"
        try:
            loader = importlib.util.spec_from_file_location(module_name, spec.path)
            module = importlib.util.module_from_spec(loader)
            sys.modules[module_name] = module
            loader.loader.exec_module(module)
        except Exception as e:
            raise SuiteError(f"--policy {spec.name}: {spec.path} failed to import: {type(e).__name__}: {e}") from None
        fn = getattr(module, attr, None)
        if not callable(fn):
            raise SuiteError(f"--policy {spec.name}: {spec.path} has no function {attr!r}")
        return fn
    try:
        from stable_baselines3 import PPO
    except ImportError:
        raise SuiteError(f"--policy {spec.name}: a model file needs Stable-Baselines3: pip install "
                         "'shepherding[rl]'") from None  # fmt: skip
    try:
        return PPO.load(str(spec.path), device="cpu")
    except Exception as e:
        raise SuiteError(f"--policy {spec.name}: {spec.path} is not a loadable PPO model ({e})") from None


@dataclass(frozen=True)
class PolicyPlan:
    """One policy's part of a suite run (the counterpart of run.StrategyPlan)."""

    slug: str
    policy: PolicySpec
    policy_object: Any
    identity: str
    spec: ExperimentSpec  # the suite's evaluation runs (its seeds and run IDs)

    @property
    def given(self) -> str:
        return f"{self.policy.name}={self.policy.source}"

    @property
    def name(self) -> str:
        return self.policy.name

    @property
    def tasks(self) -> tuple[str, ...]:
        return tuple(v for v, _ in self.spec.variants)

    def entry(self) -> dict[str, Any]:
        p = self.policy
        return {
            "strategy": f"policy:{p.source}",
            "given": self.given,
            "name": p.name,
            "kind": "policy",
            "description": f"a policy ({p.source}; {p.observation} observations, {p.action} actions, "
            f"repeat {p.action_repeat})",
            "identity": self.identity,
            "observation": p.observation,
            "action": p.action,
            "action_repeat": p.action_repeat,
            "tasks": list(self.tasks),
            "skipped": [],
        }


def plan_policy(suite: Suite, policy: PolicySpec, slug: str) -> PolicyPlan:
    """Load the policy (every failure is one line) and plan its runs: every task, on the evaluation seeds."""
    obj = load_policy(policy)
    spec = suite.evaluation_spec(suite.reference)
    return PolicyPlan(slug, policy, obj, policy.identity(), spec)


@dataclass(frozen=True)
class PolicySummary:
    total: int
    skipped: int  # already stored
    done: int
    errors: int
    wall_time: float


def run_policy(
    plan: PolicyPlan,
    folder: Path,
    *,
    progress: Callable[[int, int], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
) -> PolicySummary:
    """Evaluate the policy on every task not yet in ``folder``'s store, one shard per task (Ctrl-C: the tasks
    finished are kept; SweepInterrupted is raised, as by a sweep)."""
    from shepherding.envs.policy import evaluate
    from shepherding.experiments.interrupt import SignalGuard, Stop, SweepInterrupted, signal_name
    from shepherding.experiments.store import Store, StoreError
    from shepherding.experiments.sweep import _row

    runs = list(plan.spec.runs())
    ids = [r.run_id for r in runs]
    store = Store(folder)
    guard = SignalGuard()
    began = time.perf_counter()
    done = errors = 0
    how = "interrupted"
    todo = runs
    opened = False
    with store.locked(), guard:
        try:
            session = {"executor": "policy", "workers": 1, "pid": os.getpid(), "policy": plan.entry()["given"]}
            with guard.critical():
                store.open(plan.spec.to_dict(), ids, session)
                opened = True
                store.clean_temporaries()
            stored = store.scan(ids).run_ids
            todo = [r for r in runs if r.run_id not in stored]
            if on_start:
                on_start(len(runs), len(runs) - len(todo))
            by_task: dict[str, list] = {}
            for r in todo:
                by_task.setdefault(r.variant, []).append(r)
            cache: dict[int, dict[str, Any]] = {}
            for task_runs in by_task.values():
                p = plan.policy
                started = time.perf_counter()
                try:
                    seeds = [r.seed for r in task_runs]
                    table = evaluate(plan.policy_object, task_runs[0].scenario, seeds, observation=p.observation,
                                     action=p.action, action_repeat=p.action_repeat)  # fmt: skip
                    records = table.drop(columns=["policy"]).to_dict("records")
                    pairs = zip(task_runs, records, strict=True)
                    rows = [_row(plan.spec.name, r, dict(rec), None, cache) for r, rec in pairs]
                except Exception as e:  # stored as data, as a failing strategy's runs are
                    why = f"{type(e).__name__}: {e}"
                    rows = [_row(plan.spec.name, r, None, why, cache) for r in task_runs]
                    for row in rows:
                        row["wall_time"] = (time.perf_counter() - started) / len(task_runs)
                for row in rows:
                    row["strategy"], row["strategy_source"] = plan.policy.name, plan.policy.source_hash
                with guard.critical():
                    if store.write_shard(rows) is not None:
                        done += len(rows)
                        errors += sum(row["error"] is not None for row in rows)
                if progress:
                    progress(done, errors)
            how = "finished"
        except Stop as stop:
            how = signal_name(stop.signum)
            raise SweepInterrupted(
                f"interrupted by {how}: {len(runs) - len(todo) + done}/{len(runs)} runs of policy {plan.name} stored "
                f"in {store.folder}; run the same command again to resume",
                stop.signum,
            ) from None
        finally:
            if opened:  # the session's end in the manifest, as a sweep records it
                with guard.critical(), contextlib.suppress(StoreError):
                    store.end_session(how, done, errors, time.perf_counter() - began)
    return PolicySummary(len(runs), len(runs) - len(todo), done, errors, time.perf_counter() - began)
