"""Compare two results stores run for run: every stored result except the wall time.

    python benchmarks/compare_stores.py STORE_A STORE_B [--show 10]

Reads both stores (validated, as ``shepherding report`` reads them), matches runs by ``run_id``, and compares,
for every run the two have in common, each outcome column: success, steps, fraction in the goal, the collect
and drive steps (in all and per dog), the dispersion summaries and every dispersion sample, the obstacle count
and the error text. Floats must be equal to the bit (NaN equals NaN). It prints the count of differing runs per
column, the runs only one store has, and the first differing runs; the exit status is 1 if any common run
differs, else 0.

This is how a rerun's store is checked against the shipped one (docs/performance.md#exactness): the same
seeds through two kernels must give the same stores, whatever the order or the sessions they ran in.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import pandas as pd

from shepherding.experiments.store import SCHEMA, Store

IGNORED = {"wall_time"}  # depends on the machine, not on the kernel's arithmetic


def outcome_columns() -> list[str]:
    """The schema's columns after ``n_obstacles`` (the outcomes) and ``n_obstacles`` itself, less the ignored."""
    names = [f.name for f in SCHEMA]
    return [c for c in names[names.index("n_obstacles") :] if c not in IGNORED]


def differing(a: pd.Series, b: pd.Series) -> np.ndarray:
    """(n,) bool: where two aligned columns differ (floats to the bit, NaN equal to NaN; lists element-wise)."""
    x, y = a.to_numpy(), b.to_numpy()
    if x.dtype == object:
        return np.array([not _same(u, v) for u, v in zip(x, y, strict=True)], dtype=bool)
    if x.dtype.kind == "f":
        return ~((x == y) | (np.isnan(x) & np.isnan(y)))
    return x != y


def _same(u: object, v: object) -> bool:
    if u is None or v is None or isinstance(u, str) or isinstance(v, str):
        return (u is None and v is None) or u == v
    p, q = np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64)
    return p.shape == q.shape and bool(((p == q) | (np.isnan(p) & np.isnan(q))).all())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("a", help="a store folder")
    p.add_argument("b", help="another store folder")
    p.add_argument("--show", type=int, default=10, help="differing runs to list (default 10)")
    args = p.parse_args(argv)
    frames = []
    for path in (args.a, args.b):
        df = Store(path).read().set_index("run_id")
        if not df.index.is_unique:
            sys.exit(f"{path}: some run_id is stored twice")
        frames.append(df.sort_index())
    a, b = frames
    common = a.index.intersection(b.index)
    print(f"{args.a}: {len(a)} runs; {args.b}: {len(b)} runs; {len(common)} in both")
    only_a, only_b = len(a.index.difference(b.index)), len(b.index.difference(a.index))
    print(f"only in the first: {only_a}; only in the second: {only_b}")
    a, b = a.loc[common], b.loc[common]
    any_bad = np.zeros(len(common), dtype=bool)
    for c in outcome_columns():
        if c not in a.columns or c not in b.columns:
            print(f"{c:24s} not in both stores: not compared")
            continue
        bad = differing(a[c], b[c])
        any_bad |= bad
        print(f"{c:24s} differs in {int(bad.sum())}")
    print(f"runs with any difference: {int(any_bad.sum())} of {len(common)}")
    for run_id in common[any_bad][: args.show]:
        ra, rb = a.loc[run_id], b.loc[run_id]
        print(f"  {run_id}: steps {ra.steps} / {rb.steps}, success {ra.success} / {rb.success}")
    if "wall_time" in a.columns and "wall_time" in b.columns:
        print(f"wall time of the common runs (s): {a.wall_time.sum():,.0f} / {b.wall_time.sum():,.0f}")
    return 1 if any_bad.any() else 0


if __name__ == "__main__":
    sys.exit(main())
