"""Before/after timing against another commit, side by side in one run.

``git worktree add`` checks the other commit out in a temporary folder; each measurement runs in a fresh
process (``PYTHONPATH`` set to that tree's ``src`` or this one's), the two trees taking turns (A B A B ...), so
slow drifts of a shared machine hit both alike. Each process first loads (or compiles) its kernels, then times
only the simulation, in CPU time (one thread), the better of two. The benchmarks print, per case, the median
over the processes of each tree and the ratio after / before. Processes of one tree differ by several percent
on a shared machine (where the process lands in memory and on the CPU), so use several repeats.

"This tree" is measured from a copy of its ``src`` taken when the comparison starts (:func:`snapshot`), so
editing the working tree while a comparison runs cannot mix versions into the "after" column.

The measured code must use only API that both commits have: ``Scenario(...).replace(...)`` and
``simulate(scenario, seeds, threads=...)``.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent

# Runs in the measured tree: reads a JSON list of cases from argv[1], prints one JSON list of env-steps/s.
WORKER = r"""
import json, sys, time
from shepherding import Scenario, simulate
cases = json.loads(sys.argv[1])
built = []
for c in cases:
    sc = Scenario().replace(**c["scenario"])
    simulate(sc.replace(max_steps=5), range(2), threads=1)  # load (or compile) the kernel, untimed
    built.append((sc, c["runs"]))
rates = []
for sc, runs in built:
    best = 0.0
    for _ in range(2):  # the better of two: a neighbour's burst on the shared machine slows one, rarely both
        t = time.process_time()
        res = simulate(sc, range(runs), threads=1)
        best = max(best, float(res.steps.sum()) / (time.process_time() - t))
    rates.append(best)
print(json.dumps(rates))
"""


def git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, check=True, capture_output=True, text=True).stdout.strip()


@contextlib.contextmanager
def worktree(rev: str) -> Iterator[Path]:
    """The commit ``rev`` checked out in a temporary folder (removed afterwards)."""
    folder = Path(tempfile.mkdtemp(prefix="shepherding-baseline-"))
    target = folder / "tree"
    git("worktree", "add", "--detach", "--force", str(target), rev)
    try:
        yield target
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(target)], cwd=ROOT, capture_output=True)
        shutil.rmtree(folder, ignore_errors=True)


@contextlib.contextmanager
def snapshot() -> Iterator[Path]:
    """This tree's ``src`` as it is now, copied into a temporary tree (removed afterwards)."""
    folder = Path(tempfile.mkdtemp(prefix="shepherding-this-tree-"))
    target = folder / "tree"
    shutil.copytree(ROOT / "src", target / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    try:
        yield target
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def measure(tree: Path, cases: Any, cache: Path, worker: str = WORKER) -> Any:
    """Run ``worker`` in ``tree`` (one thread, its own Numba cache) on ``cases``; its last line of JSON."""
    env = dict(os.environ, PYTHONPATH=str(tree / "src"), NUMBA_CACHE_DIR=str(cache), NUMBA_NUM_THREADS="1")
    proc = subprocess.run(
        [sys.executable, "-c", worker, json.dumps(cases)], env=env, capture_output=True, text=True, cwd=tree
    )
    if proc.returncode != 0:
        raise RuntimeError(f"measuring in {tree} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def side_by_side(rev: str, cases: list[dict], repeats: int) -> tuple[str, list[float], list[float]]:
    """(short commit, median before per case, median after per case), the trees taking turns."""
    commit = git("rev-parse", "--short", rev)
    with (
        worktree(rev) as old,
        snapshot() as new,
        tempfile.TemporaryDirectory(prefix="shepherding-bench-numba-") as cache,
    ):
        before: list[list[float]] = []
        after: list[list[float]] = []
        for _ in range(repeats):
            before.append(measure(old, cases, Path(cache) / "before"))
            after.append(measure(new, cases, Path(cache) / "after"))
    med = lambda runs: [statistics.median(r[i] for r in runs) for i in range(len(cases))]  # noqa: E731
    return commit, med(before), med(after)
