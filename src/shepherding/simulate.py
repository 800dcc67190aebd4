"""Batch in, per-run results out: ``simulate(scenario, seeds) -> Results``.

Initial states come from each run's own seed (``numpy.random.SeedSequence``), so a run's outcome does
not depend on the batch it is in or its position there. Scenarios that share a shape (model, strategy, N, M,
number of obstacles) run in one kernel call; the rest are grouped automatically.
"""

from __future__ import annotations

import itertools
import numbers
import time
from collections.abc import Callable, Iterable, Sequence, Sized
from dataclasses import dataclass
from typing import Any, NamedTuple

import numba
import numpy as np

from shepherding.engine.contract import StrategyError
from shepherding.engine.rng import SharedStream, seed_states
from shepherding.init.dogs import dog_positions, dog_positions_shared
from shepherding.init.families import obstacle_layout, start_positions
from shepherding.init.obstacles import obstacle_positions_shared
from shepherding.init.patterns import sheep_positions_shared
from shepherding.kernels import pack, prepare, prepare_all
from shepherding.limits import (
    MAX_SEED,
    MAX_SEEDS,
    MAX_THREADS,
    WORK_LIMITS,
    check_buffers,
    check_scenario,
    check_work,
)
from shepherding.params import check_integer
from shepherding.results import Results, Trajectory
from shepherding.scenario import Scenario

DTYPES = {"float64": np.float64, "float32": np.float32}


@dataclass
class InitialState:
    """Start of a batch: sheep (B,N,2), dogs (B,M,2), obstacles (B,K,2) and the run streams."""

    sheep: np.ndarray
    dogs: np.ndarray
    obstacles: np.ndarray
    rng_dynamics: np.ndarray  # (B, 4) uint64
    rng_dispersion: np.ndarray  # (B, 4) uint64


