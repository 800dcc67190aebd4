"""``shepherding suite ...``: build a suite, run strategies on it, report, list and show suites (docs/suite.md)."""

from __future__ import annotations

import os
import sys

import click


@click.group(name="suite")
def suite() -> None:
    """Versioned suites of problem instances, and evaluating strategies on them (docs/suite.md)."""


@suite.command("build")
@click.argument("name")
@click.option("--definition", "definition", default=None, type=click.Path(dir_okay=False),
              help="A suite definition file (default: the built-in definition NAME).")  # fmt: skip
@click.option("--out", "out", default=None, type=click.Path(file_okay=False),
              help="Build folder: find/ and measure/ stores and NAME.toml (default: suite-build/NAME).")  # fmt: skip
@click.option("--workers", type=click.IntRange(min=1), default=None, help="Worker processes (default: all cores).")
def build_command(name, definition, out, workers) -> None:
    """Build suite NAME from its definition: find each tier's instances, measure the reference; resumable."""
    from shepherding.suite.build import build_suite, load_definition
    from shepherding.suite.format import SuiteError

    d = load_definition(definition if definition else name)
    if d.name != name:
        raise SuiteError(f"{definition or name}: key 'suite.name': the definition builds {d.name!r}, not {name!r}")
    out = out or os.path.join("suite-build", name)
    built = build_suite(definition or name, out=out, workers=workers,
                        progress=lambda line: print(f"build: {line}", file=sys.stderr, flush=True))  # fmt: skip
    path = os.path.join(out, f"{built.name}.toml")
    print(f"{built.name} v{built.version}: {len(built.tasks)} tasks written to {path}")


@suite.command("run")
@click.argument("suite_name", metavar="SUITE")
@click.option("--strategy", "strategies", multiple=True,
              help="A strategy to evaluate (a name or path/file.py:Name); repeatable.")  # fmt: skip
@click.option("--policy", "policies", multiple=True, metavar="NAME=SOURCE",
              help="A policy to evaluate: NAME=model.zip (Stable-Baselines3 PPO) or NAME=path/file.py:function "
                   "(observations -> actions); repeatable (docs/suite.md#policies).")  # fmt: skip
@click.option("--observation", type=click.Choice(["features", "positions", "grid"]), default="features",
              show_default=True, help="The policies' observation kind (as trained).")  # fmt: skip
@click.option("--action", type=click.Choice(["velocity", "target", "waypoint"]), default="velocity", show_default=True,
              help="The policies' action kind (as trained).")  # fmt: skip
@click.option("--action-repeat", type=click.IntRange(1, 1000), default=1, show_default=True,
              help="Steps per policy decision (as trained).")  # fmt: skip
@click.option("--out", "out", required=True, type=click.Path(file_okay=False), help="Output folder of the run.")
@click.option("--workers", type=click.IntRange(min=1), default=None, help="Worker processes (default: all cores).")
@click.option("--dask", default=None, metavar="local|tcp://HOST:PORT", help="Run the sweeps on Dask.")
def run_command(suite_name, strategies, policies, observation, action, action_repeat, out, workers, dask) -> None:
    """Evaluate each strategy on every task of SUITE (a built-in name or a file), on the evaluation seeds; one
    resumable store per strategy under OUT."""
    from shepherding.progress import SweepProgress as _SweepProgress
    from shepherding.suite.policies import parse_policy
    from shepherding.suite.run import plan_suite_run, run_suite

    specs = [parse_policy(p, observation, action, action_repeat) for p in policies]
    plan = plan_suite_run(suite_name, strategies, out, specs)  # every check before anything is written
    for line in plan.notes:
        print(line, file=sys.stderr)

    def announce(s) -> None:
        print(f"{s.given}: {len(s.tasks)} tasks x {plan.suite.evaluation_runs} runs -> {os.path.join(out, s.slug)}",
              file=sys.stderr)  # fmt: skip

    def done(s, summary) -> None:
        _SweepProgress.stop()
        print(f"{s.given}: {summary.skipped + summary.done}/{summary.total} runs stored ({summary.done} this session "
              f"in {summary.wall_time:.1f} s, {summary.errors} errors)", file=sys.stderr)  # fmt: skip

    run_suite(plan.suite, strategies, out, workers=workers, dask=dask, progress=_SweepProgress.current,
              on_start=_SweepProgress.start, on_strategy=announce, on_done=done, plan=plan)  # fmt: skip
    n = len(plan.strategies) + len(plan.policies)
    print(f"{plan.suite.name} v{plan.suite.version}: {n} strategies and policies evaluated in {out}; "
          f"`shepherding suite report {out}` writes the leaderboard")  # fmt: skip


