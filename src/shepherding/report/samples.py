"""Sample runs drawn in the report (Fig. 7 footprints and the replays): chosen from a store's own plan and
re-simulated exactly from their seeds, with their trajectories cached beside the report."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from shepherding.experiments.spec import RunSpec
from shepherding.experiments.store import Store
from shepherding.results import Trajectory

EXP1_RATIOS = (1.0, 2.0, 3.0)


def pick_exp1(store: Store, ratios: Sequence[float] = EXP1_RATIOS) -> list[RunSpec]:
    """Replicate 0 of each pattern at the stored ratios nearest to ``ratios`` (patterns in rows)."""
    runs = [r for r in store.experiment().runs() if r.replicate == 0]
    stored = sorted({r.scenario.speed_ratio for r in runs})
    chosen = sorted({min(stored, key=lambda s: abs(s - x)) for x in ratios})
    out = [r for r in runs if r.scenario.speed_ratio in chosen]
    return sorted(out, key=lambda r: (r.scenario.pattern_name, r.scenario.speed_ratio))


def pick_exp2(store: Store) -> list[RunSpec]:
    """Replicate 0 of P1 with the most dogs at a middle density (where dogs and obstacles interact)."""
    runs = [r for r in store.experiment().runs() if r.replicate == 0 and r.scenario.pattern_name == "P1"]
    if not runs:
        return []
    m = max(r.scenario.n_dogs for r in runs)
    dens = sorted({r.scenario.density for r in runs})
    mid = dens[len(dens) // 2]
    return [r for r in runs if r.scenario.n_dogs == m and r.scenario.density == mid][:1]


def label(run: RunSpec) -> str:
    sc = run.scenario
    text = f"{sc.pattern_name} x={sc.speed_ratio:g}"
    if sc.n_dogs > 1 or sc.density > 0:
        text += f" M={sc.n_dogs} rho={100 * sc.density:g}%"
    return text


def trajectories(runs: Sequence[RunSpec], cache: Path) -> list[Trajectory]:
    """The recorded trajectory of each run, simulated once and then read from ``cache``."""
    from shepherding.simulate import simulate

    cache.mkdir(parents=True, exist_ok=True)
    out = []
    for r in runs:  # one at a time: recording buffers are sized by the cap
        path = cache / f"{r.run_id[:16]}.npz"
        if path.exists():
            out.append(Trajectory.load(path))
        else:
            tr = simulate(r.scenario, [r.seed], record=True).trajectories[0]
            tr.save(path)
            out.append(tr)
    return out
