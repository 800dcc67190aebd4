"""Building a suite from its definition (docs/suite.md#building-a-suite): find each family's instances, measure the
reference on them, and write the suite file.

For each family (a base scenario and an axis along which the reference's success changes), find_instances locates
the axis values where the reference succeeds at each tier's target rate. Each found instance is then measured
afresh on ``build_runs`` BUILD seeds (experiment ``NAME/build``: not the evaluation seeds, which hash the suite's
name), and its reference interval is where the reference's success rate on the evaluation seeds should fall: the
beta-binomial prediction from the Jeffreys posterior of the build runs, at a Bonferroni level so that all tasks'
intervals hold together with probability ``interval_level``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from shepherding.analysis.summary import wilson_interval
from shepherding.experiments.spec import ExperimentSpec, build
from shepherding.scenario import Scenario
from shepherding.suite.format import (
    TIERS,
    Reference,
    Suite,
    SuiteError,
    Task,
    check_keys,
    check_settings,
    flatten,
    integer,
    number,
    read_toml,
    resolve,
    seeds_digest,
    table,
    text_value,
    tier_of,
)

Messages = Callable[[str], None]

# --- the definition ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Family:
    """A base scenario and an axis; one task per tier target found along it."""

    name: str
    description: str
    base: dict[str, Any]
    axis: str
    lo: float
    hi: float
    targets: dict[str, float]  # tier -> the reference's intended success rate
    seeds_per_point: int
    max_runs: int
    width: float | None  # find_instances' interval width goal (None: its default)


@dataclass(frozen=True)
class Definition:
    name: str
    version: int
    description: str
    reference: str
    evaluation_runs: int
    build_runs: int
    interval_level: float
    families: tuple[Family, ...]


_DEF_SUITE_KEYS = {"name", "version", "description", "reference", "evaluation_runs", "build_runs", "interval_level",
                   "seeds_per_point", "max_runs", "width"}  # fmt: skip
_FAMILY_KEYS = {"name", "description", "base", "axis", "lo", "hi", "targets", "seeds_per_point", "max_runs", "width"}


def load_definition(definition: str | Path | Mapping[str, Any]) -> Definition:
    """A suite definition: a built-in name (``limits-v1``), a file, or its parsed TOML; validated."""
    if isinstance(definition, Mapping):
        return parse_definition(definition, "definition")
    path = resolve(definition, "definition")
    return parse_definition(read_toml(path), str(path))


def parse_definition(data: Mapping[str, Any], source: str) -> Definition:
    check_keys(source, "", data, {"suite", "families"}, {"suite", "families"})
    head = table(source, "suite", data["suite"])
    check_keys(source, "suite", head, _DEF_SUITE_KEYS, {"name", "version"})
    name = text_value(source, "suite.name", head["name"])
    version = integer(source, "suite.version", head["version"], 1)
    reference = text_value(source, "suite.reference", head.get("reference", "elfiqi"))
    level = number(source, "suite.interval_level", head.get("interval_level", 0.95))
    if not 0 < level < 1:
        raise SuiteError(f"{source}: key 'suite.interval_level': {level!r} must be in (0, 1)")
    from shepherding import registry

    try:
        registry.strategy(reference)
    except ValueError as e:
        raise SuiteError(f"{source}: key 'suite.reference': {e}") from None
    families_raw = data["families"]
    if not isinstance(families_raw, list) or not families_raw:
        raise SuiteError(f"{source}: key 'families': expected one or more [[families]] tables")
    families = tuple(_parse_family(source, i, f, head, reference) for i, f in enumerate(families_raw))
    names = [f.name for f in families]
    for i, n in enumerate(names):
        if n in names[:i]:
            raise SuiteError(f"{source}: key 'families[{i}].name': duplicate family name {n!r}")
    return Definition(
        name=name,
        version=version,
        description=text_value(source, "suite.description", head.get("description", ""), empty=True),
        reference=reference,
        evaluation_runs=integer(source, "suite.evaluation_runs", head.get("evaluation_runs", 100), 1),
        build_runs=integer(source, "suite.build_runs", head.get("build_runs", 100), 1),
        interval_level=level,
        families=families,
    )


def _parse_family(source: str, i: int, raw: Any, head: Mapping[str, Any], reference: str) -> Family:
    where = f"families[{i}]"
    f = table(source, where, raw)
    if isinstance(f.get("name"), str) and f["name"].strip():
        where = f"families[{i}] ({f['name']})"
    check_keys(source, where, f, _FAMILY_KEYS, {"name", "base", "axis", "lo", "hi", "targets"})
    name = text_value(source, f"{where}.name", f["name"])
    base = flatten(table(source, f"{where}.base", f["base"]))
    check_settings(source, f"{where}.base", base)
    axis = text_value(source, f"{where}.axis", f["axis"])
    lo, hi = number(source, f"{where}.lo", f["lo"]), number(source, f"{where}.hi", f["hi"])
    if lo >= hi:
        raise SuiteError(f"{source}: key '{where}.lo': {lo} must be below hi = {hi}")
    for key, v in (("lo", f["lo"]), ("hi", f["hi"])):
        settings = {**base, axis: round_value(axis, v)}
        check_settings(source, f"{where}.{key}", settings)
        try:  # the base as the reference herds it (e.g. Strömbom's shepherd herds alone)
            build({**settings, "strategy": reference})
        except ValueError as e:
            raise SuiteError(f"{source}: key '{where}.base' with reference {reference!r}: {e}") from None
    targets = table(source, f"{where}.targets", f["targets"])
    if not targets:
        raise SuiteError(f"{source}: key '{where}.targets': name at least one tier")
    for tier, target in targets.items():
        if tier not in TIERS:
            raise SuiteError(f"{source}: key '{where}.targets.{tier}': not a tier; choose from {', '.join(TIERS)}")
        t = number(source, f"{where}.targets.{tier}", target)
        if not 0 < t < 1:
            raise SuiteError(f"{source}: key '{where}.targets.{tier}': {t!r} must be in (0, 1), a success rate")
    width = f.get("width", head.get("width"))
    points = f.get("seeds_per_point", head.get("seeds_per_point", 20))
    return Family(
        name=name,
        description=text_value(source, f"{where}.description", f.get("description", ""), empty=True),
        base=base,
        axis=axis,
        lo=lo,
        hi=hi,
        targets={tier: float(targets[tier]) for tier in TIERS if tier in targets},
        seeds_per_point=integer(source, f"{where}.seeds_per_point", points, 1),
        max_runs=integer(source, f"{where}.max_runs", f.get("max_runs", head.get("max_runs", 200)), 1),
        width=None if width is None else number(source, f"{where}.width", width),
    )


# --- the reference interval -------------------------------------------------------------------------------------


def beta_binomial_pmf(n: int, a: float, b: float) -> np.ndarray:
    """P(K = k), k = 0..n, for K ~ Binomial(n, p) with p ~ Beta(a, b)."""
    k = np.arange(n + 1)
    lbeta = lambda x, y: math.lgamma(x) + math.lgamma(y) - math.lgamma(x + y)  # noqa: E731
    log_p = [
        math.lgamma(n + 1) - math.lgamma(j + 1) - math.lgamma(n - j + 1) + lbeta(j + a, n - j + b) - lbeta(a, b)
        for j in k
    ]
    p = np.exp(np.array(log_p))
    return p / p.sum()  # the terms sum to 1 up to rounding


def prediction_interval(successes: int, runs: int, n: int, level: float) -> tuple[float, float]:
    """Equal-tailed ``level`` prediction interval for the success RATE of ``n`` new runs, given ``successes`` of
    ``runs``: the beta-binomial predictive from the Jeffreys posterior Beta(s + 1/2, f + 1/2). Each tail outside
    holds at most (1 - level) / 2 of the predictive mass, so it covers at least ``level``."""
    tail = (1.0 - level) / 2.0
    cdf = np.cumsum(beta_binomial_pmf(n, successes + 0.5, runs - successes + 0.5))
    lo = int(np.searchsorted(cdf, tail, side="right"))  # smallest k with P(K <= k) > tail: P(K < lo) <= tail
    hi = int(np.searchsorted(cdf, 1.0 - tail - 1e-12, side="left"))  # smallest k with P(K > k) <= tail
    return lo / n, min(hi, n) / n


def interval_kind(level: float, joint: float, n_tasks: int, n: int, runs: int) -> str:
    return (
        f"equal-tailed {level:.6g} beta-binomial prediction interval for the success rate on {n} evaluation runs, "
        f"from the Jeffreys posterior Beta(s + 1/2, f + 1/2) of the {runs} build runs; level 1 - (1 - {joint:g}) / "
        f"{n_tasks} (Bonferroni: all {n_tasks} tasks' intervals hold together with probability {joint:g})"
    )


# --- building -----------------------------------------------------------------------------------------------------

_FIELD_TYPES = {k: type(v) for k, v in Scenario().to_dict().items()}


def round_value(axis: str, value: Any) -> Any:
    """A found axis value at a sensible resolution: 4 significant digits, an int for integer fields."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return value
    if _FIELD_TYPES.get(axis) is int:
        return int(round(value))
    return float(f"{float(value):.4g}")


