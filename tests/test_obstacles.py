"""Non-cooperative obstacles: placement in the corridors, motion between waypoints, the
swept UAV-obstacle test, and the vectorised code against plain loops (tests/reference.py)."""

import numpy as np
import pytest

from mjcorridor.config import CorridorSampling, EnvConfig, ObstacleConfig
from mjcorridor.events import swept_close_pairs
from mjcorridor.obstacles import (
    MOBILE,
    OBSTACLE_KINDS,
    STATIC,
    ObstacleState,
    advance,
    draw,
    first_hit_substep,
    obstacle_hits,
    route_box,
    swept_within,
)
from mjcorridor.routes import PackedRoutes
from tests.reference import reference_obstacle_advance, reference_obstacle_hits

D_SAFE = 0.4


def random_routes(b, k, seed, spec=None):
    rng = np.random.default_rng(seed)
    packed = PackedRoutes(b, k)
    packed.draw(np.arange(b), k if spec is None else spec, rng=rng,
                difficulty=float(rng.uniform(0.05, 1.0)), test=False,
                sampling=CorridorSampling())
    return packed


def drawn(cfg, b=8, k=4, seed=0, spec=None):
    packed = random_routes(b, k, seed, spec)
    state = ObstacleState.empty(b, cfg)
    draw(state, np.arange(b), packed, np.random.default_rng(seed + 100))
    return packed, state


def one_world_hits(uav, obstacle, threshold=D_SAFE):
    """uav, obstacle: (S+1, 3) paths of one UAV and one obstacle in one world."""
    uav_path = np.asarray(uav, dtype=float)[:, None, None]
    obstacle_path = np.asarray(obstacle, dtype=float)[:, None, None]
    return obstacle_hits(uav_path, np.ones((1, 1), dtype=bool), obstacle_path, threshold)


# ---------------------------------------------------------------- config


def test_env_config_has_no_obstacles_by_default():
    cfg = EnvConfig().obstacles
    assert cfg.static == cfg.mobile == cfg.count == 0
    assert OBSTACLE_KINDS[STATIC] == "static" and OBSTACLE_KINDS[MOBILE] == "mobile"


@pytest.mark.parametrize("field, value", [
    ("static", -1), ("mobile", -2), ("static", 1.5), ("mobile", True), ("radius", -0.1),
    ("jitter", -1e-3), ("margin", -1.0), ("clearance", -0.5), ("speed_min", -0.1),
    ("radius", float("nan")), ("speed_min", 3.0)])
def test_bad_config_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"ObstacleConfig.{field}") as err:
        ObstacleConfig(**{field: value})
    assert "\n" not in str(err.value)


def test_mobile_obstacles_need_a_positive_top_speed():
    ObstacleConfig(mobile=0, speed_min=0.0, speed_max=0.0)            # no mobile: fine
    with pytest.raises(ValueError, match="ObstacleConfig.speed_max") as err:
        ObstacleConfig(mobile=1, speed_min=0.0, speed_max=0.0)
    assert "\n" not in str(err.value)


# ---------------------------------------------------------------- swept hits


def test_swept_helper_is_the_uav_pair_test():
    rng = np.random.default_rng(0)
    path = rng.normal(size=(2, 500, 2, 3))
    rel = path[:, :, 0] - path[:, :, 1]
    np.testing.assert_array_equal(swept_within(rel[0], rel[1], 1.0),
                                  swept_close_pairs(path, 1.0, np.array([0]),
                                                    np.array([1]))[0, :, 0])


def test_passing_through_a_static_obstacle_within_one_step_is_a_hit():
    obstacle = [[0.0, 0.3, 0.0]] * 2
    hits = one_world_hits([[-5.0, 0.0, 0.0], [5.0, 0.0, 0.0]], obstacle)
    assert hits.hit[0, 0] and hits.substep[0, 0] == 0 and hits.obstacle[0, 0] == 0
    assert hits.pairs[0, 0, 0]


