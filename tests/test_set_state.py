"""CorridorBatch.set_state: round trips in both modes, the observation it rebuilds, and
refusal of bad arguments with the state left unchanged."""

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor.batch import ARRIVED, BREACHED, FLYING, STATUS_NAMES, TIMEOUT
from mjcorridor.observations import own_state, shape_features
from mjcorridor.physics import parking_spots
from mjcorridor.routes import measure

COAST = [0.0, 0.5, 0.5]          # zero acceleration
IDEAL = mjc.EnvConfig(physics=mjc.PhysicsConfig.ideal())
B, N = 3, 4


def make(mode="kinematic", seed=0, **kwargs):
    batch = mjc.CorridorBatch(B, N, route="cttc", mode=mode, seed=seed, config=IDEAL, **kwargs)
    batch.reset()
    return batch


def some_state(batch, seed=0):
    """UAVs near the centrelines of random corridors, slow, a few ended."""
    rng = np.random.default_rng(seed)
    index = rng.integers(0, batch.num_corridors, size=(B, N))
    s = rng.uniform(0.1, 0.9, size=(B, N))
    pos = np.array([[batch.routes[b].corridors[index[b, i]].centerline(s[b, i])
                     for i in range(N)] for b in range(B)])
    pos += rng.normal(scale=0.3, size=pos.shape)
    vel = rng.normal(scale=0.4, size=pos.shape)
    status = np.full((B, N), FLYING, dtype=np.int8)
    status[0, 1], status[1, 3], status[2, 0] = ARRIVED, BREACHED, TIMEOUT
    return {"positions": pos, "velocities": vel, "corridor_index": index, "status": status}


def read(batch):
    return {"positions": batch.positions, "velocities": batch.velocities,
            "corridor_index": batch.corridor_index, "status": batch.status}


def snapshot(batch):
    """Copies of every state array, the observation and (physics) MuJoCo's state."""
    snap = {k: np.array(v) for k, v in read(batch).items()}
    snap.update(steps=np.array(batch.steps), flight=np.array(batch.flight_steps),
                **{f"obs_{k}": v for k, v in batch.observation().items()})
    if batch.mode == "physics":
        snap.update(qpos=batch._backend.qpos, qvel=batch._backend.qvel)  # MuJoCo's own state
    return snap


