"""Evaluating strategies on a suite (docs/suite.md#running): every strategy on every task it can herd, on the
evaluation seeds, one standard results store per strategy.

Layout of the output folder::

    OUT/_suite.toml        the exact suite evaluated (a later run into OUT with another suite is refused)
    OUT/_strategies.json   slug -> strategy, its description and the tasks it skipped (and why)
    OUT/<slug>/            a results store (shepherding status / report read it), resumable

Everything is checked before anything is written: a strategy that cannot be loaded, a store that holds other runs,
a folder that is not a suite run. A strategy that cannot herd a task (Strömbom's shepherd herds alone; a task
with three dogs) skips that task; a strategy that fails at run time has its runs stored as errors by the sweep.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from shepherding.experiments.spec import ExperimentSpec, build
from shepherding.suite.build import write_atomic
from shepherding.suite.format import Suite, SuiteError, load_suite

SUITE_FILE = "_suite.toml"
STRATEGIES_FILE = "_strategies.json"


@dataclass(frozen=True)
class StrategyPlan:
    """One strategy's part of a suite run."""

    slug: str  # its store's folder name
    strategy: str  # the reference a Scenario takes (a plug-in file as an absolute path)
    given: str  # as the user wrote it
    name: str
    description: str
    identity: str  # name, parameters and code hash: a changed plug-in is another strategy
    tasks: tuple[str, ...]  # the tasks it runs
    skipped: tuple[tuple[str, str], ...]  # (task, why) it cannot run
    spec: ExperimentSpec | None  # None when it can run no task

    def entry(self) -> dict[str, Any]:
        return {
            "strategy": self.strategy,
            "given": self.given,
            "name": self.name,
            "description": self.description,
            "identity": self.identity,
            "tasks": list(self.tasks),
            "skipped": [{"task": t, "why": why} for t, why in self.skipped],
        }


@dataclass(frozen=True)
class SuitePlan:
    suite: Suite
    out: Path
    strategies: tuple[StrategyPlan, ...]
    existing: dict[str, dict[str, Any]] = field(default_factory=dict)  # entries of an earlier run into out
    policies: tuple[Any, ...] = ()  # suite.policies.PolicyPlan: dogs moved by a model or a function

    @property
    def notes(self) -> list[str]:
        """One line per strategy that skips tasks."""
        lines = []
        for s in self.strategies:
            if s.spec is None:
                lines.append(f"note: {s.given} can run none of the suite's tasks ({s.skipped[0][1]}); not evaluated")
            elif s.skipped:
                names = ", ".join(t for t, _ in s.skipped)
                lines.append(f"note: {s.given} skips {len(s.skipped)} task(s) it cannot herd: {names} "
                             f"({s.skipped[0][1]})")  # fmt: skip
        return lines


@dataclass(frozen=True)
class SuiteRunSummary:
    plan: SuitePlan
    sweeps: dict[str, Any]  # slug -> SweepSummary (a policy's: PolicySummary)


def _slug(name: str) -> str:
    return re.sub(r"[^a-z0-9._-]+", "-", name.lower()).strip("-._") or "strategy"


def plan_suite_run(
    suite: Suite | str | Path, strategies: Sequence[str], out: str | Path, policies: Sequence[Any] = ()
) -> SuitePlan:
    """Check everything a suite run needs, writing nothing; SuiteError (one line) on the first problem.
    ``policies`` are :class:`~shepherding.suite.policies.PolicySpec` (or ``NAME=SOURCE`` texts)."""
    from shepherding import registry
    from shepherding.experiments.store import Store, StoreError
    from shepherding.suite.policies import PolicySpec, parse_policy, plan_policy

    suite = suite if isinstance(suite, Suite) else load_suite(suite)
    out = Path(out)
    if not strategies and not policies:
        raise SuiteError("name at least one strategy (--strategy NAME) or policy (--policy NAME=SOURCE)")
    changed = suite.seed_problems()
    if changed:
        made = suite.built.get("package_version", "?")
        raise SuiteError(
            f"suite {suite.name} v{suite.version}: this package computes other evaluation seeds for {len(changed)} "
            f"task(s) ({', '.join(changed[:3])}{', ...' if len(changed) > 3 else ''}) than the suite was built with "
            f"(a parameter or its default changed); evaluate it with shepherding {made}, or rebuild the suite"
        )
    existing = _existing(suite, out)
    taken = {slug: e.get("identity") for slug, e in existing.items()}
    plans: list[StrategyPlan] = []
    for given in strategies:
        try:
            dogs = registry.strategy(given)
        except ValueError as e:
            raise SuiteError(str(e)) from None
        ref = dogs.ref or given
        runnable, skipped = [], []
        for task in suite.tasks:
            try:
                build({**task.settings, "strategy": ref})
            except ValueError as e:
                skipped.append((task.name, str(e)))
                continue
            runnable.append(task.name)
        identity = json.dumps({"strategy": dogs.name, "source": dogs.source_hash}, sort_keys=True)
        twice = [p.given for p in plans if p.identity == identity]
        if twice:
            raise SuiteError(f"strategy {given!r} is the same strategy as {twice[0]!r}; name it once")
        slug = _slug(dogs.name)
        n = 1
        while (slug in taken and taken[slug] != identity) or any(p.slug == slug for p in plans):
            n += 1  # another strategy of that name (or an edited plug-in): a store of its own
            slug = f"{_slug(dogs.name)}-{n}"
        spec = suite.evaluation_spec(ref, runnable) if runnable else None
        if spec is not None:
            try:
                spec.validate(f"suite {suite.name} with {given}")
                Store(out / slug).check(spec.to_dict(), [r.run_id for r in spec.runs()])
            except (StoreError, ValueError) as e:
                raise SuiteError(str(e)) from None
        plans.append(StrategyPlan(slug, ref, given, dogs.name, dogs.description, identity, tuple(runnable),
                                  tuple(skipped), spec))  # fmt: skip
    policy_plans: list[Any] = []
    for given in policies:
        policy = given if isinstance(given, PolicySpec) else parse_policy(given)
        if any(p.name == policy.name for p in [*plans, *policy_plans]):
            raise SuiteError(f"--policy {policy.name}: that name is taken by another strategy or policy of this run")
        slug = _slug(policy.name)
        identity = policy.identity()
        n = 1
        while (slug in taken and taken[slug] != identity) or any(p.slug == slug for p in [*plans, *policy_plans]):
            n += 1
            slug = f"{_slug(policy.name)}-{n}"
        planned = plan_policy(suite, policy, slug)
        try:
            Store(out / slug).check(planned.spec.to_dict(), [r.run_id for r in planned.spec.runs()])
        except StoreError as e:
            raise SuiteError(str(e)) from None
        policy_plans.append(planned)
    return SuitePlan(suite, out, tuple(plans), existing, tuple(policy_plans))


