"""Adaptive difficulty finder: where along one axis does a reference strategy succeed at a target rate?

Numeric axes (docs/finding-instances.md#method): a binomial GLM with the logit link, p(x) = 1 / (1 + exp(-(a + b x))),
fitted by maximum likelihood (Newton = IRLS for the canonical link), on every run so far. Round 1 brackets the
targets cheaply (a third of ``seeds_per_point`` runs at lo, the middle and hi); each later round runs
``seeds_per_point`` runs at the current estimate of every unfinished target. Each target's 95% interval is the
profile-likelihood interval {x0 : D(x0) <= chi2_1(0.95)}; it is reported open whenever the data cannot close it.

Categorical axes (``pattern``, a string or true/false field): sequential racing on the values whose Wilson 95%
interval still contains a target.

Storage (docs/finding-instances.md#storage): with ``out``, ``OUT/definition.json``, one results store per round
(``OUT/round-NN/``, run by :func:`~shepherding.experiments.sweep.run_sweep`) and ``OUT/found.json``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import json
import math
import os
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from shepherding.experiments.spec import ExperimentSpec
from shepherding.instances.progress import FindProgress, RoundStart
from shepherding.scenario import DERIVED_KEYS, Scenario

CHI2_95 = 3.841458820694124  # chi-square with 1 df, 95th percentile: the profile interval's threshold
FORMAT = 1  # of definition.json / found.json
QUANTUM = 1000  # sampled x is rounded to (hi - lo) / QUANTUM: stable run identities, no float noise in the stores
RUN_COLUMNS = ("x", "success", "steps", "round", "error")
_NON_AXES = ("strategy", "strategy_params", "strategy_source", "profile", "model")

Runner = Callable[[ExperimentSpec, Path], pd.DataFrame]  # a round's spec and folder -> rows (axis, success, steps)


# --- results ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TargetEstimate:
    """Where the success rate equals ``target``.

    Numeric axes: ``value`` is the fitted x (None when the data give no fit), ``low``/``high`` its 95%
    profile-likelihood interval (None on an open side). Categorical axes: ``value`` is the value whose success
    rate is nearest the target and ``low``/``high`` the Wilson 95% interval of that rate. ``nearest`` (integer
    axes) holds the integers either side of ``value``.
    """

    target: float
    value: Any
    low: float | None
    high: float | None
    converged: bool
    bracketed: bool
    nearest: tuple[int, ...] | None = None

    @property
    def width(self) -> float | None:
        return None if self.low is None or self.high is None else self.high - self.low

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["nearest"] = list(self.nearest) if self.nearest is not None else None
        return d


@dataclass(frozen=True)
class LevelEstimate:
    """One value of a categorical axis: its runs, successes and the Wilson 95% interval of its rate."""

    value: Any
    runs: int
    successes: int
    rate: float
    low: float
    high: float

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class GlmFit:
    """A logistic fit p(x) = 1/(1+exp(-(a + b x))) of binomial counts, in the axis's own units.

    ``dispersion`` (>= 1) scales the interval threshold when the fit shows lack of fit (Pearson X^2 over the
    distinct points, p < 0.05): quasi-likelihood, so a curve that is not logistic widens the intervals instead of
    hiding behind them. ``slope_significant``: the flat curve (b = 0) is rejected; without it no interval closes.
    """

    a: float
    b: float
    cov: tuple[tuple[float, float], tuple[float, float]]
    loglik: float
    deviance: float
    null_deviance: float
    points: int
    pearson: float
    lack_of_fit_p: float | None
    dispersion: float
    center: float
    scale: float

    @property
    def slope_significant(self) -> bool:
        return (self.null_deviance - self.deviance) / self.dispersion > CHI2_95

    def predict(self, x: Any) -> Any:
        return _expit(self.a + self.b * np.asarray(x, dtype=float))

    def x_at(self, target: float) -> float:
        return (_logit(target) - self.a) / self.b if self.b != 0 else math.nan

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["cov"] = [list(r) for r in self.cov]
        d["link"] = "logit"
        return d


@dataclass(frozen=True)
class FindResult:
    """The answer of :func:`find_instances` and the runs that support it."""

    axis: str
    kind: str  # "continuous", "integer" or "categorical"
    lo: float | None
    hi: float | None
    targets: tuple[float, ...]
    estimates: tuple[TargetEstimate, ...]
    n_runs: int
    n_rounds: int
    seeds_per_point: int
    max_runs: int
    width: float
    stopped: str  # "converged", "budget", "no-targets" (all out of range) or "not-bracketed" (no fit, no straddle)
    base: Scenario
    name: str
    fit: GlmFit | None = None
    levels: tuple[LevelEstimate, ...] = ()
    values: tuple[Any, ...] | None = None  # categorical axes: the values raced
    new_runs: int = 0  # simulated by this call (0 on a finished resume)
    runs: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=list(RUN_COLUMNS)), compare=False)
    version: str = ""

    def grid_runs(self, points: int) -> int:
        """Runs of a grid of ``points`` values at the same seeds per point (the brute-force comparison)."""
        return int(points) * self.seeds_per_point

    def predict(self, x: Any) -> Any:
        """Fitted success probability at ``x`` (numeric axes); a categorical value's observed rate."""
        if self.kind == "categorical":
            rates = {_key(lv.value): lv.rate for lv in self.levels}
            return rates[_key(x)]
        if self.fit is None:
            raise ValueError("no fitted curve: the runs did not overlap (every success on one side of every failure)")
        return self.fit.predict(x)

    def to_dict(self) -> dict[str, Any]:
        runs = self.runs
        return {
            "format": FORMAT,
            "package_version": self.version,
            "name": self.name,
            "base": self.base.to_dict(),
            "axis": self.axis,
            "kind": self.kind,
            "lo": self.lo,
            "hi": self.hi,
            "values": list(self.values) if self.values is not None else None,
            "targets": list(self.targets),
            "seeds_per_point": self.seeds_per_point,
            "max_runs": self.max_runs,
            "width": self.width,
            "stopped": self.stopped,
            "n_runs": self.n_runs,
            "n_rounds": self.n_rounds,
            "estimates": [e.to_dict() for e in self.estimates],
            "levels": [lv.to_dict() for lv in self.levels],
            "fit": self.fit.to_dict() if self.fit is not None else None,
            "runs": {c: _plain_list(runs[c]) for c in RUN_COLUMNS if c in runs},
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write :meth:`to_dict` as JSON, atomically (a temporary file renamed: never half-written)."""
        return _write_json(Path(path), self.to_dict())


def load(path: str | os.PathLike) -> FindResult:
    """The FindResult a :meth:`FindResult.save` (or ``OUT/found.json``) holds."""
    d = json.loads(Path(path).read_text())
    fit = None
    if d.get("fit"):
        f = {k: v for k, v in d["fit"].items() if k != "link"}
        f["cov"] = tuple(tuple(r) for r in f["cov"])
        fit = GlmFit(**f)
    estimates = tuple(
        TargetEstimate(**{**e, "nearest": tuple(e["nearest"]) if e.get("nearest") is not None else None})
        for e in d["estimates"]
    )
    values = d.get("values")
    return FindResult(
        axis=d["axis"], kind=d["kind"], lo=d["lo"], hi=d["hi"], targets=tuple(d["targets"]), estimates=estimates,
        n_runs=d["n_runs"], n_rounds=d["n_rounds"], seeds_per_point=d["seeds_per_point"], max_runs=d["max_runs"],
        width=d["width"], stopped=d["stopped"], base=Scenario.from_dict(d["base"]), name=d["name"], fit=fit,
        levels=tuple(LevelEstimate(**lv) for lv in d.get("levels", [])),
        values=tuple(_from_json(v) for v in values) if values is not None else None,
        runs=pd.DataFrame(d.get("runs") or {c: [] for c in RUN_COLUMNS}), version=d.get("package_version", ""),
    )  # fmt: skip


# --- statistics ------------------------------------------------------------------------------------------------


def _expit(z: Any) -> Any:
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(z, dtype=float)))  # overflow-free logistic


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


def _softplus(z: np.ndarray) -> np.ndarray:
    return np.logaddexp(0.0, z)


def _loglik(eta: np.ndarray, k: np.ndarray, n: np.ndarray) -> float:
    return float(np.sum(k * eta - n * _softplus(eta)))


def _saturated(k: np.ndarray, n: np.ndarray) -> float:
    with np.errstate(divide="ignore", invalid="ignore"):
        p = k / n
        terms = np.where(k > 0, k * np.log(p), 0.0) + np.where(n - k > 0, (n - k) * np.log1p(-p), 0.0)
    return float(np.sum(terms))


def chi2_sf(x: float, df: int) -> float:
    """Upper tail of the chi-square distribution with integer ``df`` (closed forms; no SciPy)."""
    if x <= 0:
        return 1.0
    if df % 2 == 0:
        term, total = 1.0, 1.0
        for i in range(1, df // 2):
            term *= (x / 2) / i
            total += term
        return min(1.0, math.exp(-x / 2) * total)
    total = math.erfc(math.sqrt(x / 2))
    term = math.sqrt(x)
    acc = 0.0
    for i in range(1, (df - 1) // 2 + 1):
        term = math.sqrt(x) if i == 1 else term * x / (2 * i - 1)
        acc += term
    return min(1.0, total + math.sqrt(2 / math.pi) * math.exp(-x / 2) * acc)


def separated(x: np.ndarray, k: np.ndarray, n: np.ndarray) -> bool:
    """Whether the maximum-likelihood fit does not exist: no successes, no failures, or (quasi-)complete
    separation (every success at or on one side of every failure), where the slope runs off to infinity."""
    succ, fail = x[k > 0], x[n - k > 0]
    if not len(succ) or not len(fail):
        return True
    return bool(succ.max() <= fail.min() or succ.min() >= fail.max())


def fit_logistic(x: Sequence[float], k: Sequence[float], n: Sequence[float]) -> GlmFit | None:
    """Maximum-likelihood logistic fit of binomial counts (``k`` successes of ``n`` at each ``x``) by Newton's
    method (IRLS: the canonical link makes them one), with step halving. None when the MLE does not exist."""
    x, k, n = (np.asarray(v, dtype=float) for v in (x, k, n))
    keep = n > 0
    x, k, n = x[keep], k[keep], n[keep]
    if len(np.unique(x)) < 2 or separated(x, k, n):
        return None
    center = float(np.average(x, weights=n))
    scale = float(np.ptp(x)) / 2 or 1.0
    z = (x - center) / scale  # centred and scaled: a well-conditioned 2x2 system whatever the axis's units
    X = np.column_stack([np.ones_like(z), z])
    pbar = k.sum() / n.sum()
    beta = np.array([_logit(min(max(pbar, 1e-6), 1 - 1e-6)), 0.0])
    ll = _loglik(X @ beta, k, n)
    for _ in range(200):
        p = _expit(X @ beta)
        grad = X.T @ (k - n * p)
        info = (X * (n * p * (1 - p))[:, None]).T @ X
        try:
            step = np.linalg.solve(info, grad)
        except np.linalg.LinAlgError:
            return None
        t = 1.0
        while True:
            cand = beta + t * step
            ll_new = _loglik(X @ cand, k, n)
            if ll_new >= ll - 1e-12 or t < 1e-8:
                break
            t /= 2
        beta, done = cand, abs(ll_new - ll) < 1e-11 and np.max(np.abs(t * step)) < 1e-9
        ll = ll_new
        if done:
            break
    if not np.all(np.isfinite(beta)) or abs(beta[1]) > 1e4:  # a runaway slope: separated in all but name
        return None
    p = _expit(X @ beta)
    info = (X * (n * p * (1 - p))[:, None]).T @ X
    cov_z = np.linalg.inv(info)
    # back to the axis's units: a = a_z - b_z c / s, b = b_z / s
    J = np.array([[1.0, -center / scale], [0.0, 1.0 / scale]])
    cov = J @ cov_z @ J.T
    a, b = float(beta[0] - beta[1] * center / scale), float(beta[1] / scale)
    sat = _saturated(k, n)
    null_ll = _loglik(np.full_like(z, _logit(pbar)), k, n)
    with np.errstate(divide="ignore", invalid="ignore"):
        pearson = float(np.sum(np.where(n * p * (1 - p) > 0, (k - n * p) ** 2 / (n * p * (1 - p)), 0.0)))
    df = len(x) - 2
    lof = chi2_sf(pearson, df) if df >= 1 else None
    dispersion = max(1.0, pearson / df) if lof is not None and lof < 0.05 else 1.0
    return GlmFit(
        a=a, b=b, cov=((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))), loglik=ll,
        deviance=2 * (sat - ll), null_deviance=2 * (sat - null_ll), points=len(x), pearson=pearson,
        lack_of_fit_p=lof, dispersion=dispersion, center=center, scale=scale,
    )  # fmt: skip


def profile_deviance(fit: GlmFit, x: np.ndarray, k: np.ndarray, n: np.ndarray, target: float, x0: float) -> float:
    """D(x0) = 2 (l_hat - max l subject to p(x0) = target), divided by the fit's dispersion. The constrained
    model is logit p = logit(target) + beta (x - x0): one parameter, a concave Newton problem."""
    z = (np.asarray(x, dtype=float) - fit.center) / fit.scale
    z0 = (x0 - fit.center) / fit.scale
    d = z - z0
    off = _logit(target)
    beta = fit.b * fit.scale
    ll = _loglik(off + beta * d, k, n)
    for _ in range(100):
        p = _expit(off + beta * d)
        g = float(np.sum((k - n * p) * d))
        h = float(np.sum(n * p * (1 - p) * d * d))
        if h <= 0:
            break
        step, t = g / h, 1.0
        while True:
            cand = beta + t * step
            ll_new = _loglik(off + cand * d, k, n)
            if ll_new >= ll - 1e-12 or t < 1e-8:
                break
            t /= 2
        done = abs(ll_new - ll) < 1e-11 and abs(t * step) < 1e-10
        beta, ll = cand, ll_new
        if done:
            break
    return max(0.0, 2 * (fit.loglik - ll)) / fit.dispersion


def profile_interval(
    fit: GlmFit, x: Sequence[float], k: Sequence[float], n: Sequence[float], target: float, level: float = CHI2_95
) -> tuple[float | None, float | None]:
    """The 95% profile-likelihood interval of the x where p(x) = target: every x0 whose constrained fit's
    (scaled) deviance rises by at most chi2_1(0.95). An end the data cannot close is None: when the flat curve
    is not rejected (D(x0) tends to the null deviance as x0 runs off), that is both ends."""
    x, k, n = (np.asarray(v, dtype=float) for v in (x, k, n))
    if not fit.slope_significant:
        return None, None
    xhat = fit.x_at(target)
    span = float(np.ptp(x)) or 1.0

    def D(x0: float) -> float:
        return profile_deviance(fit, x, k, n, target, x0)

    ends: list[float | None] = []
    for sign in (-1.0, 1.0):
        inner, step, outer = xhat, span * 1e-3, None
        while step < span * 1e4:  # walk out, doubling, to the first x0 the threshold excludes
            cand = xhat + sign * step
            if D(cand) > level:
                outer = cand
                break
            inner, step = cand, step * 2
        if outer is None:
            ends.append(None)
            continue
        for _ in range(60):  # then bisect the crossing
            mid = 0.5 * (inner + outer)
            if D(mid) > level:
                outer = mid
            else:
                inner = mid
        ends.append(0.5 * (inner + outer))
    return ends[0], ends[1]


def wilson(k: float, n: float, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score 95% interval of a binomial rate (exact 0/1 bounds at k = 0 / k = n)."""
    if n <= 0:
        return 0.0, 1.0
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (0.0 if k == 0 else centre - half), (1.0 if k == n else centre + half)


# --- the finder ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Plan:
    """A checked definition: what find_instances was asked, with defaults filled in."""

    base: Scenario
    axis: str
    kind: str
    lo: Any
    hi: Any
    values: tuple[Any, ...] | None
    targets: tuple[float, ...]
    k: int
    max_runs: int
    width: float
    name: str

    def definition(self) -> dict[str, Any]:
        return json.loads(json.dumps({
            "format": FORMAT, "name": self.name, "base": self.base.to_dict(), "axis": self.axis, "kind": self.kind,
            "lo": self.lo, "hi": self.hi, "values": list(self.values) if self.values is not None else None,
            "targets": list(self.targets), "seeds_per_point": self.k, "max_runs": self.max_runs, "width": self.width,
        }))  # fmt: skip

    def spec(self, index: int, points: Sequence[Any], replicates: int) -> ExperimentSpec:
        base = {k: v for k, v in self.base.to_dict().items() if k not in DERIVED_KEYS and k != self.axis}
        # the round in the name: a second round at the same x draws new seeds
        return ExperimentSpec(
            name=f"{self.name}-r{index:02d}",
            base=base,
            axes=((self.axis, tuple(points)),),
            replicates=replicates,
            description=f"instances find: {self.axis} round {index}",
        )


def find_instances(
    base: Scenario,
    axis: str,
    targets: Sequence[float],
    lo: float | None = None,
    hi: float | None = None,
    *,
    seeds_per_point: int = 30,
    max_runs: int | None = None,
    width: float | None = None,
    out: str | os.PathLike | None = None,
    workers: int | None = None,
    dask: Any = None,
    progress: FindProgress | Callable[[RoundStart], None] | None = None,
    name: str | None = None,
    values: Sequence[Any] | None = None,
    runner: Runner | None = None,
) -> FindResult:
    """Locate the values of ``axis`` at which ``base``'s dogs succeed at each rate of ``targets``.

    Args:
        base: the scenario; its own dogs (``strategy``) are the reference.
        axis: a Scenario field, dotted for groups (``density``, ``n_sheep``, ``dog.r2``); numeric fields are
            searched over [lo, hi], categorical ones (``pattern``, strings, true/false) over ``values``.
        targets: success rates in (0, 1).
        seeds_per_point: runs per sampled point and round (the bracketing round uses a third of it per point).
        max_runs: the budget (default: 10 x seeds_per_point; categorical: 3 x values x seeds_per_point).
        width: stop once every target's 95% interval is at most this wide (default: 5% of hi - lo, at least 1 on
            an integer axis; categorical: 0.2 in success rate: a value whose Wilson interval is narrower is decided).
        out: a folder for the round stores and found.json (resumable); None: a temporary folder, removed after.
        workers, dask: passed to :func:`~shepherding.experiments.sweep.run_sweep` for each round.
        progress: a :class:`FindProgress` or a callable given each :class:`RoundStart`.
        name: the experiments' name stem (default ``find-<axis>``); with the round number, it seeds the runs.
        values: the values of a categorical axis (default for ``pattern``: P1..P6; for true/false: both).
        runner: tests: ``runner(spec, folder) -> DataFrame`` with columns axis, success, steps instead of a sweep.

    Everything is checked before anything runs; errors are ValueError with one line naming the problem.
    """
    plan = _check(base, axis, targets, lo, hi, seeds_per_point, max_runs, width, name, values, workers)
    hooks = progress if isinstance(progress, FindProgress) else _CallableProgress(progress)
    with contextlib.ExitStack() as stack:
        if out is None:
            folder = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="shepherding-find-")))
        else:
            folder = Path(out)
            _claim(folder, plan)
        execute = _Execute(plan, folder, runner, workers, dask, hooks)
        result = _race(plan, execute) if plan.kind == "categorical" else _search(plan, execute)
        if out is not None:
            result.save(folder / "found.json")
        return result


