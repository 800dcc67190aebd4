"""The compiled kernel of a scenario: its (flock, strategy) pair's loop, its packed parameter rows, and loading
the cached build.

``kernel(scenario)`` is the generated module of :mod:`shepherding.engine.compose` for the scenario's flock and
strategy; ``pack(scenarios, dtype)`` gives the rows it reads (world, flock, strategy); ``prepare(scenario,
dtype)`` makes sure the kernel is loaded from Numba's cache, compiling it in a child process first if needed.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Any, NamedTuple

import numba
import numpy as np

from shepherding import registry
from shepherding.engine.compose import kernel_module
from shepherding.engine.contract import Flock, Strategy, StrategyError
from shepherding.engine.world import (
    N_WORLD,
    N_WORLD_INT,
    W_CELL,
    W_DQ_R,
    W_GR,
    W_GX,
    W_GY,
    W_K,
    W_R1,
    W_S_BETA,
    W_S_PI,
    W_SIZE,
    WI_DEVERY,
    WI_DNQ,
    WI_MAXSTEPS,
)

_MODULES: dict[tuple[str, str], ModuleType] = {}  # generated once per pair and process: its text reads files


def _pair_key(flock: Flock, strategy: Strategy) -> tuple[str, str]:
    return flock.name, strategy.ref or f"{strategy.name}@{id(strategy):x}"


def kernel_for(flock: Flock, strategy: Strategy) -> ModuleType:
    """The generated kernel module (``run_batch``, ``run_serial``, ``step_batch``) of a pair."""
    key = _pair_key(flock, strategy)
    if key not in _MODULES:
        _MODULES[key] = _generate(flock, strategy)
    return _MODULES[key]


def _generate(flock: Flock, strategy: Strategy) -> ModuleType:
    ref = strategy.ref or strategy.name
    binding = "\n".join(
        [
            "from shepherding.registry import flock as _flock, strategy as _strategy",
            f"_FLOCK = _flock({flock.name!r})",
            f"_STRATEGY = _strategy({ref!r})",
            "flock_step = _FLOCK.step",
            "dogs_step = _STRATEGY.step",
            "dogs_walk = _STRATEGY.walk if _STRATEGY.walk is not None else straight_walk",
            f"FLOCK_DRAWS = {flock.draws}",
            f"FLOCK_LATE_DRAWS = {flock.late_draws}",
            f"FLOCK_SCRATCH = {flock.scratch}",
            f"FLOCK_ISCRATCH = {flock.iscratch}",
            f"DOG_DRAWS = {strategy.draws}",
            f"DOG_SCRATCH = {strategy.scratch}",
            f"DOG_ISCRATCH = {strategy.iscratch}",
        ]
    )
    if not strategy.ref:  # no file another process could load: a kernel of this process only, never reused
        binding += f"\n# compiled for process {os.getpid()}, strategy object {id(strategy):x}, {time.time_ns()}"
    sources = [*flock.source_files, *(Path(p) for p in strategy.source if Path(p).is_file())]
    return kernel_module(f"{flock.name}-{strategy.name}", binding, sources)


def kernel(scenario: Any) -> ModuleType:
    return kernel_for(registry.flock(scenario.model), scenario.dog_strategy)


# --- packing ---------------------------------------------------------------------------------------------


class Rows(NamedTuple):
    """Per-environment parameter rows: world, flock and strategy, each a float and an int array."""

    world: np.ndarray
    wint: np.ndarray
    fprm: np.ndarray
    fint: np.ndarray
    sprm: np.ndarray
    sint: np.ndarray


def _world(sc: Any) -> tuple[list[float], list[int]]:
    f = [0.0] * N_WORLD
    f[W_S_PI] = sc.sheep.speed
    f[W_S_BETA] = sc.dog_speed
    f[W_GX], f[W_GY] = sc.arena.goal
    f[W_GR] = sc.arena.goal_radius
    f[W_R1] = sc.r1
    f[W_K] = sc.switches.decay_k
    f[W_SIZE] = sc.arena.size
    f[W_CELL] = sc.sheep.obstacle_range
    f[W_DQ_R] = sc.dispersion.quadrat_radius
    i = [0] * N_WORLD_INT
    i[WI_MAXSTEPS] = sc.max_steps
    i[WI_DEVERY] = sc.dispersion.every
    i[WI_DNQ] = sc.dispersion.n_quadrats
    return f, i


def _strategy_rows(sc: Any) -> tuple[list[float], list[int]]:
    strategy = sc.dog_strategy
    try:
        return strategy.pack_rows(sc, sc.strategy_params)
    except StrategyError:
        raise
    except Exception as e:
        raise StrategyError(f"strategy {strategy.name!r}: pack() failed: {type(e).__name__}: {e}") from None


def pack(scenarios: Sequence[Any], dtype: Any) -> Rows:
    """The rows of a batch of scenarios that share a kernel (one flock, one strategy)."""
    rows: dict[int, tuple] = {}  # replicates share one Scenario object
    per = []
    for sc in scenarios:
        if id(sc) not in rows:
            rows[id(sc)] = (*_world(sc), *registry.flock(sc.model).pack(sc), *_strategy_rows(sc))
        per.append(rows[id(sc)])
    out = []
    for k, kind in enumerate((dtype, np.int64) * 3):
        width = max(len(p[k]) for p in per)
        if any(len(p[k]) != width for p in per):
            raise StrategyError("packed rows of one kernel batch differ in length (a pack() depends on the scenario)")
        a = np.zeros((len(per), max(width, 1)), dtype=kind)
        for r, p in enumerate(per):
            a[r, : len(p[k])] = p[k]
        out.append(a)
    return Rows(*out)


# --- loading the cached build ----------------------------------------------------------------------------


@functools.cache
def signature(dtype: str) -> tuple:
    """``run_batch``'s argument types for a float type: every kernel of every pair shares them (made once per
    dtype: building Numba types costs about a millisecond, on every ``simulate`` call otherwise)."""
    f = np.dtype(dtype)

    def arr(ndim: int, kind: Any = f) -> Any:
        return numba.typeof(np.zeros((1,) * ndim, dtype=kind))

    return (
        numba.typeof(1),
        arr(2), arr(2, np.int64), arr(2), arr(2, np.int64), arr(2), arr(2, np.int64),  # rows
        arr(2), arr(2), arr(2), arr(2), arr(2), arr(2), arr(2), arr(2),  # x y vx vy bx by ox oy
        arr(2, np.uint64), arr(2, np.uint64),  # streams
        arr(1, np.int64), arr(1, np.bool_), arr(1, np.int64), arr(1, np.int64),  # steps success in_goal bad
        arr(2, np.int64), arr(2, np.int64), arr(2, np.float64),  # collect drive disp
        numba.typeof(True),
        arr(4), arr(4), arr(3, np.int8), arr(4), arr(3, np.int32),  # recording buffers
    )  # fmt: skip


@functools.cache
def _stepping_signatures(dtype: str) -> tuple[tuple[str, tuple], ...]:
    return tuple(_build_stepping_signatures(dtype).items())


def stepping_signatures(dtype: str) -> dict[str, tuple]:
    """The stepping core's entry points (``advance_batch``, ``expert_batch``) and their argument types."""
    return dict(_stepping_signatures(dtype))


