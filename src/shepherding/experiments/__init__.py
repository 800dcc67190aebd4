"""Experiments: definitions (the paper's Exp 0/1/2 and TOML files), sweeps, the results store."""

from shepherding.experiments.definitions import EXPERIMENTS, SCALES, experiment
from shepherding.experiments.spec import ExperimentError, ExperimentSpec, RunSpec, load_toml

__all__ = ["EXPERIMENTS", "SCALES", "ExperimentError", "ExperimentSpec", "RunSpec", "experiment", "load_toml"]
