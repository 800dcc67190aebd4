"""The suite file (docs/suite.md#format): a versioned set of problem instances (tasks), each a full scenario with
its tier, the target success of the reference strategy it was chosen for, and the reference's measured success.

A suite fixes the problems, never the dogs: evaluating a strategy on it is one sweep
(:meth:`Suite.evaluation_spec`) whose run seeds are a hash of (suite name, task parameters, replicate), so every
strategy meets the same starts and random streams (a paired comparison), and a learned policy can be evaluated on
the same seeds outside the sweep (:meth:`Suite.evaluation_seeds`).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from shepherding.experiments.spec import STRATEGY_KEYS, ExperimentSpec, build, canonical_params, run_identity
from shepherding.scenario import Scenario

# beyond = beyond reactive: the reference strategy nearly always fails there
TIERS = ("easy", "medium", "hard", "beyond")
# A built task's tier is where the reference's measured success lies (docs/suite.md#tiers): [low, high) per tier.
TIER_BANDS = {"easy": (0.7, 1.01), "medium": (0.3, 0.7), "hard": (0.05, 0.3), "beyond": (0.0, 0.05)}


def tier_of(success: float) -> str:
    """The tier of a reference success rate: easy >= 0.7 > medium >= 0.3 > hard >= 0.05 > beyond."""
    return next(t for t, (lo, hi) in TIER_BANDS.items() if lo <= success < hi)


DATA = Path(__file__).with_name("data")
DEFINITION_SUFFIX = ".definition.toml"


class SuiteError(ValueError):
    """An invalid suite, suite definition or suite run; the message is one line naming the file and the key."""


@dataclass(frozen=True)
class Reference:
    """The reference strategy's success on a task, measured on the build seeds (never the evaluation seeds)."""

    strategy: str
    success: float  # success rate on the build runs
    runs: int
    seeds: str  # how the build seeds were drawn, in words
    interval: tuple[float, float]  # where its success rate on the evaluation seeds should lie
    interval_kind: str  # what that interval is, in words
    mean_steps: float | None  # mean steps of the successful build runs; None when none succeeded


@dataclass(frozen=True)
class Task:
    """One problem instance: a full scenario (``settings``, flat with dotted keys, including the axis value)."""

    name: str
    tier: str
    family: str
    description: str
    target: float  # the reference's intended success rate
    axis: str  # the setting the instance was found along
    value: float | int | str  # its value (also in settings[axis])
    settings: dict[str, Any] = field(default_factory=dict)
    reference: Reference | None = None
    # a digest of its evaluation seeds when the suite was built: the seeds hash every parameter of the scenario
    # (experiments/spec.py: run_identity), so a package whose parameters changed would evaluate other episodes
    seeds_hash: str | None = None

    def scenario(self) -> Scenario:
        return build(self.settings)


@dataclass(frozen=True)
class Suite:
    name: str
    version: int
    description: str
    reference: str  # the reference strategy the tiers are defined by
    evaluation_runs: int  # runs per task when a strategy is evaluated
    interval_level: float  # joint level of the reference intervals (Bonferroni over the tasks)
    built: dict[str, Any]  # provenance: package_version, commit, date, how, build_runs
    tasks: tuple[Task, ...]

    def task(self, name: str) -> Task:
        for t in self.tasks:
            if t.name == name:
                return t
        raise SuiteError(f"suite {self.name!r} has no task {name!r}; tasks: {', '.join(t.name for t in self.tasks)}")

    def evaluation_spec(self, strategy: str, tasks: Sequence[str] | None = None) -> ExperimentSpec:
        """The sweep that evaluates ``strategy``: one variant per task (all, or those named), evaluation_runs
        replicates. Named after the suite, so a run's seed depends on the task and replicate only."""
        chosen = self.tasks if tasks is None else tuple(self.task(n) for n in tasks)
        return ExperimentSpec(
            name=self.name,
            description=f"suite {self.name} v{self.version}: {strategy}",
            base={"strategy": strategy},
            variants=tuple((t.name, dict(t.settings)) for t in chosen),
            replicates=self.evaluation_runs,
        )

    def evaluation_seeds(self, task_name: str) -> list[int]:
        """The seeds of a task's evaluation runs (replicates 0..evaluation_runs-1), as the sweep uses them: e.g.
        ``env.reset(seed=s)`` for each, to evaluate a learned policy on the same episodes."""
        params = canonical_params(self.task(task_name).scenario())
        return [run_identity(self.name, params, r)[1] for r in range(self.evaluation_runs)]

    def seed_problems(self) -> list[str]:
        """The tasks whose evaluation seeds, as this package computes them, differ from those the suite was built
        with (their ``seeds_hash``); empty when every recorded digest matches."""
        return [
            t.name
            for t in self.tasks
            if t.seeds_hash is not None and seeds_digest(self.evaluation_seeds(t.name)) != t.seeds_hash
        ]

    def to_toml(self) -> str:
        return _suite_toml(self)