class _CallableProgress(FindProgress):
    def __init__(self, fn: Callable[[RoundStart], None] | None) -> None:
        self.fn = fn

    def round(self, info: RoundStart) -> None:
        if self.fn is not None:
            self.fn(info)


class _Execute:
    """Runs a round into ``folder/round-NN`` (a finished one is only read back) and returns its rows."""

    def __init__(self, plan: _Plan, folder: Path, runner: Runner | None, workers, dask, hooks: FindProgress):
        self.plan, self.folder, self.runner, self.hooks = plan, folder, runner, hooks
        self.workers, self.dask = workers, dask
        self.rounds: list[pd.DataFrame] = []
        self.new_runs = 0

    @property
    def used(self) -> int:
        return sum(len(r) for r in self.rounds)

    def __call__(self, phase: str, points: Sequence[Any], replicates: int) -> pd.DataFrame:
        index = len(self.rounds) + 1
        spec = self.plan.spec(index, points, replicates)
        where = self.folder / f"round-{index:02d}"
        self.hooks.round(RoundStart(index, phase, tuple(points), spec.n_runs, self.used, self.plan.max_runs))
        if self.runner is not None:
            rows = self.runner(spec, where)
            self.new_runs += len(rows)
        else:
            from shepherding.experiments.store import Store
            from shepherding.experiments.sweep import run_sweep

            try:
                summary = run_sweep(spec, where, workers=self.workers, dask=self.dask, progress=self.hooks.runs,
                                    on_start=self.hooks.start)  # fmt: skip
            finally:
                self.hooks.end()
            self.new_runs += summary.done
            rows = Store(where).read(columns=[self.plan.axis, "seed", "success", "steps", "error"])
        rows = pd.DataFrame({
            "x": rows[self.plan.axis].to_numpy(), "success": rows["success"].astype(bool).to_numpy(),
            "steps": rows["steps"].to_numpy(), "round": index,
            "error": rows["error"].to_numpy() if "error" in rows else None,
        })  # fmt: skip
        if len(rows) != spec.n_runs:
            raise ValueError(f"{where}: round {index} holds {len(rows)} runs, expected {spec.n_runs}")
        self.rounds.append(rows)
        return rows

    def runs(self) -> pd.DataFrame:
        if not self.rounds:
            return pd.DataFrame(columns=list(RUN_COLUMNS))
        return pd.concat(self.rounds, ignore_index=True)