def coast(batch):
    return batch.step(np.tile(COAST, (B, N, 1)))


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_round_trip_and_mujoco_starts_from_the_set_state(mode):
    batch = make(mode)
    state = some_state(batch)
    batch.set_state(**state)
    for name, value in read(batch).items():
        np.testing.assert_array_equal(value, state[name], err_msg=name)
    flying = state["status"] == FLYING
    if mode == "physics":
        qpos = batch._backend.qpos.reshape(B, N, 7)[..., :3]
        qvel = batch._backend.qvel.reshape(B, N, 6)[..., :3]
        np.testing.assert_array_equal(qpos[flying], state["positions"][flying])
        np.testing.assert_array_equal(qvel[flying], state["velocities"][flying])
        spots = np.broadcast_to(parking_spots(N), (B, N, 3))
        np.testing.assert_array_equal(qpos[~flying], spots[~flying])   # ended: parked
        np.testing.assert_array_equal(qvel[~flying], 0.0)
    # one step of zero acceleration: the ideal physics preset moves exactly as kinematic mode
    kinematic = make("kinematic")
    kinematic.set_state(**state)
    coast(batch), coast(kinematic)
    np.testing.assert_allclose(batch.positions, kinematic.positions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(batch.velocities, kinematic.velocities, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(batch.status, kinematic.status)
    moved = state["positions"] + state["velocities"] * IDEAL.limits.dt
    np.testing.assert_allclose(batch.positions[flying], moved[flying], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(batch.positions[~flying], state["positions"][~flying])


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_observation_equals_that_of_a_batch_that_flew_there(mode):
    flown, placed = make(mode, seed=4), make(mode, seed=4)          # the same routes
    policy = mjc.ScriptedPolicy(IDEAL)
    obs = flown.observation()
    for _ in range(25):
        obs, *_ = flown.step(policy.act(obs))
    assert (flown.corridor_index > 0).any()
    assert not (flown.corridor_index == placed.corridor_index).all()
    got = placed.set_state(**{k: np.array(v) for k, v in read(flown).items()})
    for name, value in flown.observation().items():
        np.testing.assert_array_equal(got[name], value, err_msg=name)
        np.testing.assert_array_equal(placed.observation()[name], value, err_msg=name)
    # and both go on alike
    actions = policy.act(got)
    flown.step(actions), placed.step(actions)
    for name, value in read(flown).items():
        np.testing.assert_allclose(read(placed)[name], value, rtol=0, atol=1e-12, err_msg=name)


def test_own_state_matches_the_set_values():
    batch = make()
    state = some_state(batch, seed=2)
    obs = batch.set_state(**state)
    routes = batch.packed_routes
    local = routes.local(state["corridor_index"])
    cfg = batch.config
    expected = own_state(state["velocities"], state["corridor_index"], local,
                         measure(local, state["positions"]),
                         shape_features(routes.shape_table(), cfg.observation),
                         cfg.observation, cfg.limits.v_max)
    np.testing.assert_array_equal(obs["self"], expected)
    ended = state["status"] != FLYING
    assert obs["mask"][ended].sum() == 0                      # ended UAVs see nobody
    assert obs["mask"][~ended].sum() > 0


def test_some_worlds_only():
    batch = make("physics")
    before = snapshot(batch)
    state = some_state(batch)
    batch.set_state(positions=state["positions"][[2]], status=state["status"][[2]], worlds=[2])
    np.testing.assert_array_equal(batch.positions[2], state["positions"][2])
    np.testing.assert_array_equal(batch.status[2], state["status"][2])
    np.testing.assert_array_equal(batch.velocities[2], before["velocities"][2])
    for name in ("positions", "status", "qpos", "qvel", "obs_self"):
        value = snapshot(batch)[name]
        np.testing.assert_array_equal(value[:2], before[name][:2], err_msg=name)


def _bad(state, name, change):
    bad = {k: np.array(v) for k, v in state.items()}
    bad[name] = change(bad[name])
    return bad


def _nan(a):
    a[1, 2, 0] = np.nan
    return a


def _inf(a):
    a[0, 0, 2] = np.inf
    return a


def _set(value):
    def change(a):
        a[1, 1] = value
        return a
    return change


BAD = {
    "positions NaN": ("positions", _nan, "positions must be finite: uav_2 in world 1"),
    "velocities inf": ("velocities", _inf, "velocities must be finite: uav_0 in world 0"),
    "positions shape": ("positions", lambda a: a[:, :, :2], r"positions must have shape"),
    "velocities shape": ("velocities", lambda a: a[0], r"velocities must have shape"),
    "status high": ("status", _set(len(STATUS_NAMES)),
                    "status must hold status codes .*uav_1 in world 1"),
    "status negative": ("status", _set(-1), "status must hold status codes"),
    "status float": ("status", lambda a: a.astype(float), "status must hold integers"),
    "status shape": ("status", lambda a: a[:, :2], r"status must have shape"),
    "index high": ("corridor_index", _set(4),
                   r"corridor_index must hold corridor indices in \[0, 4\)"),
    "index negative": ("corridor_index", _set(-1), "corridor_index must hold corridor"),
    "index float": ("corridor_index", lambda a: a + 0.5, "corridor_index must hold integers"),
}


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
@pytest.mark.parametrize("case", list(BAD))
def test_bad_argument_is_refused_and_nothing_changes(mode, case):
    batch = make(mode)
    coast(batch)
    name, change, message = BAD[case]
    state = some_state(batch)
    before = snapshot(batch)
    with pytest.raises(ValueError, match=message) as info:
        batch.set_state(**_bad(state, name, change))   # the other arguments are valid
    assert "\n" not in str(info.value)
    after = snapshot(batch)
    for key, value in before.items():
        np.testing.assert_array_equal(after[key], value, err_msg=key)


@pytest.mark.parametrize("worlds", [[3], [-1], [0, 0], [], [[0]], [0.0]])
def test_bad_worlds_are_refused(worlds):
    batch = make()
    before = snapshot(batch)
    with pytest.raises(ValueError, match="worlds must be distinct world indices"):
        batch.set_state(status=np.zeros((max(len(worlds), 1), N), dtype=np.int8), worlds=worlds)
    for key, value in snapshot(batch).items():
        np.testing.assert_array_equal(value, before[key], err_msg=key)


def test_needs_a_reset_first():
    batch = mjc.CorridorBatch(1, 2, route="c", seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        batch.set_state(status=np.zeros((1, 2), dtype=np.int8))


@pytest.mark.parametrize("field, value, message", [
    ("positions", np.nan, "saved batch positions must be finite: uav_0 in world 0"),
    ("velocities", np.inf, "saved batch velocities must be finite: uav_0 in world 0"),
    ("status", 99, r"saved batch status must hold status codes in \[0, 7\)"),
    ("corridor_index", 4, r"saved batch corridor_index must hold corridor indices in \[0, 4\)"),
    ("steps", -1, "saved batch steps must be >= 0")])
def test_a_saved_state_with_impossible_values_is_refused_and_changes_nothing(field, value,
                                                                             message):
    batch = mjc.CorridorBatch(2, 3, "cttc", seed=0)
    batch.reset()
    batch.step(np.full((2, 3, 3), 0.7))
    before = batch.state_dict()
    bad = batch.state_dict()
    bad[field] = np.array(bad[field], dtype=float if field in ("positions", "velocities")
                          else bad[field].dtype)
    bad[field].flat[1] = value
    with pytest.raises(ValueError, match=message) as err:
        batch.load_state_dict(bad)
    assert "\n" not in str(err.value)
    after = batch.state_dict()
    for name in ("positions", "velocities", "status", "corridor_index", "steps"):
        np.testing.assert_array_equal(after[name], before[name])
    with pytest.raises(ValueError, match="a batch state is a dict"):
        batch.load_state_dict("x")
