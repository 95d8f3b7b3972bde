"""The compiled backend (mjcorridor.kernels, CorridorBatch(backend="numba")) against the numpy
reference: every output of every step the same bits, on every kind of scenario."""

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor import kernels
from mjcorridor.batch import COLLIDED, FLYING, memory_estimate
from mjcorridor.events import exit_crossings
from mjcorridor.geometry import TORUS
from mjcorridor.networks import RandomNetworks
from mjcorridor.observations import (
    Others,
    PathPosition,
    neighbor_tokens,
    own_state,
    shape_features,
    token_dim,
)
from mjcorridor.obstacles import first_hit_substep
from mjcorridor.routes import PackedRoutes, measure
from mjcorridor.scenarios import HTRANSRL
from mjcorridor.transrl.checkpoint import env_config_from_dict, env_config_to_dict
from tests.reference import assert_same_bits

needs_numba = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")

POISSON = mjc.TrafficConfig(schedule="poisson", rate=2.0, continuous=True, horizon=60)
CASES = {
    "random routes": dict(route=4),
    "cttc": dict(route="cttc"),
    "obstacles": dict(route=4, config=HTRANSRL),
    "traffic": dict(route="cttc", config=replace(mjc.EnvConfig(), traffic=POISSON)),
    "network": dict(route="net-diamond"),
    "network, traffic and obstacles": dict(
        route="net-merge", config=replace(HTRANSRL, traffic=POISSON)),
    "queues on a network": dict(route="net-merge", config=replace(mjc.EnvConfig(), traffic=replace(
        POISSON, rate=30.0))),
    "random networks": dict(route=RandomNetworks(5, merges=1, splits=1)),
    "htransrl-l21": dict(scenario="htransrl-l21"),
    "waves": dict(route="cttc", config=replace(mjc.EnvConfig(), traffic=mjc.TrafficConfig(
        schedule="waves", size=2, interval=3))),
    "poisson, one flight each": dict(route=4, config=replace(
        mjc.EnvConfig(), traffic=replace(POISSON, continuous=False))),
    "together, continuous": dict(route="ct", config=replace(mjc.EnvConfig(), traffic=replace(
        POISSON, schedule="together"))),
    "network, obstacle slot, no lookahead or types": dict(route="net-merge", config=replace(
        HTRANSRL, observation=replace(HTRANSRL.observation, max_neighbors=4, obstacle_slots=1,
                                      lookahead=False, token_types=False))),
    "integer rewards": dict(route="tct", config=replace(mjc.EnvConfig(), rewards=mjc.Rewards(
        arrival=160, exit=40, time=0))),
}


def outputs(batch: mjc.CorridorBatch, steps: int, seed: int, dense: bool) -> list:
    """Every output of `steps` biased random steps (after a reset; `dense`: the UAVs of each
    world first packed into a ball a few d_safe wide, so that they see and hit each other)."""
    obs, _ = batch.reset(seed=seed)
    rng = np.random.default_rng(seed)
    got = [obs]
    if dense:
        b, n = batch.num_worlds, batch.num_uavs
        centre = batch.positions.mean(axis=1, keepdims=True)
        spread = batch.config.limits.d_safe * n ** (1 / 3)
        flying = batch.status == FLYING
        positions = np.where(flying[..., None], centre + rng.uniform(-spread, spread, (b, n, 3)),
                             batch.positions)
        got.append(batch.set_state(positions=positions))
    for _ in range(steps):
        actions = rng.random((batch.num_worlds, batch.num_uavs, 3))
        actions[..., 0] *= 0.3
        actions[..., 1] *= 0.1
        obs, rewards, terminated, truncated, info = batch.step(actions)
        got.append((obs, rewards, terminated, truncated, info))
    return got


