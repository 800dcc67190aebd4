"""Compaction rewrites a store's shards as a few zstd ones with the same rows, and survives being killed at any
point: readers never see a run twice or miss one, and the next writer finishes or undoes it."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd
import pyarrow.parquet as pq
import pytest

from shepherding.experiments import ExperimentSpec
from shepherding.experiments.status import repair_store, store_status
from shepherding.experiments.store import COMPACTING, SHARD_NAME, Store, StoreCorrupt, StoreLocked, shard_name
from shepherding.experiments.sweep import run_sweep

TINY = ExperimentSpec(
    name="compact",
    base={"n_sheep": 10, "max_steps": 30},
    axes=(("speed_ratio", (1.5, 2.0)), ("pattern", ("P1", "P2"))),
    replicates=3,
)


def everything(store: Store) -> pd.DataFrame:
    """Every stored row and column (lists as tuples, so rows compare), sorted by run ID."""
    df = store.read()
    for col in df.columns:
        if df[col].dtype == object:
            df[col] = df[col].map(lambda v: tuple(v) if hasattr(v, "__len__") and not isinstance(v, str) else v)
    return df.sort_values("run_id").reset_index(drop=True)


@pytest.fixture
def store(tmp_path) -> Store:
    out = tmp_path / "store"
    run_sweep(TINY, out, workers=1, chunk_size=2)
    return Store(out)


def test_compaction_keeps_every_row_and_value_in_fewer_zstd_shards(store):
    before = everything(store)
    n_before = len(store.shards())
    assert n_before == 6
    with store.locked():
        done = store.compact(rows_per_shard=5)
    assert (done.runs, done.shards_before, done.shards_after) == (12, 6, 3)
    shards = store.shards()
    assert len(shards) == 3 and all(SHARD_NAME.fullmatch(p.name) for p in shards)
    for p in shards:
        meta = pq.ParquetFile(p).metadata
        assert {meta.row_group(0).column(c).compression for c in range(meta.num_columns)} == {"ZSTD"}
        assert p.name == shard_name(pq.read_table(p, columns=["run_id"]).column("run_id").to_pylist())
    pd.testing.assert_frame_equal(everything(store), before)
    assert not (store.folder / COMPACTING).exists()


def test_compacting_twice_changes_nothing(store):
    with store.locked():
        store.compact()
        first = sorted(p.name for p in store.shards())
        again = store.compact()
    assert sorted(p.name for p in store.shards()) == first and len(first) == 1
    assert (again.shards_before, again.shards_after) == (1, 1)


def test_a_sweep_resumes_into_a_compacted_store_without_duplicates(store):
    for p in store.shards()[:2]:  # as if the sweep had been stopped two chunks short
        p.unlink()
    stored = len(store.read())
    with store.locked():
        store.compact()
    assert len(store.read()) == stored == TINY.n_runs - 4
    summary = run_sweep(TINY, store.folder, workers=1, chunk_size=2)
    assert summary.done == 4
    df = store.read()
    assert len(df) == TINY.n_runs and df.run_id.is_unique


def _kill_after(monkeypatch, n_shards: int) -> None:
    """Make the compaction die (as a kill would) after writing ``n_shards`` new shards."""
    real = Store._write_table
    written = []

    def dying(self, table, path, level=None):
        if len(written) == n_shards:
            raise KeyboardInterrupt
        written.append(path)
        return real(self, table, path, level)

    monkeypatch.setattr(Store, "_write_table", dying)


def test_killed_while_writing_new_shards_readers_see_the_old_ones_and_the_next_writer_undoes_it(store, monkeypatch):
    before = everything(store)
    old = sorted(p.name for p in store.shards())
    _kill_after(monkeypatch, 1)
    with store.locked(), pytest.raises(KeyboardInterrupt):
        store.compact(rows_per_shard=4)
    monkeypatch.undo()
    assert (store.folder / COMPACTING).exists() and len(store.shards()) == len(old) + 1
    pd.testing.assert_frame_equal(everything(store), before)  # the new shard is skipped: nothing twice
    assert "a compaction is under way or was killed" in store_status(store.folder)
    repair_store(store.folder)  # any writer taking the lock settles it
    assert sorted(p.name for p in store.shards()) == old and not (store.folder / COMPACTING).exists()
    pd.testing.assert_frame_equal(everything(store), before)


def test_killed_after_the_new_shards_readers_see_the_new_ones_and_the_next_writer_finishes_it(store, monkeypatch):
    before = everything(store)
    real = Store._settle_compaction
    calls = []

    def dying(self):
        calls.append(1)
        if len(calls) == 2:  # the first call is compact's own clean-up, before it starts
            raise KeyboardInterrupt
        return real(self)

    monkeypatch.setattr(Store, "_settle_compaction", dying)
    with store.locked(), pytest.raises(KeyboardInterrupt):
        store.compact(rows_per_shard=100)
    monkeypatch.undo()
    assert len(store.shards()) == 7  # six old, one new, both sets whole
    pd.testing.assert_frame_equal(everything(store), before)  # the old ones are skipped
    with store.locked():
        store.clean_temporaries()
    assert len(store.shards()) == 1 and not (store.folder / COMPACTING).exists()
    pd.testing.assert_frame_equal(everything(store), before)


def test_a_store_with_bad_shards_is_not_compacted(store):
    bad = store.shards()[0]
    data = bytearray(bad.read_bytes())
    data[200] ^= 0xFF
    bad.write_bytes(bytes(data))
    with store.locked(), pytest.raises(StoreCorrupt, match="bad shard"):
        store.compact()
    assert len(store.shards()) == 6 and not (store.folder / COMPACTING).exists()


def test_compaction_needs_the_lock_and_valid_arguments(store):
    with pytest.raises(RuntimeError, match="lock"):
        store.compact()
    with store.locked():
        with pytest.raises(ValueError, match="rows_per_shard"):
            store.compact(rows_per_shard=0)
        with pytest.raises(ValueError, match="level"):
            store.compact(level=23)
        with pytest.raises(StoreLocked):
            Store(store.folder).locked().__enter__()


def test_the_cli_compacts_and_reports_sizes(store):
    proc = subprocess.run(
        [sys.executable, "-m", "shepherding", "compact", str(store.folder), "--rows", "6"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert "12 runs: 6 shards" in proc.stdout and "-> 2 shard(s)" in proc.stdout
    assert len(store.shards()) == 2
    assert json.loads((store.folder / "_manifest.json").read_text())["experiment"]["name"] == "compact"
