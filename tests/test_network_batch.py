"""CorridorBatch on corridor networks (docs/design.md section 13): a chain given as a network
flies exactly as the route, each UAV follows its own path through splits and merges, sees
its own next corridor, and bad input is one line."""

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import mjcorridor as mjc
from mjcorridor.batch import BREACHED, COLLIDED, FLYING
from mjcorridor.networks import Network, RandomNetworks, make_network, network
from mjcorridor.observations import SELF_SLICES
from mjcorridor.routes import make_route
from mjcorridor.scenarios import HTRANSRL

STEADY = np.array([0.0, 0.5, 0.5])   # rho = 0: no acceleration


def fly(batch: mjc.CorridorBatch, steps: int, seed: int) -> list:
    """Observations, rewards, terminations, truncations, status and positions of `steps`
    steps under seeded random actions."""
    rng = np.random.default_rng(seed)
    obs, _ = batch.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, rewards, term, trunc, _ = batch.step(rng.random((batch.num_worlds,
                                                               batch.num_uavs, 3)))
        out.append((obs, rewards, term, trunc, batch.status.copy(), batch.positions.copy()))
    return out


def same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    return np.array_equal(a, b)


@pytest.mark.parametrize("mode,config", [("kinematic", None), ("physics", None),
                                         ("kinematic", HTRANSRL)])
def test_a_chain_given_as_a_network_flies_exactly_as_the_route(mode, config):
    route = make_route("cttct", rng=np.random.default_rng(3), test=False, difficulty=0.7)
    kwargs = {"num_worlds": 3, "num_uavs": 6, "mode": mode, "config": config,
              "auto_reset": True}
    on_route = fly(mjc.CorridorBatch(route=route, **kwargs), 120, seed=5)
    on_network = fly(mjc.CorridorBatch(route=Network.from_route(route), **kwargs), 120,
                     seed=5)
    assert same(on_route, on_network)


def test_uavs_are_shared_out_over_origins_and_paths_and_spawn_on_their_origin():
    net = network("net-merge")
    batch = mjc.CorridorBatch(4, 7, route="net-merge", seed=0)
    batch.reset()
    for b in range(4):
        assert sorted(np.bincount(batch.origins[b])) == [3, 4]
        for i in range(7):
            path = net.paths[batch.path_index[b, i]]
            assert path.origin == batch.origins[b, i]
            assert path.destination == batch.destinations[b, i]
            own = batch.own_paths
            assert own.length[b, i] == len(path.corridors)
            assert tuple(own.corridors[b, i, :len(path.corridors)]) == path.corridors
            disc = net.origins[path.origin]                 # on the spawn grid just past it
            gap = batch.positions[b, i] - net.disc_center[disc]
            assert 0 < np.dot(gap, net.disc_normal[disc]) < 2.0
            assert net.corridors[path.corridors[0]].contains(batch.positions[b, i])
    assert (batch.status == FLYING).all() and (batch.current_corridor
                                               == batch.own_paths.corridors[..., 0]).all()


def split_batch() -> tuple[mjc.CorridorBatch, int, int]:
    """net-split with two UAVs, one per branch: (batch, uav of path 0, uav of path 1)."""
    batch = mjc.CorridorBatch(1, 2, route="net-split", seed=1)
    batch.reset()
    north = int(np.flatnonzero(batch.path_index[0] == 0)[0])
    return batch, north, 1 - north


def test_crossing_a_split_disc_continues_in_the_uavs_own_next_corridor():
    batch, north, south = split_batch()
    pos = np.zeros((1, 2, 3))
    pos[0, north], pos[0, south] = (-0.5, 0.6, 12.0), (-0.5, -0.6, 12.0)
    vel = np.zeros((1, 2, 3))
    vel[0, :, 0] = 1.0
    batch.set_state(positions=pos, velocities=vel, corridor_index=np.zeros((1, 2), int))
    _, rewards, _, _, info = batch.step(np.tile(STEADY, (1, 2, 1)))
    assert (batch.status == FLYING).all()
    assert batch.corridor_index.tolist() == [[1, 1]]
    assert batch.current_corridor[0, north] == 1 and batch.current_corridor[0, south] == 3
    assert (info["reward_terms"]["exit"] > 0).all()           # an intermediate exit each


def test_taking_the_other_branch_is_a_breach_of_the_own_path():
    batch, north, south = split_batch()
    centre, major = np.array([0.0, -7.5, 12.0]), 7.5   # the south branch's torus (corridor 3)
    pos, vel = np.zeros((1, 2, 3)), np.zeros((1, 2, 3))
    for uav, angle in ((north, np.radians(45)), (south, np.radians(20))):
        pos[0, uav] = centre + major * np.array([np.sin(angle), np.cos(angle), 0.0])
        vel[0, uav] = np.array([np.cos(angle), -np.sin(angle), 0.0])
    batch.set_state(positions=pos, velocities=vel, corridor_index=np.ones((1, 2), int))
    batch.step(np.tile(STEADY, (1, 2, 1)))
    assert batch.status[0, north] == BREACHED     # inside corridor 3, but not on its path
    assert batch.status[0, south] == FLYING and batch.current_corridor[0, south] == 3


