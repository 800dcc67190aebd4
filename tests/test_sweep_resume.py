"""Sweeps survive being killed: SIGKILL at random moments, a worker killed mid-sweep (local processes
and a real Dask LocalCluster); every run ends up stored exactly once, identical to an uninterrupted sweep."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from shepherding.experiments import load_toml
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
    for _ in range(4):
        proc = subprocess.Popen(
            sweep_cmd(spec_file, out), start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        time.sleep(rng.uniform(1.0, 6.0))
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


def _wait_for_shards(store: Store, n: int, timeout: float = 120) -> None:
    end = time.time() + timeout
    while len(store.shards()) < n:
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
    with pytest.raises(ValueError, match="different experiment"):
        run_sweep(spec.replace(replicates=2), out, workers=1)


def test_store_refuses_a_definition_that_resolves_to_other_runs(tmp_path):
    store = Store(tmp_path / "s")
    experiment_dict = {"name": "x", "base": {"profile": "paper"}}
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
