"""The El-Fiqi sheep's and dogs' parameters, with the paper's defaults (docs/model.md#parameters)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from shepherding.params import Validated, param


@dataclass(frozen=True)
class SheepParams(Validated):
    """El-Fiqi sheep (docs/model.md#parameters-sheep, docs/model.md#sheep-forces)."""

    _prefix = "sheep."
    speed: float = param(1.0, lo_open=True, doc="S_pi: sheep step length per time step")
    dog_sensing_range: float = param(65.0, doc="R_pi_beta")
    cohesion_range: float = param(3.0, doc="R^s_pi_pi")
    avoidance_range: float = param(0.4, lo_open=True, doc="R^a_pi_pi (also sets R1 = R^a sqrt(2N))")
    obstacle_range: float = param(5.0, lo_open=True, doc="R^a_pi_o, measured to the obstacle centre")
    w_cohesion: float = param(1.05, doc="W_pi_Lambda")
    w_avoidance: float = param(2.0, doc="W_pi_pi")
    w_dog: float = param(1.0, doc="W_pi_beta")
    w_obstacle: float = param(3.0, doc="W_pi_o")
    w_inertia: float = param(0.5, doc="W_pi_v")
    w_jitter: float = param(0.3, doc="W_e_pi")
    jitter_amplitude: float = param(0.05, doc="eta: per-axis jitter amplitude U(-eta, eta)")


@dataclass(frozen=True)
class DogParams(Validated):
    """El-Fiqi sheepdogs (docs/model.md#parameters-dog; rules: docs/model.md#single-dog to docs/model.md#dog-step).

    The dog speed is ``Scenario.speed_ratio * sheep.speed``.
    """

    _prefix = "dog."
    r2: float = param(4.0, doc="R2: minimum dog-sheep separation (collect stand-off)")
    r3: float = param(10.0, lo_open=True, doc="R3: dog influence length")
    avoidance_range: float = param(2.0, lo_open=True, doc="R_beta_beta")
    w_avoidance: float = param(0.5, doc="W_beta_beta")
    w_jitter: float = param(0.3, doc="W_e_beta")
    jitter_amplitude: float = param(0.05, doc="eta for the dog jitter")
    w_obstacle: float = param(2.0, doc="W_beta_o, applied only if Switches.dog_obstacle_repulsion")
    obstacle_range: float = param(5.0, lo_open=True, doc="dog obstacle range (code: 5)")
    # docs/model.md#reading-bearing-test and docs/model.md#switch-bearing_quantised
    bearing_tolerance: float = param(0.2, hi=math.pi, doc="circular path: bearing test, rad")
    bearing_step: float = param(0.1, lo_open=True, hi=math.pi, doc="quantised bearing step, rad")