@needs_numba
@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("n, dense", [(5, False), (6, True), (50, True)])
def test_the_numba_backend_gives_the_numpy_steps_bit_for_bit(case, n, dense):
    """Observations, rewards and their terms, terminations, truncations, statuses, flight
    records and final observations of auto-reset worlds: the same bits and token order, in
    worlds small enough for all pairs and (N = 50) large enough for the cell lists; packed
    densely, without traffic, they collide."""
    options = CASES[case]
    batches = [mjc.CorridorBatch(3, n, seed=0, auto_reset=True, backend=backend, **options)
               for backend in kernels.BACKENDS]
    results = [outputs(batch, 30, 7, dense) for batch in batches]
    assert_same_bits(*results)
    collided = sum(int((step[4]["status"] == COLLIDED).sum()) for step in results[0][2:])
    if dense and not batches[0].config.traffic.staggered:
        assert collided > 0


@needs_numba
def test_the_step_kernels_measure_and_exit_test_are_the_numpy_ones():
    """step_kernels._measure and _crosses_exit, one UAV at a time, against routes.measure and
    events.exit_crossings on segments around the exit discs of random routes' corridors
    (both shapes; inside and outside, crossing and not): the same bits."""
    from mjcorridor import step_kernels
    rng = np.random.default_rng(3)
    packed = PackedRoutes(64, 4)
    packed.draw(np.arange(64), 4, rng=rng, difficulty=1.0, test=False,
                sampling=mjc.CorridorSampling())
    local = packed.local(rng.integers(0, 4, (64, 8)))
    radius = local.radius[..., None]
    p0 = (local.exit_center - local.exit_normal * rng.uniform(0, 2, (64, 8, 1))
          + rng.normal(0, 1, (64, 8, 3)) * radius)
    p1 = p0 + local.exit_normal * rng.uniform(0, 3, (64, 8, 1))
    want = measure(local, p1)
    crossed = exit_crossings(np.stack([p0, p1]), local)[0]
    q = np.empty(3)
    for w, i in np.ndindex(64, 8):
        got = step_kernels._measure(local.rotation[w, i], local.anchor[w, i], local.kind[w, i],
                                    local.radius[w, i], local.length[w, i], local.major[w, i],
                                    local.mu[w, i], p1[w, i], q)
        assert (q.tolist(), *got) == (want.q[w, i].tolist(), want.wall[w, i],
                                      want.inside[w, i], want.progress[w, i])
        assert step_kernels._crosses_exit(p0[w, i], p1[w, i], local.exit_center[w, i],
                                          local.exit_normal[w, i], local.radius[w, i]
                                          ) == crossed[w, i]
    assert 0 < want.inside.sum() < want.inside.size
    assert 0 < crossed.sum() < crossed.size
    assert 0 < (local.kind == TORUS).sum() < local.kind.size


@needs_numba
def test_the_step_kernels_obstacle_test_is_the_prefiltered_numpy_one():
    """_hits_obstacle (every obstacle of the world, exactly) against
    obstacles.first_hit_substep (a bounding-ball prefilter, then the exact swept test) on
    dense random one-step paths of UAVs and obstacles."""
    from mjcorridor import step_kernels
    rng = np.random.default_rng(4)
    b, n, m, threshold = 40, 6, 5, 1.0
    uav, obstacle = rng.uniform(-4, 4, (2, b, n, 3)), rng.uniform(-4, 4, (2, b, m, 3))
    uav[1] = uav[0] + rng.normal(0, 1.5, (b, n, 3))
    obstacle[1] = obstacle[0] + rng.normal(0, 1.0, (b, m, 3))
    flying = rng.random((b, n)) < 0.8
    want = first_hit_substep(uav, flying, obstacle, threshold) == 0
    got = np.array([[flying[w, i] and step_kernels._hits_obstacle(
        uav[0, w, i], uav[1, w, i], obstacle[0, w], obstacle[1, w], threshold ** 2)
        for i in range(n)] for w in range(b)])
    np.testing.assert_array_equal(got, want)
    assert 0 < want.sum() < flying.sum()


