"""The results store: an output folder of Parquet shards plus a manifest.

``DIR/part-<hash>.parquet``: one shard per finished chunk of runs, written to a hidden temporary name,
flushed to disk and renamed, so a shard is whole or absent. ``DIR/_manifest.json``: the experiment
definition, package version, git commit, start times and machine. Names starting with ``_`` or ``.``
are ignored by Parquet readers, so the folder reads directly::

    pandas.read_parquet("DIR")
    duckdb.sql("select pattern, avg(steps) from read_parquet('DIR/*.parquet') group by pattern")

Only the process that drives a sweep writes shards, and a shard's name is a hash of its run IDs, so a
run can never be stored twice: resuming skips every run already in a shard.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import platform
import subprocess
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from shepherding.scenario import Scenario

MANIFEST = "_manifest.json"
FORMAT = 1

_OUTCOMES = [
    ("success", pa.bool_()),
    ("steps", pa.int64()),
    ("fraction_in_goal", pa.float64()),
    ("collect_steps", pa.int64()),
    ("drive_steps", pa.int64()),
    ("collect_steps_per_dog", pa.list_(pa.int64())),
    ("drive_steps_per_dog", pa.list_(pa.int64())),
    ("dispersion_mean", pa.float64()),
    ("dispersion_max", pa.float64()),
    ("dispersion_q25", pa.float64()),
    ("dispersion_q50", pa.float64()),
    ("dispersion_q75", pa.float64()),
    ("dispersion_q95", pa.float64()),
    ("dispersion", pa.list_(pa.float32())),  # every sample of the run (stores written before this: null)
    ("wall_time", pa.float64()),
    ("error", pa.string()),
]


def _param_fields() -> list[tuple[str, pa.DataType]]:
    out = []
    for name, value in Scenario().to_dict().items():
        if name == "pattern":
            out.append((name, pa.string()))
        elif isinstance(value, bool):
            out.append((name, pa.bool_()))
        elif isinstance(value, int):
            out.append((name, pa.int64()))
        elif isinstance(value, float):
            out.append((name, pa.float64()))
        else:
            out.append((name, pa.string()))
    return out


SCHEMA = pa.schema(
    [
        ("run_id", pa.string()),
        ("experiment", pa.string()),
        ("variant", pa.string()),
        ("replicate", pa.int64()),
        ("seed", pa.int64()),
        *_param_fields(),
        ("n_obstacles", pa.int64()),
        *_OUTCOMES,
    ]
)


def git_commit() -> str | None:
    """The commit of the source tree the package runs from, when it is a git checkout."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5, check=True
        )
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def machine() -> dict[str, Any]:
    return {
        "node": platform.node(),
        "system": platform.system(),
        "machine": platform.machine(),
        "processor": platform.processor(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
    }


def now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


class StoreError(ValueError):
    """The output folder cannot take this sweep (for example it holds another experiment)."""


class Store:
    """An output folder of Parquet shards and a manifest."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)

    @property
    def manifest_path(self) -> Path:
        return self.folder / MANIFEST

    def exists(self) -> bool:
        return self.manifest_path.exists()

    def manifest(self) -> dict[str, Any]:
        if not self.exists():
            raise StoreError(f"{self.folder}: no results store here (no {MANIFEST})")
        return json.loads(self.manifest_path.read_text())

    def open(self, experiment: dict[str, Any], run_ids: Sequence[str], session: dict[str, Any]) -> dict[str, Any]:
        """Create the store, or check that an existing one holds this experiment; log the session.

        The plan hash (of every run ID) catches a definition that now resolves to other runs, e.g. after
        a package upgrade changed a default: resuming would mix two sets of runs.
        """
        from shepherding import __version__

        plan = hashlib.sha256("\n".join(sorted(run_ids)).encode()).hexdigest()[:16]
        if self.exists():
            manifest = self.manifest()
            if manifest.get("experiment") != json.loads(json.dumps(experiment)):
                raise StoreError(
                    f"{self.folder} holds results of a different experiment definition "
                    f"({manifest.get('experiment', {}).get('name')!r}); choose another --out folder"
                )
            if manifest.get("plan_hash") not in (None, plan):
                raise StoreError(
                    f"{self.folder}: this definition now resolves to different runs than the stored ones "
                    f"(parameters or defaults changed since version {manifest.get('package_version')}); "
                    "choose another --out folder"
                )
        else:
            self.folder.mkdir(parents=True, exist_ok=True)
            manifest = {
                "format": FORMAT,
                "experiment": experiment,
                "total_runs": len(run_ids),
                "plan_hash": plan,
                "package_version": __version__,
                "git_commit": git_commit(),
                "created": now(),
                "machine": machine(),
                "sessions": [],
            }
        manifest["sessions"].append({"started": now(), **session})
        self._write_json(self.manifest_path, manifest)
        return manifest

    def shards(self) -> list[Path]:
        return sorted(self.folder.glob("part-*.parquet"))

    def read(self, columns: Sequence[str] | None = None):
        """All stored runs as a pandas DataFrame (pass ``columns`` to skip e.g. the dispersion series)."""
        shards = self.shards()
        if not shards:
            return SCHEMA.empty_table().select(list(columns) if columns else SCHEMA.names).to_pandas()
        return pq.read_table(shards, columns=list(columns) if columns else None, schema=SCHEMA).to_pandas()

    def experiment(self):
        """The stored experiment definition, as an ExperimentSpec."""
        from shepherding.experiments.spec import ExperimentSpec

        return ExperimentSpec.from_dict(self.manifest()["experiment"])

    def run_spec(self, run_id: str):
        """The RunSpec (scenario and seed) of a stored or planned run, so it can be re-simulated exactly.

        A unique prefix of the run ID is accepted."""
        matches = [r for r in self.experiment().runs() if r.run_id.startswith(run_id)]
        if not matches:
            raise StoreError(f"{self.folder}: no run {run_id!r} in this experiment")
        if len(matches) > 1:
            raise StoreError(f"{self.folder}: run ID prefix {run_id!r} is ambiguous ({len(matches)} runs)")
        return matches[0]

    def done_ids(self) -> set[str]:
        return set(self.read(["run_id"]).run_id)

    def write_shard(self, rows: Iterable[dict[str, Any]]) -> Path | None:
        """Write one chunk's rows as a shard, atomically. Returns None if that shard already exists."""
        rows = list(rows)
        if not rows:
            return None
        ids = sorted(r["run_id"] for r in rows)
        name = "part-" + hashlib.sha256("\n".join(ids).encode()).hexdigest()[:20] + ".parquet"
        path = self.folder / name
        if path.exists():
            return None
        table = pa.Table.from_pylist(rows, schema=SCHEMA)
        tmp = self.folder / f".{name}.{os.getpid()}.tmp"
        with open(tmp, "wb") as fh:
            pq.write_table(table, fh, compression="snappy")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        return path

    def clean_temporaries(self) -> int:
        """Remove temporary files left by a killed writer (never a finished shard)."""
        n = 0
        for tmp in self.folder.glob(".part-*.tmp"):
            tmp.unlink(missing_ok=True)
            n += 1
        return n

    @staticmethod
    def _write_json(path: Path, data: dict[str, Any]) -> None:
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(data, indent=2, default=str))
        os.replace(tmp, path)
