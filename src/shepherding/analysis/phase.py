"""The phase transition of Exp 2 (paper §V-C, Fig. 9a): per number of dogs, a two-segment piecewise-linear
fit of mean completion time (failures at the cap) against obstacle density, its breakpoint with a bootstrap
interval, and the density at which the success rate first drops below 90%."""

from __future__ import annotations

import numpy as np
import pandas as pd

from shepherding.analysis.fits import two_segment_with_interval


def first_below(densities, rates, level: float = 0.9) -> float | None:
    """The smallest density whose success rate is below ``level`` (None if none is)."""
    for d, sr in sorted(zip(densities, rates, strict=True)):
        if sr < level - 1e-12:
            return float(d)
    return None


def phase_transition(runs: pd.DataFrame, n_boot: int = 200, seed: int = 0) -> pd.DataFrame:
    """One row per n_dogs (densities in percent): breakpoint [bp_lo, bp_hi], intercept, left/right slopes (steps per
    percentage point), fit RMSE, first density with SR < 90%, and the last density whose mean completion
    time stays within 2000 steps while every smaller density does too (Fig. 9a's text)."""
    rows = []
    for m, g in runs.groupby("n_dogs", sort=True):
        g = g.assign(density_pct=(100 * g.density).round(6))
        if g.density_pct.nunique() < 4:
            continue
        fit, lo, hi = two_segment_with_interval(g, x="density_pct", y="steps", n_boot=n_boot, seed=seed)
        sr = g.groupby("density_pct").success.mean()
        mean_t = g.groupby("density_pct").steps.mean()
        within = None
        for d, t in mean_t.sort_index().items():
            if t > 2000:
                break
            within = float(d)
        below = first_below(list(sr.index), list(sr.values))
        rows.append(
            {
                "n_dogs": int(m),
                "breakpoint": fit.breakpoint,
                "bp_lo": lo,
                "bp_hi": hi,
                "intercept": fit.intercept,
                "left_slope": fit.left_slope,
                "right_slope": fit.right_slope,
                "rmse": fit.rmse,
                "sr_below_90_from": np.nan if below is None else below,
                "mean_le_2000_up_to": np.nan if within is None else within,
            }
        )
    return pd.DataFrame(rows)
