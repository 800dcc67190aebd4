"""The smallest useful strategy: every dog walks to a point behind the flock, away from the goal."""

from dataclasses import dataclass

from shepherding.strategies import W_GX, W_GY, W_S_BETA, Strategy, Validated, njit, param, slots, unit


@dataclass(frozen=True)
class Params(Validated):
    offset: float = param(6.0, doc="how far behind the flock centre the dogs stand")


P = slots(Params)  # P.offset: the index of `offset` in the packed parameter row


@njit
def step(world, params, flags, x, y, vx, vy, bx, by, ox, oy, cx, cy, far, spread, draws, scratch, iscratch,
         tx, ty, mode, chased, nbx, nby):  # fmt: skip
    ux, uy = unit(cx - world[W_GX], cy - world[W_GY])  # from the goal through the flock centre
    for j in range(bx.shape[0]):
        tx[j] = cx + params[P.offset] * ux
        ty[j] = cy + params[P.offset] * uy
        mode[j] = 1  # driving
        chased[j] = -1
        sx, sy = unit(tx[j] - bx[j], ty[j] - by[j])
        nbx[j] = bx[j] + world[W_S_BETA] * sx
        nby[j] = by[j] + world[W_S_BETA] * sy


Behind = Strategy(name="behind", step=step, params=Params, description="stand behind the flock, never collect")
