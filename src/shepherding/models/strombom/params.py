"""The Strömbom et al. 2014 parameters (docs/model.md#parameters-strombom) and the quantities they derive."""

from __future__ import annotations

import math
from dataclasses import dataclass

from shepherding.limits import MAX_SHEEP
from shepherding.params import Validated, param


@dataclass(frozen=True)
class StrombomParams(Validated):
    """Strömbom et al. 2014 baseline (docs/model.md#parameters-strombom)."""

    _prefix = "strombom."
    detection_range: float = param(65.0, doc="r_s: shepherd detection distance")
    interaction_range: float = param(2.0, lo_open=True, doc="r_a: agent-agent repulsion distance")
    w_repulsion: float = param(2.0, doc="rho_a")
    w_attraction: float = param(1.05, doc="c: attraction to the LCM of n nearest neighbours")
    w_shepherd: float = param(1.0, doc="rho_s")
    w_inertia: float = param(0.5, doc="h")
    w_noise: float = param(0.3, doc="e: angular noise (agents and shepherd)")
    graze_probability: float = param(0.05, hi=1.0, doc="eta: move probability while grazing")
    neighbour_fraction: float = param(0.5, hi=1.0, lo_open=True, doc="n = floor(fraction * N)")
    n_neighbours: int = param(0, hi=MAX_SHEEP, doc="n, if > 0 (overrides neighbour_fraction)")
    stall_factor: float = param(3.0, doc="shepherd stops within stall_factor * r_a of any agent")
    # docs/model.md#strombom-stalling
    stall_speed: float = param(0.0, hi=1.0, doc="fraction of speed kept when stalled (0 = stops)")

    def neighbours(self, n_sheep: int) -> int:
        n = self.n_neighbours if self.n_neighbours > 0 else math.floor(self.neighbour_fraction * n_sheep)
        return max(0, min(int(n), n_sheep - 1))


def grouping_radius(n_sheep: int, interaction_range: float) -> float:
    """f(N) = r_a N^(2/3) (Strömbom 2014)."""
    return interaction_range * n_sheep ** (2.0 / 3.0)


def drive_offset(n_sheep: int, interaction_range: float) -> float:
    """P_d sits r_a sqrt(N) behind the GCM."""
    return interaction_range * math.sqrt(n_sheep)
