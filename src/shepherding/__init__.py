"""shepherding: reactive swarm shepherding after El-Fiqi et al. 2020 and Strömbom et al. 2014.

Quick start::

    from shepherding import Scenario, simulate
    res = simulate(Scenario(model="elfiqi", n_sheep=100, speed_ratio=1.25, pattern="P1"), seeds=range(30))
    print(res.success_rate, res.mean_steps)
    df = res.to_pandas()
"""

from shepherding._target import TARGET as TARGET  # first: it picks the kernels' code target before Numba loads
from shepherding.engine.contract import Strategy, StrategyError
from shepherding.envs.registration import register_envs
from shepherding.models.elfiqi.params import DogParams, SheepParams
from shepherding.models.strombom.params import StrombomParams
from shepherding.params import ArenaParams, DispersionParams, Switches, flock_radius
from shepherding.results import Results, Trajectory
from shepherding.scenario import MODELS, Scenario
from shepherding.simulate import simulate

__version__ = "0.1.0"

register_envs()  # gymnasium.make("shepherding/Herding-v0") after ``import shepherding``

__all__ = [
    "MODELS",
    "ArenaParams",
    "DispersionParams",
    "DogParams",
    "Results",
    "Scenario",
    "SheepParams",
    "Strategy",
    "StrategyError",
    "StrombomParams",
    "Switches",
    "Trajectory",
    "__version__",
    "flock_radius",
    "simulate",
]
