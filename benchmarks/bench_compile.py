"""How long a new dog strategy waits for its kernel: the first ``simulate`` of a plug-in nobody has compiled.

    python benchmarks/bench_compile.py [--repeats 3] [--entries run_batch]

Each round copies ``examples/strategies/behind.py`` to a new file in a temporary folder (a new file is a new
(flock, strategy) pair, so a new kernel), and times, in a fresh Python process, the import of ``shepherding``
and the first ``simulate`` of three runs with it (El-Fiqi sheep). That call compiles the pair's kernel in a
child process, writes it to Numba's cache and loads it: what a user waits for after writing or editing a
strategy. The built-in functions the kernel calls (the flock, the geometry) come from the cache, as they do
once the package has run once; run the script twice after changing the engine's sources, and read the second.
``--entries advance_batch`` times the stepping core's kernel (``HerdingCore``) instead. Medians of
``--repeats`` rounds.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PLUGIN = ROOT / "examples" / "strategies" / "behind.py"

CHILD = """
import json, sys, time
t0 = time.perf_counter()
from shepherding import Scenario, simulate
t1 = time.perf_counter()
sc = Scenario(strategy=sys.argv[1] + ":Behind")
if sys.argv[2] == "run_batch":
    simulate(sc, range(3))
else:
    from shepherding.envs.core import HerdingCore
    core = HerdingCore(sc, 2)
    core.reset([0, 1])
    core.step(None)
print(json.dumps({"import": t1 - t0, "first": time.perf_counter() - t1}))
"""


def one_round(folder: Path, i: int, entry: str) -> dict[str, float]:
    path = folder / f"behind_{i}.py"
    shutil.copyfile(PLUGIN, path)
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(path), entry], capture_output=True, text=True, check=True, cwd=folder
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--entries", choices=("run_batch", "advance_batch"), default="run_batch")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        rounds = [one_round(Path(tmp), i, args.entries) for i in range(args.repeats)]
    for r in rounds:
        print(f"import {r['import']:.1f} s, first call with a new strategy {r['first']:.1f} s")
    print(
        f"median over {len(rounds)}: first call {statistics.median(r['first'] for r in rounds):.1f} s "
        f"({args.entries}), import {statistics.median(r['import'] for r in rounds):.1f} s"
    )


if __name__ == "__main__":
    main()
