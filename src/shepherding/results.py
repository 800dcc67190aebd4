"""Per-run results and recorded trajectories."""

from __future__ import annotations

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
        """Write an ``.npz`` file (no pickles); :meth:`load` reads it back."""
        import json

        path = Path(path)
        np.savez_compressed(
            path,
            sheep=self.sheep,
            dogs=self.dogs,
            modes=self.modes,
            targets=self.targets,
            chased=self.chased,
            obstacles=self.obstacles,
            meta=np.array(
                json.dumps(
                    {"seed": int(self.seed), "success": self.success, "steps": self.steps, "scenario": self.scenario}
                )
            ),
        )
        return path if path.suffix == ".npz" else path.with_suffix(path.suffix + ".npz")

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        import json

        with np.load(Path(path), allow_pickle=False) as z:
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


@dataclass
class Results:
    """Outcomes of a batch of runs, in input order.

    ``success``, ``steps`` (completion time T, the cap on failure), ``fraction_in_goal`` (at the end),
    ``wall_time`` (seconds, the batch's time shared evenly) are (B,) arrays; ``collect_steps`` and
    ``drive_steps`` hold one (M,) array per run (steps each dog spent collecting / driving);
    ``dispersion`` one array per run of the index of dispersion sampled every k steps (from t = 0).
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

    def __len__(self) -> int:
        return len(self.scenarios)

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.success))

    @property
    def mean_steps(self) -> float:
        """Mean completion time with failures counted at the cap (SPEC §5)."""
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
        for i, sc in enumerate(self.scenarios):
            row: dict[str, Any] = {
                "seed": int(self.seeds[i]),
                "profile": sc.profile,
                "model": sc.model,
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
        )