def test_crossing_a_mobile_obstacle_mid_step_is_a_hit_and_end_points_far_apart():
    uav = [[-3.0, 0.0, 0.0], [3.0, 0.0, 0.0]]
    obstacle = [[0.0, -3.0, 0.0], [0.0, 3.0, 0.0]]          # both at the origin at t = 1/2
    assert one_world_hits(uav, obstacle).hit[0, 0]
    # the same lines, but the obstacle passes the crossing a quarter step later: a miss
    late = [[0.0, -4.5, 0.0], [0.0, 1.5, 0.0]]
    assert not one_world_hits(uav, late).hit[0, 0]


@pytest.mark.parametrize("radius", [0.0, 0.25])
def test_a_miss_by_threshold_plus_eps_is_not_a_hit(radius):
    threshold = D_SAFE + radius
    uav = [[-5.0, 0.0, 0.0], [5.0, 0.0, 0.0]]
    assert not one_world_hits(uav, [[0.0, threshold + 1e-9, 0.0]] * 2, threshold).hit[0, 0]
    assert one_world_hits(uav, [[0.0, threshold - 1e-9, 0.0]] * 2, threshold).hit[0, 0]
    # moving in parallel at the same velocity, threshold + eps apart all along
    beside = [[-5.0, 0.0, threshold + 1e-9], [5.0, 0.0, threshold + 1e-9]]
    assert not one_world_hits(uav, beside, threshold).hit[0, 0]


def test_first_hit_substep_and_obstacle_and_grounded_uavs():
    # 3 substeps along x; obstacle 1 sits on substep 2's segment, obstacle 0 on substep 1's
    uav = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0], [3.0, 0, 0]])
    obstacles = np.array([[[2.5, 0.1, 0.0], [1.5, 0.1, 0.0]]] * 4)          # (S+1, M, 3)
    uav_path = np.stack([uav, uav + [0, 10.0, 0]], axis=1)[:, None]         # (S+1, 1, 2, 3)
    flying = np.array([[True, True]])
    hits = obstacle_hits(uav_path, flying, obstacles[:, None], D_SAFE)
    assert hits.hit.tolist() == [[True, False]]
    assert hits.substep.tolist() == [[1, 3]] and hits.obstacle.tolist() == [[1, -1]]
    assert hits.pairs[0, 0].tolist() == [True, True]
    grounded = obstacle_hits(uav_path, np.zeros((1, 2), dtype=bool), obstacles[:, None],
                             D_SAFE)
    assert not grounded.hit.any() and not grounded.pairs.any()


def test_no_obstacles_no_hits():
    hits = obstacle_hits(np.zeros((3, 2, 4, 3)), np.ones((2, 4), dtype=bool),
                         np.zeros((3, 2, 0, 3)), D_SAFE)
    assert hits.hit.shape == (2, 4) and not hits.hit.any() and (hits.substep == 2).all()
    assert hits.pairs.shape == (2, 4, 0)
    substep = first_hit_substep(np.zeros((3, 2, 4, 3)), np.ones((2, 4), dtype=bool),
                                np.zeros((3, 2, 0, 3)), D_SAFE)
    assert substep.shape == (2, 4) and (substep == 2).all()


def test_first_hit_substep_is_that_of_obstacle_hits_with_fast_grounded_uavs():
    """Many UAVs and obstacles, one substep (kinematic mode): the prefilter's bound comes
    from the flying UAVs' moves, so a grounded UAV jumping far changes nothing."""
    rng = np.random.default_rng(7)
    b, n, m = 64, 6, 7
    uav_path = rng.uniform(-4, 4, (1, b, n, 3)) + np.concatenate(
        [np.zeros((1, b, n, 3)), rng.normal(0, 0.3, (1, b, n, 3))])
    obstacle_path = rng.uniform(-4, 4, (1, b, m, 3)) + np.concatenate(
        [np.zeros((1, b, m, 3)), rng.normal(0, 0.2, (1, b, m, 3))])
    flying = rng.random((b, n)) < 0.7
    uav_path[1][~flying] += 50.0
    hits = obstacle_hits(uav_path, flying, obstacle_path, 0.6)
    assert 0 < hits.hit.sum() < flying.sum()
    assert not hits.hit[~flying].any()
    np.testing.assert_array_equal(first_hit_substep(uav_path, flying, obstacle_path, 0.6),
                                  hits.substep)
    hit, substep, _, pairs, ambiguous = reference_obstacle_hits(uav_path, flying,
                                                                obstacle_path, 0.6)
    assert not ambiguous
    np.testing.assert_array_equal(hits.pairs, pairs)
    np.testing.assert_array_equal(hits.substep, substep)