def _build_stepping_signatures(dtype: str) -> dict[str, tuple]:
    f = np.dtype(dtype)

    def arr(ndim: int, kind: Any = f) -> Any:
        return numba.typeof(np.zeros((1,) * ndim, dtype=kind))

    rows = (arr(2), arr(2, np.int64), arr(2), arr(2, np.int64), arr(2), arr(2, np.int64))
    state = (arr(2),) * 8
    return {
        "advance_batch": (
            *rows, *state, arr(2, np.uint64), arr(2, np.uint64),
            arr(1, np.int64), arr(1, np.bool_), arr(1, np.int64), arr(1, np.int64),  # steps success in_goal bad
            arr(2, np.int64), arr(2, np.int64), arr(2, np.float64),  # collect drive disp
            arr(3), arr(2, np.bool_), numba.typeof(1), arr(1, np.bool_), arr(3, np.float64),  # actions ... last
            numba.typeof(1),  # block
            numba.typeof(True), arr(2), arr(2, np.int64), arr(2, np.int64), arr(2), arr(2),  # the obstacle grids
            numba.typeof(True), arr(2), arr(2), arr(1, np.float64), arr(1, np.float64),  # keep_prev ... goal_d
        ),
        "expert_batch": (
            rows[0], *rows[2:], *state, arr(2, np.uint64), arr(2), arr(2), arr(3, np.float64),
        ),
    }  # fmt: skip


