"""Per-run results and recorded trajectories."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from shepherding.scenario import Scenario

DISPERSION_QUANTILES = (0.25, 0.5, 0.75, 0.95)


def _quantiles_sorted(a: np.ndarray, qs: tuple[float, ...]) -> list[float]:
    """numpy.quantile's default (linear) method on sorted data, without its per-call overhead."""
    last = len(a) - 1
    out = []
    for q in qs:
        pos = q * last
        lo = int(pos)
        hi = min(lo + 1, last)
        out.append(float(a[lo] + (a[hi] - a[lo]) * (pos - lo)))
    return out


@dataclass
class Trajectory:
    """One recorded run: ``sheep`` (T+1,N,2), ``dogs`` (T+1,M,2), per step ``modes`` (T,M) (0 collect,
    1 + m driving as formation member m: C, CL, CR, ...), ``targets`` (T,M,2), ``chased`` (T,M) (sheep
    index or -1), and the fixed ``obstacles`` (K,2). Step t's mode and target led from frame t to t+1."""

    sheep: np.ndarray
    dogs: np.ndarray
    modes: np.ndarray
    targets: np.ndarray
    chased: np.ndarray
    obstacles: np.ndarray
    seed: int
    success: bool
    steps: int
    scenario: dict[str, Any] = field(default_factory=dict)

    @property
    def centres(self) -> np.ndarray:
        """Flock centre of mass Gamma per frame (T+1, 2)."""
        return self.sheep.mean(axis=1)

    def save(self, path: str | Path) -> Path:
        """Write the trajectory; the suffix picks the format: ``.parquet``, else ``.npz`` (appended if missing).

        :meth:`load` reads either back. Neither uses pickles."""
        path = Path(path)
        if path.suffix == ".parquet":
            return self._save_parquet(path)
        np.savez_compressed(
            path,
            sheep=self.sheep,
            dogs=self.dogs,
            modes=self.modes,
            targets=self.targets,
            chased=self.chased,
            obstacles=self.obstacles,
            meta=np.array(json.dumps(self._meta())),
        )
        return path if path.suffix == ".npz" else path.with_suffix(path.suffix + ".npz")

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a trajectory written by :meth:`save` (``.parquet`` or ``.npz``)."""
        path = Path(path)
        if path.suffix == ".parquet":
            return cls._load_parquet(path)
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            return cls(
                sheep=z["sheep"],
                dogs=z["dogs"],
                modes=z["modes"],
                targets=z["targets"],
                chased=z["chased"],
                obstacles=z["obstacles"],
                seed=meta["seed"],
                success=meta["success"],
                steps=meta["steps"],
                scenario=meta["scenario"],
            )

    def _meta(self) -> dict[str, Any]:
        return {"seed": int(self.seed), "success": bool(self.success), "steps": int(self.steps),
                "scenario": self.scenario}  # fmt: skip

    def _save_parquet(self, path: Path) -> Path:
        """One row per frame t = 0..T (``t``, ``sheep`` [x0, y0, x1, ...], ``dogs``, and the decision taken
        from that frame: ``mode``, ``target``, ``chased``, null on the last frame). Seed, outcome, scenario
        and obstacles go in the schema metadata, so the table stays tidy for pandas or duckdb."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        frames = self.sheep.shape[0]
        last = np.zeros(frames, dtype=bool)
        last[-1] = True  # no decision is taken from the final frame

        def per_frame(a: np.ndarray, dtype: Any, pad: Any) -> pa.Array:
            rows = a.reshape(a.shape[0], -1).astype(dtype)
            width = rows.shape[1]
            if rows.shape[0] < frames:
                rows = np.vstack([rows, np.full((frames - rows.shape[0], width), pad, dtype=dtype)])
                mask = pa.array(last)
            else:
                mask = None
            return pa.FixedSizeListArray.from_arrays(pa.array(rows.ravel()), width, mask=mask)

        table = pa.table(
            {
                "t": pa.array(np.arange(frames, dtype=np.int32)),
                "sheep": per_frame(self.sheep, np.float64, 0.0),
                "dogs": per_frame(self.dogs, np.float64, 0.0),
                "mode": per_frame(self.modes, np.int8, 0),
                "target": per_frame(self.targets, np.float64, 0.0),
                "chased": per_frame(self.chased, np.int32, -1),
            }
        )
        meta = {**self._meta(), "obstacles": self.obstacles.tolist(), "n_sheep": int(self.sheep.shape[1]),
                "n_dogs": int(self.dogs.shape[1])}  # fmt: skip
        table = table.replace_schema_metadata({b"shepherding.trajectory": json.dumps(meta).encode()})
        pq.write_table(table, path, compression="zstd")
        return path

    @classmethod
    def _load_parquet(cls, path: Path) -> Trajectory:
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        raw = (table.schema.metadata or {}).get(b"shepherding.trajectory")
        if raw is None:
            raise ValueError(f"{path}: not a trajectory written by Trajectory.save (no trajectory metadata)")
        meta = json.loads(raw)
        n, m = meta["n_sheep"], meta["n_dogs"]
        steps = table.num_rows - 1

        def column(name: str, shape: tuple[int, ...], rows: int) -> np.ndarray:
            # flatten() skips the null last frame of the decision columns
            values = table.column(name).combine_chunks().flatten().to_numpy(zero_copy_only=False)
            return values.reshape(rows, *shape).copy()

        return cls(
            sheep=column("sheep", (n, 2), steps + 1),
            dogs=column("dogs", (m, 2), steps + 1),
            modes=column("mode", (m,), steps),
            targets=column("target", (m, 2), steps),
            chased=column("chased", (m,), steps),
            obstacles=np.asarray(meta["obstacles"], dtype=np.float64).reshape(-1, 2),
            seed=meta["seed"],
            success=meta["success"],
            steps=meta["steps"],
            scenario=meta["scenario"],
        )


