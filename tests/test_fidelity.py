"""The authors' code under ``authors-code`` (issue 11): its Strömbom r_a, its shared start stream, and the
obstacle terms as the C++ has them (Behaviors.cpp, Flock.cpp, Terrain.cpp, Sim.cpp of the first commit)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from shepherding import Scenario, Switches, simulate
from shepherding.engine.reference import EnvState
from shepherding.engine.rng import SharedStream
from shepherding.init.patterns import PATTERNS
from shepherding.kernels import pack
from shepherding.models.strombom import flock, shepherd
from shepherding.simulate import initial_state

from helpers import kernel_steps, reference_steps

# --- Strömbom's r_a -------------------------------------------------------------------------------


@pytest.mark.parametrize(("profile", "ra"), [("paper", 2.0), ("paper-text", 2.0), ("authors-code", 0.4)])
def test_strombom_ra_sets_every_range_it_scales(profile, ra):
    n = 50
    sc = Scenario(model="strombom", n_sheep=n, profile=profile)
    assert sc.strombom_ra == ra
    rows = pack([sc], np.float64)
    assert rows.fprm[0, flock.RA] == pytest.approx(ra)  # sheep-sheep repulsion
    assert rows.sprm[0, shepherd.RA] == pytest.approx(ra)  # the collecting offset
    assert rows.sprm[0, shepherd.FN] == pytest.approx(ra * n ** (2 / 3))  # f(N)
    assert rows.sprm[0, shepherd.PD] == pytest.approx(ra * math.sqrt(n))  # driving offset
    assert rows.sprm[0, shepherd.STALL] == pytest.approx(3 * ra)  # stall radius


def test_strombom_range_follows_the_sheep_avoidance_range():
    sc = Scenario(model="strombom", profile="authors-code").replace(**{"sheep.avoidance_range": 0.7})
    assert sc.strombom_ra == 0.7
    assert sc.replace(**{"switches.strombom_range": "strombom"}).strombom_ra == 2.0


def _one_dog_step(sc: Scenario, sheep: np.ndarray, dog: np.ndarray, obstacles: np.ndarray | None = None):
    k = np.zeros((0, 2)) if obstacles is None else obstacles
    state = EnvState(sheep, np.zeros_like(sheep), dog[None], k)
    draws = [(np.full((len(sheep), 2), 0.5), np.full((1, 2), 0.5), np.ones(len(sheep)))]
    return kernel_steps([sc], [state], [draws])[0], reference_steps(sc, state, draws)


@pytest.mark.parametrize(("profile", "stalls"), [("paper", True), ("authors-code", False)])
def test_stall_radius_is_three_r_a(profile, stalls):
    """A shepherd 1.5 from the nearest sheep stalls inside 3 x 2 = 6, not inside the code's 3 x 0.4 = 1.2."""
    sc = Scenario(model="strombom", n_sheep=3, speed_ratio=1.25, profile=profile)
    sheep = np.array([[25.0, 30.0], [26.0, 30.0], [25.5, 31.0]])
    dog = np.array([25.5, 32.5])
    kernel, ref = _one_dog_step(sc, sheep, dog)
    for out in (kernel, ref):
        moved = np.linalg.norm(out.dogs[0] - dog)
        assert (moved == 0.0) if stalls else moved == pytest.approx(1.25, abs=0.05)


def test_code_shepherd_collects_from_r_a_behind_the_furthest_sheep():
    """f(N) = 0.4 N^(2/3) = 0.84 for N = 3: a flock of radius ~1 is not grouped, so the dog collects from
    0.4 (not 2) behind the furthest sheep."""
    sc = Scenario(model="strombom", n_sheep=3, profile="authors-code")
    sheep = np.array([[25.0, 30.0], [25.0, 31.0], [28.0, 30.0]])
    kernel, ref = _one_dog_step(sc, sheep, np.array([25.0, 45.0]))
    gamma = sheep.mean(0)
    far = sheep[2]
    expected = far + 0.4 * (far - gamma) / np.linalg.norm(far - gamma)
    np.testing.assert_allclose(kernel.targets[0], expected, atol=1e-12)
    np.testing.assert_allclose(ref.targets[0], expected, atol=1e-12)


