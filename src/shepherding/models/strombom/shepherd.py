"""The Strömbom et al. 2014 shepherd as a dog strategy (docs/model.md#strombom-shepherd), one shepherd.

Stall near any sheep; else drive from r_a sqrt(N) behind the flock centre when the flock is within f(N), or
collect from r_a behind the furthest sheep. ``Switches.strombom_variant="authors-code"`` moves it with the
proposed model's dog force instead (docs/model.md#strombom-authors-code).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from shepherding.engine.contract import Strategy
from shepherding.engine.geometry import angle_noise, box_jitter, unit
from shepherding.engine.jit import fconst, njit
from shepherding.engine.world import MODE_COLLECT, W_GX, W_GY, W_S_BETA
from shepherding.models.strombom.params import drive_offset, grouping_radius

# --- the strategy's float slots (params) and int slots (flags) ---------------------------------------
FN, PD, RA, STALL, STALL_V, E, W_EB, ETA_B, W_BO, R_BO, N_PARAMS = range(11)
VARIANT, JITTER, N_FLAGS = range(3)


def pack(sc: Any, params: Any = None) -> tuple[list[float], list[int]]:
    """The shepherd's rows: f(N), the driving offset, r_a, stalling, noise and the authors' dog terms."""
    st, d, sw = sc.strombom, sc.dog, sc.switches
    ra = sc.strombom_ra
    f = [0.0] * N_PARAMS
    f[FN] = grouping_radius(sc.n_sheep, ra)
    f[PD] = drive_offset(sc.n_sheep, ra)
    f[RA] = ra
    f[STALL] = st.stall_factor * ra
    f[STALL_V] = st.stall_speed
    f[E] = st.w_noise
    f[W_EB] = d.w_jitter
    f[ETA_B] = d.jitter_amplitude
    f[W_BO] = d.w_obstacle if sw.dog_obstacle_repulsion else 0.0
    f[R_BO] = d.obstacle_range
    i = [0] * N_FLAGS
    i[VARIANT] = int(sw.strombom_variant == "authors-code")
    i[JITTER] = int(sw.jitter == "unit")
    return f, i


@njit
def step(world, params, flags, x, y, vx, vy, bx, by, ox, oy, cx, cy, far, spread, draws, scratch, iscratch,
         tx, ty, mode, chased, nbx, nby):  # fmt: skip
    """Stall near any sheep; else drive from r_a sqrt(N) behind Gamma when the flock is within f(N), or collect
    from r_a behind the furthest sheep. Single shepherd (index 0). See docs/model.md#strombom-shepherd."""
    sx0 = bx[0]
    sy0 = by[0]
    stall2 = params[STALL] * params[STALL]
    stalled = False
    for i in range(x.shape[0]):
        if (x[i] - sx0) ** 2 + (y[i] - sy0) ** 2 < stall2:
            stalled = True
            break
    if spread <= params[FN]:
        ux, uy = unit(cx - world[W_GX], cy - world[W_GY])
        tx[0] = cx + params[PD] * ux
        ty[0] = cy + params[PD] * uy
        mode[0] = 1
        chased[0] = -1
    else:
        ux, uy = unit(x[far] - cx, y[far] - cy)
        tx[0] = x[far] + params[RA] * ux
        ty[0] = y[far] + params[RA] * uy
        mode[0] = MODE_COLLECT
        chased[0] = far
    speed = world[W_S_BETA] * (params[STALL_V] if stalled else fconst(world[W_S_BETA], 1.0))
    gx, gy = unit(tx[0] - sx0, ty[0] - sy0)
    if flags[VARIANT] == 1:
        # The code's dog: F = unit(P* - b) + W_e jitter, not re-normalised.
        jx, jy = box_jitter(draws[0, 0], draws[0, 1], params[ETA_B], flags[JITTER] == 1)
        hx = gx + params[W_EB] * jx
        hy = gy + params[W_EB] * jy
        # With ForceRegulated=0 the code's dog obstacle term is an unregulated unit-vector sum (weight W_beta_o,
        # zero unless Switches.dog_obstacle_repulsion).
        if params[W_BO] > 0:
            rbo2 = params[R_BO] * params[R_BO]
            for q in range(ox.shape[0]):
                dx = sx0 - ox[q]
                dy = sy0 - oy[q]
                if dx * dx + dy * dy < rbo2:
                    ux, uy = unit(dx, dy)
                    hx += params[W_BO] * ux
                    hy += params[W_BO] * uy
    else:
        ex, ey = angle_noise(draws[0, 0])
        hx, hy = unit(gx + params[E] * ex, gy + params[E] * ey)
    nbx[0] = sx0 + speed * hx
    nby[0] = sy0 + speed * hy


def circles(sc: Any, params: Any, sheep: np.ndarray, centres: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Strömbom's shepherd has no circular path; it shows its grouping radius f(N) and driving offset."""
    frames = len(centres)
    ra = sc.strombom_ra
    return [
        ("f(N)", np.full(frames, grouping_radius(sc.n_sheep, ra))),
        ("drive offset", np.full(frames, drive_offset(sc.n_sheep, ra))),
    ]


def _reference(sc: Any, params: Any, state: Any, ud: np.ndarray):
    from shepherding.models.strombom.reference import shepherd_step

    return shepherd_step(sc, state, ud)


STRATEGY = Strategy(
    name="strombom",
    step=step,
    pack=pack,
    reference=_reference,
    draws=2,
    scratch=0,
    iscratch=0,
    dogs=(1, 1),
    circles=circles,
    description="Strömbom et al. 2014: one shepherd, collect the furthest agent or drive from behind",
)