def seeds_digest(seeds: Sequence[int]) -> str:
    """16 hex digits of a SHA-256 of the seeds, comma-separated in order."""
    return hashlib.sha256(",".join(str(int(s)) for s in seeds).encode()).hexdigest()[:16]


# --- reading ---------------------------------------------------------------------------------------------------

_SUITE_KEYS = {"name", "version", "description", "reference", "evaluation_runs", "interval_level", "built"}
_SUITE_REQUIRED = _SUITE_KEYS - {"built"}
_BUILT_KEYS = {"package_version", "commit", "date", "how", "build_runs", "skipped", "off_target"}
_TASK_KEYS = {"name", "tier", "family", "description", "target", "axis", "value", "seeds_hash", "settings",
              "reference"}  # fmt: skip
_TASK_REQUIRED = _TASK_KEYS - {"reference", "seeds_hash"}
_REFERENCE_KEYS = {"strategy", "success", "runs", "seeds", "interval", "interval_kind", "mean_steps"}
_REFERENCE_REQUIRED = _REFERENCE_KEYS - {"mean_steps"}  # TOML has no null: absent when no build run succeeded


def builtin_suites() -> list[str]:
    """Names of the built suites shipped with the package."""
    return sorted(p.name[: -len(".toml")] for p in DATA.glob("*.toml") if not p.name.endswith(DEFINITION_SUFFIX))


def builtin_definitions() -> list[str]:
    """Names of the suite definitions shipped with the package (``shepherding suite build NAME``)."""
    return sorted(p.name[: -len(DEFINITION_SUFFIX)] for p in DATA.glob("*" + DEFINITION_SUFFIX))


def resolve(name_or_path: str | Path, what: str = "suite") -> Path:
    """A built-in name (``data/NAME.toml``, or ``data/NAME.definition.toml`` for a definition) or a file path."""
    text = str(name_or_path)
    path = Path(text)
    if path.suffix == ".toml" or path.exists() or "/" in text or "\\" in text:
        if not path.is_file():
            raise SuiteError(f"{text}: no such file")
        return path
    suffix = DEFINITION_SUFFIX if what == "definition" else ".toml"
    candidate = DATA / f"{text}{suffix}"
    if candidate.is_file():
        return candidate
    names = builtin_definitions() if what == "definition" else builtin_suites()
    known = ", ".join(names) or "none"
    extra = ""
    if what == "suite" and text in builtin_definitions():
        extra = f"; {text} is a definition not built yet: `shepherding suite build {text}` writes it"
    raise SuiteError(f"{what} {text!r} is unknown; built-in {what}s: {known} (or give a .toml file){extra}")


