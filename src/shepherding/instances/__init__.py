"""Problem instances: find the axis values at which a reference strategy succeeds at target rates
(docs/finding-instances.md)."""

from shepherding.instances.find import (
    FindProgress,
    FindResult,
    GlmFit,
    LevelEstimate,
    RoundStart,
    TargetEstimate,
    find_instances,
    fit_logistic,
    load,
    profile_interval,
)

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
