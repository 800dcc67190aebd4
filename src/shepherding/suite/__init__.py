"""Versioned suites of problem instances, and evaluating dog strategies on them (docs/suite.md)."""

from shepherding.suite.format import TIERS, Reference, Suite, SuiteError, Task, load_suite

__all__ = ["TIERS", "Reference", "Suite", "SuiteError", "Task", "load_suite"]
