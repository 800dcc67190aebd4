"""Progress on long work: a rich bar (done/total, runs/s, ETA) on a terminal, a line every 10 s elsewhere.

Shared by every command that runs a sweep (``sweep``, ``reproduce``, ``instances find``, ``suite run``).
"""

from __future__ import annotations

import time


class Eta:
    """Time left, from the rate since the kernels were ready: a first chunk that waited a minute for Numba to
    compile must not make the whole run look 60 times slower. Shows "compiling" while the kernels compile."""

    def __init__(self) -> None:
        self.compiling = False
        self.ready = time.perf_counter()

    def prepare(self, console, dtype: str = "float64", quiet: bool = False, on_compile=None, scenarios=None) -> None:
        """Compile (or load) the kernels now, in the foreground, and start the clock once they are ready."""
        from shepherding.kernels import cached
        from shepherding.scenario import Scenario
        from shepherding.simulate import prepare_kernels

        scenarios = list(scenarios) if scenarios else [Scenario()]
        if not all(cached(sc, dtype) for sc in scenarios):
            self.compiling = True
            if not quiet:
                console.print("[dim]compiling the kernels (once per model and strategy, about a minute)...[/dim]")
            if on_compile is not None:
                on_compile()
        prepare_kernels(dtype, scenarios)
        self.compiling = False
        self.ready = time.perf_counter()

    def rate(self, done: int) -> float:
        elapsed = time.perf_counter() - self.ready
        return done / elapsed if done > 0 and elapsed > 0 else 0.0

    def text(self, done: int, remaining: int) -> str:
        from shepherding.experiments.sweep import eta_text

        if self.compiling:
            return "compiling"
        if remaining <= 0:
            return "0:00"
        rate = self.rate(done)
        return eta_text(remaining / rate) if rate > 0 else "?"


class SweepProgress:
    """A rich progress bar (done/total, runs/s, ETA) on a terminal; a line every 10 s elsewhere."""

    bar = None
    task = None
    total = 0
    skipped = 0
    eta = Eta()
    last_line = 0.0

    @classmethod
    def start(cls, total: int, skipped: int) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

        cls.total, cls.skipped, cls.eta, cls.last_line = total, skipped, Eta(), 0.0
        console = Console(stderr=True)
        if skipped:
            console.print(f"resuming: {skipped}/{total} runs already stored")
        if console.is_terminal:
            cls.bar = Progress(
                TextColumn("runs"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[rate]}"),
                TextColumn("ETA {task.fields[eta]}"), console=console,
            )  # fmt: skip
            cls.bar.start()
            cls.task = cls.bar.add_task("runs", total=total, completed=skipped, rate="", eta="?")
        if skipped < total:  # the sweep compiles anyway: do it here, where the display can say so
            cls.eta.prepare(console, on_compile=cls._compiling)

    @classmethod
    def _compiling(cls) -> None:
        if cls.bar is not None:
            cls.bar.update(cls.task, eta="compiling")

    @classmethod
    def current(cls, done: int, errors: int) -> None:
        rate = cls.eta.rate(done)
        remaining = cls.total - cls.skipped - done
        eta = cls.eta.text(done, remaining)
        if cls.bar is not None:
            text = f"{rate:.1f} runs/s" + (f", {errors} errors" if errors else "")
            cls.bar.update(cls.task, completed=cls.skipped + done, rate=text, eta=eta)
        else:
            elapsed = time.perf_counter() - cls.eta.ready
            if elapsed - cls.last_line >= 10 or remaining == 0:
                from shepherding.experiments.sweep import log

                cls.last_line = elapsed
                log(f"{cls.skipped + done}/{cls.total} runs, {rate:.1f} runs/s, ETA {eta}, {errors} errors")

    @classmethod
    def stop(cls) -> None:
        if cls.bar is not None:
            cls.bar.stop()
            cls.bar = None
