"""What a results store holds: done/total, unsuccessful runs, errors, bad shards, and an ETA for the rest.

``store_status`` only reads (a read-only store, or one a sweep is writing, is fine); ``repair_store`` takes the
store's lock and moves bad shards to ``_quarantine/``."""

from __future__ import annotations

from pathlib import Path

from shepherding.experiments.store import FORMAT, QUARANTINE, Store, describe_holder
from shepherding.experiments.sweep import eta_text


def store_status(folder: str | Path) -> str:
    store = Store(folder)
    manifest = store.manifest()
    total = int(manifest["total_runs"])
    scan = store.scan()
    df = scan.table.select(["run_id", "success", "error", "wall_time"]).to_pandas()
    done = len(df)
    errors = int(df.error.notna().sum())
    failures = int((~df.success.astype(bool)).sum()) - errors
    last = manifest["sessions"][-1] if manifest.get("sessions") else {}
    workers = int(last.get("workers") or 1)
    scale = f" ({manifest['scale']} scale)" if manifest.get("scale") else ""
    lines = [
        f"{manifest['experiment']['name']}{scale}: {done}/{total} runs ({100 * done / max(total, 1):.1f}%)",
        f"  unsuccessful (hit the step cap): {failures}   errors: {errors}",
    ]
    if store.compacting():
        lines.append(
            f"  a compaction is under way or was killed: readers see the shards it replaces until it is done; the "
            f"next `shepherding compact {store.folder}`, sweep or status --repair finishes or undoes it"
        )
    if scan.problems:
        lines.append(f"  {len(scan.problems)} bad shard(s), not counted:")
        lines += [f"    {p}" for p in scan.problems]
        lines.append(
            f"  run `shepherding status {store.folder} --repair` (or the sweep again) to move them to "
            f"{QUARANTINE}/ and redo their runs"
        )
    if done < total:
        per_run = float(df.wall_time.mean()) if done else float("nan")
        eta = eta_text((total - done) * per_run / workers)
        basis = f"at the {per_run:.3g} s per run of the {done} stored so far" if done else "no runs stored yet"
        lines.append(
            f"  ETA for the remaining {total - done} runs on {workers} worker{'s' if workers != 1 else ''}: {eta} "
            f"({basis}; conditions differ in cost, so this is rough)"
        )
    else:
        lines.append("  complete")
    holder = store.holder()
    if holder is not None:
        lines.append(f"  a sweep is writing it now: {describe_holder(holder)}")
    fmt = int(manifest.get("format", 1))
    if fmt < FORMAT:
        lines.append(f"  store format {fmt} (run identity v1): readable; a sweep cannot resume it (use a new folder)")
    sessions = manifest.get("sessions", [])
    timed = [x for x in sessions if "wall_s" in x]
    if timed:
        untimed = len(sessions) - len(timed) - (1 if holder is not None else 0)
        note = f" ({untimed} more without an end record: older versions, or killed)" if untimed > 0 else ""
        lines.append(
            f"  sweeping time: {eta_text(sum(float(x['wall_s']) for x in timed))} over {len(timed)} session(s) "
            f"that recorded their end{note}"
        )
    dirty = "+changes" if manifest.get("git_dirty") else ""
    lines.append(
        f"  created {manifest.get('created')}, {len(sessions)} session(s), "
        f"version {manifest.get('package_version')}, commit {str(manifest.get('git_commit'))[:10]}{dirty}"
    )
    return "\n".join(lines)


def repair_store(folder: str | Path) -> list[str]:
    """Move every bad shard to ``_quarantine/`` under the store's lock; one line per shard moved."""
    store = Store(folder)
    store.manifest()  # a store, not just any folder
    with store.locked():
        store.clean_temporaries()  # and settles a compaction that was killed
        scan = store.scan()
        moved = store.quarantine(scan.problems)
    if not moved:
        return [f"{store.folder}: no bad shards"]
    pairs = zip(scan.problems, moved, strict=True)
    return [f"{store.folder}: moved {p} to {m.relative_to(store.folder)}" for p, m in pairs]
