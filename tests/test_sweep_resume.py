"""Sweeps survive being killed: SIGKILL at random moments, a worker killed mid-sweep (local processes
and a real Dask LocalCluster); every run ends up stored exactly once, identical to an uninterrupted sweep."""

from __future__ import annotations

import contextlib
import os
import random
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from shepherding.experiments import load_toml
from shepherding.experiments.status import store_status
from shepherding.experiments.store import Store
from shepherding.experiments.sweep import run_sweep

# Runs that last their whole cap (the goal is unreachable) so that a kill lands mid-sweep.
SWEEP = """
[experiment]
name = "resume-test"
replicates = 4
max_steps = 1500

[base]
n_sheep = 100
arena.goal_radius = 0.5

[axes]
speed_ratio = [1.0, 1.5, 2.0, 2.5, 3.0]
pattern = ["P1", "P3", "P6"]
n_dogs = [1, 2]
"""

OUTCOMES = ["run_id", "seed", "success", "steps", "fraction_in_goal", "collect_steps", "drive_steps", "dispersion_mean"]


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("spec") / "sweep.toml"
    path.write_text(SWEEP)
    return path


@pytest.fixture(scope="module")
def reference(spec_file, tmp_path_factory) -> pd.DataFrame:
    """The same sweep, uninterrupted, in-process."""
    out = tmp_path_factory.mktemp("ref") / "store"
    summary = run_sweep(load_toml(spec_file), out, workers=2, chunk_size=4)
    assert summary.done == summary.total == 120
    return canonical(Store(out).read())


def canonical(df: pd.DataFrame) -> pd.DataFrame:
    return df[OUTCOMES].sort_values("run_id").reset_index(drop=True)


def check_complete(store: Store, reference: pd.DataFrame) -> None:
    df = store.read()
    assert df.run_id.is_unique, "a run is stored twice"
    assert df.error.isna().all()
    pd.testing.assert_frame_equal(canonical(df), reference)
    assert not list(store.folder.glob(".*.tmp"))


def sweep_cmd(spec_file: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "shepherding", "sweep", str(spec_file), "--out", str(out), "--workers", "2",
            "--chunk-size", "4"]  # fmt: skip