@pytest.mark.parametrize("dz,collide", [(0.0, True), (1.0, False)])
def test_uavs_from_two_lanes_meeting_at_a_merge_within_a_step_collide(dz, collide):
    batch = mjc.CorridorBatch(1, 2, route="net-merge", seed=2)
    batch.reset()
    north = int(np.flatnonzero(batch.origins[0] == 0)[0])   # origin 0: the northern lane
    south = 1 - north
    pos, vel = np.zeros((1, 2, 3)), np.zeros((1, 2, 3))
    pos[0, north], vel[0, north] = (-0.3, 0.5, 12.0 + dz / 2), (0.6, -1.0, 0.0)
    pos[0, south], vel[0, south] = (-0.3, -0.5, 12.0 - dz / 2), (0.6, 1.0, 0.0)
    assert np.linalg.norm(pos[0, 0] - pos[0, 1]) > batch.config.limits.d_safe
    batch.set_state(positions=pos, velocities=vel, corridor_index=np.ones((1, 2), int))
    batch.step(np.tile(STEADY, (1, 2, 1)))
    # the end points are as far apart as the start points: only the swept test sees it
    assert np.linalg.norm(batch.positions[0, 0] - batch.positions[0, 1]) > 0.9
    expected = COLLIDED if collide else FLYING
    assert (batch.status[0] == expected).all()
    if not collide:
        assert (batch.current_corridor[0] == 4).all()      # both on the trunk now


def network_with_unlike_branches() -> Network:
    """A random network whose split leads to a cylinder on one path and a torus on the
    other (so the two UAVs' lookaheads must differ)."""
    for seed in range(200):
        net = make_network(corridors=5, splits=1, rng=np.random.default_rng(seed))
        split = net.split_discs[0]
        leaving = [k for k, d in enumerate(net.entry_disc) if d == split]
        if len({net.corridors[k].letter for k in leaving}) == 2:
            return net
    raise AssertionError("no network with a cylinder and a torus leaving the split")


def test_each_uav_sees_its_own_next_corridor_at_a_split():
    net = network_with_unlike_branches()
    split = net.split_discs[0]
    batch = mjc.CorridorBatch(1, 2, route=net, seed=0)
    batch.reset()
    index = np.zeros((1, 2), int)
    pos = np.zeros((1, 2, 3))
    for i in range(2):
        path = net.paths[batch.path_index[0, i]].corridors
        index[0, i] = next(j for j, k in enumerate(path) if net.exit_disc[k] == split)
        before = net.corridors[path[index[0, i]]]
        lateral = np.cross(before.exit_normal, [0.0, 0.0, 1.0])
        lateral /= np.linalg.norm(lateral)
        pos[0, i] = (np.asarray(before.exit_center) - 0.5 * np.asarray(before.exit_normal)
                     + (0.5 if i else -0.5) * lateral)
    assert batch.path_index[0, 0] != batch.path_index[0, 1]
    obs = batch.set_state(positions=pos, corridor_index=index)
    kinds = obs["self"][0, :, SELF_SLICES["next_kind"]]
    for i in range(2):
        path = net.paths[batch.path_index[0, i]].corridors
        nxt = net.corridors[path[index[0, i] + 1]]
        assert kinds[i].tolist() == ([1.0, 0.0] if nxt.letter == "c" else [0.0, 1.0])
    assert kinds[0].tolist() != kinds[1].tolist()


def test_the_last_corridor_of_a_path_has_no_next_and_arrival_is_at_the_own_destination():
    batch = mjc.CorridorBatch(2, 8, route="net-split", seed=3)
    obs, _ = batch.reset()
    policy = mjc.ScriptedPolicy(batch.config)
    arrived_at = []
    for _ in range(300):
        last = batch.corridor_index == batch.own_paths.length - 1
        flying = batch.status == FLYING
        nxt = obs["self"][..., SELF_SLICES["next_kind"]]
        assert (nxt[last & flying] == 0).all() and (nxt[~last & flying].sum(-1) == 1).all()
        before = batch.status.copy()
        obs, *_ = batch.step(policy.act(obs))
        now = (before == FLYING) & (batch.status == mjc.batch.ARRIVED)
        arrived_at += [(batch.current_corridor[b, i], batch.destinations[b, i])
                       for b, i in zip(*np.nonzero(now), strict=True)]
        if not (batch.status == FLYING).any():
            break
    net = batch.network
    ends = {k: net.destinations.index(net.exit_disc[k]) for k in range(len(net.corridors))
            if net.exit_disc[k] in net.destinations}
    assert arrived_at and all(ends[k] == d for k, d in arrived_at)