@pytest.mark.parametrize("steps", [1, 4])
def test_vectorised_hits_equal_plain_loops(steps):
    rng = np.random.default_rng(steps)
    b, n, m = 4, 5, 6
    threshold = 0.9
    start_u, start_o = rng.uniform(-3, 3, (b, n, 3)), rng.uniform(-3, 3, (b, m, 3))
    uav_path = start_u + np.cumsum(np.concatenate(
        [np.zeros((1, b, n, 3)), rng.normal(0, 0.6, (steps, b, n, 3))]), axis=0)
    obstacle_path = start_o + np.cumsum(np.concatenate(
        [np.zeros((1, b, m, 3)), rng.normal(0, 0.6, (steps, b, m, 3))]), axis=0)
    flying = rng.random((b, n)) < 0.8
    hits = obstacle_hits(uav_path, flying, obstacle_path, threshold)
    hit, substep, obstacle, pairs, ambiguous = reference_obstacle_hits(
        uav_path, flying, obstacle_path, threshold)
    assert not ambiguous
    assert 0 < pairs.sum() < pairs.size                      # both outcomes are exercised
    np.testing.assert_array_equal(hits.pairs, pairs)
    np.testing.assert_array_equal(hits.hit, hit)
    np.testing.assert_array_equal(hits.substep, substep)
    np.testing.assert_array_equal(hits.obstacle, obstacle)
    np.testing.assert_array_equal(first_hit_substep(uav_path, flying, obstacle_path, threshold),
                                  substep)


# ---------------------------------------------------------------- draw


def test_static_obstacles_lie_in_their_corridor_beyond_the_clearance():
    cfg = ObstacleConfig(static=6, clearance=3.0)
    skipped = 0
    for seed in range(6):
        k = 1 + seed % 5
        packed, state = drawn(cfg, b=64, k=k, seed=seed)
        assert (state.kinds == STATIC).all()
        origin = packed.entry_center[:, 0]
        dist = np.linalg.norm(state.positions - origin[:, None], axis=-1)
        assert dist.min() >= cfg.clearance
        np.testing.assert_array_equal(state.positions, state.home)
        assert not state.velocities.any()
        for b in range(packed.kind.shape[0]):
            route = packed.route(b)
            chosen = state.corridor[b]
            # corridors with their exit at least clearance + r away, the first ones distinct
            far = [j for j, c in enumerate(route.corridors)
                   if np.linalg.norm(c.exit_center - origin[b]) >= cfg.clearance + c.radius]
            skipped += k - len(far)
            assert set(chosen.tolist()) == set(far)          # static = 6 >= K: all used
            assert len(set(chosen[:len(far)].tolist())) == min(cfg.static, len(far))
            for m, c in enumerate(chosen):
                corridor = route.corridors[c]
                p = state.positions[b, m]
                assert corridor.contains(p), (seed, b, m)
                assert corridor.wall_distance(p) < 0
    assert skipped > 0                         # short first tori of the curriculum


