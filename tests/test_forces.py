"""Each force and each dog rule against values computed by hand from docs/model.md#elfiqi and docs/model.md#strombom.

Every case runs through both the Numba kernel and the NumPy reference (``one_step`` asserts that they
agree) and is then checked against numbers worked out here from docs/model.md's formulas. The sheep step
only reveals the direction of the fused force, so each force is measured against a known gauge: the
previous heading (W_pi_v = 0.5) or a second force of known size.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from shepherding import DogParams, Scenario, SheepParams, StrombomParams, Switches
from shepherding.engine.world import role_name

from helpers import one_step, unit

E = math.exp
ZERO_WEIGHTS = dict(w_cohesion=0.0, w_avoidance=0.0, w_dog=0.0, w_obstacle=0.0, w_inertia=0.0, w_jitter=0.0)


def sheep_only(n_dogs: int = 1, switches: Switches | None = None, **weights: float) -> Scenario:
    """Sheep feel only the forces named in ``weights``; dogs keep still (no jitter, no target pull)."""
    return Scenario(
        n_sheep=2,
        n_dogs=n_dogs,
        speed_ratio=1.5,
        sheep=SheepParams(**{**ZERO_WEIGHTS, **weights}),
        switches=switches or Switches(decay_k=1.0),
    )


# --- sheep forces (docs/model.md#sheep-forces) --------------------------------------------------


def test_dog_repulsion_m1_with_speed_ratio():
    # d = 5, s = S_beta/S_pi = 1.5, k = 1, R3 = 10: F = 1.5 e^{-0.5} unit(p - b) = 1.5 e^{-0.5} (-0.6, -0.8)
    sc = sheep_only(w_dog=1.0, w_inertia=0.5)
    r = one_step(sc, sheep=[[0, 0], [40, 40]], dogs=[[3, 4]], heading=[[0, 1], [0, 1]])
    f = 0.5 * np.array([0, 1]) + 1.5 * E(-0.5) * np.array([-0.6, -0.8])
    np.testing.assert_allclose(r.heading[0], unit(f), atol=1e-12)
    np.testing.assert_allclose(r.sheep[0], unit(f), atol=1e-12)  # S_pi = 1 from the origin


def test_dog_repulsion_decay_k2_and_range_cut():
    sc = sheep_only(w_dog=1.0, w_inertia=0.5, switches=Switches(decay_k=2.0))
    r = one_step(sc, sheep=[[0, 0], [200, 0]], dogs=[[3, 4]], heading=[[0, 1], [0, 1]])
    f = 0.5 * np.array([0, 1]) + 1.5 * E(-1.0) * np.array([-0.6, -0.8])
    np.testing.assert_allclose(r.heading[0], unit(f), atol=1e-12)
    # the second sheep is 197 > R_pi_beta = 65 from the dog: no escape force, heading kept
    np.testing.assert_allclose(r.heading[1], [0, 1], atol=1e-12)


def test_cohesion_towards_neighbours_within_sensing_range():
    # neighbours of sheep 0 within R^s = 3: (1,0), (0,2); (5,5) is out. Lambda = (0.5, 1).
    sc = sheep_only(w_cohesion=1.05, w_inertia=0.5).replace(n_sheep=4)
    r = one_step(sc, sheep=[[0, 0], [1, 0], [0, 2], [5, 5]], dogs=[[100, 100]], heading=[[1, 0]] * 4)
    f = 0.5 * np.array([1, 0]) + 1.05 * unit([0.5, 1])
    np.testing.assert_allclose(r.heading[0], unit(f), atol=1e-12)
    # (5,5) has no neighbour within 3: cohesion is zero, heading unchanged
    np.testing.assert_allclose(r.heading[3], [1, 0], atol=1e-12)


def test_collision_avoidance_m2_neighbour_normaliser():
    # K_0 = {(0.2,0), (0,-0.3)}: sum e^{-0.2/0.4}(-1,0) + e^{-0.3/0.4}(0,1), divided by sqrt(|K|) = sqrt(2)
    sc = sheep_only(w_avoidance=2.0, w_inertia=0.5).replace(n_sheep=4)
    sheep = [[0, 0], [0.2, 0], [0, -0.3], [10, 10]]
    r = one_step(sc, sheep=sheep, dogs=[[100, 100]], heading=[[1, 0]] * 4)
    avoid = (E(-0.5) * np.array([-1, 0]) + E(-0.75) * np.array([0, 1])) / math.sqrt(2)
    np.testing.assert_allclose(r.heading[0], unit(0.5 * np.array([1, 0]) + 2 * avoid), atol=1e-12)


def test_collision_avoidance_m2_total_normaliser():
    sw = Switches(decay_k=1.0, m2_normaliser="N")
    sc = sheep_only(w_avoidance=2.0, w_inertia=0.5, switches=sw).replace(n_sheep=4)
    sheep = [[0, 0], [0.2, 0], [0, -0.3], [10, 10]]
    r = one_step(sc, sheep=sheep, dogs=[[100, 100]], heading=[[1, 0]] * 4)
    avoid = (E(-0.5) * np.array([-1, 0]) + E(-0.75) * np.array([0, 1])) / math.sqrt(4)
    np.testing.assert_allclose(r.heading[0], unit(0.5 * np.array([1, 0]) + 2 * avoid), atol=1e-12)


def test_coincident_sheep_give_no_nan():
    sc = Scenario(n_sheep=3, switches=Switches(decay_k=1.0))
    r = one_step(sc, sheep=[[25, 25], [25, 25], [25, 25]], dogs=[[25, 47]], heading=[[0, 0]] * 3)
    assert np.isfinite(r.sheep).all() and np.isfinite(r.heading).all() and np.isfinite(r.dogs).all()
    # only the dog's escape force is non-zero: all three run straight away from it, one step each
    np.testing.assert_allclose(r.sheep, [[25, 24]] * 3, atol=1e-12)


def test_obstacle_repulsion():
    # obstacle at distance 3: M1(s=S_pi=1, d=3, 0, 5) = e^{-3/5}, away from it, weight 3
    sc = sheep_only(w_obstacle=3.0, w_inertia=0.5)
    r = one_step(sc, sheep=[[0, 0], [30, 30]], dogs=[[100, 100]], heading=[[1, 0]] * 2, obstacles=[[0, 3], [40, 0]])
    np.testing.assert_allclose(r.heading[0], unit(np.array([0.5, 0]) + 3 * E(-0.6) * np.array([0, -1])), atol=1e-12)
    np.testing.assert_allclose(r.heading[1], [1, 0], atol=1e-12)  # nothing within 5


def test_box_jitter_and_unit_noise():
    sc = sheep_only(w_jitter=0.3, w_inertia=0.5)
    # box: 0.3 * 0.05 * (2u - 1) per axis
    r = one_step(sc, sheep=[[0, 0], [30, 30]], dogs=[[100, 100]], heading=[[1, 0]] * 2, us=[[0.75, 0.25], [1, 0]])
    np.testing.assert_allclose(r.heading[0], unit([0.5 + 0.3 * 0.025, -0.3 * 0.025]), atol=1e-12)
    np.testing.assert_allclose(r.heading[1], unit([0.5 + 0.3 * 0.05, -0.3 * 0.05]), atol=1e-12)
    # unit-vector noise (docs/model.md#switch-jitter): angle 2 pi u0
    sc = sheep_only(w_jitter=0.3, w_inertia=0.5, switches=Switches(jitter="unit"))
    r = one_step(sc, sheep=[[0, 0], [30, 30]], dogs=[[100, 100]], heading=[[1, 0]] * 2, us=[[0.25, 0.9], [0.5, 0.1]])
    np.testing.assert_allclose(r.heading[0], unit([0.5, 0.3]), atol=1e-12)
    np.testing.assert_allclose(r.heading[1], unit([0.5 - 0.3, 0.0]), atol=1e-12)


def test_sheep_step_length_is_speed():
    sc = Scenario(n_sheep=3, sheep=SheepParams(speed=0.7))
    r = one_step(sc, sheep=[[20, 20], [21, 20.5], [22, 22]], dogs=[[25, 40]], us=[[0.1, 0.9], [0.3, 0.3], [0.8, 0.6]])
    start = np.array([[20, 20], [21, 20.5], [22, 22]])
    np.testing.assert_allclose(np.linalg.norm(r.sheep - start, axis=1), 0.7, atol=1e-12)


# --- single dog (docs/model.md#single-dog) ------------------------------------------------------

# Two sheep around Gamma = (25, 25) with R^a = 0.5: R1 = 0.5 sqrt(4) = 1 exactly, so the driving point
# Gamma + (R1 + R2) unit(Gamma - P_G) is exactly (25, 20) and a dog can stand exactly on it.
PAIR = [[24.75, 25], [25.25, 25]]
DRIVE_POINT = np.array([25.0, 20.0])
STILL_DOG = DogParams(w_jitter=0.0)


def dog_scenario(n_sheep: int = 2, n_dogs: int = 1, dog: DogParams = STILL_DOG, **switches) -> Scenario:
    return Scenario(
        n_sheep=n_sheep,
        n_dogs=n_dogs,
        speed_ratio=1.5,
        sheep=SheepParams(avoidance_range=0.5),
        dog=dog,
        switches=Switches(**switches),
    )


def test_driving_point_behind_flock():
    r = one_step(dog_scenario(circular_path=False), sheep=PAIR, dogs=[[40, 40]])
    np.testing.assert_allclose(r.targets[0], DRIVE_POINT, atol=1e-12)
    assert r.modes[0] == 1
    np.testing.assert_allclose(r.dogs[0], [40, 40] + 1.5 * unit(DRIVE_POINT - [40, 40]), atol=1e-12)


def test_collecting_point_behind_furthest_sheep():
    # sheep (20,20), (20,22), (26,20): Gamma = (22, 20.667), R1 = 0.5 sqrt(6) = 1.22; the furthest is (26,20)
    sheep = np.array([[20, 20], [20, 22], [26, 20]])
    gamma = sheep.mean(0)
    r = one_step(dog_scenario(3, circular_path=False), sheep=sheep, dogs=[[40, 40]])
    np.testing.assert_allclose(r.targets[0], sheep[2] + 4 * unit(sheep[2] - gamma), atol=1e-12)
    assert r.modes[0] == 0


def test_dog_exactly_on_its_target_stays():
    r = one_step(dog_scenario(circular_path=False), sheep=PAIR, dogs=[DRIVE_POINT])
    assert np.isfinite(r.dogs).all()
    np.testing.assert_array_equal(r.dogs[0], DRIVE_POINT)  # unit(0) = 0 and no jitter


def test_dog_jitter_box():
    # W_e_beta F_eps = 0.3 * 0.05 * (2u - 1): u = (1, 0) -> (0.015, -0.015), times S_beta = 1.5
    sc = dog_scenario(dog=DogParams(), circular_path=False)
    r = one_step(sc, sheep=PAIR, dogs=[DRIVE_POINT], ud=[[1.0, 0.0]])
    np.testing.assert_allclose(r.dogs[0], DRIVE_POINT + 1.5 * np.array([0.015, -0.015]), atol=1e-12)


def test_dog_obstacle_repulsion_switch():
    # dog on its target; obstacle 3 to its east: F = W_beta_o e^{-3/5} (-1, 0) = 2 e^{-0.6} (-1, 0) when on
    obs = [DRIVE_POINT + np.array([3.0, 0.0])]
    on = dog_scenario(circular_path=False, dog_obstacle_repulsion=True)
    r = one_step(on, sheep=PAIR, dogs=[DRIVE_POINT], obstacles=obs)
    np.testing.assert_allclose(r.dogs[0], DRIVE_POINT - [1.5 * 2 * E(-0.6), 0], atol=1e-12)
    off = dog_scenario(circular_path=False)
    np.testing.assert_array_equal(one_step(off, sheep=PAIR, dogs=[DRIVE_POINT], obstacles=obs).dogs[0], DRIVE_POINT)


def test_dog_step_clip():
    # unit(P* - b) + 2 e^{-0.1} (0, 1) has length > 1: the step is clipped to S_beta
    sc = dog_scenario(circular_path=False, dog_obstacle_repulsion=True, dog_step_clip=True)
    r = one_step(sc, sheep=PAIR, dogs=[[40, 40]], obstacles=[[40, 39.5]])
    assert np.linalg.norm(r.dogs[0] - [40, 40]) == pytest.approx(1.5, abs=1e-12)
    free = one_step(
        sc.replace(**{"switches.dog_step_clip": False}), sheep=PAIR, dogs=[[40, 40]], obstacles=[[40, 39.5]]
    )
    assert np.linalg.norm(free.dogs[0] - [40, 40]) > 1.6


# --- circular path (docs/model.md#circular-path) ------------------------------------------------
# With PAIR: furthest sheep 0.25 < R1 = 1, so R_out = 1 + 4 + 10 = 15. The target (25, 20) has bearing -pi/2.


def test_circular_path_projects_back_onto_circle():
    b = np.array([40.0, 25.0])  # due east, distance 15
    r = one_step(dog_scenario(bearing_quantised=False), sheep=PAIR, dogs=[b])
    b_prop = b + 1.5 * unit(DRIVE_POINT - b)  # inside 15 and ~0.1 rad off a bearing of -pi/2
    theta = math.atan2(b_prop[1] - 25, b_prop[0] - 25)
    radius = min(15, 15 + 1.5)
    np.testing.assert_allclose(r.dogs[0], [25 + radius * math.cos(theta), 25 + radius * math.sin(theta)], atol=1e-12)


def test_circular_path_quantised_bearing():
    b = np.array([40.0, 25.0])
    r = one_step(dog_scenario(bearing_quantised=True), sheep=PAIR, dogs=[b])
    b_prop = b + 1.5 * unit(DRIVE_POINT - b)
    tp = math.atan2(b_prop[1] - 25, b_prop[0] - 25) % (2 * math.pi)  # just below 2 pi
    sp = 0.0  # current bearing; sp - tp < 0, so the code walks counter-clockwise in 0.1-rad steps
    theta = sp + 0.1 * math.ceil(((tp - sp) % (2 * math.pi)) / 0.1)  # first multiple of 0.1 past tp
    assert 0 < theta - tp <= 0.1
    np.testing.assert_allclose(r.dogs[0], [25 + 15 * math.cos(theta), 25 + 15 * math.sin(theta)], atol=1e-12)


def test_circular_path_lets_dog_in_near_target_bearing():
    # dog due north at distance 16, heading for the target: within 0.2 rad of its bearing, so it enters
    b = np.array([25.5, 9.0])
    r = one_step(dog_scenario(), sheep=PAIR, dogs=[b])
    np.testing.assert_allclose(r.dogs[0], b + 1.5 * unit(DRIVE_POINT - b), atol=1e-12)


def test_circular_path_fixed_outer_circle_and_off():
    # strays at distance 6 > R1 = 0.5 sqrt(8): "furthest" R_out = 6 + 14 = 20, "fixed" R1 + 14 = 15.41.
    # The dog collects (19, 25) from (15, 25); its proposed position (40.5, 25) is 15.5 from Gamma.
    sheep = [[19, 25], [31, 25], [25, 25], [25, 25]]
    b = np.array([42.0, 25.0])
    free = b + 1.5 * unit(np.array([15, 25]) - b)
    fixed = one_step(dog_scenario(4, outer_circle="fixed"), sheep=sheep, dogs=[b])
    np.testing.assert_allclose(fixed.dogs[0], free, atol=1e-12)
    off = one_step(dog_scenario(4, circular_path=False), sheep=sheep, dogs=[b])
    np.testing.assert_allclose(off.dogs[0], free, atol=1e-12)
    furthest = one_step(dog_scenario(4, bearing_quantised=False), sheep=sheep, dogs=[b])
    np.testing.assert_allclose(furthest.dogs[0], [25 + min(20, 17 + 1.5), 25], atol=1e-12)


def test_raw_angle_difference_switch():
    # goal east of the flock: the target bearing is just above -pi; the dog, west and a little south,
    # proposes a bearing just below +pi. Wrapped they differ by ~0.08 < 0.2 (it enters); raw by ~2 pi.
    sc = dog_scenario(bearing_quantised=False).replace(**{"arena.goal_x": 50.0, "arena.goal_y": 25.3})
    b = np.array([12.0, 26.0])
    wrapped = one_step(sc, sheep=PAIR, dogs=[b])
    np.testing.assert_allclose(wrapped.dogs[0], b + 1.5 * unit(wrapped.targets[0] - b), atol=1e-12)
    raw = one_step(sc.replace(**{"switches.angle_wrap": False}), sheep=PAIR, dogs=[b])
    b_prop = b + 1.5 * unit(wrapped.targets[0] - b)
    theta = math.atan2(b_prop[1] - 25, b_prop[0] - 25)
    r = min(15, np.linalg.norm(b - [25, 25]) + 1.5)
    np.testing.assert_allclose(raw.dogs[0], [25 + r * math.cos(theta), 25 + r * math.sin(theta)], atol=1e-12)


# --- several dogs (docs/model.md#multi-dog) -----------------------------------------------------


def ideal_formation(m_dogs: int, gamma, rho: float, theta_c: float, theta_d: float) -> np.ndarray:
    """Where d_0..d_{M-1} stand when the formation is complete: C at theta_c, then L/R pairs."""
    pos = []
    for m in range(m_dogs):
        level = (m + 1) // 2
        sign = 0 if m == 0 else (-1 if m % 2 == 1 else 1)
        theta = theta_c + sign * level * theta_d
        pos.append([gamma[0] + rho * math.cos(theta), gamma[1] + rho * math.sin(theta)])
    return np.array(pos)


@pytest.mark.parametrize("m_dogs", range(2, 11))
def test_formation_roles_up_to_ten_dogs(m_dogs):
    # empty out-of-flock set: every dog drives. Dogs standing on their formation spots are at a fixed
    # point: each target (theta_ref -/+ pi/(2 M_d) at the reference's radius) is the dog's own spot.
    dogs = ideal_formation(m_dogs, (25, 25), 5.0, -math.pi / 2, math.pi / (2 * m_dogs))
    # (dogs sit within rounding of their targets, so unit(P* - b) is ill-conditioned: compare targets only)
    r = one_step(dog_scenario(n_dogs=m_dogs), sheep=PAIR, dogs=dogs, compare=("sheep", "targets"))
    np.testing.assert_array_equal(r.modes, np.arange(1, m_dogs + 1))
    np.testing.assert_allclose(r.targets, dogs, atol=1e-9)
    names = [role_name(int(x)) for x in r.modes]
    expected = ["C"] + [
        ("CL" if m % 2 else "CR") + ("L" if m % 2 else "R") * ((m + 1) // 2 - 1) for m in range(1, m_dogs)
    ]
    assert names == expected
    assert names[:5] == ["C", "CL", "CR", "CLL", "CRR"][:m_dogs]


def test_formation_targets_from_reference_positions():
    # 3 drivers, theta_dist = pi/6. d_1 (CL) and d_2 (CR) both take d_0's current position as reference.
    dogs = np.array([[25, 10], [10, 25], [40, 40]])
    r = one_step(dog_scenario(n_dogs=3), sheep=PAIR, dogs=dogs)
    theta0, rho0 = -math.pi / 2, 15.0
    np.testing.assert_allclose(r.targets[0], DRIVE_POINT, atol=1e-12)
    for j, sign in ((1, -1), (2, +1)):
        th = theta0 + sign * math.pi / 6
        np.testing.assert_allclose(r.targets[j], [25 + rho0 * math.cos(th), 25 + rho0 * math.sin(th)], atol=1e-12)
    # code spacing (docs/model.md#switch-formation_spacing): (22/7)/(2 M) with M all dogs; equal to pi/(2 M_d)
    # up to 22/7 vs pi here
    r = one_step(dog_scenario(n_dogs=3, formation_spacing="all"), sheep=PAIR, dogs=dogs)
    th = theta0 - (22 / 7) / 6
    np.testing.assert_allclose(r.targets[1], [25 + rho0 * math.cos(th), 25 + rho0 * math.sin(th)], atol=1e-12)


def test_collect_assignment_nearest_out_of_flock_sheep_per_dog():
    # 4 sheep: two at the centre, two strays (W and E). Dog 0 is nearest the east stray, dog 1 the west.
    sheep = np.array([[25, 25], [25, 25], [15, 25], [35, 25]])
    gamma = sheep.mean(0)
    dogs = np.array([[45, 25], [5, 25], [25, 45]])
    r = one_step(dog_scenario(4, n_dogs=3), sheep=sheep, dogs=dogs)
    np.testing.assert_array_equal(r.modes, [0, 0, 1])
    np.testing.assert_allclose(r.targets[0], sheep[3] + 4 * unit(sheep[3] - gamma), atol=1e-12)
    np.testing.assert_allclose(r.targets[1], sheep[2] + 4 * unit(sheep[2] - gamma), atol=1e-12)
    # both strays taken: dog 2 is the only driver, C
    r1 = 0.5 * math.sqrt(8)
    np.testing.assert_allclose(r.targets[2], gamma + (r1 + 4) * np.array([0, -1]), atol=1e-12)


def test_collect_assignment_when_strays_fewer_than_dogs_and_greedy_order():
    # one stray (20 sheep at the centre keep Gamma near them); dog 1 is nearer to it, but dog 0 is
    # served first (ID order) and takes it; dog 1 drives
    sheep = np.array([[25, 25]] * 20 + [[35, 25]])
    dogs = np.array([[30, 40], [36, 26]])
    r = one_step(dog_scenario(21, n_dogs=2), sheep=sheep, dogs=dogs)
    np.testing.assert_array_equal(r.modes, [0, 1])
    gamma = sheep.mean(0)
    np.testing.assert_allclose(r.targets[0], sheep[20] + 4 * unit(sheep[20] - gamma), atol=1e-12)


def test_absolute_id_roles_with_a_collector():
    # dog 0 collects, dogs 1..3 drive. Code roles: dog 1 = C, dog 2 = CL1 (ref dog 1),
    # dog 3 (ID 4, even) = L with ref = ID-2 = dog 1 (index 1): the same spot as dog 2's.
    sheep = np.array([[25, 25]] * 20 + [[35, 25]])
    dogs = np.array([[40, 25], [25, 10], [20, 11], [30, 11]])
    r = one_step(dog_scenario(21, n_dogs=4, formation_roles="absolute"), sheep=sheep, dogs=dogs)
    np.testing.assert_array_equal(r.modes, [0, 1, 2, 3])
    gamma = sheep.mean(0)
    ref = dogs[1] - gamma
    th = math.atan2(ref[1], ref[0]) - math.pi / 6  # pi / (2 * 3 drivers)
    spot = gamma + np.hypot(*ref) * np.array([math.cos(th), math.sin(th)])
    np.testing.assert_allclose(r.targets[2], spot, atol=1e-12)
    np.testing.assert_allclose(r.targets[3], spot, atol=1e-12)
    rel = one_step(dog_scenario(21, n_dogs=4), sheep=sheep, dogs=dogs)
    th_r = math.atan2(ref[1], ref[0]) + math.pi / 6  # relative roles: dog 3 is CR
    np.testing.assert_allclose(
        rel.targets[3], gamma + np.hypot(*ref) * np.array([math.cos(th_r), math.sin(th_r)]), atol=1e-12
    )


def test_dog_dog_repulsion():
    # dog 0 (C) on its target, dog 1 one unit east (< R_bb = 2): F_bb = e^{-1/2} / sqrt(1) unit(b_j - b_l),
    # weight W_beta_beta = 0.5, each pushed away from the other
    sc = dog_scenario(n_dogs=2, circular_path=False)
    b1 = DRIVE_POINT + np.array([1.0, 0.0])
    r = one_step(sc, sheep=PAIR, dogs=[DRIVE_POINT, b1])
    np.testing.assert_allclose(r.dogs[0], DRIVE_POINT + 1.5 * 0.5 * E(-0.5) * np.array([-1, 0]), atol=1e-12)
    expected1 = b1 + 1.5 * (unit(r.targets[1] - b1) + 0.5 * E(-0.5) * np.array([1, 0]))
    np.testing.assert_allclose(r.dogs[1], expected1, atol=1e-12)


# --- Strömbom (docs/model.md#strombom) -----------------------------------------------------------


def strombom(n: int, **kw) -> Scenario:
    return Scenario(model="strombom", n_sheep=n, speed_ratio=1.25, strombom=StrombomParams(**kw))


def test_strombom_shepherd_stalls_near_sheep():
    r = one_step(strombom(2), sheep=[[25, 25], [26, 25]], dogs=[[25, 30]])
    np.testing.assert_allclose(r.dogs[0], [25, 30], atol=1e-12)  # 5 < 3 r_a = 6


def test_strombom_driving_and_collecting_points():
    # N = 2: f(N) = 2 * 2^(2/3) = 3.17. Close pair -> drive from r_a sqrt(2) behind Gamma.
    r = one_step(strombom(2, w_noise=0.0), sheep=[[25, 25], [26, 25]], dogs=[[10, 10]], ud=[[0.0, 0.0]])
    gamma = np.array([25.5, 25])
    np.testing.assert_allclose(r.targets[0], gamma + 2 * math.sqrt(2) * unit(gamma - [25, 50]), atol=1e-12)
    assert r.modes[0] == 1
    np.testing.assert_allclose(r.dogs[0], np.array([10, 10]) + 1.25 * unit(r.targets[0] - [10, 10]), atol=1e-12)
    # far pair -> collect from r_a behind the furthest (the first of equals)
    r = one_step(strombom(2, w_noise=0.0), sheep=[[20, 25], [30, 25]], dogs=[[10, 10]], ud=[[0.0, 0.0]])
    np.testing.assert_allclose(r.targets[0], [18, 25], atol=1e-12)
    assert r.modes[0] == 0


def test_strombom_sheep_terms():
    # sheep 0 at origin; neighbours (1,0) [nearest], (0,3), (1.5,0.5) -> within r_a = 2: (1,0) and (1.5,0.5)
    # n = 1 nearest: LCM = (1,0). Shepherd at (0,-10): R_s = (0,1). Noise angle 2 pi * 0.25 = (0,1).
    sc = strombom(4, n_neighbours=1)
    sheep = [[0, 0], [1, 0], [0, 3], [1.5, 0.5]]
    r = one_step(sc, sheep=sheep, dogs=[[0, -10]], heading=[[1, 0]] * 4, us=[[0.25, 0]] * 4)
    ra = unit(unit([-1, 0]) + unit([-1.5, -0.5]))
    h = 0.5 * np.array([1, 0]) + 1.05 * np.array([1, 0]) + 2 * ra + 1 * np.array([0, 1]) + 0.3 * np.array([0, 1])
    np.testing.assert_allclose(r.heading[0], unit(h), atol=1e-12)
    np.testing.assert_allclose(r.sheep[0], unit(h), atol=1e-12)


def test_strombom_grazing_move_and_stay():
    # shepherd out of detection range (r_s = 5): a sheep moves only if its draw < eta (= 0.05)
    sc = strombom(2, detection_range=5.0)
    sheep, dogs = [[0, 0], [30, 30]], [[100, 100]]
    r = one_step(sc, sheep=sheep, dogs=dogs, heading=[[1, 0], [1, 0]], us=[[0.25, 0]] * 2, ug=[0.01, 0.5])
    np.testing.assert_allclose(r.sheep[0], unit([0.5, 0.3]), atol=1e-12)  # h H + e eps, no repulsion
    np.testing.assert_allclose(r.sheep[1], [30, 30], atol=1e-12)
    stay = sc.replace(**{"switches.strombom_grazing": "stay"})
    r = one_step(stay, sheep=sheep, dogs=dogs, heading=[[1, 0], [1, 0]], us=[[0.25, 0]] * 2, ug=[0.01, 0.5])
    np.testing.assert_allclose(r.sheep, sheep, atol=1e-12)


def test_strombom_authors_code_neighbour_bug():
    # distances from sheep 0: itself 0, sheep 2 at 1, sheep 1 at 2, sheep 3 at 3 -> argsort = [0, 2, 1, 3].
    # The code picks columns k with 1 <= argsort[k] <= n = 2: k = 1 (value 2) and k = 2 (value 1),
    # i.e. sheep 1 and 2 -- here by chance the two nearest; with n = 1 it picks k = 2 only (sheep 2).
    sheep = [[0, 0], [0, 2], [1, 0], [3, 0]]
    sc = strombom(4, n_neighbours=1).replace(
        **{"switches.strombom_variant": "authors-code", "sheep": SheepParams(**{**ZERO_WEIGHTS, "w_cohesion": 1.0})}
    )
    r = one_step(sc, sheep=sheep, dogs=[[100, 100]])
    np.testing.assert_allclose(r.heading[0], [1, 0], atol=1e-12)  # toward sheep 2 at (1, 0)
    sheep = [[0, 0], [1, 0], [0, 2], [3, 0]]  # argsort = [0, 1, 2, 3]: column k=1 -> sheep 1 at (1,0)
    np.testing.assert_allclose(one_step(sc, sheep=sheep, dogs=[[100, 100]]).heading[0], [1, 0], atol=1e-12)
    sheep = [[0, 0], [0, 1], [3, 0], [0, -2]]  # argsort = [0, 1, 3, 2]: column k=1 -> sheep 1 at (0,1)
    np.testing.assert_allclose(one_step(sc, sheep=sheep, dogs=[[100, 100]]).heading[0], [0, 1], atol=1e-12)
    # argsort = [0, 3, 1, 2]: value 1 sits in column 2 -> sheep 2 at (0,-3), not the nearest sheep 3 at (1,0)
    sheep = [[0, 0], [0, 2], [0, -3], [1, 0]]
    np.testing.assert_allclose(one_step(sc, sheep=sheep, dogs=[[100, 100]]).heading[0], [0, -1], atol=1e-12)
    true = sc.replace(**{"switches.strombom_variant": "true"})
    assert true.strombom_neighbours == 1
