"""The world row: what the episode loop, every flock and every dog strategy read alike.

Each environment has one float row ``world`` (the kernel's float type) and one integer row ``wint``; the
slots are module constants, frozen into the kernels at compile time. A flock or a strategy reads its own
parameters from its own rows (``params``, ``flags``), and these shared values from ``world``
(docs/model.md#strategy-contract).
"""

from __future__ import annotations

# --- float slots -----------------------------------------------------------------------------------
(
    W_S_PI,  # S_pi, the sheep step length
    W_S_BETA,  # S_beta = speed_ratio * S_pi, the dog step length
    W_GX,  # goal centre P_G, x
    W_GY,  # goal centre P_G, y
    W_GR,  # goal radius D
    W_R1,  # R1 = f_n = R^a_pi_pi sqrt(2N), the flock radius (paper Eq. 4)
    W_K,  # k, the decay factor of M1 (Switches.decay_k)
    W_SIZE,  # L, the side of the field
    W_CELL,  # cell side of the obstacles' lookup grid (R^a_pi_o)
    W_DQ_R,  # quadrat radius of the dispersion index
    N_WORLD,
) = range(11)

# --- integer slots ---------------------------------------------------------------------------------
(
    WI_MAXSTEPS,  # T_max, the step cap
    WI_DEVERY,  # dispersion sampled every k steps (0 = off)
    WI_DNQ,  # number of dispersion quadrats
    N_WORLD_INT,
) = range(4)

# Dog modes, recorded per step: 0 collecting, 1 + m driving as formation member d_m (C, CL, CR, ...).
# A strategy without a formation writes 1 for every driving dog.
MODE_COLLECT = 0
MODE_EXTERNAL = -1  # a dog moved from outside (an action, the environments' stepping core)

# Kinds of outside action (docs/environments.md#actions)
ACTION_VELOCITY = 0  # a vector in the unit disc, times S_beta
ACTION_TARGET = 1  # a point of the field (normalised to [-1, 1]) the dog walks to at S_beta
ACTION_WAYPOINT = 2  # a point (normalised as for ACTION_TARGET) the dog heads for by its strategy's walk


def role_name(mode: int) -> str:
    """'collect', 'external' (moved by an action) or the formation role of a driving dog: C, CL, CR, CLL, CRR, ..."""
    if mode == MODE_EXTERNAL:
        return "external"
    if mode <= MODE_COLLECT:
        return "collect"
    m = mode - 1
    if m == 0:
        return "C"
    side = "L" if m % 2 == 1 else "R"
    return "C" + side * ((m + 1) // 2)
