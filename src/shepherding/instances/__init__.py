"""Problem instances: find the axis values at which a reference strategy succeeds at target rates
(docs/finding-instances.md).

The names load on first use (PEP 562), so that the command line does not import NumPy and pandas at start-up.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "FindProgress",
    "FindResult",
    "GlmFit",
    "LevelEstimate",
    "RoundStart",
    "TargetEstimate",
    "find_instances",
    "fit_logistic",
    "load",
    "profile_interval",
]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from shepherding.instances import find

        return getattr(find, name)
    raise AttributeError(f"module 'shepherding.instances' has no attribute {name!r}")
