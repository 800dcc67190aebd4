"""The paper's published numbers (``shared/paper/published.yaml``, copied into the package as data)."""

from __future__ import annotations

from functools import cache
from importlib.resources import files
from typing import Any

import yaml

PATTERNS = ("P1", "P2", "P3", "P4", "P5", "P6")
TABLE4_TARGETS = ("sr100", "sr90", "sr50", "sr_gt0")


@cache
def published() -> dict[str, Any]:
    return yaml.safe_load(files("shepherding.data").joinpath("published.yaml").read_text(encoding="utf-8"))


def table3() -> dict[str, dict[str, float]]:
    """Per pattern: lin_rmse, a1, a2, par_rmse, a3, a4, a5 (y1 = a1 x + a2; y2 = a3 (x - a4)^2 + a5)."""
    return published()["exp1_single_dog"]["table3"]


def table3_parabola(pattern: str, ratio: float) -> float:
    """The paper's fitted mean completion time at a speed ratio (Table 3, parabolic fit)."""
    t = table3()[pattern]
    return t["a3"] * (ratio - t["a4"]) ** 2 + t["a5"]


def table4() -> dict[int, dict[str, float | str | None]]:
    """Per number of dogs: density thresholds (percent) for SR = 100%, >= 90%, >= 50%, > 0."""
    raw = published()["exp2_multi_dog"]["table4_density_thresholds_percent"]
    return {int(k[1:]): v for k, v in raw.items()}