@needs_numba
@pytest.mark.parametrize("n, k, obstacles, slots, types", [
    (6, 4, 0, 0, False), (6, 4, 5, 0, True), (8, 4, 7, 2, True), (50, 8, 7, 3, False),
    (1, 4, 3, 1, True), (3, 6, 3, 0, False)])
def test_the_token_kernels_are_neighbor_tokens_on_dense_random_states(n, k, obstacles, slots,
                                                                      types):
    """neighbor_tokens by the compiled kernels (backend "numba"), and kernels.observe where
    kernels.turns_like_matmul holds, against the numpy path on UAVs and obstacles packed
    within a sensing radius, some not flying, with random frames: the same bits, order and
    mask, with obstacles merged in and (slots) kept over the UAVs where more than K are
    seen."""
    rng = np.random.default_rng(n * 100 + obstacles)
    b = 30
    cfg = replace(mjc.ObservationConfig(), max_neighbors=k, obstacle_slots=slots,
                  token_types=types)
    r = cfg.sensing_radius
    positions, velocities = rng.uniform(-r, r, (b, n, 3)), rng.normal(0, 3, (b, n, 3))
    flying = rng.random((b, n)) < 0.8
    rotation = np.linalg.qr(rng.normal(size=(b, n, 3, 3)))[0]
    others = (Others(rng.uniform(-r, r, (b, obstacles, 3)), rng.normal(0, 2, (b, obstacles, 3)),
                     rng.integers(1, 3, obstacles)) if obstacles else None)
    want, got = (neighbor_tokens(positions, velocities, flying, rotation, cfg, 3.0, others,
                                 backend) for backend in kernels.BACKENDS)
    assert_same_bits(want, got)
    m = min(n - 1, k)
    if kernels.turns_like_matmul(m):
        obstacle = (others if obstacles else
                    (np.zeros((b, 0, 3)), np.zeros((b, 0, 3)), np.zeros(0, dtype=np.int64)))
        assert_same_bits(want, kernels.observe(
            positions, velocities, flying, rotation, *obstacle, 1.0 / r, 1.0 / 3.0, m, k, slots,
            token_dim(cfg), types))
    mask = want[1]
    assert 0 < mask.sum() < mask.size
    if obstacles:
        seen_obstacles = (want[0][..., 6] > 0) & (mask == 1)
        assert seen_obstacles.any()
    if slots and n > 1:          # some observers see more than K: the slots were reserved
        assert (mask.sum(axis=-1) == k).any()


@needs_numba
def test_the_own_state_kernel_is_own_state_on_random_corridors_and_paths():
    """kernels.own_state against observations.own_state on random routes' corridors (both
    shapes, first, middle and last), on a route and on random own paths (with and without
    lookahead): the same bits."""
    rng = np.random.default_rng(5)
    b, n, k = 32, 6, 4
    packed = PackedRoutes(b, k)
    packed.draw(np.arange(b), k, rng=rng, difficulty=1.0, test=False,
                sampling=mjc.CorridorSampling())
    corridors = np.stack([np.stack([rng.permutation(k) for _ in range(n)]) for _ in range(b)])
    length = rng.integers(1, k + 1, (b, n))
    index = rng.integers(0, length)
    velocities = rng.normal(0, 3, (b, n, 3))
    worlds, uavs = np.repeat(np.arange(b), n), np.tile(np.arange(n), b)
    status = np.zeros((b, n), dtype=np.int8)
    for lookahead, paths in [(True, False), (False, False), (True, True), (False, True)]:
        cfg = replace(mjc.ObservationConfig(), lookahead=lookahead)
        features = shape_features(packed.shape_table(), cfg)
        current = np.take_along_axis(corridors, index[..., None], axis=-1)[..., 0]
        local = packed.local(current if paths else index)
        where = measure(local, local.anchor + rng.normal(0, 5, (b, n, 3)))
        if paths:
            last = index == length - 1
            following = np.take_along_axis(corridors, np.minimum(index + 1, k - 1)[..., None],
                                           axis=-1)[..., 0]
            position = PathPosition(current, np.where(last, k, following), index == 0, last)
            want = own_state(velocities, index, local, where, features, cfg, 3.0, position)
        else:
            want = own_state(velocities, index, local, where, features, cfg, 3.0)
        got = kernels.own_state(worlds, uavs, velocities, index, local.rotation, local.radius,
                                where.q, where.wall, where.progress, features, corridors,
                                length, paths, lookahead, 1.0 / cfg.position_scale, 1.0 / 3.0,
                                status, -1)
        assert_same_bits(want, got.reshape(b, n, -1))
    assert 0 < (local.kind == TORUS).sum() < local.kind.size