def test_code_shepherd_feels_obstacles_as_unit_vectors():
    """With ForceRegulated=0 the code's dog adds W_beta_o unit(b - o) per obstacle within 5, unregulated."""
    base = Scenario(model="strombom", n_sheep=3, speed_ratio=1.0, profile="authors-code")
    sheep = np.array([[25.0, 20.0], [25.4, 20.0], [25.2, 20.3]])  # grouped: the dog drives, target far north
    dog = np.array([25.0, 40.0])
    obstacle = np.array([[29.0, 40.0]])
    kernel_on, ref_on = _one_dog_step(base, sheep, dog, obstacle)
    off = base.replace(**{"switches.dog_obstacle_repulsion": False})
    kernel_off, ref_off = _one_dog_step(off, sheep, dog, obstacle)
    # the obstacle, 4 east of the dog, pushes it W_beta_o = 2 west whatever the distance (no M1)
    np.testing.assert_allclose(kernel_on.dogs - kernel_off.dogs, [[-2.0, 0.0]], atol=1e-12)
    np.testing.assert_allclose(ref_on.dogs - ref_off.dogs, [[-2.0, 0.0]], atol=1e-12)


# --- the shared start stream ----------------------------------------------------------------------


def _word(fraction: float) -> int:
    """The 32-bit word a real draw came from: value = lo + (hi - lo) w / 2^32."""
    return round(fraction * 2**32)


@pytest.mark.parametrize("seed", [0, 1, 7, 123])
def test_shared_stream_couples_dog_sheep_and_obstacles(seed):
    sc = Scenario(profile="authors-code", n_sheep=20, n_dogs=2, density=0.01)
    assert sc.switches.init_stream == "shared" and sc.dog_start == "box"
    sheep, dogs, obstacles, _, _ = initial_state(sc, seed)
    w0 = _word((dogs[0, 0] - 15.0) / 20.0)  # dog 0's x is word 0 ...
    w1 = _word((dogs[0, 1] - 45.0) / 5.0)  # ... its y word 1
    # sheep 0: cell from word 0 (w mod 25 for P1's 25 cells), x in the cell from word 1
    row, col = divmod(PATTERNS["P1"][w0 % 25], 5)
    assert 20 + 2 * col <= sheep[0, 0] < 22 + 2 * col and 20 + 2 * row <= sheep[0, 1] < 22 + 2 * row
    assert _word((sheep[0, 0] - (20 + 2 * col)) / 2.0) == w1
    # obstacle 0 reuses words 0 and 1 as integers in 0..50
    np.testing.assert_array_equal(obstacles[0], [w0 % 51, w1 % 51])
    # sheep 0's y is word 2, dog 1's x and obstacle 1's x too
    w2 = _word((sheep[0, 1] - (20 + 2 * row)) / 2.0)
    assert _word((dogs[1, 0] - 15.0) / 20.0) == w2
    assert obstacles[1, 0] == w2 % 51


def test_independent_stream_has_no_coupling():
    sc = Scenario(profile="authors-code", n_sheep=20, n_dogs=2, density=0.01).replace(
        **{"switches.init_stream": "independent"}
    )
    coupled = 0
    for seed in range(20):
        _, dogs, obstacles, _, _ = initial_state(sc, seed)
        w0 = _word((dogs[0, 0] - 15.0) / 20.0)
        coupled += obstacles[0, 0] == w0 % 51
    assert coupled <= 3  # 20 / 51 expected by chance


@pytest.mark.parametrize("pattern", list(PATTERNS))
def test_shared_stream_keeps_every_start_inside_its_region(pattern):
    sc = Scenario(profile="authors-code", n_sheep=60, n_dogs=5, density=0.05, pattern=pattern)
    sheep, dogs, obstacles, _, _ = initial_state(sc, 5)
    cells = np.floor((sheep - 20.0) / 2.0).astype(int)
    assert set((5 * cells[:, 1] + cells[:, 0]).tolist()) <= set(PATTERNS[pattern])
    assert ((dogs >= [15, 45]) & (dogs < [35, 50])).all()
    assert obstacles.shape == (sc.n_obstacles, 2) and np.isin(obstacles, np.arange(51)).all()
    again = initial_state(sc, 5)
    np.testing.assert_array_equal(again[0], sheep)  # a function of the seed
    np.testing.assert_array_equal(again[2], obstacles)