def entry_signatures(dtype: str, entries: Sequence[str] = ("run_batch",)) -> dict[str, tuple]:
    """Argument types of the named entry points of a pair's kernel module."""
    known = {"run_batch": signature(dtype), **stepping_signatures(dtype)}
    unknown = [e for e in entries if e not in known]
    if unknown:
        raise ValueError(f"unknown kernel entry point(s) {unknown}; known: {sorted(known)}")
    return {e: known[e] for e in entries}


_PREPARED: set[tuple[tuple[str, str], str, str]] = set()  # (pair, dtype, entry point) loaded in this process


def _in_cache(fn: Any, sig: tuple) -> bool:
    try:
        return fn._cache.load_overload(sig, fn.targetctx) is not None
    except Exception:  # a Numba without this (private) API: fall back to "anything cached for this source"
        from shepherding.engine.jit import kernels_cached

        return kernels_cached()


def cached(scenario: Any, dtype: str = "float64") -> bool:
    """Whether the scenario's kernel is loaded here or compiled in Numba's cache (so running it compiles nothing)."""
    if (_pair_key(registry.flock(scenario.model), scenario.dog_strategy), dtype, "run_batch") in _PREPARED:
        return True
    fn = kernel(scenario).run_batch
    sig = signature(dtype)
    return sig in fn.overloads or _in_cache(fn, sig)


def compile_here(flock: str, strategy: str, dtype: str, entries: Sequence[str] = ("run_batch",)) -> None:
    """Compile a pair's kernel entry points in this process (the child of :func:`prepare`), writing Numba's cache."""
    module = kernel_for(registry.flock(flock), registry.strategy(strategy))
    for entry, sig in entry_signatures(dtype, entries).items():
        getattr(module, entry).compile(sig)


def _compile_in_subprocess(flock: Flock, strategy: Strategy, dtype: str, entries: Sequence[str]) -> None:
    root = str(Path(__file__).resolve().parent.parent)  # the folder holding this very package
    env = dict(os.environ)
    env["PYTHONPATH"] = root + os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else root
    code = (
        "from shepherding.kernels import compile_here; "
        f"compile_here({flock.name!r}, {strategy.ref!r}, {dtype!r}, {tuple(entries)!r})"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], env=env, stdin=subprocess.DEVNULL, capture_output=True, text=True
    )
    if proc.returncode != 0:
        raise StrategyError(
            f"strategy {strategy.name!r} (with the {flock.name} flock) does not compile: {_compile_error(proc.stderr)}"
        )


def _compile_error(stderr: str) -> str:
    """The informative line of a failed compile: Numba's error class and its first line."""
    lines = [ln.strip() for ln in stderr.strip().splitlines() if ln.strip()]
    for k in range(len(lines) - 1, -1, -1):
        if lines[k].startswith(("numba.core.errors.", "numba.", "shepherding.", "TypingError", "ValueError")):
            head = lines[k]
            detail = next((ln for ln in lines[k + 1 : k + 4] if not ln.startswith(("-", ">", "^"))), "")
            return f"{head} {detail}".strip()[:600]
    return (lines[-1] if lines else "no message")[:600]


