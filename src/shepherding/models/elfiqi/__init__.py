"""The El-Fiqi et al. 2020 model (docs/model.md#elfiqi): its sheep (``flock``), its dogs (``dogs``, a strategy),
their parameters (``params``) and their NumPy reference (``reference``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from shepherding.engine.contract import Flock, Model
from shepherding.models.elfiqi import dogs, flock
from shepherding.models.elfiqi.params import DogParams, SheepParams


def _reference(sc: Any, state: Any, us: np.ndarray, ug: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from shepherding.models.elfiqi.reference import sheep_step

    return sheep_step(sc, state, us)


FLOCK = Flock(name="elfiqi", step=flock.step, pack=flock.pack, reference=_reference, draws=2, late_draws=0,
              scratch=6, iscratch=0)  # fmt: skip
STRATEGY = dogs.STRATEGY
MODEL = Model(
    name="elfiqi", flock=FLOCK, strategy=STRATEGY, description="the paper's proposed model (El-Fiqi et al. 2020)"
)

__all__ = ["FLOCK", "MODEL", "STRATEGY", "DogParams", "SheepParams"]
