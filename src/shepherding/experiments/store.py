"""The results store: an output folder of Parquet shards plus a manifest (format described in docs/store.md).

``DIR/part-<hash>.parquet``: one shard per finished chunk of runs, named by a hash of its run IDs, written with
page checksums under a hidden temporary name, flushed to disk and renamed, so a shard is whole or absent.
``DIR/_manifest.json``: the store format, the experiment definition, its scale, the plan hash, package version,
git commit, and every writing session. ``DIR/_lock``: the lock a sweep holds for its whole life, so one writer
owns the store at a time; it holds the writer's pid, host, start time and command. ``DIR/_quarantine/``: shards
that failed validation, moved aside so that their runs are redone. Names starting with ``_`` or ``.`` are ignored
by Parquet readers, so the folder reads directly::

    pandas.read_parquet("DIR")
    duckdb.sql("select pattern, avg(steps) from read_parquet('DIR/*.parquet') group by pattern")

:meth:`Store.read` validates what it reads: shard names and file types, schema, checksums, run IDs that belong to
the store's plan and one row per run ID; a bad shard is reported by name with what to do.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import functools
import hashlib
import json
import os
import platform
import re
import stat
import subprocess
import sys
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from shepherding.scenario import Scenario

MANIFEST = "_manifest.json"
LOCK = "_lock"
QUARANTINE = "_quarantine"
COMPACTING = "_compacting.json"  # a compaction's journal: which shards replace which (see Store.compact)
COMPRESSION = "zstd"  # every shard this package writes; a reader takes any codec Parquet has
FORMAT = 2  # 2: run IDs include the variant name and numbers are normalised before hashing (run identity v2)
SHARD_NAME = re.compile(r"part-[0-9a-f]{20}\.parquet")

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
# A shard lacking one of these is not a shard of this store; other columns may be absent (older versions).
REQUIRED_COLUMNS = ("run_id", "experiment", "variant", "replicate", "seed", "success", "steps", "error")


# --- provenance ----------------------------------------------------------------------------------------------


def _git(args: list[str], cwd: Path) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=5, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def checkout_commit(folder: str | Path, tracked: str | None = None) -> tuple[str, bool] | None:
    """(commit, dirty) of the git checkout containing ``folder``, or None when it is not one, or when the file
    ``tracked`` (in ``folder``) is not tracked there (e.g. an installed copy in a virtualenv inside some repo)."""
    if tracked is not None and _git(["ls-files", "--error-unmatch", tracked], Path(folder)) is None:
        return None
    commit = _git(["rev-parse", "HEAD"], Path(folder))
    if not commit:
        return None
    changes = _git(["status", "--porcelain", "--untracked-files=no"], Path(folder))
    return commit, bool(changes)


def provenance() -> dict[str, Any]:
    """The commit of the code that runs: its source checkout's (an editable install or ``PYTHONPATH=src``), else
    the one recorded when the package was built (``_build_info.py``, written by ``setup.py``); ``None`` if neither.
    """
    here = checkout_commit(Path(__file__).resolve().parent, tracked=Path(__file__).name)
    if here is not None:
        return {"git_commit": here[0], "git_dirty": here[1], "git_commit_from": "source checkout"}
    try:
        from shepherding import _build_info  # type: ignore[attr-defined]
    except ImportError:
        return {"git_commit": None, "git_dirty": None, "git_commit_from": None}
    return {"git_commit": _build_info.GIT_COMMIT, "git_dirty": _build_info.GIT_DIRTY, "git_commit_from": "build"}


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


# --- errors --------------------------------------------------------------------------------------------------


class StoreError(ValueError):
    """The output folder cannot take this sweep (for example it holds another experiment)."""


class StoreLocked(StoreError):
    """Another process holds the store's lock."""


class StoreCorrupt(StoreError):
    """The store holds entries that failed validation; ``problems`` lists them."""

    def __init__(self, message: str, problems: list[Problem]):
        super().__init__(message)
        self.problems = problems


_READ_ONLY = {errno.EACCES, errno.EPERM, errno.EROFS}


