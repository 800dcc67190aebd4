"""Distances of our runs to the paper: Table 3 (Exp 1 completion times) and Table 4 (Exp 2 thresholds).

Table 3 distance: the mean relative error of our mean completion time (failures at the cap) against the
paper's parabolic fit, over every (pattern, ratio) of the store (41 ratios x 6 patterns at paper scale).

Table 4 distance, from the pilot grid (M in {1, 5, 10}, densities 1/3/5/7%): for each M and target, our
first-crossing threshold on the pilot's densities against the paper's threshold mapped onto the same grid
(the largest pilot density not above it; 0 below the grid; ">10" counts as above every density), as the
mean absolute error in percentage points over the 12 (M, target) cells.

The combination nearest the paper minimises the sum of both distances, each divided by its mean over the
combinations (so neither unit dominates).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from shepherding.analysis.published import TABLE4_TARGETS, table3_parabola, table4
from shepherding.analysis.thresholds import first_crossing


def table3_distance(runs: pd.DataFrame) -> tuple[float, pd.DataFrame]:
    """(mean relative error, per-(pattern, ratio) table of ours vs paper)."""
    means = runs.groupby(["pattern", "speed_ratio"]).steps.mean().reset_index(name="ours")
    means["paper"] = [table3_parabola(p, x) for p, x in zip(means.pattern, means.speed_ratio, strict=True)]
    means["rel_error"] = (means.ours - means.paper).abs() / means.paper
    return float(means.rel_error.mean()), means


def _on_grid(value, grid: list[float]) -> float:
    if value is None:
        return 0.0
    v = 100.0 if isinstance(value, str) else float(value)  # ">10": every density qualifies
    below = [g for g in grid if g <= v + 1e-9]
    return max(below) if below else 0.0


def table4_distance(pilot: pd.DataFrame) -> tuple[float, pd.DataFrame]:
    """(mean absolute error in percentage points, per-(M, target) table) for one combination's pilot runs."""
    grid = sorted(round(100 * d, 6) for d in pilot.density.unique())
    paper = table4()
    rows = []
    for m, group in pilot.groupby("n_dogs"):
        sr = group.groupby("density").success.mean()
        dens = [round(100 * d, 6) for d in sr.index]
        for target in TABLE4_TARGETS:
            ours = first_crossing(dens, list(sr.values), target)
            rows.append(
                {
                    "n_dogs": int(m),
                    "target": target,
                    "ours": 0.0 if ours is None else ours,
                    "paper": paper[int(m)][target],
                    "paper_on_grid": _on_grid(paper[int(m)][target], grid),
                }
            )
    cells = pd.DataFrame(rows)
    cells["abs_error"] = (cells.ours - cells.paper_on_grid).abs()
    return float(cells.abs_error.mean()), cells


def calibration_table(exp1_by_k: dict[float, pd.DataFrame], pilot: pd.DataFrame) -> pd.DataFrame:
    """One row per (k, density reading, dog repulsion) with both distances and the combined score."""
    t3 = {k: table3_distance(df)[0] for k, df in exp1_by_k.items()}
    rows = []
    keys = ["switches.decay_k", "switches.obstacle_density_reading", "switches.dog_obstacle_repulsion"]
    for (k, reading, repulsion), group in pilot.groupby(keys):
        t4, _ = table4_distance(group)
        rows.append(
            {
                "decay_k": float(k),
                "density_reading": reading,
                "dog_obstacle_repulsion": bool(repulsion),
                "table3_mean_rel_error": t3.get(float(k), np.nan),
                "table4_mean_abs_error_pp": t4,
                "success_rate_pilot": float(group.success.mean()),
            }
        )
    table = pd.DataFrame(rows)
    table["score"] = table.table3_mean_rel_error / table.table3_mean_rel_error.mean() + (
        table.table4_mean_abs_error_pp / max(table.table4_mean_abs_error_pp.mean(), 1e-12)
    )
    table = table.sort_values("score").reset_index(drop=True)
    table["nearest"] = table.index == 0
    return table