def test_static_obstacles_are_uniform_in_the_tube_not_on_the_wall():
    # HTransRL's sampling puts cylinder obstacles on the wall; ours fill the volume
    cfg = ObstacleConfig(static=1, clearance=0.0)
    for spec in ("c", "t"):
        packed, state = drawn(cfg, b=4000, k=1, seed=7, spec=spec)
        q = np.einsum("bij,bj->bi", packed.rotation[:, 0],
                      state.positions[:, 0] - packed.anchor[:, 0])
        if spec == "c":
            radial = np.hypot(q[:, 0], q[:, 1]) / packed.radius[:, 0]
            along = q[:, 2] / packed.length[:, 0] + 0.5
        else:
            ring = np.hypot(q[:, 0], q[:, 1])
            radial = np.hypot(ring - packed.major[:, 0], q[:, 2]) / packed.radius[:, 0]
            along = ((np.arctan2(q[:, 1], q[:, 0]) - packed.mu[:, 0])
                     / (0.5 * np.pi - packed.mu[:, 0]))
            # more volume on the outer side of the bend
            assert np.mean(ring > packed.major[:, 0]) > 0.52
        assert np.mean(radial ** 2) == pytest.approx(0.5, abs=0.03)   # uniform in the disc
        assert np.mean(along) == pytest.approx(0.5, abs=0.03)
        assert radial.max() < 1.0


def test_an_impossible_clearance_is_a_clear_error():
    packed = random_routes(3, 1, 0, spec="c")
    state = ObstacleState.empty(3, ObstacleConfig(static=2, clearance=100.0))
    with pytest.raises(ValueError, match="ObstacleConfig.clearance") as err:
        draw(state, np.arange(3), packed, np.random.default_rng(0))
    assert "\n" not in str(err.value)


def test_mobile_obstacles_start_in_the_box_with_a_speed_in_range():
    cfg = ObstacleConfig(static=2, mobile=5, margin=4.0, speed_min=0.7, speed_max=1.3)
    packed, state = drawn(cfg, b=50, k=5, seed=3)
    mob = state.kinds == MOBILE
    assert mob.tolist() == [False] * 2 + [True] * 5
    low, high = route_box(packed, np.arange(50), cfg.margin)
    np.testing.assert_array_equal(state.box_low, low)
    for a in (state.positions[:, mob], state.waypoint[:, mob]):
        assert ((a >= low[:, None]) & (a <= high[:, None])).all()
    speed = state.speed[:, mob]
    assert speed.min() >= cfg.speed_min and speed.max() <= cfg.speed_max
    np.testing.assert_allclose(np.linalg.norm(state.velocities[:, mob], axis=-1), speed)
    dist = np.linalg.norm(state.positions[:, mob] - packed.entry_center[:, None, 0], axis=-1)
    assert dist.min() >= cfg.clearance
    assert (state.corridor[:, mob] == -1).all()


def test_drawing_some_worlds_leaves_the_others():
    cfg = ObstacleConfig(static=3, mobile=2)
    packed, state = drawn(cfg, b=6, k=3, seed=1)
    before = state.positions.copy()
    draw(state, np.array([1, 4]), packed, np.random.default_rng(9))
    keep = np.array([0, 2, 3, 5])
    np.testing.assert_array_equal(state.positions[keep], before[keep])
    assert not np.allclose(state.positions[[1, 4]], before[[1, 4]])


# ---------------------------------------------------------------- advance


def test_mobile_obstacles_reach_their_waypoints_at_speeds_in_range():
    cfg = ObstacleConfig(mobile=4, margin=1.0, speed_min=0.8, speed_max=1.6)
    packed, state = drawn(cfg, b=5, k=1, seed=4, spec="c")
    rng = np.random.default_rng(5)
    dt, steps, changes = 1.0, 4, 0
    for _ in range(150):
        old_wp, old_speed = state.waypoint.copy(), state.speed.copy()
        path = advance(state, rng, dt, steps)
        np.testing.assert_array_equal(path[-1], state.positions)
        seg = np.linalg.norm(np.diff(path, axis=0), axis=-1)          # (S, B, M)
        assert (seg <= cfg.speed_max * dt / steps + 1e-9).all()
        changed = np.any(state.waypoint != old_wp, axis=-1)
        # without a waypoint reached, every substep covers exactly speed * dt / S
        np.testing.assert_allclose(seg[:, ~changed], np.broadcast_to(
            old_speed[~changed] * dt / steps, seg[:, ~changed].shape), atol=1e-12)
        for b, m in zip(*np.nonzero(changed), strict=True):
            gap = np.linalg.norm(path[1:, b, m] - old_wp[b, m], axis=-1)
            assert gap.min() < 1e-9                                    # passed through it
        changes += changed.sum()
        speed = state.speed
        assert speed.min() >= cfg.speed_min and speed.max() <= cfg.speed_max
        low, high = state.box_low[:, None], state.box_high[:, None]
        assert ((state.positions >= low - 1e-9) & (state.positions <= high + 1e-9)).all()
        np.testing.assert_allclose(np.linalg.norm(state.velocities, axis=-1), speed)
    assert changes > 20