def initial_state(scenario: Scenario, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(sheep (N,2), dogs (M,2), obstacles (K,2), dynamics stream, dispersion stream) of one run."""
    gen, dyn, disp = seed_states(seed)
    sw = scenario.switches
    if sw.init_stream == "shared":
        # The authors' order (Sim.cpp): dogs, sheep, obstacles, each from its own copy of one stream.
        shared = SharedStream(gen)
        dogs = dog_positions_shared(shared.reader(), scenario.n_dogs, scenario.dog_start, scenario.arena)
        sheep = sheep_positions_shared(shared.reader(), scenario.n_sheep, scenario.cells, scenario.arena)
        obstacles = obstacle_positions_shared(
            shared.reader(), scenario.n_obstacles, sw.obstacle_lattice, scenario.arena
        )
        return sheep, dogs, obstacles, dyn, disp
    # Sheep, dogs, obstacles from one stream in turn; the default instance is the paper's, draw for draw.
    inst = scenario.instance
    sheep = start_positions(gen, scenario.n_sheep, scenario.cells, inst, scenario.arena)
    dogs = dog_positions(gen, scenario.n_dogs, scenario.dog_start, scenario.arena)
    obstacles = obstacle_layout(gen, scenario.n_density_obstacles, sw.obstacle_lattice, inst, scenario.arena)
    return sheep, dogs, obstacles, dyn, disp


def initial_batch(scenarios: Sequence[Scenario], seeds: Sequence[int]) -> InitialState:
    parts = [initial_state(sc, s) for sc, s in zip(scenarios, seeds, strict=True)]
    return InitialState(*(np.stack(p) for p in zip(*parts, strict=True)))


def prepare_kernels(dtype: str = "float64", scenarios: Sequence[Scenario] | None = None) -> None:
    """Load the kernels of ``scenarios`` (default: the El-Fiqi model's) from Numba's cache, compiling them there
    first if needed, without running them (:func:`shepherding.kernels.prepare`)."""
    prepare_all(list(scenarios) if scenarios is not None else [Scenario()], dtype)


def _as_seeds(seeds: Any, allow_large: bool) -> list[int]:
    """The seeds as a list of ints; ``ValueError`` naming ``seeds`` for anything but integer-like numbers."""
    if isinstance(seeds, numbers.Integral) and not isinstance(seeds, bool):
        return [check_integer("seeds", seeds, 0, MAX_SEED)]
    if seeds is None or isinstance(seeds, (str, bytes)) or not isinstance(seeds, Iterable):
        raise ValueError(f"seeds={seeds!r} is not a seed or a list of seeds (non-negative integers)")
    limit = MAX_SEEDS if allow_large else WORK_LIMITS["seeds"]

    def too_many(count: str | int) -> None:
        if not allow_large:
            check_work("seeds", count if isinstance(count, int) else limit + 1)
        raise ValueError(f"seeds: {count} seeds exceed the hard limit of {MAX_SEEDS:,} per call")

    if isinstance(seeds, Sized):
        try:
            count = len(seeds)
        except OverflowError:  # e.g. range(10**30)
            count = MAX_SEEDS + 1
        if count > limit:
            too_many(count)
    out = []
    for s in itertools.islice(seeds, limit + 1):
        if isinstance(s, bool) or not isinstance(s, numbers.Integral):
            raise ValueError(f"seeds: {s!r} is not an integer; seeds are integers in [0, 2**63-1]")
        if not 0 <= s <= MAX_SEED:
            raise ValueError(f"seeds: {s!r} is out of range; seeds are integers in [0, 2**63-1]")
        out.append(int(s))
    if len(out) > limit:
        too_many(f"more than {limit:,}")
    if not out:
        raise ValueError("seeds is empty: give at least one seed")
    return out


def _check_threads(threads: Any) -> int | None:
    if threads is None:
        return None
    return check_integer("threads", threads, 1, MAX_THREADS)


Progress = Callable[[int, int, int], None]  # (step reached, largest step cap, runs still going)


def simulate(
    scenario: Scenario | Sequence[Scenario],
    seeds: int | Iterable[int] = range(30),
    *,
    dtype: str = "float64",
    record: bool = False,
    threads: int | None = None,
    allow_large: bool = False,
    progress: Progress | None = None,
) -> Results:
    """Run a scenario over seeds (or a list of scenarios, one per seed) and collect per-run results.

    Args:
        scenario: one :class:`Scenario` run with every seed, or a sequence of scenarios paired with
            ``seeds`` element by element.
        seeds: run seeds (integers in [0, 2**63-1]); an int means a single seed.
        dtype: ``"float64"`` (default) or ``"float32"``.
        record: keep each run's trajectory (positions, dog modes and targets per step) in
            ``Results.trajectories``. Memory grows as runs x steps x N: meant for a handful of runs.
        threads: Numba threads for this call (default: all cores).
        allow_large: lift the work limits of :mod:`shepherding.limits` (N, M, obstacles, step cap,
            number of seeds, worst-case buffer memory); the hard limits of the parameter ranges stay.
        progress: called between pieces of the episode loop with (step reached, largest cap, runs still
            going), about once a second; the results do not depend on it.

    Returns:
        :class:`Results`, one entry per run in input order; ``.to_pandas()`` gives a table. A run whose
        state turned non-finite has ``success`` False and its message in ``Results.errors``.
    """
    if dtype not in DTYPES:
        raise ValueError(f"dtype={dtype!r} is unknown; choose 'float64' or 'float32'")
    threads = _check_threads(threads)
    seed_list = _as_seeds(seeds, allow_large)
    if isinstance(scenario, Scenario):
        scenarios = [scenario] * len(seed_list)
    else:
        if isinstance(scenario, (str, bytes)) or not isinstance(scenario, Iterable):
            raise ValueError(f"scenario must be a Scenario or a list of them, got {type(scenario).__name__}")
        scenarios = list(itertools.islice(scenario, len(seed_list) + 1))
        if len(scenarios) != len(seed_list):
            raise ValueError(f"{len(scenarios)} scenarios but {len(seed_list)} seeds: pair them one to one")
    for sc in scenarios:
        if not isinstance(sc, Scenario):
            raise ValueError(f"scenario must be a Scenario, got {type(sc).__name__}")
    groups: dict[tuple, list[int]] = {}
    for i, sc in enumerate(scenarios):
        groups.setdefault(sc.shape_key, []).append(i)
    if not allow_large:
        for idx in groups.values():
            check_scenario(max((scenarios[i] for i in idx), key=lambda sc: sc.max_steps))
        check_buffers(scenarios, np.dtype(dtype).itemsize, record)
    parts: list[tuple[list[int], Results]] = []
    for idx in groups.values():
        res = _simulate_group(
            [scenarios[i] for i in idx], [seed_list[i] for i in idx], DTYPES[dtype], record, threads, progress
        )
        parts.append((idx, res))
    return Results.merge(parts, len(seed_list))


class KernelArgs(NamedTuple):
    """The batch kernel's arguments, in order: parameters, state, streams, outputs, recording buffers."""

    world: np.ndarray
    wint: np.ndarray
    fprm: np.ndarray
    fint: np.ndarray
    sprm: np.ndarray
    sint: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    bx: np.ndarray
    by: np.ndarray
    ox: np.ndarray
    oy: np.ndarray
    rng_dynamics: np.ndarray
    rng_dispersion: np.ndarray
    steps: np.ndarray
    success: np.ndarray
    in_goal: np.ndarray
    bad: np.ndarray
    collect: np.ndarray
    drive: np.ndarray
    disp: np.ndarray
    record: bool
    rec_sheep: np.ndarray
    rec_dogs: np.ndarray
    rec_mode: np.ndarray
    rec_target: np.ndarray
    rec_chased: np.ndarray


def _kernel_args(
    scenarios: list[Scenario], seeds: list[int], dtype: type, record: bool
) -> tuple[KernelArgs, InitialState]:
    """The kernel's argument arrays for a batch: state, parameters, streams and output buffers."""
    sc0 = scenarios[0]
    b, n, m, k = len(scenarios), sc0.n_sheep, sc0.n_dogs, sc0.n_obstacles
    init = initial_batch(scenarios, seeds)
    rows = pack(scenarios, dtype)
    x = np.ascontiguousarray(init.sheep[..., 0], dtype=dtype)
    y = np.ascontiguousarray(init.sheep[..., 1], dtype=dtype)
    vx = np.zeros((b, n), dtype=dtype)
    vy = np.zeros((b, n), dtype=dtype)
    bx = np.ascontiguousarray(init.dogs[..., 0], dtype=dtype)
    by = np.ascontiguousarray(init.dogs[..., 1], dtype=dtype)
    ox = np.ascontiguousarray(init.obstacles[..., 0], dtype=dtype).reshape(b, k)
    oy = np.ascontiguousarray(init.obstacles[..., 1], dtype=dtype).reshape(b, k)
    steps = np.zeros(b, dtype=np.int64)
    success = np.zeros(b, dtype=np.bool_)
    in_goal = np.zeros(b, dtype=np.int64)
    bad = np.full(b, -1, dtype=np.int64)
    collect = np.zeros((b, m), dtype=np.int64)
    drive = np.zeros((b, m), dtype=np.int64)
    disp = np.full((b, 1), np.nan)
    rb = b if record else 0
    rec_sheep = np.zeros((rb, 1, n, 2), dtype=dtype)
    rec_dogs = np.zeros((rb, 1, m, 2), dtype=dtype)
    rec_mode = np.zeros((rb, 0, m), dtype=np.int8)
    rec_target = np.zeros((rb, 0, m, 2), dtype=dtype)
    rec_chased = np.zeros((rb, 0, m), dtype=np.int32)
    args = KernelArgs(
        *rows, x, y, vx, vy, bx, by, ox, oy, init.rng_dynamics, init.rng_dispersion,
        steps, success, in_goal, bad, collect, drive, disp,
        record, rec_sheep, rec_dogs, rec_mode, rec_target, rec_chased,
    )  # fmt: skip
    return args, init


def _grown(a: np.ndarray, length: int, fill: Any) -> np.ndarray:
    """``a`` with its step axis (axis 1) extended to at least ``length``, doubling to keep copies rare."""
    if a.shape[1] >= length:
        return a
    new = np.full((a.shape[0], max(length, 2 * a.shape[1]), *a.shape[2:]), fill, dtype=a.dtype)
    new[:, : a.shape[1]] = a
    return new


# The episode loop runs in pieces of about this many seconds: often enough for a progress line, rarely
# enough that the pauses between pieces cost nothing.
PIECE_SECONDS = 1.0
FIRST_PIECE_STEPS = 64


def _run_pieces(
    module: Any, args: KernelArgs, scenarios: list[Scenario], seeds: list[int], progress: Progress | None
) -> KernelArgs:
    """Run the batch to completion in pieces of steps, growing the buffers before each piece.

    The dispersion buffer holds the samples up to the piece's end step and the recording buffers its
    steps, so memory follows the longest episode actually run, not the step cap. Pieces do not change
    the results: the kernel keeps every piece of state in the arrays (tests/test_input_limits.py)."""
    caps = np.array([sc.max_steps for sc in scenarios], dtype=np.int64)
    every = np.array([sc.dispersion.every for sc in scenarios], dtype=np.int64)
    n_samples = np.where(every > 0, caps // np.maximum(every, 1) + 1, 0)
    cap = int(caps.max())
    t_end, piece = 0, FIRST_PIECE_STEPS
    going = int(caps.size)
    while going:
        t_end = min(t_end + piece, cap)
        width = int(np.minimum(n_samples, np.where(every > 0, t_end // np.maximum(every, 1) + 1, 0)).max())
        args = args._replace(disp=_grown(args.disp, max(width, 1), np.nan))
        if args.record:
            args = args._replace(
                rec_sheep=_grown(args.rec_sheep, t_end + 1, 0),
                rec_dogs=_grown(args.rec_dogs, t_end + 1, 0),
                rec_mode=_grown(args.rec_mode, t_end, 0),
                rec_target=_grown(args.rec_target, t_end, 0),
                rec_chased=_grown(args.rec_chased, t_end, 0),
            )
        started = time.perf_counter()
        raised: Exception | None = None
        try:
            with numba.parallel_chunksize(1):
                module.run_batch(t_end, *args)
        except Exception as e:  # Numba may lose or mangle an exception raised inside the parallel loop
            raised = e
        if raised is not None or (args.bad == -2).any():
            _diagnose(module, args, scenarios, seeds, t_end, raised)
        elapsed = time.perf_counter() - started
        going = int((~args.success & (args.steps < caps) & (args.bad < 0)).sum())
        if progress is not None:
            progress(t_end, cap, going)
        # aim each piece at PIECE_SECONDS; at most x4 per piece, so a first piece slowed by compiling is harmless
        scale = PIECE_SECONDS / elapsed if elapsed > 0 else 4.0
        piece = int(min(max(piece * min(scale, 4.0), FIRST_PIECE_STEPS), 2**40))
    return args


def _diagnose(
    module: Any, args: KernelArgs, scenarios: list[Scenario], seeds: list[int], t_end: int, raised: Exception | None
) -> None:
    """A step raised inside the kernel: rerun the first such run on one thread, where the exception reaches
    Python, and raise :class:`StrategyError` naming the strategy and the exception."""
    stuck = [int(e) for e in np.flatnonzero(args.bad == -2)] or list(range(len(scenarios)))
    dtype = args.x.dtype.type
    message = f"{type(raised).__name__}: {raised}" if raised is not None else "an exception inside the kernel"
    for e in stuck:
        single, _ = _kernel_args([scenarios[e]], [seeds[e]], dtype, False)
        single = single._replace(disp=np.full((1, scenarios[e].max_steps + 1), np.nan))
        try:
            module.run_serial(t_end, *single)
        except Exception as exc:
            message = f"{type(exc).__name__}: {exc}"
            where = f" (seed {seeds[e]})"
            break
    else:
        where = ""
    sc = scenarios[stuck[0]]
    raise StrategyError(
        f"strategy {sc.dog_strategy.name!r} (with the {sc.model} flock) raised inside the kernel{where}: {message}"
    )


def _simulate_group(
    scenarios: list[Scenario],
    seeds: list[int],
    dtype: type,
    record: bool,
    threads: int | None,
    progress: Progress | None = None,
) -> Results:
    args, init = _kernel_args(scenarios, seeds, dtype, record)
    b, n = args.x.shape
    every = [sc.dispersion.every for sc in scenarios]
    old_threads = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    module = prepare(scenarios[0], np.dtype(dtype).name)  # the cached build, never one compiled on the fly here
    start = time.perf_counter()
    try:
        args = _run_pieces(module, args, scenarios, seeds, progress)
    finally:
        numba.set_num_threads(old_threads)
    wall = time.perf_counter() - start
    steps, success, collect, drive, disp = args.steps, args.success, args.collect, args.drive, args.disp
    name = scenarios[0].dog_strategy.name
    errors = [
        None if args.bad[e] < 0 else f"non-finite positions at step {args.bad[e]} (strategy {name!r})" for e in range(b)
    ]
    trajectories = None
    if record:
        trajectories = [
            Trajectory(
                sheep=args.rec_sheep[e, : steps[e] + 1].astype(np.float64),
                dogs=args.rec_dogs[e, : steps[e] + 1].astype(np.float64),
                modes=args.rec_mode[e, : steps[e]].copy(),
                targets=args.rec_target[e, : steps[e]].astype(np.float64),
                chased=args.rec_chased[e, : steps[e]].copy(),
                obstacles=init.obstacles[e].copy(),
                seed=seeds[e],
                success=bool(success[e]),
                steps=int(steps[e]),
                scenario=scenarios[e].to_dict(),
            )
            for e in range(b)
        ]
    return Results(
        scenarios=scenarios,
        seeds=np.asarray(seeds, dtype=object),
        success=success,
        steps=steps,
        fraction_in_goal=args.in_goal / n,
        collect_steps=list(collect),
        drive_steps=list(drive),
        dispersion=[disp[e, : (steps[e] // every[e] + 1)].copy() if every[e] > 0 else np.empty(0) for e in range(b)],
        wall_time=np.full(b, wall / b),
        trajectories=trajectories,
        errors=errors,
    )


__all__ = ["InitialState", "initial_batch", "initial_state", "simulate"]
