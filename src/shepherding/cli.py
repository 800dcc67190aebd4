"""Command-line interface: ``shepherding run ...``. The CLI only parses options and calls the API."""

from __future__ import annotations

import json
import os
import sys
import threading
import time

import click

from shepherding.experiments.interrupt import SweepInterrupted
from shepherding.instances.cli import instances
from shepherding.limits import MAX_SEED, MAX_SEEDS, MAX_THREADS
from shepherding.options import OPTION_OF_FIELD, SET_OPTION, build_scenario, parse_sets, scenario_options
from shepherding.profiles import PROFILES
from shepherding.progress import Eta as _Eta
from shepherding.progress import SweepProgress as _SweepProgress
from shepherding.results import json_safe
from shepherding.suite.cli import suite
from shepherding.viz.cli import animate


@click.group(
    name="shepherding",
    context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 110},
)
@click.version_option(package_name="shepherding", message="%(version)s")
def app() -> None:
    """Reactive swarm shepherding (El-Fiqi et al. 2020; Strömbom et al. 2014)."""


@app.command()
@scenario_options
@click.option("--seeds", type=click.IntRange(1, MAX_SEEDS), default=30, show_default=True, help="Run seeds 0..K-1.")
@click.option("--seed", type=click.IntRange(0, MAX_SEED), default=None, help="Run this single seed instead.")
@click.option("--dtype", type=click.Choice(["float64", "float32"]), default="float64", show_default=True,
              help="Kernel floating-point precision: float32 is about 20% faster, but its runs are not identical "
                   "to float64's (stores and the paper's numbers use float64).")  # fmt: skip
@click.option(
    "--threads", type=click.IntRange(1, MAX_THREADS), default=None, help="Kernel threads (default: all cores)."
)
@click.option("--json", "as_json", is_flag=True, help="One JSON object per run on stdout (NaN written as null).")
@click.option(
    "--no-limits", is_flag=True,
    help="Lift the work limits (N, M, obstacles, step cap, number of seeds; see docs/limits.md).",
)  # fmt: skip
def run(seeds, seed, dtype, threads, as_json, no_limits, **scenario_kw) -> None:
    """Simulate one scenario over a range of seeds and summarise the runs."""
    from shepherding.limits import LimitError, check_buffers, check_scenario, check_work

    scenario = build_scenario(**scenario_kw)
    if not no_limits:  # before compiling or allocating anything
        try:
            check_scenario(scenario, hint="--no-limits")
            check_work("seeds", 1 if seed is not None else seeds, hint="--no-limits")
            check_buffers([scenario] * (1 if seed is not None else seeds), hint="--no-limits")
        except LimitError as e:
            name = str(e).split("=", 1)[0]
            hint = {"seeds": "'--seeds'", "n_obstacles": "'--density'"}.get(name) or OPTION_OF_FIELD.get(
                name, "'--max-steps' / '--seeds'"
            )
            raise click.BadParameter(str(e), param_hint=hint) from None
    seed_list = [seed] if seed is not None else list(range(seeds))
    results = _run_with_progress(scenario, seed_list, dtype, threads, quiet=as_json)
    if as_json:
        for row in results.records():
            print(json.dumps(json_safe(row), allow_nan=False))
        return
    _print_summary(scenario, results)