def test_static_obstacles_are_in_the_networks_corridors():
    batch = mjc.CorridorBatch(8, 6, route="net-diamond", config=HTRANSRL, seed=0)
    batch.reset()
    kinds = batch.obstacle_kinds
    static = batch.obstacle_positions[:, kinds == 0]
    inside = np.zeros(static.shape[:2], dtype=bool)
    for c in batch.network.corridors:
        inside |= np.vectorize(lambda *p, c=c: c.contains(np.array(p)), signature="(),(),()->()")(
            static[..., 0], static[..., 1], static[..., 2])
    assert inside.all()


def test_obstacles_keep_their_clearance_from_every_origin_of_a_network():
    batch = mjc.CorridorBatch(32, 6, route="net-merge", config=HTRANSRL, seed=1)
    batch.reset()
    centres = batch.network.disc_center[list(batch.network.origins)]          # (2, 3)
    gaps = np.linalg.norm(batch.obstacle_positions[:, :, None] - centres, axis=-1)
    assert gaps.min() >= HTRANSRL.obstacles.clearance


def test_state_dict_round_trip_on_a_network_continues_exactly():
    batch = mjc.CorridorBatch(3, 6, route="net-diamond", seed=0, auto_reset=True)
    first = fly(batch, 30, seed=4)[-1]
    state = batch.state_dict()
    rng = np.random.default_rng(9)
    actions = rng.random((40, 3, 6, 3))
    a = [batch.step(x)[:4] for x in actions]
    other = mjc.CorridorBatch(3, 6, route="net-diamond", seed=99, auto_reset=True)
    other.reset()
    other.load_state_dict(state)
    assert same(other.observation(), first[0])
    assert same([other.step(x)[:4] for x in actions], a)
    route_batch = mjc.CorridorBatch(3, 6, route="c" * 12, seed=0)   # as many corridors
    route_batch.reset()
    with pytest.raises(ValueError, match="corridor network"):
        route_batch.load_state_dict(state)


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_parallel_api_test_and_whole_episode_determinism_on_net_diamond(mode):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(mjc.parallel_env(route="net-diamond", num_uavs=6, seed=0,
                                           mode=mode), num_cycles=200)
    runs = []
    for _ in range(2):
        env = mjc.parallel_env(route="net-diamond", num_uavs=6, seed=0, mode=mode)
        obs, _ = env.reset(seed=11)
        rng, trace = np.random.default_rng(1), [obs]
        policy = mjc.ScriptedPolicy(env.batch.config)
        while env.agents:   # the scripted baseline, jittered by seeded noise
            planned = policy.act({k: np.stack([obs[a][k] for a in env.agents])
                                  for k in obs[env.agents[0]]})
            noisy = np.clip(planned + rng.normal(0.0, 0.05, planned.shape), 0.0, 1.0)
            obs, rewards, term, trunc, _ = env.step(dict(zip(env.agents, noisy,
                                                             strict=True)))
            trace.append((obs, rewards, term, trunc))
        runs.append(trace)
        env.close()
    assert len(runs[0]) > 20 and same(runs[0], runs[1])


def test_bad_input_is_one_line_and_leaves_the_state_unchanged():
    with pytest.raises(ValueError, match="unknown network layout 'net-ring'") as err:
        mjc.CorridorBatch(1, 4, route="net-ring")
    assert "\n" not in str(err.value)
    batch = mjc.CorridorBatch(1, 4, route="net-merge", seed=0)
    batch.reset()
    before = (batch.positions.copy(), batch.corridor_index.copy(), batch.observation())
    with pytest.raises(ValueError, match="position on the UAV's own path") as err:
        batch.set_state(corridor_index=np.full((1, 4), 3))
    assert "\n" not in str(err.value)
    assert same((batch.positions, batch.corridor_index, batch.observation()), before)