def test_stream_reader_rejects_the_incomplete_block_like_msvc():
    """uniform_int_distribution(0, 24): words >= 25 * floor((2^32 - 1) / 25) are redrawn."""
    stream = SharedStream(np.random.default_rng(0))
    limit = 25 * ((2**32 - 1) // 25)
    stream._words = [limit, limit - 1, 7]  # the first is rejected, the second gives (limit - 1) mod 25 = 24
    reader = stream.reader()
    assert reader.integer(0, 24) == 24 and reader.position == 2
    assert reader.integer(0, 24) == 7
    other = stream.reader()  # a second copy starts at word 0 again
    assert other.real(0.0, 1.0) == limit / 2**32


def test_shared_stream_changes_the_runs_but_not_the_dynamics_streams():
    sc = Scenario(profile="authors-code", n_sheep=30, max_steps=300)
    ind = sc.replace(**{"switches.init_stream": "independent"})
    a, b = initial_state(sc, 3), initial_state(ind, 3)
    assert not np.array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[3], b[3])  # same dynamics stream
    np.testing.assert_array_equal(a[4], b[4])
    res = simulate([sc, ind], [3, 3])
    assert res.steps[0] != res.steps[1] or not np.array_equal(res.fraction_in_goal[0], res.fraction_in_goal[1])


# --- obstacles as the code has them (Behaviors.cpp CollisionAvoidanceStaticObstacles) --------------


def _obstacle_only(k: float) -> Scenario:
    """One sheep feeling only obstacles: every other weight zero, so unit(F) is the obstacle term's direction."""
    return Scenario(n_sheep=1, n_dogs=1, switches=Switches(decay_k=k)).replace(
        **{"sheep.w_cohesion": 0.0, "sheep.w_dog": 0.0, "sheep.w_inertia": 0.0, "sheep.w_jitter": 0.0}
    )


def _sheep_step(sc: Scenario, sheep, obstacles, dog=(25.0, 49.0)):
    state = EnvState(np.array([sheep], float), np.zeros((1, 2)), np.array([dog], float), np.array(obstacles, float))
    draws = [(np.full((1, 2), 0.5), np.full((1, 2), 0.5), np.ones(0))]
    return kernel_steps([sc], [state], [draws])[0], reference_steps(sc, state, draws)


@pytest.mark.parametrize("k", [1.0, 2.0])
def test_obstacle_push_decays_as_exp_minus_k_d_over_5(k):
    """Obstacles 1 east and 3 north: F = -e^{-k/5} x - e^{-3k/5} y, measured to the centres (radius unused)."""
    sc = _obstacle_only(k)
    p = np.array([20.0, 20.0])
    for out in _sheep_step(sc, p, [[21.0, 20.0], [20.0, 23.0]]):
        step = out.sheep[0] - p
        assert np.linalg.norm(step) == pytest.approx(1.0)  # the sheep still steps S_pi
        assert step[1] / step[0] == pytest.approx(math.exp(-3 * k / 5) / math.exp(-k / 5))


def test_obstacle_range_is_strict_and_coincident_obstacles_add():
    sc = _obstacle_only(1.0)
    p = np.array([20.0, 20.0])
    # one obstacle exactly 5 west (outside: d < 5 is strict), a doubled one 2 north, a single one 2 east
    for out in _sheep_step(sc, p, [[15.0, 20.0], [20.0, 22.0], [20.0, 22.0], [22.0, 20.0]]):
        step = out.sheep[0] - p
        assert step[1] / step[0] == pytest.approx(2.0)  # the lattice duplicate pushes twice as hard


def test_no_hard_obstacle_or_field_boundary():
    """Obstacles are soft points and the field has no fence: a sheep driven at an obstacle ends inside its
    drawn disc, and one outside the field keeps walking out."""
    sc = Scenario(n_sheep=1, n_dogs=1, speed_ratio=1.0).replace(**{"sheep.w_dog": 10.0})
    for out in _sheep_step(sc, [20.0, 20.7], [[20.0, 20.0]], dog=(20.0, 22.0)):
        assert np.linalg.norm(out.sheep[0] - [20.0, 20.0]) < sc.arena.obstacle_radius
    for out in _sheep_step(sc, [-0.5, 20.0], [[0.0, 20.0]], dog=(2.0, 20.0)):
        assert out.sheep[0, 0] < -1.4