@dataclass(frozen=True)
class _Found:
    family: Family
    tier: str
    target: float
    value: Any
    settings: dict[str, Any]

    @property
    def name(self) -> str:
        """The name of its build measurement (the tier it was aimed at)."""
        return f"{self.family.name}-{self.tier}"

    @property
    def task_name(self) -> str:
        """The task's name in the suite: its family and the success rate it was aimed at (``density-m1-10``)."""
        return f"{self.family.name}-{round(100 * self.target):02d}"


def _say(progress: Messages | None, message: str) -> None:
    if progress is not None:
        progress(message)


def build_suite(
    definition: str | Path | Mapping[str, Any],
    *,
    out: str | Path,
    workers: int | None = None,
    progress: Messages | None = None,
) -> Suite:
    """Build a suite from its definition into ``out`` (``find/`` and ``measure/`` stores, and ``NAME.toml``);
    resumable: a rerun resumes both kinds of store. ``progress`` receives one line per stage and per skipped
    target."""
    from shepherding.experiments.store import provenance
    from shepherding.experiments.sweep import run_sweep
    from shepherding.instances import find_instances  # lazily: the search is its own module

    d = load_definition(definition)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    found: list[_Found] = []
    skipped: list[str] = []
    for fam in d.families:
        base = check_settings(fam.name, "base", fam.base).replace(strategy=d.reference)
        tiers = list(fam.targets)
        _say(progress, f"{fam.name}: finding {', '.join(tiers)} along {fam.axis} in [{fam.lo:g}, {fam.hi:g}]")
        result = find_instances(
            base, fam.axis, [fam.targets[t] for t in tiers], fam.lo, fam.hi, seeds_per_point=fam.seeds_per_point,
            max_runs=fam.max_runs, width=fam.width, out=out / "find" / fam.name, workers=workers,
            name=f"{d.name}/find/{fam.name}",
        )  # fmt: skip
        estimates = list(result.estimates)
        for tier in tiers:
            target = fam.targets[tier]
            est = next((e for e in estimates if math.isclose(e.target, target, abs_tol=1e-12)), None)
            why = _unusable(est)
            if why:
                skipped.append(f"{fam.name}/{tier} (target {target:g}): {why}")
                _say(progress, f"{fam.name}: skipping {tier} (target {target:g}): {why}")
                continue
            value = round_value(fam.axis, est.value)
            settings = {**fam.base, fam.axis: value}
            check_settings(fam.name, tier, settings)
            found.append(_Found(fam, tier, target, value, settings))
            loose = "" if est.converged else f", wider than width {result.width:g}"
            _say(progress, f"{fam.name}: {tier} at {fam.axis} = {value!r} (found in [{est.low:.4g}, {est.high:.4g}]"
                           f"{loose})")  # fmt: skip
    if not found:
        raise SuiteError(f"{d.name}: no target was found in any family ({'; '.join(skipped)})")
    measured = _measure(d, found, out, workers, progress, run_sweep)
    joint = d.interval_level
    level = 1.0 - (1.0 - joint) / len(found)
    kind = interval_kind(level, joint, len(found), d.evaluation_runs, d.build_runs)
    seeds_text = (f"build seeds: sha256 of ('{d.name}/build', the task's parameters, replicate 0..{d.build_runs - 1}); "
                  f"the evaluation seeds hash '{d.name}' instead, so they are fresh")  # fmt: skip
    tasks = []
    off_target = []
    for f in found:
        successes, mean_steps = measured[f.name]
        lo, hi = (float(v) for v in wilson_interval(successes, d.build_runs))
        if not lo <= f.target <= hi:  # the search's curve missed here: say so, the task's rate is what was measured
            off_target.append(f"{f.task_name}: {successes}/{d.build_runs} on the build seeds "
                              f"(95% [{lo:.2f}, {hi:.2f}]), target {f.target:g}")  # fmt: skip
            _say(progress, f"{f.task_name}: measured {successes}/{d.build_runs}, off its target {f.target:g}")
        ref = Reference(strategy=d.reference, success=successes / d.build_runs, runs=d.build_runs, seeds=seeds_text,
                        interval=prediction_interval(successes, d.build_runs, d.evaluation_runs, level),
                        interval_kind=kind, mean_steps=mean_steps)  # fmt: skip
        # the tier is where the reference was measured, not where the search aimed (a curve can miss in its tails)
        tier = tier_of(ref.success)
        text = (f"{f.family.description} {f.family.axis} = {f.value!r}: aimed at {f.target:.0%} success for "
                f"{d.reference}, measured {ref.success:.0%} on the build seeds ({tier}).").strip()  # fmt: skip
        tasks.append(Task(f.task_name, tier, f.family.name, text, f.target, f.family.axis, f.value, f.settings, ref))
    prov = provenance()
    commit = prov.get("git_commit")
    from shepherding import __version__
    from shepherding.experiments.store import now

    built = {
        "package_version": __version__,
        "commit": f"{commit}{'+dirty' if prov.get('git_dirty') else ''}" if commit else None,
        "date": now(),
        "how": (f"find_instances located each tier's axis value for {d.reference} (seeds_per_point and max_runs per "
                f"family in the definition); each instance was then measured on {d.build_runs} build seeds"),
        "build_runs": d.build_runs,
        **({"skipped": skipped} if skipped else {}),
        **({"off_target": off_target} if off_target else {}),
    }  # fmt: skip
    suite = Suite(d.name, d.version, d.description, d.reference, d.evaluation_runs, joint, built, tuple(tasks))
    # each task's evaluation seeds, as a digest: a later package that would evaluate other episodes refuses to
    suite = dataclasses.replace(suite, tasks=tuple(dataclasses.replace(t, seeds_hash=seeds_digest(
        suite.evaluation_seeds(t.name))) for t in suite.tasks))  # fmt: skip
    path = out / f"{d.name}.toml"
    write_atomic(path, suite.to_toml())
    _say(progress, f"{d.name}: {len(tasks)} tasks written to {path}")
    return suite