@dataclass
class Results:
    """Outcomes of a batch of runs, in input order.

    ``success``, ``steps`` (completion time T, the cap on failure), ``fraction_in_goal`` (at the end),
    ``wall_time`` (seconds, the batch's time shared evenly) are (B,) arrays; ``collect_steps`` and
    ``drive_steps`` hold one (M,) array per run (steps each dog spent collecting / driving);
    ``dispersion`` one array per run of the index of dispersion sampled every k steps (from t = 0);
    ``errors`` per run ``None`` or why the run is not a valid outcome (e.g. "non-finite positions at step
    12": the state overflowed, so the run stopped there and counts as an error, not as a failure).
    """

    scenarios: list[Scenario]
    seeds: np.ndarray
    success: np.ndarray
    steps: np.ndarray
    fraction_in_goal: np.ndarray
    collect_steps: list[np.ndarray]
    drive_steps: list[np.ndarray]
    dispersion: list[np.ndarray]
    wall_time: np.ndarray
    trajectories: list[Trajectory] | None = None
    errors: list[str | None] | None = None

    def __post_init__(self) -> None:
        if self.errors is None:
            self.errors = [None] * len(self.scenarios)

    def __len__(self) -> int:
        return len(self.scenarios)

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.success))

    @property
    def mean_steps(self) -> float:
        """Mean completion time with failures counted at the cap (docs/model.md#metric-time)."""
        return float(np.mean(self.steps))

    def dispersion_summary(self) -> dict[str, np.ndarray]:
        """Per run: mean, max and quantiles of the sampled dispersion index (NaN when off)."""
        out: dict[str, list[float]] = {"dispersion_mean": [], "dispersion_max": []}
        for q in DISPERSION_QUANTILES:
            out[f"dispersion_q{int(q * 100):02d}"] = []
        names = [f"dispersion_q{int(q * 100):02d}" for q in DISPERSION_QUANTILES]
        for series in self.dispersion:
            ok = series[np.isfinite(series)] if len(series) else series
            if len(ok) == 0:
                for key in out:
                    out[key].append(np.nan)
                continue
            ok = np.sort(ok)
            out["dispersion_mean"].append(float(ok.mean()))
            out["dispersion_max"].append(float(ok[-1]))
            for name, value in zip(names, _quantiles_sorted(ok, DISPERSION_QUANTILES), strict=True):
                out[name].append(value)
        return {k: np.asarray(v) for k, v in out.items()}

    def records(self) -> list[dict[str, Any]]:
        """One plain dict per run: scenario parameters, seed and outcomes."""
        summary = self.dispersion_summary()
        rows = []
        dogs: dict[int, tuple[str, str, str]] = {}  # replicates share their Scenario object
        for i, sc in enumerate(self.scenarios):
            if id(sc) not in dogs:
                d = sc.to_dict()
                dogs[id(sc)] = (sc.strategy, d["strategy_params"], d["strategy_source"])
            row: dict[str, Any] = {
                "seed": int(self.seeds[i]),
                "profile": sc.profile,
                "model": sc.model,
                "strategy": dogs[id(sc)][0],
                "strategy_params": dogs[id(sc)][1],
                "strategy_source": dogs[id(sc)][2],
                "n_sheep": sc.n_sheep,
                "n_dogs": sc.n_dogs,
                "speed_ratio": sc.speed_ratio,
                "pattern": sc.pattern_name,
                "density": sc.density,
                "n_obstacles": sc.n_obstacles,
                "max_steps": sc.max_steps,
                "success": bool(self.success[i]),
                "steps": int(self.steps[i]),
                "fraction_in_goal": float(self.fraction_in_goal[i]),
                "collect_steps": int(self.collect_steps[i].sum()),
                "drive_steps": int(self.drive_steps[i].sum()),
                "collect_steps_per_dog": self.collect_steps[i].tolist(),
                "drive_steps_per_dog": self.drive_steps[i].tolist(),
            }
            row.update({k: float(v[i]) for k, v in summary.items()})
            row["dispersion"] = self.dispersion[i].astype(np.float32).tolist()  # every sample, for Fig. 6
            row["wall_time"] = float(self.wall_time[i])
            row["error"] = self.errors[i]
            rows.append(row)
        return rows

    def to_pandas(self):
        """A ``pandas.DataFrame``, one row per run."""
        import pandas as pd

        return pd.DataFrame.from_records(self.records())

    @classmethod
    def merge(cls, parts: Sequence[tuple[Sequence[int], Results]], total: int) -> Results:
        """Reassemble groups run separately into one Results in the original order."""
        if len(parts) == 1 and list(parts[0][0]) == list(range(total)):
            return parts[0][1]
        slots: list[Any] = [None] * total
        for idx, res in parts:
            for pos, i in enumerate(idx):
                slots[i] = (res, pos)

        def pick(name: str) -> list[Any]:
            return [getattr(r, name)[p] for r, p in slots]

        has_traj = all(r.trajectories is not None for r, _ in slots)
        return cls(
            scenarios=pick("scenarios"),
            seeds=np.asarray(pick("seeds"), dtype=object),
            success=np.asarray(pick("success"), dtype=bool),
            steps=np.asarray(pick("steps"), dtype=np.int64),
            fraction_in_goal=np.asarray(pick("fraction_in_goal"), dtype=float),
            collect_steps=pick("collect_steps"),
            drive_steps=pick("drive_steps"),
            dispersion=pick("dispersion"),
            wall_time=np.asarray(pick("wall_time"), dtype=float),
            trajectories=pick("trajectories") if has_traj else None,
            errors=pick("errors"),
        )


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float (NaN, inf), however deeply nested, as ``None``: strict JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value