def prepare(scenario: Any, dtype: str = "float64", entries: Sequence[str] = ("run_batch",)) -> ModuleType:
    """The scenario's kernel module with ``run_batch`` loaded from Numba's cache (compiled there first if needed).

    Every process runs the *cached* build. A kernel that Numba compiles in the process that runs it can
    differ from the same kernel loaded from the cache in the last bits of some floating-point results
    (fastmath lets LLVM reassociate differently when the callees were compiled in the same process), and a
    chaotic run can then end differently. So a missing kernel is compiled in a child process, which writes
    the cache, and loaded from there: a run's result depends on its scenario and seed only, whether the
    cache was cold or warm. If Numba cannot write its cache, or the strategy has no home a child process can
    import (one made in ``__main__`` or a notebook), the kernel is compiled here, and a warning says so.

    Running a parallel kernel starts Numba's thread pool, after which a process may no longer fork
    safely (GNU OpenMP); compiling or loading alone does not. Sweeps call this before forking their workers.

    ``entries`` names the entry points to load: ``run_batch`` (``simulate``), or the stepping core's
    ``advance_batch`` and ``expert_batch`` (:func:`stepping_signatures`).
    """
    flock = registry.flock(scenario.model)
    strategy = scenario.dog_strategy
    module = kernel_for(flock, strategy)
    pair = _pair_key(flock, strategy)
    wanted = {e: sig for e, sig in entry_signatures(dtype, entries).items() if (pair, dtype, e) not in _PREPARED}
    missing = [e for e, sig in wanted.items() if sig not in getattr(module, e).overloads]
    if missing and strategy.ref and not all(_in_cache(getattr(module, e), wanted[e]) for e in missing):
        try:
            _compile_in_subprocess(flock, strategy, dtype, missing)
        except (OSError, subprocess.SubprocessError) as e:  # no child processes here: compile in this process
            warnings.warn(f"could not compile the kernels in a child process ({e})", RuntimeWarning, 2)
    for entry, sig in wanted.items():
        _load(module, entry, sig, flock, strategy, dtype)
        _PREPARED.add((pair, dtype, entry))
    return module


def _load(module: ModuleType, entry: str, sig: tuple, flock: Flock, strategy: Strategy, dtype: str) -> None:
    """Load (or, failing that, compile here, with a warning) one entry point of a pair's kernel module."""
    fn = getattr(module, entry)
    if sig not in fn.overloads:
        try:
            fn.compile(sig)
        except Exception as e:
            raise StrategyError(
                f"strategy {strategy.name!r} (with the {flock.name} flock) does not compile: {type(e).__name__}: "
                f"{str(e).strip().splitlines()[0] if str(e).strip() else ''}"
            ) from None
        if fn.stats.cache_hits.get(sig, 0) == 0 and fn.stats.cache_misses.get(sig, 0) > 0:
            why = (
                f"Numba could not cache the {dtype} kernel in {numba.config.CACHE_DIR}"
                if strategy.ref
                else f"strategy {strategy.name!r} has no importable home for a child process to compile it in"
            )
            warnings.warn(
                f"{why}; this process compiled it itself, and its results may differ in the last bits from those "
                "of cached kernels (set NUMBA_CACHE_DIR to a writable folder, or define the strategy in a file)",
                RuntimeWarning,
                3,
            )


def compile_missing(jobs: Sequence[tuple[Any, str, Sequence[str]]], workers: int = 2) -> int:
    """Compile into Numba's cache, in up to ``workers`` child processes at once, the kernels of ``jobs``
    (``(scenario, dtype, entries)``) that it lacks; returns how many were compiled. Nothing is loaded here:
    each process loads what it runs (:func:`prepare`). Compiling is single-threaded, so a machine with
    several cores compiles several pairs in the time of one (the test suite warms its cache this way)."""
    todo = []
    for sc, dtype, entries in jobs:
        flock, strategy = registry.flock(sc.model), sc.dog_strategy
        if not strategy.ref:
            continue
        module = kernel_for(flock, strategy)
        missing = [e for e, sig in entry_signatures(dtype, entries).items() if not _in_cache(getattr(module, e), sig)]
        if missing:
            todo.append((flock, strategy, dtype, missing))
    if todo:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max(1, workers)) as pool:
            list(pool.map(lambda job: _compile_in_subprocess(*job), todo))
    return len(todo)


def prepare_all(scenarios: Sequence[Any], dtype: str = "float64") -> None:
    """:func:`prepare` every distinct (flock, strategy) pair among ``scenarios``."""
    seen: set[tuple[str, str]] = set()
    for sc in scenarios:
        key = (sc.model, sc.strategy)
        if key not in seen:
            seen.add(key)
            prepare(sc, dtype)