def _unusable(est: Any) -> str:
    if est is None:
        return "find_instances gave no estimate"
    if not getattr(est, "bracketed", False):
        return "not bracketed by the axis range"
    low, high = getattr(est, "low", None), getattr(est, "high", None)
    if not getattr(est, "converged", False) and not (_finite(low) and _finite(high)):
        # an interval wider than the family's width is still an instance near its target (the build seeds
        # measure where it really lies); an open one is not
        return "no closed interval within max_runs"
    value = getattr(est, "value", None)
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "no value"
    return ""


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def _measure(
    d: Definition, found: Sequence[_Found], out: Path, workers: int | None, progress: Messages | None, run_sweep
) -> dict[str, tuple[int, float | None]]:
    """Each instance's reference successes and mean steps of its successful runs, on the build seeds (one
    resumable store per task, ``measure/FAMILY/TIER``: a task found later adds a store, never changes one)."""
    from shepherding.experiments.store import Store

    results: dict[str, tuple[int, float | None]] = {}
    for fam in d.families:
        mine = [f for f in found if f.family is fam]
        if mine:
            _say(progress, f"{fam.name}: measuring {len(mine)} instances x {d.build_runs} build runs -> "
                           f"{out / 'measure' / fam.name}")  # fmt: skip
        for f in mine:
            spec = ExperimentSpec(
                name=f"{d.name}/build",
                description=f"suite {d.name} v{d.version}: the reference {d.reference} on the build seeds",
                base={"strategy": d.reference},
                variants=((f.name, f.settings),),
                replicates=d.build_runs,
            )
            folder = out / "measure" / fam.name / f.tier
            run_sweep(spec, folder, workers=workers)
            g = Store(folder).read(columns=["variant", "success", "steps", "error"])
            errors = int(g.error.notna().sum())
            if errors:
                first = g.error.dropna().iloc[0]
                _say(progress, f"{f.name}: {errors} build runs are errors (counted as failures): {first}")
            ok = g.success.to_numpy(dtype=bool)
            results[f.name] = (int(ok.sum()), float(g.steps[ok].mean()) if ok.any() else None)
    return results


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that a reader sees the old file or the new one, never a part."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it 0600; a suite file is for everyone to read, as others are
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
