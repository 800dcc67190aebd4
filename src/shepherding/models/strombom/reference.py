"""NumPy reference of the Strömbom et al. 2014 sheep and shepherd (docs/model.md#strombom), vectorised over agents.

Random draws are given: ``us`` (N,2) and ``ug`` (N,) for the sheep, ``ud`` (1,2) for the shepherd, U[0,1).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from shepherding.engine.reference import EnvState, StepInfo, jitter, pairs, unit
from shepherding.models.strombom.params import drive_offset, grouping_radius


def sheep_step(sc: Any, st: EnvState, us: np.ndarray, ug: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    stp, sw = sc.strombom, sc.switches
    p, h_prev = st.sheep, st.heading
    n = p.shape[0]
    n_nb = sc.strombom_neighbours
    diff, d = pairs(p, p)
    others = ~np.eye(n, dtype=bool)
    close = others & (d < sc.strombom_ra)
    rep = (close[..., None] * unit(diff)).sum(1)
    if sw.strombom_variant == "authors-code":
        return _strombom_code_sheep(sc, st, us, rep, d)
    r_a = unit(rep)
    if n_nb > 0:
        d_nb = np.where(others, d**2, np.inf)
        idx = np.argsort(d_nb, axis=1, kind="stable")[:, :n_nb]
        lcm = p[idx].mean(1)
        c_hat = unit(lcm - p)
    else:
        c_hat = np.zeros_like(p)
    # each agent's shepherd is its nearest dog (the first of equals); with one dog, that dog
    s = st.dogs[np.argmin(((p[:, None, :] - st.dogs[None, :, :]) ** 2).sum(-1), axis=1)]
    r_s = unit(p - s)
    a = 2 * math.pi * us[:, 0]
    eps = np.stack([np.cos(a), np.sin(a)], axis=1)
    detected = np.linalg.norm(p - s, axis=1) < stp.detection_range
    h_det = stp.w_inertia * h_prev + stp.w_attraction * c_hat + stp.w_repulsion * r_a + stp.w_shepherd * r_s
    h_det = h_det + stp.w_noise * eps
    h_graze = stp.w_inertia * h_prev + stp.w_repulsion * r_a + stp.w_noise * eps
    moves_grazing = (sw.strombom_grazing == "move") & (ug < stp.graze_probability)
    h_new = np.where(detected[:, None], unit(h_det), np.where(moves_grazing[:, None], unit(h_graze), h_prev))
    moves = detected | moves_grazing
    return np.where(moves[:, None], p + sc.sheep.speed * h_new, p), h_new


def _strombom_code_sheep(sc, st, us, rep, d):
    sp = sc.sheep
    p = st.sheep
    n_nb = sc.strombom_neighbours
    if n_nb > 0:
        order = np.argsort(d**2, axis=1, kind="stable")  # row i: sheep sorted by distance from i
        chosen = (order >= 1) & (order <= n_nb)  # the bug: column k chosen when order[i, k] in 1..n
        lcm = (chosen[..., None] * p[None]).sum(1) / n_nb
        coh = unit(lcm - p)
    else:
        coh = np.zeros_like(p)

    def unit_sum(others, r):
        if others.shape[0] == 0:
            return np.zeros_like(p)
        diff, dist = pairs(p, others)
        return ((dist < r)[..., None] * unit(diff)).sum(1)

    f = (
        sp.w_inertia * st.heading
        + sp.w_cohesion * coh
        + sp.w_dog * unit_sum(st.dogs, sp.dog_sensing_range)
        + sp.w_avoidance * rep
        + sp.w_jitter * jitter(us, sp.jitter_amplitude, sc.switches.jitter == "unit")
        + sp.w_obstacle * unit_sum(st.obstacles, sp.obstacle_range)
    )
    v = unit(f)
    return p + sp.speed * v, v


def shepherd_step(sc: Any, st: EnvState, ud: np.ndarray) -> tuple[np.ndarray, StepInfo]:
    stp = sc.strombom
    p, s = st.sheep, st.dogs[0]
    n = p.shape[0]
    gamma = p.mean(0)
    dist = np.linalg.norm(p - gamma, axis=1)
    ra = sc.strombom_ra
    if dist.max() <= grouping_radius(n, ra):
        target = gamma + drive_offset(n, ra) * unit((gamma - np.array(sc.arena.goal))[None])[0]
        mode = 1
    else:
        far = int(np.argmax(dist))
        target = p[far] + ra * unit((p[far] - gamma)[None])[0]
        mode = 0
    stalled = np.linalg.norm(p - s, axis=1).min() < stp.stall_factor * ra
    speed = sc.dog_speed * (stp.stall_speed if stalled else 1.0)
    g = unit((target - s)[None])[0]
    if sc.switches.strombom_variant == "authors-code":
        heading = g + sc.dog.w_jitter * jitter(ud[:1], sc.dog.jitter_amplitude, sc.switches.jitter == "unit")[0]
        if sc.switches.dog_obstacle_repulsion and st.obstacles.shape[0] > 0:
            diff, dist = pairs(s[None], st.obstacles)
            heading = heading + sc.dog.w_obstacle * ((dist < sc.dog.obstacle_range)[..., None] * unit(diff)).sum(1)[0]
    else:
        a = 2 * math.pi * ud[0, 0]
        heading = unit((g + stp.w_noise * np.array([math.cos(a), math.sin(a)]))[None])[0]
    return (s + speed * heading)[None], StepInfo(target[None], np.array([mode]))