@app.command()
@click.argument("experiment_name", metavar="EXPERIMENT|FILE.toml")
@click.option(
    "--scale",
    type=click.Choice(["quick", "paper"]),
    default="paper",
    show_default=True,
    help="For exp0/exp1/exp2: the paper's full design or a quick version of it.",
)
@click.option(
    "--out", "out", required=True, type=click.Path(file_okay=False), help="Output folder (the results store)."
)
@click.option("--workers", type=click.IntRange(min=1), default=None, help="Worker processes (default: all cores).")
@click.option(
    "--dask",
    default=None,
    metavar="local|tcp://HOST:PORT",
    help="Run on a Dask LocalCluster ('local') or an existing scheduler.",
)
@click.option("--chunk-size", type=click.IntRange(min=1), default=None, help="Runs per chunk (default: automatic).")
@click.option(
    "--profile",
    type=click.Choice(list(PROFILES)),
    default=None,
    help="Reading of the paper (default: the experiment's own, else paper).",
)
@SET_OPTION
def sweep(experiment_name, scale, out, workers, dask, chunk_size, profile, sets) -> None:
    """Run an experiment (exp0, exp1, exp2 or a TOML file) into a resumable results store."""
    from shepherding.experiments.definitions import with_settings
    from shepherding.experiments.sweep import run_sweep

    spec = load_experiment(experiment_name, scale)
    extra = {**({"profile": profile} if profile else {}), **parse_sets(sets)}
    if extra:
        spec = with_settings(spec, extra)
        spec.validate(experiment_name)
    named = not (experiment_name.endswith(".toml") or os.path.exists(experiment_name))
    summary = run_sweep(spec, out, workers=workers, dask=dask, chunk_size=chunk_size, scale=scale if named else None,
                        progress=_SweepProgress.current, on_start=_SweepProgress.start)  # fmt: skip
    _SweepProgress.stop()
    print(
        f"{spec.name}: {summary.skipped + summary.done}/{summary.total} runs stored in {out} "
        f"({summary.done} this session in {summary.wall_time:.1f} s, {summary.skipped} already there, "
        f"{summary.errors} errors)"
    )


def load_experiment(name: str, scale: str):
    from shepherding.experiments import experiment, load_toml

    if name.endswith(".toml") or os.path.exists(name):
        return load_toml(name)
    return experiment(name, scale)


@app.command()
@click.option(
    "--scale",
    type=click.Choice(["quick", "paper"]),
    default="quick",
    show_default=True,
    help="quick: every axis with fewer values and seeds (minutes); paper: the full design (hours).",
)
@click.option(
    "--out",
    "out",
    required=True,
    type=click.Path(file_okay=False),
    help="Output folder: one store per experiment and the report.",
)
@click.option(
    "--profile",
    type=click.Choice(list(PROFILES)),
    default=None,
    help="Reading of the paper (default: paper, the published results).",
)
@click.option(
    "--only",
    "only",
    multiple=True,
    type=click.Choice(["exp0", "exp1", "exp2"]),
    help="Run only these experiments (repeatable); the report shows whatever stores exist.",
)
@click.option("--workers", type=click.IntRange(min=1), default=None, help="Worker processes (default: all cores).")
@click.option("--dask", default=None, metavar="local|tcp://HOST:PORT", help="Run the sweeps on Dask.")
@click.option("--no-replays", is_flag=True, help="Leave the interactive replays of the sample runs out.")
def reproduce(scale, out, profile, only, workers, dask, no_replays) -> None:
    """The paper's three experiments and the report beside the published numbers; resumable."""
    from shepherding.reproduce import reproduce as run_all

    started = time.perf_counter()

    def announce(name: str, n: int) -> None:
        print(f"{name}: {n} runs -> {os.path.join(out, name)}", file=sys.stderr)

    def done(name: str, summary) -> None:
        _SweepProgress.stop()
        stored = summary.skipped + summary.done
        this = f"{summary.done} this session in {summary.wall_time:.1f} s, {summary.errors} errors"
        print(f"{name}: {stored}/{summary.total} runs stored ({this})", file=sys.stderr)

    index = run_all(out, scale=scale, profile=profile, experiments=tuple(only) or ("exp0", "exp1", "exp2"),
                    workers=workers, dask=dask, replays=not no_replays, on_experiment=announce,
                    progress=_SweepProgress.current, on_start=_SweepProgress.start, on_done=done)  # fmt: skip
    _print_report_summary(index)
    print(f"done in {time.perf_counter() - started:.0f} s", file=sys.stderr)


@app.command()
@click.argument("folder", type=click.Path(exists=True, file_okay=False))
@click.option("--no-replays", is_flag=True, help="Leave the interactive replays of the sample runs out.")
@click.option("--out", "out", default=None, type=click.Path(file_okay=False),
              help="Write the report here instead of FOLDER/report (e.g. when FOLDER is read-only).")  # fmt: skip
