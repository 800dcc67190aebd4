"""NumPy reference of the El-Fiqi sheep and dogs (docs/model.md#elfiqi), vectorised over agents.

Random draws are given: ``us`` (N,2) for the sheep and ``ud`` (M,2) for the dogs, U[0,1).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from shepherding.engine.reference import EnvState, StepInfo, angdiff, jitter, m1_sum, pairs, unit


def sheep_step(sc: Any, st: EnvState, us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    sp, sw = sc.sheep, sc.switches
    k = sw.decay_k
    p = st.sheep
    n = p.shape[0]
    diff, d = pairs(p, p)
    others = ~np.eye(n, dtype=bool)
    # 1. dogs: M1(S_beta/S_pi, d, R2, R2+R3)
    f_dog = m1_sum(p, st.dogs, sc.speed_ratio, sp.dog_sensing_range, k, sc.dog.r3)
    # 2. cohesion toward the mean of neighbours within R^s
    nb = others & (d < sp.cohesion_range)
    cnt = nb.sum(1)
    mean = np.where(cnt[:, None] > 0, (nb[..., None] * p[None, :, :]).sum(1) / np.maximum(cnt, 1)[:, None], p)
    f_coh = unit(mean - p)
    # 3. collision avoidance, M2
    close = others & (d < sp.avoidance_range)
    kk = close.sum(1)
    norm = np.full(n, math.sqrt(n)) if sw.m2_normaliser == "N" else np.sqrt(np.maximum(kk, 1))
    w = np.where(close, np.exp(-k * d / sp.avoidance_range), 0.0)
    f_avoid = (w[..., None] * unit(diff)).sum(1) / norm[:, None]
    # 4. jitter, 6. obstacles: M1(S_pi, d, 0, R^a_pi_o)
    f_eps = jitter(us, sp.jitter_amplitude, sw.jitter == "unit")
    f_obs = m1_sum(p, st.obstacles, sp.speed, sp.obstacle_range, k, sp.obstacle_range)
    f = (
        sp.w_inertia * st.heading
        + sp.w_cohesion * f_coh
        + sp.w_dog * f_dog
        + sp.w_avoidance * f_avoid
        + sp.w_jitter * f_eps
        + sp.w_obstacle * f_obs
    )
    v = unit(f)
    return p + sp.speed * v, v


def targets(sc: Any, st: EnvState) -> StepInfo:
    p, b = st.sheep, st.dogs
    m_dogs = b.shape[0]
    r1, r2 = sc.r1, sc.dog.r2
    gamma = p.mean(0)
    dist = np.linalg.norm(p - gamma, axis=1)
    out = dist > r1
    drive_dir = unit((gamma - np.array(sc.arena.goal))[None])[0]
    drive_point = gamma + (r1 + r2) * drive_dir
    targets = np.zeros((m_dogs, 2))
    modes = np.zeros(m_dogs, dtype=np.int64)
    if m_dogs == 1:
        if out.any():
            far = int(np.argmax(dist))
            targets[0] = p[far] + r2 * unit((p[far] - gamma)[None])[0]
        else:
            targets[0] = drive_point
            modes[0] = 1
        return StepInfo(targets, modes)
    remaining = out.copy()
    drivers = []
    for j in range(m_dogs):
        if remaining.any():
            d2 = np.where(remaining, ((p - b[j]) ** 2).sum(1), np.inf)
            kj = int(np.argmin(d2))
            remaining[kj] = False
            targets[j] = p[kj] + r2 * unit((p[kj] - gamma)[None])[0]
        else:
            drivers.append(j)
    if not drivers:
        return StepInfo(targets, modes)
    sw = sc.switches
    if sw.formation_spacing == "all":
        theta_dist = 0.5 * (22 / 7) / m_dogs
    else:
        theta_dist = math.pi / (2 * len(drivers))
    for m, j in enumerate(drivers):
        modes[j] = 1 + m
        if m == 0:
            targets[j] = drive_point
            continue
        if sw.formation_roles == "absolute" and m >= 2:
            ref, left = j - 2, (j + 1) % 2 == 0
        else:
            ref, left = (drivers[0] if m <= 2 else drivers[m - 2]), m % 2 == 1
        rel = b[ref] - gamma
        theta = math.atan2(rel[1], rel[0]) + (-theta_dist if left else theta_dist)
        targets[j] = gamma + np.hypot(*rel) * np.array([math.cos(theta), math.sin(theta)])
    return StepInfo(targets, modes)


def move(sc: Any, st: EnvState, info: StepInfo, ud: np.ndarray) -> np.ndarray:
    d, sw = sc.dog, sc.switches
    k = sw.decay_k
    b = st.dogs
    f = unit(info.targets - b) + d.w_jitter * jitter(ud, d.jitter_amplitude, sw.jitter == "unit")
    diff, dist = pairs(b, b)
    near = (dist < d.avoidance_range) & ~np.eye(b.shape[0], dtype=bool)
    w = np.where(near, np.exp(-k * dist / d.avoidance_range), 0.0)
    cnt = near.sum(1)
    f_bb = (w[..., None] * unit(diff)).sum(1) / np.sqrt(np.maximum(cnt, 1))[:, None]
    f = f + d.w_avoidance * f_bb
    if sw.dog_obstacle_repulsion:
        f = f + d.w_obstacle * m1_sum(b, st.obstacles, 1.0, d.obstacle_range, k, d.obstacle_range)
    step = sc.dog_speed * f
    if sw.dog_step_clip:
        length = np.linalg.norm(step, axis=1, keepdims=True)
        step = np.where(length > sc.dog_speed, step * sc.dog_speed / np.maximum(length, 1e-300), step)
    proposed = b + step
    return circular_path(sc, st, info, proposed)


def circular_path(sc: Any, st: EnvState, info: StepInfo, proposed: np.ndarray) -> np.ndarray:
    sw = sc.switches
    if not sw.circular_path:
        return proposed
    p, b = st.sheep, st.dogs
    gamma = p.mean(0)
    furthest = np.linalg.norm(p - gamma, axis=1).max()
    base = max(furthest, sc.r1) if sw.outer_circle == "furthest" else sc.r1
    r_out = base + sc.dog.r2 + sc.dog.r3
    rel_p = proposed - gamma
    rel_t = info.targets - gamma
    rel_b = b - gamma
    theta_p = np.arctan2(rel_p[:, 1], rel_p[:, 0])
    theta_t = np.arctan2(rel_t[:, 1], rel_t[:, 0])
    inside = np.linalg.norm(rel_p, axis=1) < r_out
    off_bearing = angdiff(theta_p, theta_t, sw.angle_wrap) > sc.dog.bearing_tolerance
    fix = inside & off_bearing
    r = np.minimum(r_out, np.linalg.norm(rel_b, axis=1) + sc.dog_speed)
    theta = theta_p
    if sw.bearing_quantised:
        step = sc.dog.bearing_step
        sp_ = np.mod(np.arctan2(rel_b[:, 1], rel_b[:, 0]), 2 * math.pi)
        tp = np.mod(theta_p, 2 * math.pi)
        diff = sp_ - tp
        cw = (diff > 0) & (diff < math.pi)
        theta = np.where(
            cw, sp_ - step * np.ceil(diff / step), sp_ + step * np.ceil(np.mod(tp - sp_, 2 * math.pi) / step)
        )
    fixed = gamma + r[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    return np.where(fix[:, None], fixed, proposed)


def dogs_step(sc: Any, st: EnvState, ud: np.ndarray) -> tuple[np.ndarray, StepInfo]:
    """The dogs' new positions and this step's targets and modes."""
    info = targets(sc, st)
    return move(sc, st, info, ud), info
