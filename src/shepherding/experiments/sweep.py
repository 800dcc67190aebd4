"""Run an experiment into a results store: plan, chunk, execute (local processes or Dask), store.

Runs already in the store are skipped, so rerunning a sweep resumes it. Workers only compute; the
driver writes every shard, and holds the store's lock while it runs, so a killed worker, a retried chunk or a
second sweep can never store a run twice. A run whose simulation raises is stored with its error message, and
the sweep goes on. SIGINT/SIGTERM stop it cleanly (see :func:`run_sweep`).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

from shepherding.experiments.interrupt import SignalGuard, Stop, SweepInterrupted, children_ignore_sigint, signal_name
from shepherding.experiments.spec import ExperimentSpec, RunSpec
from shepherding.experiments.store import Store, StoreError


@dataclass
class SweepSummary:
    total: int
    skipped: int
    done: int
    errors: int
    wall_time: float
    store: Store


# --- the work of one chunk (runs in a worker) -------------------------------------------------------


def run_chunk(experiment: str, runs: Sequence[RunSpec], threads: int = 1) -> list[dict[str, Any]]:
    """Simulate a chunk of runs (one kernel call when all goes well) and return one row per run."""
    from shepherding.simulate import simulate

    params: dict[int, dict[str, Any]] = {}  # replicates share their Scenario object
    try:
        res = simulate([r.scenario for r in runs], [r.seed for r in runs], threads=threads, allow_large=True)
        return [_row(experiment, r, rec, None, params) for r, rec in zip(runs, res.records(), strict=True)]
    except Exception:
        rows = []
        for r in runs:  # isolate the failing run(s)
            try:
                rec = simulate(r.scenario, [r.seed], threads=threads, allow_large=True).records()[0]
                rows.append(_row(experiment, r, rec, None, params))
            except Exception as e:  # stored as data, never aborts the sweep
                rows.append(_row(experiment, r, None, f"{type(e).__name__}: {e}", params))
        return rows


def _row(
    experiment: str,
    run: RunSpec,
    record: dict[str, Any] | None,
    error: str | None,
    params: dict[int, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    sc = run.scenario
    cache = {} if params is None else params
    if id(sc) not in cache:
        cache[id(sc)] = {**sc.to_dict(), "pattern": sc.pattern_name, "n_obstacles": sc.n_obstacles}
    row: dict[str, Any] = {
        "run_id": run.run_id,
        "experiment": experiment,
        "variant": run.variant,
        "replicate": run.replicate,
        "seed": run.seed,
        **cache[id(sc)],
        "error": error,
    }
    if record is not None:
        for key in ("profile", "model", "strategy", "strategy_params", "strategy_source", "n_sheep", "n_dogs",
                    "speed_ratio", "pattern", "density", "max_steps", "seed"):  # fmt: skip
            record.pop(key, None)
        row.update(record)
    else:
        row["success"] = False
    return row


def _worker_init() -> None:
    import signal

    import numba

    numba.set_num_threads(1)  # parallelism comes from the worker processes
    # Ctrl-C reaches the whole process group: the driver decides (it stores what finished and terminates us).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()


def _die_with_parent() -> None:
    """Linux: the kernel kills this worker when the driver dies, even by SIGKILL, so no worker is orphaned."""
    if sys.platform != "linux":
        return
    import ctypes
    import signal

    parent = os.getppid()
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the driver died before the request took effect
        os._exit(1)


# --- planning ------------------------------------------------------------------------------------------


def make_chunks(runs: Sequence[RunSpec], workers: int, chunk_size: int | None = None) -> list[list[RunSpec]]:
    """Group runs that can share a kernel batch (same model, N, M, obstacle count) and cut them into
    chunks: big enough that each Numba call has real work, small enough to balance the workers."""
    groups: dict[tuple, list[RunSpec]] = defaultdict(list)
    for r in runs:
        groups[r.scenario.shape_key].append(r)
    size = chunk_size or max(4, min(128, math.ceil(len(runs) / (16 * max(1, workers)))))
    chunks = []
    for group in groups.values():
        n = math.ceil(len(group) / size)
        step = math.ceil(len(group) / n)
        chunks += [group[i : i + step] for i in range(0, len(group), step)]
    # costly conditions first, and small chunks last, so that the workers finish together
    chunks.sort(key=lambda c: -c[0].scenario.max_steps * c[0].scenario.n_sheep * (1 + c[0].scenario.n_dogs))
    if chunk_size is None:
        head, tail = chunks[: -2 * workers], chunks[-2 * workers :]
        chunks = head + [half for c in tail for half in (c[: len(c) // 2], c[len(c) // 2 :]) if half]
    return chunks


def _start_method() -> str:
    """Fork (fast: workers inherit the loaded kernels) unless this process already runs Numba's
    thread pool, after which forking is unsafe (GNU OpenMP); then spawn."""
    import multiprocessing as mp

    from numba.np.ufunc import parallel

    forced = os.environ.get("SHEPHERDING_START_METHOD")
    if forced:
        return forced
    if "fork" in mp.get_all_start_methods() and sys.platform == "linux" and not parallel._is_initialized:
        return "fork"
    return "spawn"


# --- execution -----------------------------------------------------------------------------------------

Progress = Callable[[int, int], None]  # (runs finished in this session, errors so far)


def run_sweep(
    spec: ExperimentSpec,
    out: str | os.PathLike,
    *,
    workers: int | None = None,
    dask: str | Any | None = None,
    chunk_size: int | None = None,
    retries: int = 3,
    progress: Progress | None = None,
    on_start: Callable[[int, int], None] | None = None,
    scale: str | None = None,
) -> SweepSummary:
    """Run every run of ``spec`` not yet in the store at ``out``.

    The sweep holds the store's lock for its whole life (a second sweep on the same store raises StoreLocked);
    a complete store is left untouched (so a read-only one resumes as a no-op). Bad shards are moved to
    ``_quarantine/`` and their runs redone. SIGINT or SIGTERM stop the sweep within seconds: queued chunks are
    cancelled, every finished chunk is stored, the workers are terminated, and SweepInterrupted is raised.

    Args:
        workers: worker processes (default: all cores).
        dask: None for local processes; ``"local"`` for a Dask LocalCluster; a scheduler address
            (``"tcp://host:8786"``); or a ``distributed.Client``.
        chunk_size: runs per chunk (default: sized from the number of runs and workers).
        retries: how often a chunk whose worker died is tried again before its runs are stored as errors.
        progress: called after each stored chunk with (runs stored this session, errors so far).
        on_start: called once with (total runs, runs already stored).
        scale: the scale the definition was made at (``quick``/``paper``), recorded so a resume at another
            scale is named as such.
    """
    workers = workers or os.cpu_count() or 1
    spec.validate(spec.name)
    runs = list(spec.runs())
    plan = [r.run_id for r in runs]
    store = Store(out)
    store.check(spec.to_dict(), plan, scale)
    if store.exists():  # complete and sound: nothing to write (a read-only store resumes too)
        scan = store.scan(plan)
        if not scan.problems and len(scan.run_ids) == len(runs):
            if on_start:
                on_start(len(runs), len(runs))
            return SweepSummary(len(runs), len(runs), 0, 0, 0.0, store)
    executor = "local" if dask is None else (dask if isinstance(dask, str) else "dask-client")
    guard = SignalGuard()
    counter = _Counter(progress, store, guard)
    todo: list[RunSpec] = runs
    began = time.perf_counter()
    opened = False
    ended = "interrupted"
    with store.locked(), guard:
        try:
            session = {"executor": executor, "workers": workers, "pid": os.getpid()}
            with guard.critical():  # the manifest is never left half-written by a signal
                store.open(spec.to_dict(), plan, session, scale)
                opened = True
                store.clean_temporaries()
            scan = store.scan(plan)  # again: another writer may have stored runs before we took the lock
            with guard.critical():
                moved = store.quarantine(scan.problems)
            for problem, target in zip(scan.problems, moved, strict=True):
                log(f"{store.folder}: moved {problem} to {target.parent.name}/; its runs will be redone")
            todo = [r for r in runs if r.run_id not in scan.run_ids]
            if on_start:
                on_start(len(runs), len(runs) - len(todo))
            start = time.perf_counter()
            if todo:
                from shepherding.simulate import prepare_kernels

                # compile or load once here, so workers (forked or spawned) find them ready
                prepare_kernels(scenarios=[r.scenario for r in todo])
                chunks = make_chunks(todo, workers, chunk_size)
                if dask is None:
                    _run_local(spec.name, chunks, workers, retries, counter)
                else:
                    _run_dask(spec.name, chunks, workers, retries, counter, dask)
            ended = "finished"
        except Stop as stop:
            ended = signal_name(stop.signum)
            if todo is runs:  # stopped before the store was read: count what it holds
                stored = len(store.scan(plan).run_ids) if store.exists() else 0
            else:
                stored = len(runs) - len(todo) + counter.runs
            raise SweepInterrupted(
                f"interrupted by {signal_name(stop.signum)}: {stored}/{len(runs)} runs stored in {store.folder} "
                f"({counter.runs} this session); run the same command again to resume",
                stop.signum,
            ) from None
        finally:
            if opened:  # the session's end in the manifest, so a sweep's sessions add up to its wall time
                with guard.critical(), contextlib.suppress(StoreError):
                    store.end_session(ended, counter.runs, counter.errors, time.perf_counter() - began)
    return SweepSummary(
        len(runs), len(runs) - len(todo), counter.runs, counter.errors, time.perf_counter() - start, store
    )


class _Counter:
    """Stores each finished chunk (a shard write is never cut short by a signal) and reports progress."""

    def __init__(self, progress: Progress | None, store: Store, guard: SignalGuard):
        self.runs = 0
        self.errors = 0
        self.progress = progress
        self.store = store
        self.guard = guard

    def stored(self, rows: list[dict[str, Any]]) -> None:
        with self.guard.critical():
            # a chunk already stored (a signal right after its write, then the clean-up stores what finished)
            # writes nothing and counts nothing: the count is of runs stored, never of runs seen twice
            written = self.store.write_shard(rows) is not None
            if written:
                self.runs += len(rows)
                self.errors += sum(r["error"] is not None for r in rows)
        if written and self.progress:
            self.progress(self.runs, self.errors)


def _crash_rows(experiment: str, chunk: Sequence[RunSpec], why: str) -> list[dict[str, Any]]:
    return [_row(experiment, r, None, why) for r in chunk]


def _finished(fut) -> bool:
    return fut.done() and not fut.cancelled() and fut.exception() is None


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Cancel the queued chunks and end the workers now (a running chunk cannot be cancelled otherwise)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())  # before shutdown(), which forgets them
    manager = getattr(pool, "_executor_manager_thread", None)
    calls = getattr(pool, "_call_queue", None)
    if calls is not None:
        # The queue's feeder thread may be writing a chunk into the pipe when the workers die, and would then
        # block for good (nobody reads the rest), and with it the manager thread, which joins the feeder as it
        # ends, and interpreter exit, which joins the manager. So the manager does not wait for the feeder, and
        # our end of the pipe is closed once the workers are gone, failing the feeder's write instead (CPython
        # does the same for a pool whose worker died: gh-94777). The CLI also ends a process whose threads
        # still hang after a signal (cli._exit_now_if_a_thread_hangs).
        calls.cancel_join_thread()
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.terminate()
    for p in procs:
        p.join(5)
        if p.is_alive():
            p.kill()
            p.join(5)
    reader = getattr(calls, "_reader", None)
    if reader is not None:
        with contextlib.suppress(OSError):
            reader.close()
    if manager is not None:  # it sees the workers gone and ends; else interpreter exit would wait for it
        manager.join(10)


def _run_local(experiment, chunks, workers, retries, counter) -> None:
    import multiprocessing as mp

    pending = list(range(len(chunks)))
    attempts = [0] * len(chunks)
    context = mp.get_context(_start_method())

    def retry_or_give_up(i: int) -> None:
        attempts[i] += 1
        if attempts[i] > retries:
            counter.stored(_crash_rows(experiment, chunks[i], "worker process died"))
        else:
            pending.append(i)

    while pending:
        pool = ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=context, initializer=_worker_init)
        futures: dict = {}
        try:
            with children_ignore_sigint():  # the pool starts its workers on submit
                for i in pending:
                    futures[pool.submit(run_chunk, experiment, chunks[i])] = i
            pending.clear()
            broken = False
            while futures:
                # a timeout, so that a signal delivered to another thread of this process (the kernel picks any
                # that does not block it) is handled within a second, not when the next chunk ends
                finished, _ = wait(futures, timeout=0.5, return_when=FIRST_COMPLETED)
                for fut in finished:
                    i = futures.pop(fut)
                    try:
                        rows = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        retry_or_give_up(i)
                    else:
                        counter.stored(rows)
                if broken:  # the pool is unusable: keep what finished, retry the rest
                    for fut, i in futures.items():
                        if _finished(fut):
                            counter.stored(fut.result())
                        else:
                            retry_or_give_up(i)
                    futures = {}
        except Stop:
            _terminate(pool)
            for fut in futures:  # chunks that finished before the signal are stored, never dropped
                if _finished(fut):
                    counter.stored(fut.result())
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def local_cluster(workers: int):
    """A Dask LocalCluster whose every listener is on 127.0.0.1 and with no dashboard. The scheduler always
    serves some HTTP routes (health, metrics): on a random localhost port, never on 0.0.0.0:8787."""
    from distributed import LocalCluster

    return LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        worker_dashboard_address=None,
        scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
        silence_logs=logging.ERROR,  # the workers' warnings about chunks cancelled on Ctrl-C are expected
        preload=["shepherding.experiments.sweep"],  # runs dask_setup below in each worker, restarted ones too
    )


def dask_setup(worker: Any) -> None:
    """Dask preload hook of our own LocalCluster's workers: Ctrl-C at the terminal signals the whole process
    group, and the driver stops the cluster itself, so the workers ignore SIGINT (else each prints a
    KeyboardInterrupt traceback)."""
    import signal

    with contextlib.suppress(ValueError):  # not the worker's main thread: leave it
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.getLogger("distributed.worker").addFilter(_drop_heartbeat_after_close)


def _drop_heartbeat_after_close(record: logging.LogRecord) -> bool:
    """Drop the heartbeat's "Failed to communicate with scheduler" (an ERROR with a traceback) that a worker of
    our own cluster logs when its heartbeat races the driver closing the scheduler on a signal: the cluster
    lives and dies with the driver, so that failure is the shutdown itself, not something to report."""
    return not str(record.msg).startswith("Failed to communicate with scheduler during heartbeat")


def _run_dask(experiment, chunks, workers, retries, counter, dask) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ValueError("--dask needs Dask: pip install 'shepherding[dask]'") from None

    own = None
    cluster = None
    futures: list = []
    stored: set = set()
    try:
        if isinstance(dask, str):
            if dask == "local":
                cluster = local_cluster(workers)
                own = Client(cluster)
            else:
                own = Client(dask)
            client = own
        else:
            client = dask
        client.run(_worker_init_dask)
        futures = [
            client.submit(run_chunk, experiment, chunk, pure=False, retries=retries, key=f"chunk-{i}-{chunk[0].run_id}")
            for i, chunk in enumerate(chunks)
        ]
        index = {f.key: i for i, f in enumerate(futures)}
        for fut in as_completed(futures):
            try:
                rows = fut.result()
            except Exception as e:  # the chunk failed on every retry (e.g. its workers kept dying)
                rows = _crash_rows(experiment, chunks[index[fut.key]], f"chunk failed: {type(e).__name__}: {e}")
            counter.stored(rows)
            stored.add(fut.key)
            fut.release()
    except Stop:
        pending = [f for f in futures if f.key not in stored]
        finished = [f for f in pending if f.status == "finished"]
        if futures:
            client.cancel([f for f in pending if f.status != "finished"])
        for fut in finished:  # chunks that finished before the signal are stored, never dropped
            with contextlib.suppress(Exception):
                counter.stored(fut.result(timeout=5))
        raise
    finally:
        if own is not None:
            own.close()
        if cluster is not None:
            cluster.close()


def _worker_init_dask() -> None:
    import numba

    numba.set_num_threads(1)  # the worker processes are Dask's: its nanny handles their signals


def eta_text(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)