@needs_numba
def test_the_matmul_check_refuses_another_rounding_and_the_step_then_uses_matmul(monkeypatch):
    """kernels.turns_like_matmul is False against a matmul that rounds otherwise (products
    summed in order, unfused); a compiled batch built where it is False makes its tokens by
    np.matmul and still gives the numpy steps bit for bit."""
    kernels.turns_like_matmul.cache_clear()
    monkeypatch.setattr(kernels.np, "matmul", lambda a, b: np.einsum("...ij,...jk->...ik", a, b))
    assert not kernels.turns_like_matmul(4)
    kernels.turns_like_matmul.cache_clear()
    monkeypatch.undo()
    monkeypatch.setattr("mjcorridor.state.turns_like_matmul", lambda m: False)
    batches = [mjc.CorridorBatch(3, 6, seed=0, auto_reset=True, backend=backend,
                                 **CASES["obstacles"]) for backend in kernels.BACKENDS]
    assert not batches[1].static.kernel.observe
    assert_same_bits(*[outputs(batch, 20, 7, True) for batch in batches])


@needs_numba
def test_physics_mode_tokens_are_the_same_with_the_numba_backend():
    results = [outputs(mjc.CorridorBatch(2, 6, "cttc", mode="physics", seed=0,
                                         backend=backend), 5, 3, True)
               for backend in kernels.BACKENDS]
    assert_same_bits(*results)


def test_a_bad_or_missing_backend_is_one_line_and_builds_nothing(monkeypatch):
    with pytest.raises(ValueError, match=r"^backend must be one of \('numpy', 'numba'\), "
                                         r"got 'jax'$"):
        mjc.CorridorBatch(1, 3, backend="jax")
    monkeypatch.setattr(kernels, "AVAILABLE", False)
    with pytest.raises(ValueError, match=r"^backend 'numba' needs numba, which is not "
                                         r"installed \(pip install numba\)"):
        mjc.CorridorBatch(1, 3, backend="numba")
    assert mjc.CorridorBatch(1, 3, backend="numpy").backend == "numpy"


def test_the_config_backend_is_one_of_the_backends_in_one_line():
    with pytest.raises(ValueError, match=r"^EnvConfig.backend must be one of numpy, numba, "
                                         r"got 'jax'$"):
        mjc.EnvConfig(backend="jax")
    assert mjc.EnvConfig().backend == "numpy"
    config = mjc.EnvConfig(backend="numba")
    assert env_config_from_dict(env_config_to_dict(config)) == config
    older = {k: v for k, v in env_config_to_dict(config).items() if k != "backend"}
    assert env_config_from_dict(older).backend == "numpy"      # saved before the field


