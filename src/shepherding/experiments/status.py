"""What a results store holds: done/total, unsuccessful runs, errors, and an ETA for the rest."""

from __future__ import annotations

from pathlib import Path

from shepherding.experiments.store import Store
from shepherding.experiments.sweep import eta_text


def store_status(folder: str | Path) -> str:
    store = Store(folder)
    manifest = store.manifest()
    total = int(manifest["total_runs"])
    df = store.read(["run_id", "success", "error", "wall_time"])
    done = len(df)
    errors = int(df.error.notna().sum())
    failures = int((~df.success.astype(bool)).sum()) - errors
    last = manifest["sessions"][-1] if manifest.get("sessions") else {}
    workers = int(last.get("workers") or 1)
    lines = [
        f"{manifest['experiment']['name']}: {done}/{total} runs ({100 * done / max(total, 1):.1f}%)",
        f"  unsuccessful (hit the step cap): {failures}   errors: {errors}",
    ]
    if done < total:
        per_run = float(df.wall_time.mean()) if done else float("nan")
        eta = eta_text((total - done) * per_run / workers)
        lines.append(f"  ETA for the remaining {total - done} runs on {workers} workers: {eta}")
    else:
        lines.append("  complete")
    lines.append(
        f"  created {manifest.get('created')}, {len(manifest.get('sessions', []))} session(s), "
        f"version {manifest.get('package_version')}, commit {str(manifest.get('git_commit'))[:10]}"
    )
    return "\n".join(lines)