def test_sigkill_at_random_moments_then_resume(spec_file, reference, tmp_path):
    out = tmp_path / "store"
    rng = random.Random(20261213)
    partial_seen = False
    for k in range(4):
        shards = len(Store(out).shards())
        if shards == 120 // 4:  # a fast machine finished the sweep during the last pause: nothing left to kill
            break
        proc = subprocess.Popen(
            sweep_cmd(spec_file, out), start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        # random moments that do not depend on the machine's speed: once while starting up, then each time
        # after the sweep stored one more chunk (mid-write, mid-chunk or between chunks)
        if k == 0:
            time.sleep(rng.uniform(0.5, 3.0))
        else:
            _wait_for_shards(Store(out), shards + 1, timeout=300, proc=proc)
            time.sleep(rng.uniform(0.0, 1.5))
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its workers, at once
        proc.wait()
        store = Store(out)
        if store.exists():
            df = store.read()  # every shard is whole and readable
            assert df.run_id.is_unique
            partial_seen |= 0 < len(df) < 120
    final = subprocess.run(sweep_cmd(spec_file, out), capture_output=True, text=True, timeout=600)
    assert final.returncode == 0, final.stderr
    check_complete(Store(out), reference)
    assert partial_seen, "no kill landed mid-sweep: lengthen the sweep"
    again = subprocess.run(sweep_cmd(spec_file, out), capture_output=True, text=True, timeout=600)
    assert "0 this session" in again.stdout and "120 already there" in again.stdout
    status = subprocess.run([sys.executable, "-m", "shepherding", "status", str(out)], capture_output=True, text=True)
    assert "120/120 runs" in status.stdout and "complete" in status.stdout


def _children_of(pid: int) -> list[int]:
    kids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                kids.append(int(entry))
    return kids


def _run_in_thread(fn) -> tuple[threading.Thread, list]:
    box: list = []

    def target():
        try:
            box.append(fn())
        except BaseException as e:  # re-raised in the test thread
            box.append(e)

    t = threading.Thread(target=target, daemon=True)
    t.start()
    return t, box


def _wait_for_shards(store: Store, n: int, timeout: float = 120, proc: subprocess.Popen | None = None) -> None:
    end = time.time() + timeout
    while len(store.shards()) < n:
        if proc is not None and proc.poll() is not None:  # the sweep ended (finished): no more shards will come
            return
        assert time.time() < end, "the sweep made no progress"
        time.sleep(0.05)


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc to find worker processes")
def test_local_worker_killed_mid_sweep(spec_file, reference, tmp_path):
    out = tmp_path / "store"
    thread, box = _run_in_thread(lambda: run_sweep(load_toml(spec_file), out, workers=2, chunk_size=4))
    store = Store(out)
    _wait_for_shards(store, 3)
    workers = [p for p in _children_of(os.getpid()) if "spawn_main" in Path(f"/proc/{p}/cmdline").read_text()]
    assert workers
    os.kill(workers[0], signal.SIGKILL)
    thread.join(600)
    assert box and not isinstance(box[0], BaseException), box
    check_complete(store, reference)


def test_dask_local_cluster_worker_killed_mid_sweep(spec_file, reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    client = distributed.Client(cluster)
    try:
        out = tmp_path / "store"
        thread, box = _run_in_thread(lambda: run_sweep(load_toml(spec_file), out, dask=client, chunk_size=4))
        store = Store(out)
        _wait_for_shards(store, 3)
        pids = list(client.run(os.getpid).values())
        os.kill(pids[0], signal.SIGKILL)  # the nanny restarts it; its tasks are rescheduled
        thread.join(600)
        assert box and not isinstance(box[0], BaseException), box
        check_complete(store, reference)
    finally:
        client.close()
        cluster.close()


def _group_alive(pgid: int) -> list[int]:
    """Processes of a process group (the sweep's driver and its workers) that have not exited."""
    alive = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] != "Z":
                alive.append(int(entry))
    return alive


def _wait_gone(pgid: int, timeout: float = 10) -> list[int]:
    end = time.time() + timeout
    while (alive := _group_alive(pgid)) and time.time() < end:
        time.sleep(0.1)
    return alive


def _stored_runs(out: Path) -> int:
    return len(Store(out).scan().run_ids) if Store(out).exists() else 0


def _start_and_signal(cmd: list[str], out: Path, sig: int, to_group: bool, min_shards: int = 2):
    """Start a sweep, wait until it stored ``min_shards`` chunks, signal it; return (process, stderr, seconds
    from the signal to its exit, runs stored when the signal was sent)."""
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for_shards(Store(out), min_shards, timeout=300)
        before = _stored_runs(out)
        sent = time.perf_counter()
        os.killpg(proc.pid, sig) if to_group else os.kill(proc.pid, sig)
        _, err = proc.communicate(timeout=60)
        return proc, err, time.perf_counter() - sent, before
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc to find worker processes")
def test_ctrl_c_stops_a_two_worker_sweep_keeps_finished_chunks_and_resumes(spec_file, reference, tmp_path):
    out = tmp_path / "store"
    # Ctrl-C in a terminal signals the whole foreground process group: the driver and its workers
    proc, err, seconds, before = _start_and_signal(sweep_cmd(spec_file, out), out, signal.SIGINT, to_group=True)
    assert proc.returncode == 130, err
    assert seconds < 15, f"took {seconds:.1f} s to stop"
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("shepherding: interrupted by SIGINT") and "run the same command again to resume" in last
    stored = _stored_runs(out)
    assert before <= stored < 120 and f" {stored}/120 runs stored" in last  # every finished chunk is kept
    assert not _wait_gone(proc.pid), "worker processes outlived the sweep"
    assert not list(out.glob(".*.tmp"))
    final = subprocess.run(sweep_cmd(spec_file, out), capture_output=True, text=True, timeout=600)
    assert final.returncode == 0, final.stderr
    assert f"{120 - stored} this session" in final.stdout and f"{stored} already there" in final.stdout
    check_complete(Store(out), reference)
    sessions = Store(out).manifest()["sessions"]
    assert [x["how"] for x in sessions] == ["SIGINT", "finished"]
    assert [x["runs_stored"] for x in sessions] == [stored, 120 - stored]
    assert "sweeping time:" in store_status(out) and "over 2 session(s)" in store_status(out)


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc to find worker processes")
def test_sigterm_to_the_driver_alone_stops_the_sweep_and_its_workers(spec_file, reference, tmp_path):
    out = tmp_path / "store"
    proc, err, seconds, _ = _start_and_signal(sweep_cmd(spec_file, out), out, signal.SIGTERM, to_group=False)
    assert proc.returncode == 143, err
    assert seconds < 15 and "Traceback" not in err
    assert "interrupted by SIGTERM" in err.strip().splitlines()[-1]
    assert not _wait_gone(proc.pid), "orphaned worker processes"
    assert Store(out).read().run_id.is_unique  # valid shards only (the Ctrl-C test resumes to the end)
    session = Store(out).manifest()["sessions"][-1]  # its end is recorded, so sessions add up to a wall time
    assert session["how"] == "SIGTERM" and session["runs_stored"] == len(Store(out).read())
    assert 0 < session["wall_s"] <= seconds + 60 and session["ended"] >= session["started"]


LONG_CHUNKS = """
[experiment]
name = "long-chunks"
replicates = 2
max_steps = 200000

[base]
n_sheep = 100
arena.goal_radius = 0.5

[axes]
speed_ratio = [1.0, 1.5]
"""


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc to find worker processes")
def test_a_signal_does_not_wait_for_the_running_chunks(tmp_path):
    # each chunk runs for a minute or more: stopping within seconds means the running chunks were abandoned
    spec = tmp_path / "long.toml"
    spec.write_text(LONG_CHUNKS)
    out = tmp_path / "store"
    cmd = [sys.executable, "-m", "shepherding", "sweep", str(spec), "--out", str(out), "--workers", "2",
           "--chunk-size", "2"]  # fmt: skip
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.time() + 300
        while len([p for p in _group_alive(proc.pid) if "spawn_main" in _cmdline(p)]) < 2:
            assert time.time() < end and proc.poll() is None, "the workers did not start"
            time.sleep(0.1)
        time.sleep(3)  # the workers are inside their first chunk
        sent = time.perf_counter()
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        seconds = time.perf_counter() - sent
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130 and seconds < 10, (seconds, err)
    assert "0/4 runs stored" in err and "Traceback" not in err
    assert not _wait_gone(proc.pid, timeout=5)


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_text()
    except OSError:
        return ""


@pytest.mark.skipif(sys.platform != "linux", reason="PR_SET_PDEATHSIG is Linux's")
def test_sigkill_of_the_driver_alone_leaves_no_orphans(spec_file, tmp_path):
    out = tmp_path / "store"
    proc = subprocess.Popen(sweep_cmd(spec_file, out), start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        _wait_for_shards(Store(out), 1, timeout=300)
        os.kill(proc.pid, signal.SIGKILL)  # no handler runs: the kernel ends the workers
        proc.wait()
        assert not _wait_gone(proc.pid), "orphaned worker processes"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert Store(out).read().run_id.is_unique


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc to find worker processes")
@pytest.mark.parametrize(("sig", "to_group"), [(signal.SIGINT, True), (signal.SIGTERM, False)], ids=["ctrl-c", "term"])
def test_a_signal_stops_a_dask_local_sweep_and_its_cluster(spec_file, reference, tmp_path, sig, to_group):
    pytest.importorskip("distributed")
    out = tmp_path / "store"
    cmd = [*sweep_cmd(spec_file, out), "--dask", "local"]
    proc, err, seconds, _ = _start_and_signal(cmd, out, sig, to_group=to_group)
    assert proc.returncode == 128 + sig, err
    assert seconds < 15, f"took {seconds:.1f} s to stop"
    assert "Traceback" not in err, err  # the workers ignore Ctrl-C: the driver stops them
    assert f"interrupted by {signal.Signals(sig).name}" in err.strip().splitlines()[-1]
    assert not _wait_gone(proc.pid), "Dask worker processes outlived the sweep"
    stored = Store(out).read()
    assert stored.run_id.is_unique and f" {len(stored)}/120 runs stored" in err


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc to find worker processes")
def test_ctrl_c_stops_reproduce(tmp_path):
    out = tmp_path / "paper"
    cmd = [sys.executable, "-m", "shepherding", "reproduce", "--scale", "quick", "--only", "exp1", "--workers", "2",
           "--out", str(out), "--no-replays"]  # fmt: skip
    proc, err, seconds, _ = _start_and_signal(cmd, out / "exp1", signal.SIGINT, to_group=True, min_shards=1)
    assert proc.returncode == 130 and seconds < 15, (seconds, err)
    last = err.strip().splitlines()[-1]
    assert "Traceback" not in err and last.startswith("shepherding: interrupted by SIGINT")
    assert f"stored in {out / 'exp1'}" in last and "run the same command again to resume" in last
    assert not _wait_gone(proc.pid) and not (out / "report").exists()


def test_an_interrupted_command_exits_even_if_a_thread_hangs():
    """After a sweep stopped by a signal, a thread that never ends (a process pool's manager thread blocked on a
    worker killed mid-message did once, in CI) must not keep the process from exiting with the signal's code."""
    code = textwrap.dedent("""
        import sys, threading
        from shepherding import cli
        from shepherding.experiments.interrupt import SweepInterrupted

        def stopped(*args, **kwargs):
            raise SweepInterrupted("interrupted by SIGINT: 3/10 runs stored in here (3 this session)", 2)

        cli.app.main = stopped
        threading.Thread(target=threading.Event().wait).start()  # never ends, and is not a daemon
        sys.exit(cli.main())
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr.strip() == "shepherding: interrupted by SIGINT: 3/10 runs stored in here (3 this session)"


def test_two_concurrent_sweeps_store_each_run_once(spec_file, reference, tmp_path):
    out = tmp_path / "store"
    cmd = [*sweep_cmd(spec_file, out)[:-4], "--workers", "1", "--chunk-size", "4"]
    first = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for_shards(Store(out), 1, timeout=300)
        second = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert second.returncode == 2 and "Traceback" not in second.stderr
        assert second.stderr.count("\n") == 1, second.stderr
        assert f"in use by another sweep (pid {first.pid} on " in second.stderr and "command: shepherding sweep" in (
            second.stderr
        )
        status = subprocess.run([sys.executable, "-m", "shepherding", "status", str(out)], capture_output=True,
                                text=True)  # fmt: skip
        assert status.returncode == 0 and f"a sweep is writing it now: pid {first.pid}" in status.stdout
        _, err_first = first.communicate(timeout=600)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 0 and "Traceback" not in err_first, err_first  # its temporaries were left alone
    check_complete(Store(out), reference)
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and "120 already there" in again.stdout


def test_store_reads_with_pandas_and_duckdb(reference, spec_file, tmp_path):
    out = tmp_path / "store"
    run_sweep(load_toml(spec_file), out, workers=2, chunk_size=40)
    df = pd.read_parquet(out)
    assert len(df) == 120 and {"run_id", "seed", "switches.decay_k", "wall_time", "speed_ratio"} <= set(df.columns)
    duckdb = pytest.importorskip("duckdb")
    rows = duckdb.sql(f"select count(*), count(distinct run_id) from read_parquet('{out}/*.parquet')").fetchall()
    assert rows == [(120, 120)]
    manifest = Store(out).manifest()
    assert manifest["experiment"]["name"] == "resume-test" and manifest["total_runs"] == 120
    assert {"package_version", "git_commit", "created", "machine", "sessions"} <= manifest.keys()
    np.testing.assert_array_equal(canonical(df).steps, reference.steps)


def test_store_refuses_a_different_experiment(spec_file, tmp_path):
    out = tmp_path / "store"
    spec = load_toml(spec_file).replace(replicates=1)
    run_sweep(spec, out, workers=1)
    with pytest.raises(
        ValueError, match=r"holds a different definition of 'resume-test' \(differs: replicates 1 -> 2\)"
    ):
        run_sweep(spec.replace(replicates=2), out, workers=1)


def test_store_refuses_a_definition_that_resolves_to_other_runs(tmp_path):
    store = Store(tmp_path / "s")
    experiment_dict = {"name": "x", "base": {"profile": "paper"}}
    with store.locked():
        store.open(experiment_dict, ["a", "b"], {})
        store.open(experiment_dict, ["b", "a"], {})  # same runs: a resume
        with pytest.raises(ValueError, match="resolves to different runs"):
            store.open(experiment_dict, ["a", "c"], {})


def test_run_spec_from_store_resimulates_the_stored_run(tmp_path):
    from shepherding import simulate
    from shepherding.experiments.definitions import experiment
    from shepherding.experiments.store import Store, StoreError
    from shepherding.experiments.sweep import run_sweep

    spec = experiment("exp1", "quick").replace(replicates=1, axes=(("speed_ratio", (2.0,)), ("pattern", ("P1", "P2"))))
    run_sweep(spec, tmp_path / "s", workers=1)
    store = Store(tmp_path / "s")
    row = store.read().sort_values("run_id").iloc[0]
    rs = store.run_spec(row.run_id[:12])
    assert rs.seed == row.seed and rs.scenario.pattern_name == row.pattern
    again = simulate(rs.scenario, [rs.seed]).records()[0]
    assert again["steps"] == row.steps and again["success"] == row.success
    with pytest.raises(StoreError, match="no run"):
        store.run_spec("zzzz")


def test_a_chunk_stored_twice_is_counted_once(tmp_path):
    """A signal right after a chunk's shard is written, before the chunk is marked done, makes the clean-up store
    it again: nothing is written twice, and the runs are counted once (the message says how many are stored)."""
    from shepherding.experiments.interrupt import SignalGuard
    from shepherding.experiments.spec import ExperimentSpec
    from shepherding.experiments.sweep import _Counter, run_chunk

    spec = ExperimentSpec(name="twice", base={"n_sheep": 5, "max_steps": 20}, replicates=3)
    rows = run_chunk(spec.name, list(spec.runs()))
    store = Store(tmp_path / "store")
    seen = []
    with store.locked():
        counter = _Counter(lambda runs, errors: seen.append(runs), store, SignalGuard())
        counter.stored(rows)
        counter.stored(rows)
    assert counter.runs == 3 and seen == [3] and len(store.shards()) == 1


def test_own_cluster_workers_drop_only_the_heartbeat_error_of_a_closing_scheduler():
    import logging

    from shepherding.experiments.sweep import _drop_heartbeat_after_close

    def record(msg: str) -> logging.LogRecord:
        return logging.LogRecord("distributed.worker", logging.ERROR, __file__, 1, msg, None, None)

    assert not _drop_heartbeat_after_close(record("Failed to communicate with scheduler during heartbeat."))
    assert _drop_heartbeat_after_close(record("Compute Failed"))
