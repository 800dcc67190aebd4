"""The Strömbom et al. 2014 baseline (docs/model.md#strombom): its agents (``flock``), its shepherd
(``shepherd``, a strategy), their parameters (``params``) and their NumPy reference (``reference``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from shepherding.engine.contract import Flock, Model
from shepherding.models.strombom import flock, shepherd
from shepherding.models.strombom.params import StrombomParams


def _reference(sc: Any, state: Any, us: np.ndarray, ug: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from shepherding.models.strombom.reference import sheep_step

    return sheep_step(sc, state, us, ug)


FLOCK = Flock(name="strombom", step=flock.step, pack=flock.pack, reference=_reference, draws=2, late_draws=1,
              scratch=2, iscratch=0)  # fmt: skip
STRATEGY = shepherd.STRATEGY
MODEL = Model(name="strombom", flock=FLOCK, strategy=STRATEGY, description="the Strömbom et al. 2014 baseline")

__all__ = ["FLOCK", "MODEL", "STRATEGY", "StrombomParams"]
