"""The finder's progress hooks, apart from the search itself so that the command line can subclass them without
importing NumPy and pandas at start-up."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class RoundStart:
    """Passed to ``progress`` before each round."""

    index: int  # 1-based
    phase: str  # "bracket", "refine" or "race"
    points: tuple[Any, ...]
    runs: int  # in this round
    used: int  # before this round
    budget: int


class FindProgress:
    """Progress hooks: ``round`` before each round, ``start``/``runs`` from its sweep, ``end`` after it.

    ``find_instances(progress=...)`` takes one of these or a plain callable (called as ``round``)."""

    def round(self, info: RoundStart) -> None:
        pass

    def start(self, total: int, skipped: int) -> None:
        pass

    def runs(self, done: int, errors: int) -> None:
        pass

    def end(self) -> None:
        pass