def _existing(suite: Suite, out: Path) -> dict[str, dict[str, Any]]:
    """The strategies of an earlier run of this very suite into ``out``; SuiteError if ``out`` holds anything else."""
    if not out.exists():
        return {}
    if not out.is_dir():
        raise SuiteError(f"{out}: not a folder")
    suite_file = out / SUITE_FILE
    if not suite_file.is_file():
        if any(out.iterdir()):
            raise SuiteError(f"{out}: not empty and not a suite run (no {SUITE_FILE}); choose another --out folder")
        return {}
    try:
        old = load_suite(suite_file)
    except SuiteError as e:
        raise SuiteError(f"{out} holds an unreadable {SUITE_FILE} ({e}); choose another --out folder") from None
    if old != suite:
        same = old.name == suite.name and old.version == suite.version
        what = "a different copy of" if same else f"suite {old.name} v{old.version}, not"
        raise SuiteError(f"{out} holds an evaluation of {what} {suite.name} v{suite.version}; choose another "
                         "--out folder")  # fmt: skip
    path = out / STRATEGIES_FILE
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return dict(data["strategies"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SuiteError(f"{path}: unreadable ({e}); move it away to start this folder afresh") from None


def _write_index(plan: SuitePlan) -> None:
    plan.out.mkdir(parents=True, exist_ok=True)
    if not (plan.out / SUITE_FILE).is_file():
        write_atomic(plan.out / SUITE_FILE, plan.suite.to_toml())
    entries = dict(plan.existing)
    entries.update({s.slug: s.entry() for s in (*plan.strategies, *plan.policies)})
    data = {"suite": plan.suite.name, "version": plan.suite.version, "strategies": entries}
    write_atomic(plan.out / STRATEGIES_FILE, json.dumps(data, indent=2, ensure_ascii=False) + "\n")


def run_suite(
    suite: Suite | str | Path,
    strategies: Sequence[str],
    out: str | Path,
    *,
    workers: int | None = None,
    dask: str | Any | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
    on_strategy: Callable[[StrategyPlan], None] | None = None,
    on_done: Callable[[StrategyPlan, Any], None] | None = None,
    plan: SuitePlan | None = None,
    policies: Sequence[Any] = (),
) -> SuiteRunSummary:
    """Evaluate every strategy on every task it can herd, on the suite's evaluation seeds, into ``out/<slug>/``
    (resumable; see the module docstring). ``progress`` and ``on_start`` are run_sweep's, per strategy;
    ``on_strategy``/``on_done`` bracket each strategy's sweep. ``plan`` (from :func:`plan_suite_run`) skips the
    re-check."""
    from shepherding.experiments.sweep import run_sweep
    from shepherding.suite.policies import run_policy

    plan = plan or plan_suite_run(suite, strategies, out, policies)
    _write_index(plan)  # first, so a report of an interrupted run knows every strategy
    sweeps = {}
    for s in plan.strategies:
        if s.spec is None:
            continue
        if on_strategy:
            on_strategy(s)
        sweeps[s.slug] = run_sweep(s.spec, plan.out / s.slug, workers=workers, dask=dask, progress=progress,
                                   on_start=on_start)  # fmt: skip
        if on_done:
            on_done(s, sweeps[s.slug])
    for p in plan.policies:  # in this process: a model (PyTorch) or a function, through the stepping core
        if on_strategy:
            on_strategy(p)
        sweeps[p.slug] = run_policy(p, plan.out / p.slug, progress=progress, on_start=on_start)
        if on_done:
            on_done(p, sweeps[p.slug])
    return SuiteRunSummary(plan, sweeps)
