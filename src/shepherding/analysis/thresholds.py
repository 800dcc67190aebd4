"""Obstacle-density thresholds of success-rate targets (SPEC §5, Table 4).

For a target s in {100%, >= 90%, >= 50%, > 0%} and a success-rate curve SR(d) over densities d:
``first_crossing`` = max{d : SR(d') meets s for every d' <= d} (Table 4's definition, A16);
``last_occurrence`` = max{d : SR(d) meets s} (the text's "all runs fail beyond" reading).
Both return None ("-") when no density qualifies.
"""

from __future__ import annotations

from collections.abc import Sequence

TARGETS = {
    "sr100": lambda sr: sr >= 1.0 - 1e-12,
    "sr90": lambda sr: sr >= 0.9 - 1e-12,
    "sr50": lambda sr: sr >= 0.5 - 1e-12,
    "sr_gt0": lambda sr: sr > 0.0,
}


def first_crossing(densities: Sequence[float], rates: Sequence[float], target: str) -> float | None:
    meets = TARGETS[target]
    best = None
    for d, sr in sorted(zip(densities, rates, strict=True)):
        if not meets(sr):
            break
        best = d
    return best


def last_occurrence(densities: Sequence[float], rates: Sequence[float], target: str) -> float | None:
    meets = TARGETS[target]
    ok = [d for d, sr in zip(densities, rates, strict=True) if meets(sr)]
    return max(ok) if ok else None