def os_error(path: str | Path, e: OSError, doing: str) -> StoreError:
    """One line for an OSError met while writing, saying what to do."""
    what = e.strerror or str(e)
    if e.errno == errno.ENOSPC or e.errno == errno.EDQUOT:
        return StoreError(f"{doing} {path}: {what}: free some space, then rerun the same command to resume")
    if e.errno in _READ_ONLY:
        return StoreError(
            f"{doing} {path}: {what}: the folder is not writable; choose another --out folder "
            "(`shepherding status` and `shepherding report --out` still read a read-only store)"
        )
    return StoreError(f"{doing} {path}: {what}")


# --- validation ----------------------------------------------------------------------------------------------


@dataclass
class Problem:
    """An entry of the store that is not counted: a foreign or corrupt shard, or one that duplicates runs."""

    path: Path
    why: str

    def __str__(self) -> str:
        return f"{self.path.name}: {self.why}"


@dataclass
class Scan:
    """What a store holds: the valid shards' rows (a pyarrow Table in SCHEMA), and every problem found."""

    table: pa.Table
    problems: list[Problem] = field(default_factory=list)
    shards: list[Path] = field(default_factory=list)

    @functools.cached_property
    def run_ids(self) -> frozenset[str]:
        # cached: a resume tests every planned run against it (built per call, that was quadratic)
        return frozenset(self.table.column("run_id").to_pylist())


def shard_name(run_ids: Iterable[str]) -> str:
    return "part-" + hashlib.sha256("\n".join(sorted(run_ids)).encode()).hexdigest()[:20] + ".parquet"


def _check_shard(path: Path, table: pa.Table) -> str | None:
    """Why the table read from ``path`` is not a shard this store wrote, or None."""
    for f in table.schema:
        if f.name not in SCHEMA.names:
            return f"unknown column {f.name!r}"
        if not f.type.equals(SCHEMA.field(f.name).type):
            return f"column {f.name!r} is {f.type}, expected {SCHEMA.field(f.name).type}"
    missing = [c for c in REQUIRED_COLUMNS if c not in table.schema.names]
    if missing:
        return f"missing column(s) {', '.join(missing)}"
    ids = table.column("run_id").to_pylist()
    if None in ids:
        return "a row without a run ID"
    if len(set(ids)) != len(ids):
        return "a run ID appears twice"
    if shard_name(ids) != path.name:
        return "its name is not the hash of its run IDs (a copied or renamed file)"
    return None


def _conform(table: pa.Table) -> pa.Table:
    """The table in SCHEMA's column order, with any column it lacks (older versions) as nulls."""
    cols = [table.column(f.name) if f.name in table.schema.names else pa.nulls(len(table), f.type) for f in SCHEMA]
    return pa.Table.from_arrays(cols, schema=SCHEMA)


# --- the lock ------------------------------------------------------------------------------------------------


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def describe_holder(info: dict[str, Any]) -> str:
    return f"pid {info.get('pid')} on {info.get('host')}, started {info.get('started')}, command: {info.get('command')}"


class StoreLock:
    """An exclusive ``flock`` on ``DIR/_lock``, held for a sweep's whole life; the kernel releases it when the
    process dies, however it dies. The file is never removed (removing it would let two processes lock two
    different files of one name); it is emptied on release."""

    def __init__(self, folder: Path):
        self.path = folder / LOCK
        self.fd: int | None = None

    @property
    def held(self) -> bool:
        return self.fd is not None

    def acquire(self) -> None:
        import fcntl

        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise os_error(self.path.parent, e, "cannot lock the store") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = self._read(fd)
            os.close(fd)
            raise StoreLocked(
                f"{self.path.parent} is in use by another sweep ({describe_holder(holder)}); "
                "wait for it to finish, or stop it and rerun this command to resume"
            ) from None
        info = {
            "pid": os.getpid(),
            "host": platform.node(),
            "started": now(),
            "command": " ".join(["shepherding", *sys.argv[1:]]) if _is_cli() else " ".join(sys.argv),
        }
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(info).encode(), 0)
        except OSError as e:
            os.close(fd)
            raise os_error(self.path, e, "cannot write") from None
        self.fd = fd

    def release(self) -> None:
        if self.fd is None:
            return
        import fcntl

        with contextlib.suppress(OSError):
            os.ftruncate(self.fd, 0)
        fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)
        self.fd = None

    @staticmethod
    def _read(fd: int) -> dict[str, Any]:
        try:
            return json.loads(os.pread(fd, 4096, 0).decode() or "{}")
        except (OSError, ValueError):
            return {}

    def holder(self) -> dict[str, Any] | None:
        """Who holds the lock, if a live process on this host does (read without taking the lock)."""
        try:
            info = json.loads(self.path.read_text() or "{}")
        except (OSError, ValueError):
            return None
        pid = info.get("pid")
        if not isinstance(pid, int) or info.get("host") != platform.node() or not _pid_alive(pid):
            return None
        return info