def test_random_networks_are_drawn_per_world_and_episode_and_saved_with_the_state():
    spec = RandomNetworks(7, merges=1, splits=1)
    batch = mjc.CorridorBatch(4, 6, route=spec, seed=2, auto_reset=True)
    batch.reset()
    first = batch.networks
    assert len({tuple(n.corridors[0].entry_center) for n in first}) > 1 or len(
        {n.entry_disc for n in first}) > 1                        # not one network copied
    for b, net in enumerate(first):
        assert len(net.corridors) == 7 and len(net.origins) == 2
        assert len(net.merge_discs) == 1 and len(net.split_discs) == 1
        for i in range(6):
            path = net.paths[batch.path_index[b, i]].corridors
            assert tuple(batch.own_paths.corridors[b, i, :len(path)]) == path
    policy = mjc.ScriptedPolicy(batch.config)
    obs = batch.observation()
    reset_worlds = []
    for _ in range(400):
        obs, *_, info = batch.step(policy.act(obs))
        reset_worlds += np.flatnonzero(info["done_worlds"]).tolist()
    assert reset_worlds
    assert all(batch.networks[b] is not first[b] for b in set(reset_worlds))
    state = batch.state_dict()
    other = mjc.CorridorBatch(4, 6, route=spec, seed=7, auto_reset=True)
    other.reset()
    other.load_state_dict(state)
    for a, b in zip(other.networks, batch.networks, strict=True):
        assert (a.entry_disc, a.exit_disc, a.paths) == (b.entry_disc, b.exit_disc, b.paths)
    actions = np.random.default_rng(3).random((60, 4, 6, 3))
    assert same([other.step(x)[:4] for x in actions], [batch.step(x)[:4] for x in actions])
    again = mjc.CorridorBatch(4, 6, route=spec, seed=2, auto_reset=True)
    again.reset()
    assert [n.paths for n in again.networks] == [n.paths for n in first]


def test_random_networks_refuse_too_few_corridors_in_one_line():
    with pytest.raises(ValueError, match="too few for 1 merges and 1 splits") as err:
        RandomNetworks(4, merges=1, splits=1)
    assert "\n" not in str(err.value)


def test_a_tiny_training_on_random_networks_writes_a_policy_that_flies_net_diamond(tmp_path):
    from mjcorridor.training.options import Args
    from mjcorridor.training.transrl import main
    from mjcorridor.transrl import load_checkpoint, load_policy

    result = main(Args(scenario="net-train", uav_mix="2,4", num_worlds=4, rollout_steps=16,
                       minibatch_size=64, total_steps=4 * 16 * 2, validate_every=1,
                       validate_episodes=2, checkpoint_every=0, progress=False,
                       tensorboard=False, seed=3, out=str(tmp_path / "run")))
    trained = load_checkpoint(result["checkpoint"])["env_config"]["obstacles"]
    assert (trained["static"], trained["mobile"]) == (4, 3)
    policy = load_policy(result["checkpoint"])
    outcome = mjc.evaluate(policy, scenario="net-diamond-obstacles", num_uavs=4, episodes=2,
                           num_worlds=2)
    assert outcome.episodes == 2 and outcome.arrival_rate + outcome.collision_rate + (
        outcome.breach_rate + outcome.obstacle_rate + outcome.timeout_rate) == pytest.approx(1.0)


def test_each_origin_of_a_network_has_its_own_departure_schedule():
    waves = mjc.TrafficConfig("waves", size=1, interval=10)
    batch = mjc.CorridorBatch(3, 6, route="net-merge", config=mjc.EnvConfig(traffic=waves),
                              seed=0)
    obs, _ = batch.reset()
    net = batch.network
    for b in range(3):           # waiting slots sit on their own origin's spawn grid
        for i in range(6):
            disc = net.origins[batch.origins[b, i]]
            gap = batch.positions[b, i] - net.disc_center[disc]
            assert abs(np.dot(gap, net.disc_normal[disc])) < 0.1 and np.linalg.norm(gap) < 2
    policy = mjc.ScriptedPolicy(batch.config)
    for _ in range(25):
        obs, *_ = batch.step(policy.act(obs))
    for b in range(3):
        for o in range(2):
            mine = batch.origins[b] == o
            assert sorted(batch.due_steps[b, mine].tolist()) == [0, 10, 20]
            departed = batch.departure_steps[b, mine]
            assert sorted(departed[departed >= 0].tolist())[:2] == [0, 10]


def test_poisson_flow_on_a_network_departs_at_the_rate_from_every_origin():
    flow = mjc.TrafficConfig("poisson", rate=0.2, continuous=True, horizon=300)
    batch = mjc.CorridorBatch(8, 40, route="net-merge", config=mjc.EnvConfig(traffic=flow),
                              seed=1)
    obs, _ = batch.reset()
    policy = mjc.ScriptedPolicy(batch.config)
    flights = []
    for _ in range(300):
        obs, *_, info = batch.step(policy.act(obs))
        flights.append(info["flights"])
    records = mjc.traffic.FlightRecords.concatenate(flights)
    origin = batch.origins[records.world, records.slot]
    scheduled = np.bincount(origin[records.scheduled < 250], minlength=2)
    expected = 0.2 * 250 * 8                                   # per origin
    assert (np.abs(scheduled - expected) < 4 * np.sqrt(expected)).all()


def test_parallel_api_test_under_waves_on_a_network():
    waves = mjc.TrafficConfig("waves", size=1, interval=5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(mjc.parallel_env(route="net-merge", num_uavs=4, seed=0,
                                           config=mjc.EnvConfig(traffic=waves)),
                          num_cycles=200)