def read_toml(path: Path) -> dict[str, Any]:
    source = str(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise SuiteError(f"{source}: cannot read: {e.strerror or e}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise SuiteError(f"{source}: not UTF-8 text (byte {e.start}); save the file as UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SuiteError(f"{source}: invalid TOML: {e}") from None


def load_suite(name_or_path: str | Path) -> Suite:
    """A built-in suite by name (``limits-v1``) or a suite file; every problem is one SuiteError line."""
    path = resolve(name_or_path, "suite")
    return parse_suite(read_toml(path), str(path))


def parse_suite(data: Mapping[str, Any], source: str = "suite") -> Suite:
    """The Suite of a parsed suite file, validated."""
    check_keys(source, "", data, {"suite", "tasks"}, {"suite", "tasks"})
    head = table(source, "suite", data["suite"])
    check_keys(source, "suite", head, _SUITE_KEYS, _SUITE_REQUIRED)
    name = text_value(source, "suite.name", head["name"])
    version = integer(source, "suite.version", head["version"], 1)
    reference = text_value(source, "suite.reference", head["reference"])
    runs = integer(source, "suite.evaluation_runs", head["evaluation_runs"], 1)
    level = number(source, "suite.interval_level", head["interval_level"])
    if not 0 < level < 1:
        raise SuiteError(f"{source}: key 'suite.interval_level': {level!r} must be in (0, 1)")
    built = table(source, "suite.built", head.get("built", {}))
    check_keys(source, "suite.built", built, _BUILT_KEYS, set())
    items = data["tasks"]
    if not isinstance(items, list) or not items:
        raise SuiteError(f"{source}: key 'tasks': expected one or more [[tasks]] tables")
    tasks = tuple(_parse_task(source, i, t) for i, t in enumerate(items))
    seen: set[str] = set()
    for i, t in enumerate(tasks):
        if t.name in seen:
            raise SuiteError(f"{source}: key 'tasks[{i}].name': duplicate task name {t.name!r}")
        seen.add(t.name)
    description = text_value(source, "suite.description", head["description"], empty=True)
    return Suite(name, version, description, reference, runs, level, dict(built), tasks)


def _parse_task(source: str, i: int, raw: Any) -> Task:
    where = f"tasks[{i}]"
    t = table(source, where, raw)
    if isinstance(t.get("name"), str) and t["name"].strip():
        where = f"tasks[{i}] ({t['name']})"  # the name, so the user finds the task
    check_keys(source, where, t, _TASK_KEYS, _TASK_REQUIRED)
    name = text_value(source, f"{where}.name", t["name"])
    tier = text_value(source, f"{where}.tier", t["tier"])
    if tier not in TIERS:
        raise SuiteError(f"{source}: key '{where}.tier': {tier!r} is not a tier; choose one of {', '.join(TIERS)}")
    target = number(source, f"{where}.target", t["target"])
    if not 0 < target < 1:
        raise SuiteError(f"{source}: key '{where}.target': {target!r} must be in (0, 1), a success rate")
    axis = text_value(source, f"{where}.axis", t["axis"])
    value = t["value"]
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise SuiteError(f"{source}: key '{where}.value': {value!r} is not a number or a string")
    settings = flatten(table(source, f"{where}.settings", t["settings"]))
    check_settings(source, f"{where}.settings", settings)
    if axis not in settings:
        raise SuiteError(f"{source}: key '{where}.settings': the axis {axis!r} is missing (it must hold the value)")
    if settings[axis] != value:
        raise SuiteError(f"{source}: key '{where}.value': {value!r} differs from settings.{axis} = {settings[axis]!r}")
    ref = None
    if "reference" in t:
        ref = _parse_reference(source, f"{where}.reference", t["reference"])
    digest = None
    if "seeds_hash" in t:
        digest = text_value(source, f"{where}.seeds_hash", t["seeds_hash"])
        if not re.fullmatch(r"[0-9a-f]{16}", digest):
            raise SuiteError(f"{source}: key '{where}.seeds_hash': {digest!r} is not 16 hex digits")
    return Task(name, tier, text_value(source, f"{where}.family", t["family"]),
                text_value(source, f"{where}.description", t["description"], empty=True),
                target, axis, value, settings, ref, digest)  # fmt: skip


def _parse_reference(source: str, where: str, raw: Any) -> Reference:
    r = table(source, where, raw)
    check_keys(source, where, r, _REFERENCE_KEYS, _REFERENCE_REQUIRED)
    success = number(source, f"{where}.success", r["success"])
    if not 0 <= success <= 1:
        raise SuiteError(f"{source}: key '{where}.success': {success!r} is not a rate in [0, 1]")
    interval = r["interval"]
    if not isinstance(interval, list) or len(interval) != 2:
        raise SuiteError(f"{source}: key '{where}.interval': expected [low, high]")
    lo, hi = (number(source, f"{where}.interval", v) for v in interval)
    if not (0 <= lo <= 1 and 0 <= hi <= 1):
        raise SuiteError(f"{source}: key '{where}.interval': [{lo}, {hi}] is not within [0, 1]")
    if lo > hi:
        raise SuiteError(f"{source}: key '{where}.interval': low {lo} > high {hi}")
    mean_steps = number(source, f"{where}.mean_steps", r["mean_steps"]) if "mean_steps" in r else None
    return Reference(
        strategy=text_value(source, f"{where}.strategy", r["strategy"]),
        success=success,
        runs=integer(source, f"{where}.runs", r["runs"], 1),
        seeds=text_value(source, f"{where}.seeds", r["seeds"], empty=True),
        interval=(lo, hi),
        interval_kind=text_value(source, f"{where}.interval_kind", r["interval_kind"], empty=True),
        mean_steps=mean_steps,
    )


# --- small validators (shared with the definition reader) --------------------------------------------------------


def check_keys(source: str, where: str, t: Mapping[str, Any], known: set[str], required: set[str]) -> None:
    prefix = f"{where}." if where else ""
    for key in t:
        if key not in known:
            raise SuiteError(f"{source}: key '{prefix}{key}': unknown; expected {', '.join(sorted(known))}")
    for key in sorted(required):
        if key not in t:
            raise SuiteError(f"{source}: key '{prefix}{key}': missing")


def table(source: str, where: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise SuiteError(f"{source}: key '{where}': expected a table, got {type(value).__name__}")
    return value


def text_value(source: str, where: str, value: Any, empty: bool = False) -> str:
    if not isinstance(value, str) or (not empty and not value.strip()):
        raise SuiteError(f"{source}: key '{where}': {value!r} is not a non-empty string")
    return value


def number(source: str, where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SuiteError(f"{source}: key '{where}': {value!r} is not a finite number")
    return float(value)


def integer(source: str, where: str, value: Any, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise SuiteError(f"{source}: key '{where}': {value!r} is not an integer >= {lo}")
    return value


def flatten(t: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{dispersion = {every = 0}}`` and ``{"dispersion.every" = 0}`` alike as flat dotted settings."""
    out: dict[str, Any] = {}
    for key, value in t.items():
        if isinstance(value, dict):
            out.update(flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def check_settings(source: str, where: str, settings: Mapping[str, Any], *, dogs: bool = False) -> Scenario:
    """The Scenario of flat settings, or a SuiteError with the Scenario's own message. A task never names the
    dogs' strategy (``dogs``: a definition's base may not either; the reference is the suite's)."""
    for key in settings:
        if key in STRATEGY_KEYS or key.startswith("strategy_params."):
            raise SuiteError(f"{source}: key '{where}.{key}': a suite fixes the problem, not the dogs; the strategy "
                             "is chosen when the suite is run")  # fmt: skip
    try:
        return build(settings)
    except (ValueError, TypeError) as e:
        raise SuiteError(f"{source}: key '{where}': {e}") from None


# --- writing ---------------------------------------------------------------------------------------------------


def toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)  # the shortest text that reads back as this very float
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # JSON string escapes are valid TOML basic strings
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} ({type(value).__name__}) to TOML")


def _key(name: str) -> str:
    bare = name.replace("_", "").replace("-", "").isalnum() and name.isascii()
    return name if bare else json.dumps(name)


def _pairs(values: Mapping[str, Any]) -> list[str]:
    return [f"{_key(k)} = {toml_value(v)}" for k, v in values.items() if v is not None]


def _suite_toml(suite: Suite) -> str:
    head = {
        "name": suite.name,
        "version": suite.version,
        "description": suite.description,
        "reference": suite.reference,
        "evaluation_runs": suite.evaluation_runs,
        "interval_level": suite.interval_level,
    }
    lines = ["# A shepherding problem suite (docs/suite.md#format).", "", "[suite]", *_pairs(head)]
    if suite.built:
        lines += ["", "[suite.built]", *_pairs(suite.built)]
    for t in suite.tasks:
        task = {k: getattr(t, k) for k in ("name", "tier", "family", "description", "target", "axis", "value")}
        if t.seeds_hash is not None:
            task["seeds_hash"] = t.seeds_hash
        lines += ["", "[[tasks]]", *_pairs(task), "", "[tasks.settings]", *_pairs(t.settings)]
        if t.reference is not None:
            r = t.reference
            ref = {k: getattr(r, k) for k in ("strategy", "success", "runs", "seeds")}
            ref.update(interval=list(r.interval), interval_kind=r.interval_kind, mean_steps=r.mean_steps)
            lines += ["", "[tasks.reference]", *_pairs(ref)]
    return "\n".join(lines) + "\n"