def _is_cli() -> bool:
    main = sys.modules.get("__main__")
    return "shepherding" in (getattr(main, "__package__", None) or "") or Path(sys.argv[0]).name == "shepherding"


# --- the store -----------------------------------------------------------------------------------------------


class Store:
    """An output folder of Parquet shards and a manifest."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self._lock = StoreLock(self.folder)
        self._plan: tuple[str | None, frozenset[str] | None] | None = None

    @property
    def manifest_path(self) -> Path:
        return self.folder / MANIFEST

    def exists(self) -> bool:
        return self.manifest_path.exists()

    def manifest(self) -> dict[str, Any]:
        if not self.folder.is_dir():
            raise FileNotFoundError(f"{self.folder}: no such folder")
        if not self.exists():
            raise StoreError(f"{self.folder}: no results store here (no {MANIFEST})")
        try:
            manifest = json.loads(self.manifest_path.read_text())
        except (OSError, ValueError) as e:
            raise StoreError(f"{self.manifest_path}: unreadable ({e}); the store cannot be used") from None
        if not isinstance(manifest, dict) or not isinstance(manifest.get("experiment"), dict):
            raise StoreError(f"{self.manifest_path}: not a manifest of this package")
        return manifest

    @property
    def format(self) -> int:
        return int(self.manifest().get("format", 1))

    # --- planning and opening ---

    def check(self, experiment: dict[str, Any], run_ids: Sequence[str], scale: str | None = None) -> None:
        """Raise StoreError unless this store can take ``experiment`` (or does not exist yet). Reads only."""
        if not self.exists():
            if self.folder.is_dir() and self.entries():
                raise StoreError(
                    f"{self.folder} holds result shards but no {MANIFEST} (lost, or these files are not a "
                    "store): refusing to write into it; choose another --out folder, or move the shards away"
                )
            return
        manifest = self.manifest()
        fmt = int(manifest.get("format", 1))
        if fmt < FORMAT:
            raise StoreError(
                f"{self.folder}: store format {fmt} predates run-identity v{FORMAT} (run IDs now include the "
                f"variant name): rerun into a new folder; `shepherding status {self.folder}` and "
                "`shepherding report` still read it"
            )
        if fmt > FORMAT:
            raise StoreError(f"{self.folder}: store format {fmt} is newer than this package's ({FORMAT}); upgrade")
        stored = manifest.get("experiment", {})
        wanted = json.loads(json.dumps(experiment))
        if stored != wanted:
            diffs = definition_diff(stored, wanted)
            old_scale = manifest.get("scale")
            head = f"{self.folder} holds a different definition of {stored.get('name')!r}"
            if old_scale and scale and old_scale != scale:
                head = f"{self.folder}: this store was planned at scale {old_scale}; you asked for {scale}"
            elif stored.get("name") != wanted.get("name"):
                head = f"{self.folder} holds results of experiment {stored.get('name')!r}, not {wanted.get('name')!r}"
            raise StoreError(f"{head} (differs: {'; '.join(diffs)}); choose another --out folder")
        if manifest.get("plan_hash") not in (None, plan_hash(run_ids)):
            raise StoreError(
                f"{self.folder}: this definition now resolves to different runs than the stored ones "
                f"(parameters or defaults changed since version {manifest.get('package_version')}, or a strategy "
                "file was edited: a run ID includes a hash of its strategy's code); "
                "choose another --out folder"
            )

    def open(
        self,
        experiment: dict[str, Any],
        run_ids: Sequence[str],
        session: dict[str, Any],
        scale: str | None = None,
    ) -> dict[str, Any]:
        """Create the store, or check that an existing one holds this experiment; log the session.

        The plan hash (of every run ID) catches a definition that now resolves to other runs, e.g. after
        a package upgrade changed a default: resuming would mix two sets of runs. Needs the lock.
        """
        from shepherding import __version__

        self._require_lock()
        self.check(experiment, run_ids, scale)
        if self.exists():
            manifest = self.manifest()
        else:
            manifest = {
                "format": FORMAT,
                "experiment": experiment,
                "scale": scale,
                "total_runs": len(run_ids),
                "plan_hash": plan_hash(run_ids),
                "package_version": __version__,
                **provenance(),
                "created": now(),
                "machine": machine(),
                "sessions": [],
            }
        manifest["sessions"].append({"started": now(), **session, **provenance()})
        self._write_json(self.manifest_path, manifest)
        return manifest

    def end_session(self, how: str, runs: int, errors: int, wall_s: float) -> None:
        """Record how this process's writing session ended (``finished``, ``SIGINT``, ``SIGTERM``,
        ``interrupted``), the runs it stored and its wall time, in its entry of the manifest. Needs the lock."""
        self._require_lock()
        manifest = self.manifest()
        mine = [s for s in manifest.get("sessions", []) if s.get("pid") == os.getpid() and "ended" not in s]
        if not mine:
            return
        mine[-1].update({"ended": now(), "how": how, "runs_stored": runs, "errors": errors, "wall_s": round(wall_s, 1)})
        self._write_json(self.manifest_path, manifest)

    @contextlib.contextmanager
    def locked(self) -> Iterator[Store]:
        """Hold the store's lock (creating the folder) for the ``with`` block; StoreLocked if another holds it."""
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise os_error(self.folder, e, "cannot create") from None
        self._lock.acquire()
        try:
            yield self
        finally:
            self._lock.release()

    def holder(self) -> dict[str, Any] | None:
        return self._lock.holder()

    def _require_lock(self) -> None:
        if not self._lock.held:
            raise RuntimeError("writing to a store needs its lock: use `with store.locked():`")

    # --- reading and validation ---

    def entries(self) -> list[Path]:
        """Every entry named like a shard (``part-*``), valid or not."""
        if not self.folder.is_dir():
            return []
        return sorted(self.folder.glob("part-*"))

    def shards(self) -> list[Path]:
        """The entries that look like this store's shards (name and file type), before reading them."""
        return [p for p in self.entries() if SHARD_NAME.fullmatch(p.name) and _regular(p)]

    def plan(self) -> frozenset[str] | None:
        """The run IDs the stored definition resolves to (None if it no longer matches the plan hash)."""
        if self._plan is None:
            from shepherding.experiments.spec import ExperimentSpec

            manifest = self.manifest()
            try:
                spec = ExperimentSpec.from_dict(manifest["experiment"])
                ids = [r.run_id for r in spec.runs(identity=int(manifest.get("format", 1)))]
            except (ValueError, TypeError, KeyError):
                ids = None
            ok = ids is not None and manifest.get("plan_hash") in (None, plan_hash(ids))
            self._plan = (manifest.get("plan_hash"), frozenset(ids) if ok else None)
        return self._plan[1]

    def scan(self, plan: Iterable[str] | None = None, _retries: int = 3) -> Scan:
        """Read and validate every shard: file type, name, checksums, schema, run IDs of the plan, no run stored
        twice. Bad entries are returned as problems (nothing here raises for them)."""
        if not self.folder.is_dir():
            raise FileNotFoundError(f"{self.folder}: no such folder")
        planned = frozenset(plan) if plan is not None else (self.plan() if self.exists() else None)
        name = self.manifest()["experiment"].get("name") if self.exists() else None
        problems: list[Problem] = []
        tables: list[pa.Table] = []
        good: list[Path] = []
        seen: dict[str, Path] = {}
        skip = self._superseded()
        for path in self.entries():
            if path.name in skip:
                continue
            if not _regular(path):
                problems.append(Problem(path, "not a regular file"))
                continue
            if not SHARD_NAME.fullmatch(path.name):
                problems.append(Problem(path, "not a shard name this store writes"))
                continue
            try:
                with pq.ParquetFile(path, page_checksum_verification=True) as shard:
                    table = shard.read()
            except (OSError, pa.ArrowException) as e:
                if not path.exists() and _retries > 0:  # a compaction replaced it while we read: read again
                    return self.scan(plan, _retries=_retries - 1)
                problems.append(Problem(path, f"unreadable or corrupt ({_first_line(e)})"))
                continue
            why = _check_shard(path, table)
            if why is None:
                ids = table.column("run_id").to_pylist()
                if planned is not None and not planned.issuperset(ids):
                    why = "holds runs that are not in this store's plan"
                elif name is not None and set(table.column("experiment").to_pylist()) != {name}:
                    why = f"holds runs of another experiment than {name!r}"
                elif any(i in seen for i in ids):
                    other = next(seen[i] for i in ids if i in seen)
                    why = f"stores runs already in {other.name}"
                else:
                    seen.update(dict.fromkeys(ids, path))
            if why is not None:
                problems.append(Problem(path, why))
                continue
            tables.append(_conform(table))
            good.append(path)
        table = pa.concat_tables(tables) if tables else SCHEMA.empty_table()
        return Scan(table, problems, good)

    def read(self, columns: Sequence[str] | None = None):
        """All stored runs as a pandas DataFrame (pass ``columns`` to skip e.g. the dispersion series).

        Raises FileNotFoundError for a missing folder and StoreCorrupt (naming each bad shard and what to do)
        when a shard fails validation."""
        scan = self.scan()
        if scan.problems:
            raise StoreCorrupt(self.problem_text(scan.problems), scan.problems)
        table = scan.table.select(list(columns)) if columns else scan.table
        return table.to_pandas()

    def problem_text(self, problems: Sequence[Problem]) -> str:
        names = "; ".join(str(p) for p in problems[:5])
        if len(problems) > 5:
            names += f"; and {len(problems) - 5} more"
        return (
            f"{self.folder}: {len(problems)} bad shard(s), not read: {names}. Run `shepherding status {self.folder} "
            f"--repair` (or the sweep again) to move them to {QUARANTINE}/ and redo their runs"
        )

    def experiment(self):
        """The stored experiment definition, as an ExperimentSpec."""
        from shepherding.experiments.spec import ExperimentSpec

        return ExperimentSpec.from_dict(self.manifest()["experiment"])

    def run_spec(self, run_id: str):
        """The RunSpec (scenario and seed) of a stored or planned run, so it can be re-simulated exactly.

        A unique prefix of the run ID is accepted."""
        runs = self.experiment().runs(identity=self.format)
        matches = [r for r in runs if r.run_id.startswith(run_id)]
        if not matches:
            raise StoreError(f"{self.folder}: no run {run_id!r} in this experiment")
        if len(matches) > 1:
            raise StoreError(f"{self.folder}: run ID prefix {run_id!r} is ambiguous ({len(matches)} runs)")
        return matches[0]

    def done_ids(self) -> set[str]:
        return set(self.scan().run_ids)

    # --- writing (under the lock) ---

    def write_shard(self, rows: Iterable[dict[str, Any]]) -> Path | None:
        """Write one chunk's rows as a shard, atomically, with page checksums. Returns None if that shard
        already exists. An OSError (full disk, read-only folder) leaves nothing behind and is a StoreError."""
        self._require_lock()
        rows = list(rows)
        if not rows:
            return None
        path = self.folder / shard_name(r["run_id"] for r in rows)
        if path.exists():
            return None
        self._write_table(pa.Table.from_pylist(rows, schema=SCHEMA), path)
        return path

    def _write_table(self, table: pa.Table, path: Path, level: int | None = None) -> None:
        """Write ``table`` to ``path`` whole or not at all: a hidden temporary, fsynced, then renamed."""
        tmp = self.folder / f".{path.name}.{os.getpid()}.tmp"
        try:
            with open(tmp, "wb") as fh:
                pq.write_table(table, fh, compression=COMPRESSION, compression_level=level, write_page_checksum=True)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except OSError as e:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise os_error(path, e, "cannot write") from None
        except BaseException:  # an interrupt mid-write: no half-written temporary stays behind
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise

    def clean_temporaries(self) -> int:
        """Remove temporary files left by a killed writer, and finish (or undo) a compaction it left half done.
        Only the lock holder writes, so while this process holds the lock every temporary is stale."""
        self._require_lock()
        self._settle_compaction()
        n = 0
        temporaries = [f".{name}.*.tmp" for name in ("part-*", MANIFEST, COMPACTING)]
        for tmp in [p for pattern in temporaries for p in self.folder.glob(pattern)]:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
                n += 1
        return n

    def quarantine(self, problems: Sequence[Problem]) -> list[Path]:
        """Move bad entries to ``_quarantine/`` (never deleted: a user may want them); their runs count as not
        done, so the next sweep redoes them. Needs the lock."""
        self._require_lock()
        qdir = self.folder / QUARANTINE
        moved: list[Path] = []
        if not problems:
            return moved
        try:
            qdir.mkdir(exist_ok=True)
            for p in problems:
                target = qdir / p.path.name
                k = 1
                while target.exists():
                    target = qdir / f"{p.path.name}.{k}"
                    k += 1
                os.replace(p.path, target)
                moved.append(target)
        except OSError as e:
            raise os_error(qdir, e, "cannot move bad shards to") from None
        return moved

    # --- compaction ---

    def compact(self, rows_per_shard: int = 100_000, level: int = 9) -> Compaction:
        """Rewrite the valid shards as few large ones (zstd at ``level``, rows sorted by run ID); needs the lock.

        A sweep writes one small shard per chunk of runs, so a big store is mostly Parquet metadata: compacted,
        Exp 2 at paper scale (91,800 runs) is about 5 MB. The rows, their columns and their values are unchanged,
        and each new shard is named by its run IDs like any other. Refuses a store with bad shards (repair it
        first). Crash-safe: a journal (``_compacting.json``) names the shards to write and the shards they
        replace before anything is written, readers skip whichever set is not yet (or no longer) whole, and the
        next writer to take the lock finishes or undoes a compaction that was killed."""
        self._require_lock()
        if not 1 <= rows_per_shard <= 10_000_000:
            raise ValueError(f"rows_per_shard must be in [1, 10000000], got {rows_per_shard}")
        if not 1 <= level <= 22:
            raise ValueError(f"level (zstd) must be in [1, 22], got {level}")
        self.clean_temporaries()
        scan = self.scan()
        if scan.problems:
            raise StoreCorrupt(self.problem_text(scan.problems), scan.problems)
        if not scan.shards:
            return Compaction(0, 0, 0, 0, 0)
        before = sum(p.stat().st_size for p in scan.shards)
        table = scan.table.sort_by("run_id")
        parts = [table.slice(i, rows_per_shard) for i in range(0, len(table), rows_per_shard)]
        new = {shard_name(t.column("run_id").to_pylist()): t for t in parts}
        old = [p.name for p in scan.shards]
        journal = self.folder / COMPACTING
        self._write_json(journal, {"new": sorted(new), "old": old, "started": now()}, durable=True)
        for name, part in new.items():
            path = self.folder / name
            if not path.exists():  # already compacted this way
                self._write_table(part, path, level)
        self._settle_compaction()
        after = sum((self.folder / n).stat().st_size for n in new)
        return Compaction(len(table), len(old), before, len(new), after)

    def compacting(self) -> bool:
        """Whether a compaction's journal stands (one is running, or was killed and not yet settled)."""
        return (self.folder / COMPACTING).exists()

    def _journal(self) -> dict[str, list[str]] | None:
        try:
            data = json.loads((self.folder / COMPACTING).read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as e:
            raise StoreError(f"{self.folder / COMPACTING}: unreadable ({e}); the store cannot be used") from None
        return {"new": list(data.get("new", [])), "old": list(data.get("old", []))}

    def _compaction_whole(self, journal: dict[str, list[str]]) -> bool:
        """Whether every new shard of the journal is in place (a shard is whole or absent: renamed when done)."""
        return all((self.folder / n).is_file() for n in journal["new"])

    def _superseded(self, journal: dict[str, list[str]] | None = None) -> frozenset[str]:
        """The entries a reader skips while a compaction's journal stands (read here unless given): the old shards
        once every new one is in place, else the new ones written so far."""
        journal = journal if journal is not None else self._journal()
        if journal is None:
            return frozenset()
        keep = set(journal["new"]) & set(journal["old"])
        drop = journal["old"] if self._compaction_whole(journal) else journal["new"]
        return frozenset(drop) - keep

    def _settle_compaction(self) -> None:
        """Finish a compaction whose new shards are all in place (remove the old ones), or undo one that was
        killed before (remove the new ones), then drop its journal. Needs the lock."""
        self._require_lock()
        journal = self._journal()
        if journal is None:
            return
        for name in self._superseded(journal):
            with contextlib.suppress(FileNotFoundError):
                (self.folder / name).unlink()
        _fsync_dir(self.folder)
        (self.folder / COMPACTING).unlink()
        _fsync_dir(self.folder)

    def _write_json(self, path: Path, data: dict[str, Any], durable: bool = False) -> None:
        self._require_lock()
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            tmp.write_text(json.dumps(data, indent=2, default=str))
            if durable:
                with open(tmp, "rb+") as fh:
                    os.fsync(fh.fileno())
            os.replace(tmp, path)
            if durable:
                _fsync_dir(self.folder)
        except OSError as e:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise os_error(path, e, "cannot write") from None


@dataclass(frozen=True)
class Compaction:
    """What :meth:`Store.compact` did."""

    runs: int
    shards_before: int
    bytes_before: int
    shards_after: int
    bytes_after: int

    def __str__(self) -> str:
        return (
            f"{self.runs} runs: {self.shards_before} shards, {self.bytes_before / 1e6:.1f} MB -> "
            f"{self.shards_after} shard(s), {self.bytes_after / 1e6:.1f} MB"
        )


def _fsync_dir(folder: Path) -> None:
    """Make renames and removals in ``folder`` durable (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def plan_hash(run_ids: Iterable[str]) -> str:
    return hashlib.sha256("\n".join(sorted(run_ids)).encode()).hexdigest()[:16]


def _regular(path: Path) -> bool:
    try:
        return stat.S_ISREG(path.lstat().st_mode)
    except OSError:
        return False


def _first_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0] if text else ''}"[:200]


def definition_diff(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """Which fields of two experiment definitions (``ExperimentSpec.to_dict``) differ, as short phrases."""

    def short(v: Any) -> str:
        if isinstance(v, list) and len(v) > 6:
            return f"{len(v)} values {v[0]!r}..{v[-1]!r}"
        return json.dumps(v)

    out = []
    for key in ("name", "description", "replicates"):
        if old.get(key) != new.get(key):
            out.append(f"{key} {short(old.get(key))} -> {short(new.get(key))}")
    for key in ("base",):
        a, b = old.get(key) or {}, new.get(key) or {}
        for k in sorted(set(a) | set(b)):
            if a.get(k, "<unset>") != b.get(k, "<unset>"):
                out.append(f"{key}.{k} {short(a.get(k, '<unset>'))} -> {short(b.get(k, '<unset>'))}")
    for key in ("axes", "variants"):
        a, b = dict(_pairs(old.get(key))), dict(_pairs(new.get(key)))
        for k in list(a) + [k for k in b if k not in a]:
            if a.get(k, "<none>") != b.get(k, "<none>"):
                out.append(f"{key}.{k} {short(a.get(k, '<none>'))} -> {short(b.get(k, '<none>'))}")
        if list(a) != list(b) and set(a) == set(b):
            out.append(f"{key} order {list(a)} -> {list(b)}")
    return out or ["formatting only"]


def _pairs(items: Any) -> list[tuple[str, Any]]:
    return [(str(k), v) for k, v in (items or [])]