def test_mobile_obstacles_fly_straight_between_waypoints():
    cfg = ObstacleConfig(mobile=3, speed_min=1.0, speed_max=1.0, margin=50.0)
    _, state = drawn(cfg, b=2, k=2, seed=6)
    state.waypoint[...] = state.positions + [[[40.0, 0.0, 0.0]]]       # far away along +x
    state.speed[...] = 1.0
    start = state.positions.copy()
    path = advance(state, np.random.default_rng(0), 0.5, substeps=5)
    want = np.linspace(0, 0.5, 6)[:, None, None, None] * np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(path - start, np.broadcast_to(want, path.shape), atol=1e-12)
    np.testing.assert_allclose(state.velocities, np.broadcast_to([1.0, 0, 0], (2, 3, 3)))


def test_static_obstacles_stay_or_jitter_about_home():
    packed, fixed = drawn(ObstacleConfig(static=3), b=4, k=3, seed=2)
    home = fixed.home.copy()
    path = advance(fixed, np.random.default_rng(0), 1.0, 3)
    assert path.shape == (4, 4, 3, 3)
    np.testing.assert_array_equal(path, np.broadcast_to(home, path.shape))
    _, shaky = drawn(ObstacleConfig(static=3, jitter=0.01), b=400, k=3, seed=2)
    rng = np.random.default_rng(1)
    for _ in range(3):
        advance(shaky, rng, 1.0)
    offset = shaky.positions - shaky.home
    assert offset.std() == pytest.approx(0.01, rel=0.05)
    assert np.abs(offset).max() < 0.1                  # not a random walk away from home


def test_same_seed_same_trajectories_different_seed_different():
    cfg = ObstacleConfig(static=2, mobile=3, jitter=0.005, margin=2.0)

    def run(seed):
        packed = random_routes(3, 3, 11)
        state = ObstacleState.empty(3, cfg)
        rng = np.random.default_rng(seed)
        draw(state, np.arange(3), packed, rng)
        return np.concatenate([advance(state, rng, 1.0, 2) for _ in range(40)])

    np.testing.assert_array_equal(run(1), run(1))
    assert not np.allclose(run(1), run(2))


@pytest.mark.parametrize("steps, jitter", [(1, 0.0), (1, 0.02), (5, 0.01)])
def test_vectorised_advance_equals_plain_loops(steps, jitter):
    cfg = ObstacleConfig(static=3, mobile=4, jitter=jitter, margin=0.5, speed_min=0.5,
                         speed_max=3.0)
    _, state = drawn(cfg, b=6, k=2, seed=steps)
    rng_vec, rng_ref = np.random.default_rng(3), np.random.default_rng(3)
    reached = 0
    for _ in range(30):
        ref = reference_obstacle_advance(state, rng_ref, 0.7, steps)
        old_wp = state.waypoint.copy()
        path = advance(state, rng_vec, 0.7, steps)
        reached += np.any(state.waypoint != old_wp, axis=-1).sum()
        np.testing.assert_allclose(path, ref[0], rtol=0, atol=1e-9)
        for got, want in zip((state.positions, state.velocities, state.waypoint, state.speed),
                             ref[1:], strict=True):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
        # keep the two in lockstep exactly (rounding differs in the last bits)
        state.positions[...] = ref[1]
    assert reached > 10
