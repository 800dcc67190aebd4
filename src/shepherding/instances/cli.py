"""``shepherding instances find``: the adaptive difficulty finder on the command line (docs/finding-instances.md)."""

from __future__ import annotations

import math
import sys
from typing import TYPE_CHECKING, Any

import click

from shepherding.experiments.definitions import EXPERIMENTS
from shepherding.instances.progress import FindProgress, RoundStart
from shepherding.options import build_scenario, scenario_options

if TYPE_CHECKING:
    from shepherding.instances.find import FindResult

# the grid a brute-force sweep would use, for the runs comparison (the paper's resolution where it has one)
GRID_STEPS = {"density": 0.002, "speed_ratio": 0.05}
# scenario option -> the Scenario field it sets (for --experiment: only the options given override its base)
_OPTION_FIELDS = {"model": "model", "strategy": "strategy", "sheep": "n_sheep", "dogs": "n_dogs",
                  "speed_ratio": "speed_ratio", "density": "density", "max_steps": "max_steps",
                  "dog_start": "dog_start", "profile": "profile"}  # fmt: skip


@click.group()
def instances() -> None:
    """Problem instances: find where a reference strategy succeeds at target rates."""


@instances.command()
@click.option("--axis", required=True, help="The Scenario field to search: density, speed_ratio, n_sheep, n_dogs, "
              "dog.r2, ... (dotted for groups) or a categorical one such as pattern.")  # fmt: skip
@click.option("--lo", type=float, default=None, help="Lower end of a numeric axis.")
@click.option("--hi", type=float, default=None, help="Upper end of a numeric axis.")
@click.option("--value", "values", multiple=True, help="A value of a categorical axis (repeatable; pattern: P1..P6).")
@click.option("--target", "targets", type=float, multiple=True, default=(0.5,), show_default=True,
              help="A success rate to locate, in (0, 1) (repeatable).")  # fmt: skip
@click.option("--seeds-per-point", type=int, default=30, show_default=True, help="Runs per point and round.")
@click.option("--max-runs", type=int, default=None,
              help="Budget (default: 10 x seeds per point; categorical: 3 x values x seeds per point).")  # fmt: skip
@click.option("--width", type=float, default=None,
              help="Stop once every 95% interval is at most this wide (default: 5% of hi - lo, at least 1 on an "
                   "integer axis; categorical: 0.2 in success rate).")  # fmt: skip
@click.option("--out", "out", default=None, type=click.Path(file_okay=False),
              help="Folder for the round stores and found.json; rerun the same command to resume.")  # fmt: skip