def report(folder, no_replays, out) -> None:
    """Write FOLDER/report/index.html from the exp0/exp1/exp2 stores under FOLDER."""
    from shepherding.report.paper import write_report

    index = write_report(folder, replays=not no_replays, out=out,
                         progress=lambda s: print(f"report: {s}", file=sys.stderr))  # fmt: skip
    _print_report_summary(index)


def _print_report_summary(index) -> None:
    import json

    summary = json.loads((index.parent / "summary.json").read_text())
    c = summary["claims"]
    print(f"report: {index}")
    print(f"claims: {c['holds']} hold, {c['fails']} do not hold, {c['unchecked']} cannot be checked; "
          f"{len(summary['figures'])} figures, {len(summary['tables'])} tables")  # fmt: skip


@app.command()
@click.option("--out", "out", required=True, type=click.Path(file_okay=False), help="Output folder of the study.")
@click.option("--seeds", type=click.IntRange(min=1), default=10, show_default=True, help="Pilot seeds per cell.")
@click.option("--exp1-scale", type=click.Choice(["quick", "paper"]), default="paper", show_default=True)
@click.option("--workers", type=click.IntRange(min=1), default=None, help="Worker processes (default: all cores).")
def calibrate(out, seeds, exp1_scale, workers) -> None:
    """The calibration study of docs/model.md#profiles: Exp 1 under each profile and an Exp 2 pilot; resumable."""
    from shepherding.experiments.calibration import calibration_specs
    from shepherding.experiments.sweep import run_sweep
    from shepherding.report.calibration import write_report

    for folder, spec in calibration_specs(seeds, exp1_scale).items():
        print(f"{folder}: {spec.n_runs} runs", file=sys.stderr)
        run_sweep(spec, os.path.join(out, folder), workers=workers, scale=exp1_scale if folder != "pilot" else None,
                  progress=_SweepProgress.current, on_start=_SweepProgress.start)  # fmt: skip
        _SweepProgress.stop()
    md = write_report(out)
    print(md.read_text())


@app.command()
@click.argument("folder", type=click.Path(exists=True, file_okay=False))
@click.option("--repair", is_flag=True, help="Move bad shards to FOLDER/_quarantine/; a sweep redoes their runs.")
def status(folder, repair) -> None:
    """Progress of a results store: done/total, failures, errors, bad shards and an ETA. Reads only (unless
    --repair), so it works on a read-only store and beside a running sweep."""
    from shepherding.experiments.status import repair_store, store_status

    if repair:
        for line in repair_store(folder):
            print(line, file=sys.stderr)
    print(store_status(folder))


@app.command()
@click.argument("folder", type=click.Path(exists=True, file_okay=False))
@click.option("--rows", "rows", type=click.IntRange(1, 10_000_000), default=100_000, show_default=True,
              help="Runs per shard after compaction.")  # fmt: skip
@click.option("--level", type=click.IntRange(1, 22), default=9, show_default=True, help="zstd compression level.")
def compact(folder, rows, level) -> None:
    """Rewrite a store's many small shards as a few large zstd ones (same rows, same values), e.g. to commit or
    ship it; crash-safe, and refused while a sweep holds the store."""
    from shepherding.experiments.store import Store

    store = Store(folder)
    store.manifest()  # a store, not just any folder
    with store.locked():
        done = store.compact(rows_per_shard=rows, level=level)
    print(f"{store.folder}: {done}")