def _counts(runs: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, successes, runs) per distinct x, sorted: the fit sees the same numbers whatever order rows come in.
    Runs that ended in an error are outcomes of nothing, and left out."""
    ok = runs[runs["error"].isna()] if "error" in runs else runs
    g = ok.groupby("x", sort=True)["success"].agg(["sum", "count"])
    return g.index.to_numpy(dtype=float), g["sum"].to_numpy(dtype=float), g["count"].to_numpy(dtype=float)


def _quantize(plan: _Plan, x: float) -> Any:
    x = min(max(x, plan.lo), plan.hi)
    if plan.kind == "integer":
        return int(round(x))
    q = (plan.hi - plan.lo) / QUANTUM
    return float(round(plan.lo + round((x - plan.lo) / q) * q, 12))


@dataclass(frozen=True)
class _State:
    fit: GlmFit | None
    estimates: tuple[TargetEstimate, ...]
    done: tuple[bool, ...]  # converged, or shown to lie outside [lo, hi]
    out_of_range: tuple[bool, ...]


def _analyse(plan: _Plan, runs: pd.DataFrame) -> _State:
    x, k, n = _counts(runs)
    fit = fit_logistic(x, k, n)
    estimates, done, outside = [], [], []
    for t in plan.targets:
        if fit is None:
            estimates.append(TargetEstimate(t, None, None, None, False, _straddles(x, k, n, t)))
            done.append(False)
            outside.append(False)
            continue
        xhat = fit.x_at(t)
        low, high = profile_interval(fit, x, k, n, t)
        inside = plan.lo <= xhat <= plan.hi
        # outside and the nearer end excluded: the data place this target beyond [lo, hi]; stop sampling it
        edge = plan.lo if xhat < plan.lo else plan.hi
        away = not inside and fit.slope_significant and profile_deviance(fit, x, k, n, t, edge) > CHI2_95
        closed = low is not None and high is not None
        converged = bool(inside and closed and high - low <= plan.width)
        nearest = (math.floor(xhat), math.ceil(xhat)) if plan.kind == "integer" and math.isfinite(xhat) else None
        estimates.append(TargetEstimate(t, float(xhat), low, high, converged, bool(inside), nearest))
        done.append(converged or away)
        outside.append(away)
    return _State(fit, tuple(estimates), tuple(done), tuple(outside))


def _straddles(x: np.ndarray, k: np.ndarray, n: np.ndarray, t: float) -> bool:
    rates = k / n
    return bool(len(rates) and rates.max() >= t >= rates.min())


def _next_points(plan: _Plan, runs: pd.DataFrame, state: _State) -> list[Any]:
    x, k, n = _counts(runs)
    points: dict[Any, None] = {}
    for t, est, done in zip(plan.targets, state.estimates, state.done, strict=True):
        if done:
            continue
        if state.fit is not None:
            # the current estimate (clamped to [lo, hi]): where runs inform x_t most
            points[_quantize(plan, est.value if math.isfinite(est.value) else 0.5 * (plan.lo + plan.hi))] = None
            continue
        rates = k / n
        pair = next((i for i in range(len(x) - 1) if min(rates[i : i + 2]) <= t <= max(rates[i : i + 2])), None)
        if pair is not None and rates[pair] != rates[pair + 1]:
            # no fit (separated data): interpolate the target between the neighbouring points that straddle it
            (x0, x1), (r0, r1) = x[pair : pair + 2], rates[pair : pair + 2]
            points[_quantize(plan, x0 + (r0 - t) / (r0 - r1) * (x1 - x0))] = None
        else:
            # one outcome everywhere: more runs at the ends whose rate might still reach the target
            for end in (plan.lo, plan.hi):
                sel = x == float(end)
                lo_p, hi_p = wilson(k[sel].sum(), n[sel].sum())
                if lo_p <= t <= hi_p:
                    points[_quantize(plan, end)] = None
    return list(points)


def _search(plan: _Plan, execute: _Execute) -> FindResult:
    mid = 0.5 * (plan.lo + plan.hi)
    first = list(dict.fromkeys(_quantize(plan, v) for v in (plan.lo, mid, plan.hi)))
    per = max(1, math.ceil(plan.k / 3))
    while len(first) * per > plan.max_runs and per > 1:
        per -= 1
    execute("bracket", first, per)
    stopped = "budget"
    while True:
        runs = execute.runs()
        state = _analyse(plan, runs)
        if all(state.done):
            stopped = "converged" if not all(state.out_of_range) else "no-targets"
            break
        points = _next_points(plan, runs, state)
        left = plan.max_runs - execute.used
        if not points:  # no fit and nothing straddles any target: they lie outside [lo, hi] as far as runs tell
            stopped = "not-bracketed"
            break
        if left < len(points):
            break
        execute("refine", points, min(plan.k, left // len(points)))
    return _result(plan, execute, state.estimates, state.fit, (), stopped)


def _race(plan: _Plan, execute: _Execute) -> FindResult:
    assert plan.values is not None
    todo = list(plan.values)
    stopped = "budget"
    while True:
        left = plan.max_runs - execute.used
        if not todo or left < len(todo):
            break
        execute("race", todo, min(plan.k, left // len(todo)))
        levels = _levels(plan, execute.runs())
        # undecided: its interval still holds a target and is wider than the width asked for
        todo = [lv.value for lv in levels if lv.high - lv.low > plan.width and _holds(lv, plan.targets)]
        if not todo:
            stopped = "converged"
    levels = _levels(plan, execute.runs())
    estimates = []
    for t in plan.targets:
        best = min(levels, key=lambda lv: abs(lv.rate - t))
        decided = all(lv.high - lv.low <= plan.width or not lv.low <= t <= lv.high for lv in levels)
        bracketed = min(lv.rate for lv in levels) <= t <= max(lv.rate for lv in levels)
        estimates.append(TargetEstimate(t, best.value, best.low, best.high, decided, bracketed))
    return _result(plan, execute, tuple(estimates), None, tuple(levels), stopped)


def _holds(lv: LevelEstimate, targets: Sequence[float]) -> bool:
    return any(lv.low <= t <= lv.high for t in targets)


def _levels(plan: _Plan, runs: pd.DataFrame) -> list[LevelEstimate]:
    ok = runs[runs["error"].isna()]
    out = []
    for v in plan.values or ():
        sel = ok[ok["x"].map(_key) == _key(v)]
        n, k = len(sel), int(sel["success"].sum())
        low, high = wilson(k, n)
        out.append(LevelEstimate(v, n, k, k / n if n else math.nan, low, high))
    return out


def _result(plan, execute, estimates, fit, levels, stopped) -> FindResult:
    from shepherding import __version__

    runs = execute.runs()
    return FindResult(
        axis=plan.axis, kind=plan.kind, lo=plan.lo, hi=plan.hi, targets=plan.targets, estimates=tuple(estimates),
        n_runs=len(runs), n_rounds=len(execute.rounds), seeds_per_point=plan.k, max_runs=plan.max_runs,
        width=plan.width, stopped=stopped, base=plan.base, name=plan.name, fit=fit, levels=levels, values=plan.values,
        new_runs=execute.new_runs, runs=runs, version=__version__,
    )  # fmt: skip


# --- checks and the output folder ------------------------------------------------------------------------------


def axis_kind(base: Scenario, axis: str) -> str:
    """``continuous``, ``integer`` or ``categorical``; ValueError naming ``axis`` if it is not a Scenario field."""
    fields = {k: v for k, v in base.to_dict().items() if k not in _NON_AXES}
    if axis not in fields:
        close = difflib.get_close_matches(axis, list(fields), n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else "; e.g. density, speed_ratio, n_sheep, pattern"
        raise ValueError(f"axis {axis!r} is not a Scenario field{hint}")
    value = fields[axis]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return "categorical"
    return "integer" if isinstance(value, int) else "continuous"


def _check(base, axis, targets, lo, hi, k, max_runs, width, name, values, workers) -> _Plan:
    if not isinstance(base, Scenario):
        raise ValueError(f"base must be a Scenario, got {type(base).__name__}")
    if not isinstance(axis, str) or not axis:
        raise ValueError(f"axis={axis!r}: name a Scenario field, e.g. density")
    kind = axis_kind(base, axis)
    targets = tuple(targets) if not isinstance(targets, (int, float)) else (targets,)
    if not targets:
        raise ValueError("no targets: give at least one success rate in (0, 1)")
    for t in targets:
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0 < t < 1:
            raise ValueError(f"target={t!r} is outside (0, 1)")
    if len(set(targets)) != len(targets):
        raise ValueError(f"targets {list(targets)} repeat a value; give each once")
    targets = tuple(float(t) for t in targets)
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise ValueError(f"seeds_per_point={k!r} must be an integer >= 1")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers={workers!r} must be an integer >= 1")
    name = f"find-{axis}" if name is None else name
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"name={name!r}: a non-empty name is required")
    if kind == "categorical":
        if lo is not None or hi is not None:
            raise ValueError(f"axis {axis!r} is not numeric: it takes values (e.g. --value), not lo/hi")
        values = _categorical_values(base, axis, values)
        width = 0.2 if width is None else width
        max_runs = 3 * len(values) * k if max_runs is None else max_runs
        lo_v = hi_v = None
    else:
        if values is not None:
            raise ValueError(f"axis {axis!r} is numeric: give lo and hi, not values")
        if lo is None or hi is None:
            raise ValueError(f"axis {axis!r} is numeric: give both lo and hi")
        lo_v, hi_v = (_number(axis, kind, which, v) for which, v in (("lo", lo), ("hi", hi)))
        if not lo_v < hi_v:
            raise ValueError(f"lo={lo!r} must be below hi={hi!r}")
        if width is None:  # an integer axis: at least 1, an interval of adjacent integers
            width = 0.05 * (hi_v - lo_v) if kind == "continuous" else max(1.0, 0.05 * (hi_v - lo_v))
        max_runs = 10 * k if max_runs is None else max_runs
    if isinstance(width, bool) or not isinstance(width, (int, float)) or not math.isfinite(width) or width <= 0:
        raise ValueError(f"width={width!r} must be a number > 0")
    if isinstance(max_runs, bool) or not isinstance(max_runs, int) or max_runs < 1:
        raise ValueError(f"max_runs={max_runs!r} must be an integer >= 1")
    plan = _Plan(base, axis, kind, lo_v, hi_v, values, targets, k, max_runs, float(width), name.strip())
    need = len(values) if values is not None else 3 if kind == "continuous" or hi_v - lo_v >= 2 else 2
    if max_runs < need:
        raise ValueError(f"max_runs={max_runs} cannot pay for the first round ({need} points, one run each)")
    # both ends (or every value) as the sweep will build them, then its work limits: nothing runs on a bad plan
    ends = values if values is not None else (lo_v, hi_v)
    for which, v in zip(("lo", "hi") if values is None else ("value",) * len(ends), ends, strict=True):
        try:
            base.replace(**{axis: v})
        except (ValueError, TypeError) as e:
            raise ValueError(f"{which}={v!r} is invalid for {axis}: {e}") from None
    try:
        plan.spec(1, ends, 1).validate("instances find")
    except ValueError as e:
        raise ValueError(str(e)) from None
    return plan


def _number(axis: str, kind: str, which: str, v: Any) -> Any:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{which}={v!r} is not a finite number")
    if kind == "integer":
        if float(v) != int(v):
            raise ValueError(f"{which}={v!r}: {axis} takes integers")
        return int(v)
    return float(v)


def _categorical_values(base: Scenario, axis: str, values: Sequence[Any] | None) -> tuple[Any, ...]:
    current = base.to_dict()[axis]
    if values is None:
        if axis == "pattern":
            from shepherding.experiments.definitions import PATTERNS

            return PATTERNS
        if isinstance(current, bool):
            return (False, True)
        raise ValueError(f"axis {axis!r} is categorical: give the values to compare")
    values = tuple(values)
    if len(values) < 2:
        raise ValueError(f"axis {axis!r}: give at least two values to compare, got {list(values)}")
    if isinstance(current, bool):  # from the command line, values arrive as text
        values = tuple(_as_bool(axis, v) for v in values)
    if axis == "pattern":
        values = tuple(v.upper() if isinstance(v, str) else v for v in values)
    if len({_key(v) for v in values}) != len(values):
        raise ValueError(f"axis {axis!r}: values {list(values)} repeat a value; give each once")
    return values


def _as_bool(axis: str, v: Any) -> bool:
    if isinstance(v, bool):
        return v
    text = str(v).strip().lower()
    if text in ("true", "yes", "on", "1"):
        return True
    if text in ("false", "no", "off", "0"):
        return False
    raise ValueError(f"axis {axis!r} takes true or false, got {v!r}")


def _key(v: Any) -> str:
    return json.dumps(list(v) if isinstance(v, tuple) else v)


def _from_json(v: Any) -> Any:
    return tuple(v) if isinstance(v, list) else v


def _plain_list(col: pd.Series) -> list[Any]:
    return [None if (isinstance(v, float) and math.isnan(v)) else (v.item() if hasattr(v, "item") else v) for v in col]


def _claim(folder: Path, plan: _Plan) -> None:
    """Write ``definition.json`` into a new folder, or check that an existing one holds this definition."""
    wanted = plan.definition()
    path = folder / "definition.json"
    if path.exists():
        try:
            stored = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            raise ValueError(f"{path}: unreadable ({e}); choose another --out folder") from None
        if stored != wanted:
            diffs = [f"{k} {json.dumps(stored.get(k))} -> {json.dumps(wanted.get(k))}"
                     for k in wanted if k != "base" and stored.get(k) != wanted.get(k)]  # fmt: skip
            a, b = stored.get("base") or {}, wanted["base"]
            diffs += [f"base.{k} {json.dumps(a.get(k))} -> {json.dumps(b.get(k))}"
                      for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]  # fmt: skip
            differs = "; ".join(diffs[:6]) or "format"
            raise ValueError(f"{folder} holds a different find definition (differs: {differs}); choose another --out")
        return
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise ValueError(f"{folder} exists and is not a find folder (no definition.json); choose another --out folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"{folder}: cannot create ({e.strerror or e})") from None
    _write_json(path, wanted)


def _write_json(path: Path, data: dict[str, Any]) -> Path:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n")
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path