@click.option("--workers", type=click.IntRange(min=1), default=None, help="Worker processes (default: all cores).")
@click.option("--dask", default=None, metavar="local|tcp://HOST:PORT", help="Run the rounds on Dask.")
@click.option("--name", default=None, help="Experiment name stem (default find-AXIS); it seeds the runs.")
@click.option("--grid-step", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Resolution of the grid the runs are compared with (default: density 0.002, speed_ratio 0.05, "
                   "else (hi - lo) / 50, at least 1 on an integer axis).")  # fmt: skip
@click.option("--experiment", "experiment_name", type=click.Choice(list(EXPERIMENTS)), default=None,
              help="Start from a paper experiment's base at paper scale (exp2: N=100, ratio 1.5, dogs in the box, "
                   "cap 8000, dispersion off); scenario options given on the command line override it.")  # fmt: skip
@scenario_options
def find(axis, lo, hi, values, targets, seeds_per_point, max_runs, width, out, workers, dask, name, grid_step,
         experiment_name, **scenario_kw) -> None:  # fmt: skip
    """Locate the AXIS values at which the reference's success rate equals each target, with 95% intervals,
    by adaptive rounds of runs near the boundary (not a grid)."""
    from shepherding.instances.find import find_instances

    base = _base(experiment_name, scenario_kw)
    result = find_instances(
        base, axis, targets, lo, hi, seeds_per_point=seeds_per_point, max_runs=max_runs, width=width, out=out,
        workers=workers, dask=dask, progress=_Progress(axis), name=name, values=list(values) or None,
    )  # fmt: skip
    print(report(result, grid_step, out))


def _base(experiment_name: str | None, kw: dict[str, Any]):
    if experiment_name is None:
        return build_scenario(**kw)
    from shepherding.experiments.definitions import experiment
    from shepherding.options import _parse_cells, parse_sets
    from shepherding.scenario import Scenario

    ctx = click.get_current_context()
    given = {k for k in kw if ctx.get_parameter_source(k) == click.core.ParameterSource.COMMANDLINE}
    changes = dict(experiment(experiment_name, "paper").base)
    changes.update({_OPTION_FIELDS[k]: kw[k] for k in given if k in _OPTION_FIELDS})
    if "cells" in given and kw["cells"]:
        changes["pattern"] = _parse_cells(kw["cells"])
    elif "pattern" in given:
        changes["pattern"] = kw["pattern"].upper()
    changes.update(parse_sets(kw["sets"]))
    try:
        return Scenario().replace(**changes)
    except ValueError as e:
        hint = f"'--experiment {experiment_name}' with the options given"
        raise click.BadParameter(str(e), param_hint=hint) from None


class _Progress(FindProgress):
    """A line per round, then the sweep's own bar (or 10-second lines off a terminal) with its ETA, on stderr."""

    def __init__(self, axis: str) -> None:
        self.axis = axis

    def round(self, info: RoundStart) -> None:
        pts = ", ".join(_fmt(p) for p in info.points)
        print(f"round {info.index} ({info.phase}): {self.axis} = {pts}; {info.runs} runs "
              f"({info.used}/{info.budget} used before it)", file=sys.stderr, flush=True)  # fmt: skip

    def start(self, total: int, skipped: int) -> None:
        from shepherding.progress import SweepProgress as _SweepProgress

        _SweepProgress.start(total, skipped)

    def runs(self, done: int, errors: int) -> None:
        from shepherding.progress import SweepProgress as _SweepProgress

        _SweepProgress.current(done, errors)

    def end(self) -> None:
        from shepherding.progress import SweepProgress as _SweepProgress

        _SweepProgress.stop()


def grid_points(result: FindResult, step: float | None) -> tuple[int, float | None]:
    """(points, step) of the brute-force grid the runs are compared with."""
    if result.kind == "categorical":
        return len(result.values or ()), None
    span = result.hi - result.lo
    if step is None:
        step = GRID_STEPS.get(result.axis, span / 50)
        if result.kind == "integer":
            step = max(1.0, float(round(step)))
    return int(math.floor(span / step + 1e-9)) + 1, step


def report(result: FindResult, grid_step: float | None = None, out: str | None = None) -> str:
    """The table of estimates and the comparison with a grid, as printed by ``instances find``."""
    sc = result.base
    dogs = sc.strategy if not sc.strategy_is_native else f"{sc.model} (the model's own)"
    fixed = {
        "n_sheep": f"N={sc.n_sheep}",
        "n_dogs": f"M={sc.n_dogs}",
        "speed_ratio": f"ratio={sc.speed_ratio:g}",
        "pattern": sc.pattern_name,
        "density": f"density={sc.density:g}",
        "max_steps": f"cap={sc.max_steps}",
    }
    fixed.pop(result.axis, None)  # the axis's own value in the base is not part of the instance family
    span = (
        f"in [{_fmt(result.lo)}, {_fmt(result.hi)}]"
        if result.kind != "categorical"
        else f"over {', '.join(map(_fmt, result.values or ()))}"
    )
    lines = [f"instances find: {result.axis} {span}; reference dogs {dogs}; {' '.join(fixed.values())} "
             f"({sc.profile} profile); stopped: {result.stopped}"]  # fmt: skip
    if result.kind == "categorical":
        rows = [("value", "runs", "success", "95% interval")]
        rows += [(_fmt(lv.value), str(lv.runs), f"{lv.rate:.3f}", f"[{lv.low:.3f}, {lv.high:.3f}]")
                 for lv in result.levels]  # fmt: skip
        lines += _table(rows)
        rows = [("target", "nearest value", "its rate's 95% interval", "decided")]
        rows += [(f"{e.target:g}", _fmt(e.value), f"[{e.low:.3f}, {e.high:.3f}]", "yes" if e.converged else "no")
                 for e in result.estimates]  # fmt: skip
        lines += ["", *_table(rows)]
    else:
        head = ("target", "value", "95% interval", "width", "converged")
        integer = result.kind == "integer"
        rows = [(*head, "nearest integers") if integer else head]
        for e in result.estimates:
            interval = f"[{_fmt(e.low, open_='-inf')}, {_fmt(e.high, open_='+inf')}]"
            if e.value is None:
                interval = "open (no fit: the runs do not overlap)"
            elif e.low is None and e.high is None:
                interval = "open (curve too flat)"
            width = _fmt(e.width) if e.width is not None else "-"
            flag = "yes" if e.converged else "no" + ("" if e.bracketed else " (not bracketed)")
            row = (f"{e.target:g}", _fmt(e.value), interval, width, flag)
            rows.append((*row, ", ".join(map(str, e.nearest or ()))) if integer else row)
        lines += _table(rows)
    points, step = grid_points(result, grid_step)
    grid = result.grid_runs(points)
    where = f"a grid over [{_fmt(result.lo)}, {_fmt(result.hi)}] at step {_fmt(step)} ({points} points)"
    if result.kind == "categorical":
        where = f"every one of the {points} values"
    lines.append(
        f"runs used: {result.n_runs} in {result.n_rounds} rounds ({result.new_runs} this session); {where} at the "
        f"same {result.seeds_per_point} seeds per point: {grid} runs ({result.n_runs}/{grid} = "
        f"{100 * result.n_runs / grid:.1f}%)"
    )
    if out is not None:
        lines.append(f"stored in {out} (found.json, round-NN/)")
    return "\n".join(lines)


def _table(rows: list[tuple[str, ...]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]


def _fmt(v: Any, open_: str = "-") -> str:
    if v is None:
        return open_
    if isinstance(v, float):
        return f"{v:.5g}"
    return str(v)