def _run_with_progress(scenario, seeds: list[int], dtype: str, threads: int | None, quiet: bool):
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from shepherding.results import Results
    from shepherding.simulate import simulate

    console = Console(stderr=True)
    chunk = max(8, min(256, len(seeds) // 10 or 8))
    parts = []
    columns = [
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("ETA {task.fields[eta]}"),
    ]
    eta = _Eta()
    lines = _StepLines(len(seeds), quiet=quiet or console.is_terminal)
    with Progress(*columns, console=console, disable=quiet or not console.is_terminal, transient=True) as bar:
        task = bar.add_task("runs", total=len(seeds), eta="?")
        compiling = lambda: bar.update(task, eta="compiling")  # noqa: E731
        eta.prepare(console, dtype, quiet=quiet, on_compile=compiling, scenarios=[scenario])
        bar.update(task, eta=eta.text(0, len(seeds)))
        for start in range(0, len(seeds), chunk):
            idx = list(range(start, min(start + chunk, len(seeds))))

            def steps(t: int, cap: int, going: int) -> None:
                # a long episode: the step reached, so the bar moves while the kernel runs
                bar.update(task, description=f"runs (step {t:,}/{cap:,}, {going} going)")
                lines(t, cap, going)

            lines.batch(start)

            res = simulate(scenario, [seeds[i] for i in idx], dtype=dtype, threads=threads, allow_large=True,
                           progress=steps)  # fmt: skip
            parts.append((idx, res))
            done = idx[-1] + 1
            bar.update(task, description="runs", completed=done, eta=eta.text(done, len(seeds) - done))
    return Results.merge(parts, len(seeds))


class _StepLines:
    """Off a terminal, a progress line on stderr while long runs go: the first after FIRST seconds, then one
    every EVERY seconds, with the step reached and the time left if every run went on to its cap."""

    FIRST = 2.0
    EVERY = 10.0

    def __init__(self, total: int, quiet: bool) -> None:
        self.total, self.quiet, self.started = total, quiet, time.perf_counter()
        self.next = self.FIRST
        self.batch_start, self.done = self.started, 0

    def batch(self, done: int) -> None:
        """A batch of runs starts, after ``done`` runs."""
        self.batch_start, self.done = time.perf_counter(), done

    def __call__(self, t: int, cap: int, going: int) -> None:
        from shepherding.experiments.sweep import eta_text

        now = time.perf_counter()
        if self.quiet or now - self.started < self.next:
            return
        self.next = now - self.started + self.EVERY
        rate = t / (now - self.batch_start) if now > self.batch_start else 0.0
        left = eta_text((cap - t) / rate) if rate > 0 and going else "?"
        print(f"runs {self.done}/{self.total} done; step {t:,}/{cap:,} with {going} still going; "
              f"at most {left} left in this batch", file=sys.stderr, flush=True)  # fmt: skip


def _print_summary(scenario, results) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    df = results.to_pandas()
    dogs = "" if scenario.strategy_is_native else f" flock, {scenario.dog_strategy.name} dogs"
    title = (
        f"{scenario.model}{dogs} ({scenario.profile} profile)  N={scenario.n_sheep}  M={scenario.n_dogs}  "
        f"ratio={scenario.speed_ratio:g}  "
        f"{scenario.pattern_name}  density={scenario.density:g} ({scenario.n_obstacles} obstacles)  "
        f"cap={scenario.max_steps}"
    )
    # collect/drive are dog-steps: with several dogs they are sums, and the table says so
    many = scenario.n_dogs > 1
    collect, drive = ("collect Σ", "drive Σ") if many else ("collect", "drive")
    caption = (
        f"{collect} / {drive}: steps spent collecting / driving, summed over the {scenario.n_dogs} dogs "
        "(per dog: --json)"
        if many
        else "collect / drive: steps the dog spent collecting / driving"
    )
    table = Table(title=title, caption=caption)
    for col in ("seed", "success", "steps", "in goal", collect, drive, "dispersion"):
        table.add_column(col, justify="right")
    if len(df) <= 40:
        for row in df.itertuples():
            table.add_row(
                str(row.seed), "yes" if row.success else "no", str(row.steps), f"{row.fraction_in_goal:.0%}",
                str(row.collect_steps), str(row.drive_steps), f"{row.dispersion_mean:.2f}",
            )  # fmt: skip
    console.print(table)
    console.print(
        f"runs {len(df)}   success rate {df.success.mean():.0%}   mean steps (failures at cap) {df.steps.mean():.1f}   "
        f"median {df.steps.median():.0f}   mean in goal {df.fraction_in_goal.mean():.0%}"
    )
    errors = df.error.dropna()
    if len(errors):
        console.print(f"[red]{len(errors)} runs are errors, not outcomes[/red]: {errors.iloc[0]} (seed "
                      f"{df.seed[errors.index[0]]}); check the parameters")  # fmt: skip
        raise click.ClickException(
            f"{len(errors)} of {len(df)} runs are errors, not outcomes: {errors.iloc[0]} (seed "
            f"{df.seed[errors.index[0]]})"
        )


@app.command()
def strategies() -> None:
    """List the dog strategies known by name (built-in, registered, installed), and the models."""
    from shepherding.registry import MODELS, available

    print("models (a flock and its own dogs; --model):")
    for name, m in MODELS.items():
        print(f"  {name:<18} {m.description} (dogs: {m.strategy.name})")
    print("strategies (--strategy NAME, or --strategy path/to/file.py:Name):")
    for name, text in available().items():
        print(f"  {name:<18} {text}")


@app.command()
@scenario_options
@click.option("--seed", type=click.IntRange(0, MAX_SEED), default=0, show_default=True, help="Each new tab's seed.")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to listen on. The default serves this machine only; 0.0.0.0 lets other machines in "
                   "(the server has no authentication).")  # fmt: skip
@click.option("--port", type=click.IntRange(0, 65535), default=8765, show_default=True,
              help="TCP port (0: any free one).")  # fmt: skip
@click.option("--no-browser", is_flag=True, help="Do not open the page in a browser.")
def serve(seed, host, port, no_browser, **scenario_kw) -> None:
    """The live simulator: a web page that runs the model on this machine while you change it (speed ratio,
    weights, switches, obstacles, the goal), take over a dog, and plot the run as it goes (docs/serve.md).

    The scenario options set each new tab's start; everything can be changed on the page.
    """
    try:
        from shepherding.serve.server import serve as run_server
    except ImportError as e:
        raise click.ClickException(
            f"the live simulator needs the web stack ({e.name} is missing): pip install 'shepherding[serve]' "
            "(in a clone: pip install '.[serve]')"
        ) from None
    scenario = build_scenario(**scenario_kw)
    run_server(scenario, seed, host=host, port=port, open_browser=not no_browser)


app.add_command(animate)
app.add_command(instances)  # docs/finding-instances.md
app.add_command(suite)  # docs/suite.md


def main(argv: list[str] | None = None) -> int:
    """Entry point: errors become one line on stderr and a non-zero exit, never a traceback."""
    args = sys.argv[1:] if argv is None else list(argv)
    try:
        app.main(args=args or ["--help"], prog_name="shepherding", standalone_mode=False)
    except click.exceptions.Exit as e:
        return e.exit_code
    except click.exceptions.Abort:
        print("shepherding: aborted", file=sys.stderr)
        return 130
    except click.ClickException as e:
        print(f"shepherding: error: {e.format_message()}", file=sys.stderr)
        return 2
    except ValueError as e:  # includes invalid experiment files and store conflicts
        _SweepProgress.stop()
        print(f"shepherding: error: {e}", file=sys.stderr)
        return 2
    except SweepInterrupted as e:  # Ctrl-C or SIGTERM during a sweep: finished chunks are stored
        _SweepProgress.stop()
        print(f"shepherding: {e}", file=sys.stderr)
        if argv is None:  # the process's own command line: never end a caller's process (tests, notebooks)
            _exit_now_if_a_thread_hangs(e.exit_code)
        return e.exit_code
    except KeyboardInterrupt:
        print("shepherding: interrupted", file=sys.stderr)
        return 130
    return 0


def _exit_now_if_a_thread_hangs(code: int) -> None:
    """End the process at once if a thread other than the main one, or a child process, is still running after a
    sweep stopped by a signal. Every finished run is stored by then and the message is out, but interpreter exit
    waits for every such thread and child: a process pool's manager thread can stay blocked on a worker killed
    in the middle of a message, and the process would hang instead of stopping within seconds (a process hung
    so once in CI, after its last message)."""
    import multiprocessing

    alive = [t for t in threading.enumerate() if t is not threading.main_thread() and not t.daemon and t.is_alive()]
    if alive or multiprocessing.active_children():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


if __name__ == "__main__":
    sys.exit(main())