@needs_numba
def test_every_door_flies_the_config_backend(monkeypatch):
    """The PettingZoo and TorchRL envs and evaluate() build their batches with
    EnvConfig.backend; CorridorBatch's own backend argument replaces it."""
    evaluation = sys.modules["mjcorridor.evaluate"]  # (the package's name is the function)
    from mjcorridor.torchrl import CorridorTorchRLEnv
    config = mjc.EnvConfig(backend="numba")
    assert mjc.CorridorParallelEnv(config=config).batch.backend == "numba"
    assert CorridorTorchRLEnv(2, 3, config=config).batch.backend == "numba"
    batch = mjc.CorridorBatch(1, 3, config=config, backend="numpy")
    assert (batch.backend, batch.config.backend) == ("numpy", "numpy")
    built = []

    class Recorded(mjc.CorridorBatch):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            built.append(self.backend)

    monkeypatch.setattr(evaluation, "CorridorBatch", Recorded)
    results = [evaluation.evaluate(mjc.ScriptedPolicy(), num_uavs=3, episodes=2, num_worlds=2,
                                   config=replace(config, backend=backend))
               for backend in kernels.BACKENDS]
    assert built == list(kernels.BACKENDS)
    np.testing.assert_equal(results[0].as_dict(), results[1].as_dict())   # (NaN == NaN)


def test_the_numba_memory_estimate_grows_linearly_in_the_uavs():
    config = replace(mjc.EnvConfig(), traffic=POISSON)
    small, large = (memory_estimate(1, n, "kinematic", config, "numba") for n in (1000, 10000))
    fixed = memory_estimate(1, 0, "kinematic", config, "numba")
    assert large - fixed == pytest.approx(10 * (small - fixed))
    assert large < memory_estimate(1, 10000, "kinematic", config) / 50
    assert large < 2 ** 31                        # N = 10,000 in one world: well under 2 GB
    assert memory_estimate(1, 100, "physics", config, "numba") == memory_estimate(
        1, 100, "physics", config)                 # physics mode tests all pairs


@needs_numba
def test_the_bench_quick_run_prints_both_backends_side_by_side():
    """`python -m mjcorridor.bench --quick --backend both --mode scaling`: a row per N with
    both rates, their ratio and both peak RSS figures."""
    done = subprocess.run([sys.executable, "-m", "mjcorridor.bench", "--quick", "--backend",
                           "both", "--mode", "scaling"], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[1].split() == ["N", "numpy", "numba", "ratio", "numpy", "MB", "numba", "MB"]
    rows = [line.split() for line in lines[2:]]
    assert [int(r[0]) for r in rows] == [36, 300]
    for _, numpy_rate, numba_rate, ratio, *memory in rows:
        rates = [float(numpy_rate.replace(",", "")), float(numba_rate.replace(",", ""))]
        assert min(rates) > 0
        assert float(ratio.rstrip("x")) == pytest.approx(rates[1] / rates[0], abs=0.01)
        assert all(float(m.replace(",", "")) > 0 for m in memory)


@needs_numba
def test_the_compiled_air_force_is_the_numpy_one():
    """flight._air_force applies the air's force on the quadrotors as the numpy flight does
    (physics.air_force), bit for bit on random (unnormalised too) orientations, velocities
    and airs, into each UAV's three translational dofs of qfrc_applied."""
    from mjcorridor.config import CRAZYFLIE_DRAG, PhysicsConfig
    from mjcorridor.flight import _air_force
    from mjcorridor.physics import air_force

    physics = replace(PhysicsConfig.quadrotor(), **CRAZYFLIE_DRAG)
    drag = np.array([physics.body_drag + physics.rotor_drag, physics.rotor_drag])
    rng = np.random.default_rng(9)
    n = 200
    quat, v, air = (rng.normal(size=(n, 4)), rng.normal(scale=5.0, size=(n, 3)),
                    rng.normal(scale=5.0, size=(n, 3)))
    quat[: n // 2] /= np.linalg.norm(quat[: n // 2], axis=1, keepdims=True)
    applied = np.full((n, 6), np.nan)
    for i in range(n):
        _air_force(quat[i], v[i], air[i], drag, applied.reshape(-1), i)
    np.testing.assert_array_equal(applied[:, :3], air_force(physics, air, quat, v))
    assert np.isnan(applied[:, 3:]).all()