@suite.command("report")
@click.argument("folder", type=click.Path(file_okay=False))
@click.option("--html", "html", default=None, type=click.Path(dir_okay=False),
              help="Write the page here (default: inside FOLDER).")  # fmt: skip
def report_command(folder, html) -> None:
    """The leaderboard of a suite run (FOLDER: the --out of `suite run`): writes the page, and prints the ranking
    and the reference's calibration (each task's target, its rate on the evaluation seeds and its stated interval)."""
    from rich.console import Console
    from rich.table import Table

    from shepherding.suite.report import calibration_table, ranking, read_suite_run, task_table, write_suite_report

    run = read_suite_run(folder)  # once, for the page and the tables printed here
    path = write_suite_report(run, html=html, progress=lambda line: print(line, file=sys.stderr))
    console = Console(width=max(Console().width, 100))
    rank = ranking(run, task_table(run))
    t = Table(title=f"{run.suite.name} v{run.suite.version}: ranking")
    for col in ("rank", "strategy", "mean success", "tasks run", "tasks won", "mean steps", "errors"):
        t.add_column(col, justify="left" if col == "strategy" else "right")
    for r in rank.itertuples(index=False):
        t.add_row(str(r.rank), r.strategy, f"{r.mean_success:.3f}", f"{r.tasks_run}/{r.tasks}", str(r.tasks_won),
                  f"{r.mean_steps:.0f}", str(r.errors))  # fmt: skip
    console.print(t)
    cal = calibration_table(run)
    if cal.runs.sum():
        t = Table(title=f"calibration: {run.suite.reference} on the evaluation seeds")
        for col in ("task", "tier", "target", "measured", "runs", "stated interval", "within"):
            t.add_column(col, justify="left" if col in ("task", "tier") else "right")
        for r in cal.itertuples(index=False):
            within = "-" if r.within is None else ("yes" if r.within else "NO")
            t.add_row(r.task, r.tier, f"{r.target:g}", f"{r.measured:.2f}" if r.runs else "-", str(r.runs),
                      f"[{r.interval_lo:.2f}, {r.interval_hi:.2f}]", within)  # fmt: skip
        console.print(t)
        checked = cal.within.dropna()
        print(f"{int(checked.sum())} of {len(checked)} tasks lie within their stated interval")
    print(f"report: {path}")


@suite.command("list")
def list_command() -> None:
    """The built-in suites, and the definitions they are built from."""
    from shepherding.suite.format import builtin_definitions, builtin_suites, load_suite

    built = builtin_suites()
    print("suites (shepherding suite run NAME ...):")
    for name in built:
        s = load_suite(name)
        print(f"  {name:<18} v{s.version}, {len(s.tasks)} tasks: {s.description}")
    if not built:
        print("  (none built yet)")
    print("definitions (shepherding suite build NAME):")
    for name in builtin_definitions():
        print(f"  {name}{'' if name in built else '  (not built yet)'}")


@suite.command("show")
@click.argument("suite_name", metavar="SUITE")
def show_command(suite_name) -> None:
    """The tasks of SUITE: tier, family, target, axis value and the reference's measured success."""
    from rich.console import Console
    from rich.table import Table

    from shepherding.suite.format import load_suite

    s = load_suite(suite_name)
    table = Table(title=f"{s.name} v{s.version}: {s.description}",
                  caption=f"reference {s.reference}; {s.evaluation_runs} evaluation runs per task")  # fmt: skip
    for col in ("task", "tier", "family", "target", "axis", "value", "reference", "interval"):
        table.add_column(col, justify="right" if col in ("target", "value", "reference") else "left")
    for t in s.tasks:
        r = t.reference
        ref = "" if r is None else f"{r.success:.0%} of {r.runs}"
        interval = "" if r is None else f"[{r.interval[0]:.2f}, {r.interval[1]:.2f}]"
        table.add_row(t.name, t.tier, t.family, f"{t.target:g}", t.axis, f"{t.value}", ref, interval)
    console = Console()
    (console if console.is_terminal else Console(width=200)).print(table)  # piped: every column whole
