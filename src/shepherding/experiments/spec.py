"""Experiment definitions: a base scenario, axes to sweep, named variants, replicates, a step cap.

An experiment expands to runs: every variant x every combination of axis values x every replicate.
Each run's ID and seed come from a stable hash of (experiment name, every parameter value, replicate),
so a rerun, a resume or another machine produces the same runs.

TOML form (``shepherding sweep FILE.toml``)::

    [experiment]
    name = "ratio-sweep"            # required; part of every run's identity
    description = "..."             # optional
    replicates = 30                 # runs per condition
    max_steps = 2000                # optional: the step cap (else the base's)
    profile = "paper"               # optional: paper (default), paper-text or authors-code
    allow_large = false             # optional: lift the work limits (docs/limits.md)

    [switches]                      # optional: single switches on top of the profile
    decay_k = 2.0

    [base]                          # any Scenario field; groups as tables or dotted keys
    model = "elfiqi"
    n_sheep = 100
    [base.switches]
    decay_k = 1.0

    [axes]                          # the cartesian product of these values
    speed_ratio = {start = 1.0, stop = 3.0, step = 0.5}   # inclusive range
    pattern = ["P1", "P2"]
    "switches.decay_k" = [1.0, 2.0]

    [[variants]]                    # optional named bundles of settings, crossed with the axes
    name = "proposed"
    model = "elfiqi"
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import tomllib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from shepherding.limits import MAX_SEEDS, WORK_LIMITS, check_scenario
from shepherding.params import check_integer
from shepherding.scenario import Scenario

IDENTITY = 2  # run identity v2: the variant name is part of the run ID; numbers are normalised by field type


class ExperimentError(ValueError):
    """An invalid experiment definition; the message names the file and the key."""


@dataclass(frozen=True)
class RunSpec:
    """One run of an experiment."""

    run_id: str
    seed: int
    replicate: int
    variant: str
    condition: tuple[tuple[str, Any], ...]  # the axis values of this run
    scenario: Scenario


@dataclass(frozen=True)
class ExperimentSpec:
    """A grid of runs. ``base`` and each variant map Scenario field names (dotted for nested groups,
    e.g. ``switches.decay_k``) to values; ``axes`` is a sequence of (name, values)."""

    name: str
    base: Mapping[str, Any] = field(default_factory=dict)
    axes: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    variants: tuple[tuple[str, Mapping[str, Any]], ...] = ()
    replicates: int = 30
    description: str = ""
    allow_large: bool = False  # lift the work limits of shepherding.limits (plan size, N, M, cap)

    def __post_init__(self) -> None:
        object.__setattr__(self, "axes", tuple((k, tuple(v)) for k, v in self.axes))
        object.__setattr__(self, "variants", tuple((n, dict(v)) for n, v in self.variants))
        object.__setattr__(self, "base", dict(self.base))

    @property
    def n_conditions(self) -> int:
        return max(1, len(self.variants)) * math.prod(len(v) for _, v in self.axes)

    @property
    def n_runs(self) -> int:
        return self.n_conditions * self.replicates

    def conditions(self) -> Iterator[tuple[str, tuple[tuple[str, Any], ...], dict[str, Any]]]:
        """(variant name, axis values, full settings) of every condition, in a fixed order."""
        variants = self.variants or (("", {}),)
        names = [k for k, _ in self.axes]
        for vname, vsettings in variants:
            for values in itertools.product(*(v for _, v in self.axes)):
                condition = tuple(zip(names, values, strict=True))
                yield vname, condition, {**self.base, **vsettings, **dict(condition)}

    def runs(self, identity: int = IDENTITY) -> Iterator[RunSpec]:
        """Every run; ``identity=1`` gives the run IDs of stores written before run-identity v2."""
        for vname, condition, settings in self.conditions():
            scenario = build(settings)
            params = canonical_params(scenario, normalise=identity >= 2)
            dogs = strategy_identity(scenario)
            for r in range(self.replicates):
                run_id, seed = run_identity(self.name, params, r, variant=vname, version=identity, strategy=dogs)
                yield RunSpec(run_id, seed, r, vname, condition, scenario)

    def validate(self, source: str = "experiment") -> None:
        """Check every setting before anything runs; raise ExperimentError naming source and key."""
        if self.__dict__.get("_validated"):
            return
        if not isinstance(self.name, str) or not self.name:
            raise ExperimentError(f"{source}: key 'experiment.name': a non-empty string is required")
        try:
            check_integer("replicates", self.replicates, 1, MAX_SEEDS)
        except ValueError as e:
            raise ExperimentError(f"{source}: key 'experiment.replicates': {e}") from None
        if not isinstance(self.allow_large, bool):
            raise ExperimentError(f"{source}: key 'experiment.allow_large': {self.allow_large!r} is not true or false")
        # every key first, then the plan's size (arithmetic), and only then its combinations
        _check_settings(source, "base", self.base, {})
        for vname, vsettings in self.variants:
            _check_settings(source, f"variants.{vname}", vsettings, self.base)
        for key, values in self.axes:
            if not values:
                raise ExperimentError(f"{source}: key 'axes.{key}': the axis has no values")
            if not self.allow_large and len(values) > WORK_LIMITS["conditions"]:
                raise ExperimentError(f"{source}: key 'axes.{key}': {len(values):,} values exceed the limit of "
                                      f"{WORK_LIMITS['conditions']:,} conditions; {_LARGE_HINT}")  # fmt: skip
            _check_axis(source, key, values, self.base)
        if not self.allow_large:
            for name, size in (("conditions", self.n_conditions), ("runs", self.n_runs)):
                if size > WORK_LIMITS[name]:
                    how = (
                        f" ({self.n_conditions:,} conditions x {self.replicates:,} replicates)"
                        if name == "runs"
                        else ""
                    )
                    raise ExperimentError(f"{source}: the plan has {size:,} {name}{how}, over the limit of "
                                          f"{WORK_LIMITS[name]:,}; {_LARGE_HINT}")  # fmt: skip
        for _, _, settings in self.conditions():  # combinations (e.g. Strömbom with several dogs)
            try:
                scenario = build(settings)
                if not self.allow_large:
                    check_scenario(scenario, hint="allow_large = true in [experiment]")
            except ValueError as e:
                raise ExperimentError(f"{source}: combination {_short(settings, self.base)}: {e}") from None
        object.__setattr__(self, "_validated", True)  # immutable, so once is enough

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "description": self.description,
            "replicates": self.replicates,
            "base": _jsonable(self.base),
            "axes": [[k, _jsonable(list(v))] for k, v in self.axes],
            "variants": [[n, _jsonable(v)] for n, v in self.variants],
            **({"allow_large": True} if self.allow_large else {}),  # absent by default: old manifests match
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ExperimentSpec:
        return cls(
            name=d["name"],
            description=d.get("description", ""),
            replicates=d["replicates"],
            base=d.get("base", {}),
            axes=tuple((k, tuple(v)) for k, v in d.get("axes", [])),
            variants=tuple((n, v) for n, v in d.get("variants", [])),
            allow_large=d.get("allow_large", False),
        )

    def replace(self, **changes: Any) -> ExperimentSpec:
        return dataclasses.replace(self, **changes)


def build(settings: Mapping[str, Any]) -> Scenario:
    """A Scenario from flat settings (dotted names for nested groups)."""
    values = dict(settings)
    if isinstance(values.get("pattern"), list):
        values["pattern"] = tuple(values["pattern"])
    return Scenario().replace(**values)


def canonical_params(scenario: Scenario, normalise: bool = True) -> str:
    """Every parameter of a scenario as canonical JSON (the input of a run's identity). ``normalise`` writes
    each number as its field's type (``speed_ratio`` 2 as 2.0, ``n_sheep`` 100.0 as 100), so equal values hash
    alike. An ``instance.*`` parameter at its default is left out, so runs of the paper's instances keep the IDs
    they had before instance families (docs/instances.md) existed; any other value is part of the identity."""
    values = scenario.to_dict()
    for key in STRATEGY_KEYS:  # the strategy names the run, not its simulation: see strategy_identity
        values.pop(key)
    for key, default in _INSTANCE_DEFAULTS.items():  # the paper's instance: the IDs runs had before families
        if values.get(key) == default:
            values.pop(key)
    if normalise:
        values = {k: _normal(v, _FIELD_TYPES.get(k)) for k, v in values.items()}
    return json.dumps(values, sort_keys=True, separators=(",", ":"), default=str)


STRATEGY_KEYS = ("strategy", "strategy_params", "strategy_source")


def strategy_identity(scenario: Scenario) -> str:
    """The dogs' part of a run's identity: '' for the model's own strategy (so those runs keep the IDs they had
    before strategies were separate), else the strategy's name, parameters and source hash as JSON (not its
    path: the same file anywhere is the same strategy, and two files with one name are two)."""
    if scenario.strategy_is_native:
        return ""
    d = scenario.to_dict()
    values = {"strategy": scenario.dog_strategy.name, **{k: d[k] for k in STRATEGY_KEYS[1:]}}
    return json.dumps(values, sort_keys=True, separators=(",", ":"))


def run_identity(
    experiment: str, params: str, replicate: int, variant: str = "", version: int = IDENTITY, strategy: str = ""
) -> tuple[str, int]:
    """(run ID, seed). The seed is a SHA-256 of the experiment name, the parameters and the replicate, so two
    variants that resolve to the same parameters run the same simulations; from v2 the run ID also hashes the
    variant name, so each variant's runs are stored (and counted) apart. The dogs' strategy
    (:func:`strategy_identity`) is part of the run ID but not of the seed: in one experiment every strategy
    starts from the same states with the same random streams, a paired comparison."""
    digest = hashlib.sha256(f"{experiment}\n{params}\n{replicate}".encode()).digest()
    seed = int.from_bytes(digest[8:16], "little") >> 1
    if version < 2:
        return digest[:8].hex(), seed
    text = f"run-identity-v2\n{experiment}\n{variant}\n{params}\n{replicate}"
    if strategy:
        text += f"\n{strategy}"
    return hashlib.sha256(text.encode()).digest()[:8].hex(), seed


_FIELD_TYPES = {k: type(v) for k, v in Scenario().to_dict().items()}
_INSTANCE_DEFAULTS = {k: v for k, v in Scenario().to_dict().items() if k.startswith("instance.")}


def _normal(value: Any, kind: type | None) -> Any:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return value
    if kind is float:
        return float(value) + 0.0  # + 0.0 turns -0.0 into 0.0
    if kind is int and isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def _check_axis(source: str, key: str, values: tuple[Any, ...], base: Mapping[str, Any]) -> None:
    """Each value must be valid, and no two may resolve to the same parameters (1.5 and 1.5, 2 and 2.0):
    they would plan the same runs twice."""
    seen: dict[str, Any] = {}
    for value in values:
        scenario = _checked_build(source, f"axes.{key}", base, key, value)
        params = canonical_params(scenario) + strategy_identity(scenario)
        if params in seen:
            raise ExperimentError(
                f"{source}: key 'axes.{key}': {seen[params]!r} and {value!r} are the same value; list each value once"
            )
        seen[params] = value


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def _short(settings: Mapping[str, Any], base: Mapping[str, Any]) -> str:
    diff = {k: v for k, v in settings.items() if base.get(k, object()) != v}
    return ", ".join(f"{k}={v!r}" for k, v in diff.items()) or "base"


def _check_settings(source: str, where: str, settings: Mapping[str, Any], base: Mapping[str, Any]) -> None:
    for key, value in settings.items():
        _checked_build(source, where, base, key, value)


def _checked_build(source: str, where: str, base: Mapping[str, Any], key: str, value: Any) -> Scenario:
    try:
        return build({**base, key: value})
    except ValueError as e:
        raise ExperimentError(f"{source}: key '{where}' -> '{key}': {e}") from None
    except TypeError as e:  # e.g. a table where a number belongs
        raise ExperimentError(f"{source}: key '{where}' -> '{key}': wrong type: {e}") from None


# --- TOML -------------------------------------------------------------------------------------------

_EXPERIMENT_KEYS = {"name", "description", "replicates", "max_steps", "profile", "allow_large"}
_LARGE_HINT = "if you mean it, set allow_large = true in [experiment]"
_TOP_KEYS = {"experiment", "base", "axes", "variants", "switches"}


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _axis_values(source: str, key: str, spec: Any, allow_large: bool = False) -> tuple[Any, ...]:
    if isinstance(spec, list):
        return tuple(spec)
    if isinstance(spec, dict):
        unknown = set(spec) - {"start", "stop", "step"}
        if unknown or not {"start", "stop", "step"} <= set(spec):
            raise ExperimentError(f"{source}: key 'axes.{key}': a range needs exactly start, stop and step")
        start, stop, step = spec["start"], spec["stop"], spec["step"]
        for part, v in (("start", start), ("stop", stop), ("step", step)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ExperimentError(f"{source}: key 'axes.{key}.{part}': {v!r} is not a finite number")
        if step <= 0:
            raise ExperimentError(f"{source}: key 'axes.{key}.step': {step!r} must be > 0")
        # the count first, by arithmetic: a range of 10^8 values is refused, never expanded
        span = (stop - start) / step
        if span >= MAX_SEEDS:
            raise ExperimentError(f"{source}: key 'axes.{key}': the range has over {MAX_SEEDS:,} values")
        n = int(math.floor(span + 1e-9)) + 1
        if n < 1:
            raise ExperimentError(f"{source}: key 'axes.{key}': the range is empty")
        if n > WORK_LIMITS["conditions"] and not allow_large:
            raise ExperimentError(f"{source}: key 'axes.{key}': the range has {n:,} values, over the limit of "
                                  f"{WORK_LIMITS['conditions']:,} conditions; {_LARGE_HINT}")  # fmt: skip
        values = [start + i * step for i in range(n)]
        if all(isinstance(v, int) for v in (start, stop, step)):
            return tuple(int(v) for v in values)
        return tuple(round(v, 12) for v in values)
    raise ExperimentError(f"{source}: key 'axes.{key}': expected a list of values or {{start, stop, step}}")


def _strategy_path(value: Any, folder: Path) -> Any:
    """A strategy ``file.py:Name`` given relative to the experiment file, as an absolute path (others unchanged)."""
    if not isinstance(value, str) or ":" not in value:
        return value
    where, _, attr = value.rpartition(":")
    if not where.endswith(".py") or Path(where).is_absolute():
        return value
    candidate = folder / where
    return f"{candidate}:{attr}" if candidate.is_file() else value


def _strategy_paths(settings: dict[str, Any], folder: Path) -> dict[str, Any]:
    if "strategy" in settings:
        settings = {**settings, "strategy": _strategy_path(settings["strategy"], folder)}
    return settings


def load_toml(path: str | Path) -> ExperimentSpec:
    """Read and validate an experiment file; every problem is an ExperimentError naming file and key."""
    path = Path(path)
    source = str(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ExperimentError(f"{source}: no such file") from None
    except OSError as e:
        raise ExperimentError(f"{source}: cannot read: {e.strerror or e}") from None
    try:
        # TOML is UTF-8; a byte-order mark (some Windows editors write one) is accepted and dropped
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ExperimentError(f"{source}: not UTF-8 text (byte {e.start}: {raw[e.start : e.start + 1]!r}); "
                              "save the file as UTF-8") from None  # fmt: skip
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ExperimentError(f"{source}: invalid TOML: {e}") from None
    for key in data:
        if key not in _TOP_KEYS:
            raise ExperimentError(f"{source}: key '{key}': unknown table; expected {', '.join(sorted(_TOP_KEYS))}")
    exp = data.get("experiment")
    if not isinstance(exp, dict):
        raise ExperimentError(f"{source}: key 'experiment': a [experiment] table with a name is required")
    for key in exp:
        if key not in _EXPERIMENT_KEYS:
            raise ExperimentError(
                f"{source}: key 'experiment.{key}': unknown; expected {', '.join(sorted(_EXPERIMENT_KEYS))}"
            )
    for table in ("base", "axes"):
        if table in data and not isinstance(data[table], dict):
            raise ExperimentError(f"{source}: key '{table}': expected a table")
    for table in ("switches",):
        if table in data and not isinstance(data[table], dict):
            raise ExperimentError(f"{source}: key '{table}': expected a table")
    base = _flatten(data.get("base", {}))
    if "max_steps" in exp:
        try:
            Scenario(max_steps=exp["max_steps"])
        except ValueError as e:
            raise ExperimentError(f"{source}: key 'experiment.max_steps': {e}") from None
        base["max_steps"] = exp["max_steps"]
    if "profile" in exp:
        base["profile"] = exp["profile"]
    base.update(_flatten(data.get("switches", {}), "switches."))  # overrides on top of the profile
    allow_large = exp.get("allow_large", False)
    if not isinstance(allow_large, bool):
        raise ExperimentError(f"{source}: key 'experiment.allow_large': {allow_large!r} is not true or false")
    axes = tuple((k, _axis_values(source, k, v, allow_large)) for k, v in data.get("axes", {}).items())
    folder = path.resolve().parent
    base = _strategy_paths(base, folder)
    axes = tuple((k, tuple(_strategy_path(v, folder) for v in vs) if k == "strategy" else vs) for k, vs in axes)
    variants_raw = data.get("variants", [])
    if not isinstance(variants_raw, list):
        raise ExperimentError(f"{source}: key 'variants': expected an array of tables [[variants]]")
    variants = []
    for i, v in enumerate(variants_raw):
        if not isinstance(v, dict) or not isinstance(v.get("name"), str):
            raise ExperimentError(f"{source}: key 'variants[{i}].name': each variant needs a name")
        settings = _strategy_paths(_flatten({k: val for k, val in v.items() if k != "name"}), folder)
        variants.append((v["name"], settings))
    names = [n for n, _ in variants]
    if len(set(names)) != len(names):
        raise ExperimentError(f"{source}: key 'variants': variant names must be unique")
    spec = ExperimentSpec(
        name=exp.get("name", ""),
        description=exp.get("description", ""),
        replicates=exp.get("replicates", 30),
        base=base,
        axes=axes,
        variants=tuple(variants),
        allow_large=allow_large,
    )
    spec.validate(source)
    return spec
