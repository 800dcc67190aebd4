"""The calibration study's report: CSV tables, a figure and a Markdown summary."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from shepherding.analysis.calibration import calibration_table, table3_distance, table4_distance
from shepherding.experiments.store import Store
from shepherding.profiles import PROFILES, PURPOSE


def _md(df: pd.DataFrame, floatfmt: str = ".3f") -> str:
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(index=False):
        cells = [format(v, floatfmt) if isinstance(v, float) else str(v) for v in row]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_report(folder: str | Path) -> Path:
    """Read the study's stores under ``folder`` and write ``folder/report/`` (returns calibration.md)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    out = folder / "report"
    out.mkdir(exist_ok=True)
    exp1 = {name: Store(folder / f"exp1-{name}").read() for name in PROFILES}
    exp1_k2 = Store(folder / "exp1-paper-k2").read()
    pilot = Store(folder / "pilot").read()

    profiles = []
    for name, df in exp1.items():
        mre, per_point = table3_distance(df)
        per_point.to_csv(out / f"table3_points_{name}.csv", index=False)
        profiles.append({"profile": name, "purpose": PURPOSE[name], "table3_mean_rel_error": mre,
                         "success_rate": float(df.success.mean()), "runs": len(df)})  # fmt: skip
    profiles_df = pd.DataFrame(profiles)
    profiles_df.to_csv(out / "profiles_table3.csv", index=False)

    table = calibration_table({1.0: exp1["paper"], 2.0: exp1_k2}, pilot)
    table.to_csv(out / "calibration.csv", index=False)
    keys = ["switches.decay_k", "switches.obstacle_density_reading", "switches.dog_obstacle_repulsion"]
    cells = []
    for combo, group in pilot.groupby(keys):
        _, c = table4_distance(group)
        c.insert(0, "decay_k", combo[0])
        c.insert(1, "density_reading", combo[1])
        c.insert(2, "dog_obstacle_repulsion", combo[2])
        cells.append(c)
    pd.concat(cells).to_csv(out / "table4_pilot_cells.csv", index=False)
    rates = pilot.groupby([*keys, "n_dogs", "density"]).success.mean().unstack("density")
    rates.to_csv(out / "pilot_success_rates.csv")

    labels = [f"k={r.decay_k:g}\n{r.density_reading}\nrepel={'on' if r.dog_obstacle_repulsion else 'off'}"
              for r in table.itertuples()]  # fmt: skip
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    axes[0].bar(range(len(table)), 100 * table.table3_mean_rel_error, color="tab:blue")
    axes[0].set_ylabel("Table 3: mean relative error (%)")
    axes[1].bar(range(len(table)), table.table4_mean_abs_error_pp, color="tab:orange")
    axes[1].set_ylabel("Table 4: mean abs. error (density points, %)")
    for ax in axes:
        ax.set_xticks(range(len(table)), labels, fontsize=7)
    axes[0].set_title("Distance to the paper, by combination (left: nearest)")
    fig.tight_layout()
    fig.savefig(out / "calibration.png", dpi=120)
    fig.savefig(out / "calibration.svg")
    plt.close(fig)

    best = table.iloc[0]
    text = [
        "# Calibration study",
        "",
        "Exp 1 at the scale of the stores under each profile, and an Exp 2 pilot (M in {1, 5, 10}, density in",
        "{1, 3, 5, 7}%, P1) for each combination of k, density reading and dog repulsion by obstacles.",
        "",
        "## Table 3 distance per profile (Exp 1)",
        "",
        _md(profiles_df),
        "",
        "## Combinations (k, density reading, dog repulsion), nearest first",
        "",
        _md(table),
        "",
        f"**Nearest the paper:** k = {best.decay_k:g}, density read as `{best.density_reading}`, dogs "
        f"{'repelled' if best.dog_obstacle_repulsion else 'not repelled'} by obstacles "
        f"(Table 3 error {100 * best.table3_mean_rel_error:.1f}%, "
        f"Table 4 error {best.table4_mean_abs_error_pp:.2f} points).",
        "",
        "## Pilot success rates (rows: k, reading, repulsion, M; columns: density)",
        "",
        _md(rates.reset_index(), ".2f"),
        "",
        "Files: calibration.csv, profiles_table3.csv, table3_points_*.csv, table4_pilot_cells.csv,",
        "pilot_success_rates.csv, calibration.png/svg.",
    ]
    md = out / "calibration.md"
    md.write_text("\n".join(text) + "\n")
    return md
