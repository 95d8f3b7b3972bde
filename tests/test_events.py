"""Events and rewards of docs/design.md section 4, on hand-built states, and the vectorised event
detection against a plain per-substep loop on random paths."""

import math

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor.batch import ARRIVED, BREACHED, COLLIDED, FLYING, TIMEOUT
from mjcorridor.kinematics import acceleration_to_action

COAST = [0.0, 0.5, 0.5]          # zero acceleration


def batch_with(route, pos, vel, index=None, config=None):
    """A one-world batch with UAVs placed at `pos` (N, 3) moving at `vel`."""
    n = len(pos)
    batch = mjc.CorridorBatch(1, n, route=route, seed=0, test=True, config=config)
    batch.reset()
    batch.set_state(positions=np.asarray(pos)[None], velocities=np.asarray(vel)[None],
                    corridor_index=None if index is None else np.asarray(index)[None])
    return batch


def step(batch, actions=None):
    n = batch.num_uavs
    actions = np.tile(COAST, (batch.num_worlds, n, 1)) if actions is None else actions
    return batch.step(actions)


def lane(batch, k=0):
    return batch.routes[0].corridors[k]


def test_uavs_passing_through_each_other_within_a_step_collide():
    b = batch_with("c", np.zeros((2, 3)), np.zeros((2, 3)))
    c = lane(b)
    mid = c.centerline(0.5)
    # head-on, 1.4 apart before and after the step (far beyond d_safe), crossing in between
    pos = np.array([mid - [0.7, 0, 0], mid + [0.7, 0, 0]])
    vel = np.array([[1.4, 0, 0], [-1.4, 0, 0]])
    b = batch_with("c", pos, vel)
    assert np.linalg.norm(np.diff(pos + vel, axis=0)) > 1.0
    _, rew, term, _, info = step(b)
    assert b.status[0].tolist() == [COLLIDED, COLLIDED]
    assert term[0].all()
    assert info["reward_terms"]["collision"][0].tolist() == [-80, -80]


def test_leaving_through_the_entry_cap_breaches():
    b = batch_with("c", np.zeros((1, 3)), np.zeros((1, 3)))
    c = lane(b)
    b = batch_with("c", [c.entry_center + 0.2 * c.direction], [-0.5 * c.direction])
    _, rew, term, _, info = step(b)
    assert b.status[0, 0] == BREACHED and term[0, 0]
    assert rew[0, 0] == pytest.approx(-140.2)


def test_probe_both_sides_of_the_wall():
    b = batch_with("c", np.zeros((1, 3)), np.zeros((1, 3)))
    c = lane(b)
    side = c.rotation[0]
    mid = c.centerline(0.5)
    for eps, expected in ((-1e-6, FLYING), (1e-6, BREACHED)):
        start = mid + (c.radius - 0.5) * side
        b = batch_with("c", [start], [(0.5 + eps) * side])
        step(b)
        assert b.status[0, 0] == expected


def test_exit_crossing_switches_corridor_with_plus_40():
    b = batch_with("cc", np.zeros((1, 3)), np.zeros((1, 3)))
    c = lane(b)
    b = batch_with("cc", [c.exit_center - 0.3 * c.direction], [1.0 * c.direction])
    _, rew, term, _, info = step(b)
    assert b.corridor_index[0, 0] == 1 and b.status[0, 0] == FLYING and not term[0, 0]
    assert info["reward_terms"]["exit"][0, 0] == 40
    assert rew[0, 0] == pytest.approx(40 - 0.2)


def test_final_exit_gives_160_and_the_uav_leaves():
    b = batch_with("c", np.zeros((2, 3)), np.zeros((2, 3)))
    c = lane(b)
    side = c.rotation[0]
    b = batch_with("c", [c.exit_center - 0.3 * c.direction, c.exit_center - 1.3 * c.direction
                         + 0.25 * side], [c.direction, c.direction * 1.5])
    _, rew, term, _, info = step(b)
    assert b.status[0, 0] == ARRIVED and term[0, 0] and rew[0, 0] == pytest.approx(159.8)
    assert info["reward_terms"]["exit"][0, 0] == 0          # the final exit is the arrival
    # the arrived UAV is gone: the second passes through its last position without colliding
    obs, rew, *_ = step(b)
    assert b.status[0, 1] == ARRIVED
    assert obs["mask"][0].sum() == 0


def test_liability_goes_only_to_flying_others_and_not_winners():
    b = batch_with("c", np.zeros((5, 3)), np.zeros((5, 3)))
    c = lane(b)
    mid, side = c.centerline(0.5), c.rotation[0]
    pos = np.array([mid, mid + 0.3 * side, mid - 1.2 * side, c.exit_center - 0.2 * c.direction,
                    mid + 1.2 * side])
    vel = np.zeros((5, 3))
    vel[3] = c.direction
    b = batch_with("c", pos, vel)
    status = b.status.copy()
    status[0, 4] = BREACHED                                 # already ended before this step
    b.set_state(status=status)
    _, rew, _, _, info = step(b)
    liab = info["reward_terms"]["liability"][0]
    assert b.status[0].tolist() == [COLLIDED, COLLIDED, FLYING, ARRIVED, BREACHED]
    assert liab.tolist() == [0, 0, -10, 0, 0]
    assert rew[0, 4] == 0                                   # an ended UAV gets nothing


def test_collision_takes_precedence_over_arrival():
    b = batch_with("c", np.zeros((2, 3)), np.zeros((2, 3)))
    c = lane(b)
    side = c.rotation[0]
    start = c.exit_center - 0.3 * c.direction
    b = batch_with("c", [start, start + 0.3 * side], [c.direction, c.direction])
    _, rew, *_ = step(b)
    assert b.status[0].tolist() == [COLLIDED, COLLIDED]
    assert rew[0].tolist() == [pytest.approx(-80.2)] * 2


def test_t_max_is_truncation_not_termination():
    cfg = mjc.EnvConfig(limits=mjc.Limits(t_max=5))
    batch = mjc.CorridorBatch(2, 3, route="c", seed=0, config=cfg)
    batch.reset()
    for t in range(5):
        _, rew, term, trunc, info = step(batch)
        assert not term.any()
        assert trunc.all() == (t == 4)
    assert np.all(batch.status == TIMEOUT)
    assert np.all(rew == pytest.approx(-0.2))               # the last step is charged too
    assert info["done_worlds"].all()


def test_reward_is_the_sum_of_its_terms_over_an_episode():
    batch = mjc.CorridorBatch(8, 6, route="cttc", seed=1)
    obs, _ = batch.reset()
    policy = mjc.ScriptedPolicy()
    rng = np.random.default_rng(0)
    events = set()
    while (batch.status == FLYING).any():
        act = np.clip(policy.act(obs) + rng.normal(scale=0.2, size=(8, 6, 3)), 0, 1)
        obs, rew, _, _, info = batch.step(act)
        terms = info["reward_terms"]
        np.testing.assert_array_equal(rew, sum(terms.values()))
        events |= {k for k, v in terms.items() if np.any(v)}
    assert {"time", "exit"} <= events


def test_scripted_actions_respect_the_speed_and_acceleration_limits():
    batch = mjc.CorridorBatch(4, 5, route="cttc", seed=2, test=True)
    obs, _ = batch.reset()
    policy = mjc.ScriptedPolicy()
    prev = batch.velocities.copy()
    while (batch.status == FLYING).any():
        flying = batch.status == FLYING
        obs, *_ = batch.step(policy.act(obs))
        dv = np.linalg.norm(batch.velocities - prev, axis=-1)[flying]
        assert dv.max() <= 0.3 + 1e-12
        assert np.linalg.norm(batch.velocities, axis=-1).max() <= 1.5 + 1e-12
        prev = batch.velocities.copy()


def test_action_helper_round_trip_matches_direction():
    """acceleration_to_action gives the action whose acceleration points where asked."""
    a = acceleration_to_action(np.array([0.0, -0.2, 0.0]), 0.3)
    b = batch_with("c", np.zeros((1, 3)), np.zeros((1, 3)))
    c = lane(b)
    start = c.centerline(0.5)
    b = batch_with("c", [start], [np.zeros(3)])
    b.step(a[None, None])
    np.testing.assert_allclose(c.to_standard_vectors(b.velocities[0, 0]), [0, -0.2, 0],
                               atol=1e-12)


# ---------------------------------------------------------------- detect against a plain loop

def closest_approach(p0i, p1i, p0j, p1j):
    """Smallest distance of two points moving straight from p0 to p1 over the same time."""
    d0 = [a - b for a, b in zip(p0i, p0j, strict=True)]
    dd = [(a - b) - c for a, b, c in zip(p1i, p1j, d0, strict=True)]
    dd2 = sum(x * x for x in dd)
    t = 0.0 if dd2 == 0 else min(1.0, max(0.0, -sum(a * b for a, b in zip(d0, dd, strict=True))
                                                / dd2))
    return math.dist([a + t * b for a, b in zip(d0, dd, strict=True)], [0.0, 0.0, 0.0])


def slow_detect(path, index, flying, routes, d_safe, contacts):
    """Walk the substeps in order, UAV by UAV. Returns the fields of StepEvents and counts
    of the orderings met: pairs close after one of them ended, UAVs that crossed two exits
    in one step, UAVs that ended after crossing an exit."""
    steps, worlds, n = path.shape[:3]
    steps -= 1
    out = {k: np.zeros((worlds, n), dtype=int) for k in
           ("collided", "breached", "arrived", "exits", "partners", "corridor_index")}
    out["pairs"] = np.zeros(worlds, dtype=int)
    seen = {"late": 0, "two_exits": 0, "exit_then_end": 0}
    for b in range(worlds):
        corridors = routes[b].corridors
        alive = {i for i in range(n) if flying[b, i]}
        started = set(alive)
        idx = [int(k) for k in index[b]]
        for s in range(steps):
            p0, p1 = path[s, b], path[s + 1, b]
            hit = set()
            for i in range(n):
                for j in range(i + 1, n):
                    close = (closest_approach(p0[i], p1[i], p0[j], p1[j]) < d_safe
                             or (contacts is not None and contacts[s, b, i, j]))
                    if close and i in alive and j in alive:
                        hit |= {i, j}
                        out["partners"][b, i] += 1
                        out["partners"][b, j] += 1
                        out["pairs"][b] += 1
                    elif close and i in started and j in started:
                        seen["late"] += 1
            ended = set()
            for i in sorted(alive):
                corridor = corridors[idx[i]]
                if i in hit:
                    out["collided"][b, i] = 1
                elif corridor.crosses_exit(p0[i], p1[i]):
                    if idx[i] == len(corridors) - 1:
                        out["arrived"][b, i] = 1
                    else:
                        out["exits"][b, i] += 1
                        idx[i] += 1
                        continue
                elif not corridor.contains(p1[i]):
                    out["breached"][b, i] = 1
                else:
                    continue
                ended.add(i)
                seen["exit_then_end"] += out["exits"][b, i] > 0
            alive -= ended
        out["corridor_index"][b] = idx
        seen["two_exits"] += int((out["exits"][b] >= 2).sum())
    return out, seen


def wandering_paths(routes, num_uavs, steps, rng):
    """(S+1, B, N, 3) paths that follow each world's route centreline at random speeds, with
    random lateral offsets drifting towards and through the walls, UAVs bunched up, and
    their starting corridor indices (B, N)."""
    worlds = len(routes)
    path = np.empty((steps + 1, worlds, num_uavs, 3))
    index = np.empty((worlds, num_uavs), dtype=np.int64)
    for b, route in enumerate(routes):
        last = route.corridors[-1]
        points = [c.centerline(np.linspace(0.0, 1.0, 60)) for c in route.corridors]
        points.append(last.exit_center + np.outer(np.linspace(0.05, 4.0, 20), last.exit_normal))
        owner = np.concatenate([np.full(len(p), k) for k, p in enumerate(points)])
        line = np.concatenate(points)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
        start = rng.uniform(0.0, arc[-1] - 5.0) + rng.uniform(0.0, 1.5, num_uavs)
        index[b] = np.minimum(owner[np.searchsorted(arc, start)], len(route) - 1)
        speed = rng.uniform(0.0, 0.15, num_uavs)
        offset = rng.normal(scale=0.35, size=(num_uavs, 3))
        drift = rng.normal(scale=0.015, size=(num_uavs, 3))
        for s in range(steps + 1):
            along = start + speed * s
            centre = np.stack([np.interp(along, arc, line[:, k]) for k in range(3)], axis=-1)
            path[s, b] = centre + offset + s * drift
    return path, index


@pytest.mark.parametrize("steps", [1, 3, pytest.param(20, marks=pytest.mark.slow)])
def test_vectorised_detect_equals_a_plain_substep_loop(steps):
    from mjcorridor.config import CorridorSampling
    from mjcorridor.events import detect
    from mjcorridor.routes import PackedRoutes

    short = CorridorSampling(radius=0.8, l_min=0.3, dl=0.6, major_min=1.0, major_max=1.6)
    rng = np.random.default_rng(steps)
    worlds, n, d_safe = 8, 5, 0.4
    fields = ("collided", "breached", "arrived", "exits", "partners", "pairs", "corridor_index")
    seen = dict.fromkeys(("late", "two_exits", "exit_then_end"), 0)
    events = dict.fromkeys(fields, 0)
    for _ in range(25):
        packed = PackedRoutes(worlds, 4)
        packed.draw(np.arange(worlds), 4, rng=rng, difficulty=1.0, test=False, sampling=short)
        routes = [packed.route(b) for b in range(worlds)]
        path, index = wandering_paths(routes, n, steps, rng)
        flying = rng.random((worlds, n)) < 0.85
        contacts = rng.random((steps, worlds, n, n)) < 0.01
        contacts |= np.swapaxes(contacts, -1, -2)
        for with_contacts in (None, contacts):
            got = detect(path, index, flying, packed, d_safe, with_contacts)
            want, orderings = slow_detect(path, index, flying, routes, d_safe, with_contacts)
            for name in fields:
                np.testing.assert_array_equal(getattr(got, name), want[name], err_msg=name)
                events[name] += int(np.sum(want[name]))
            for name, count in orderings.items():
                seen[name] += count
    assert all(events[name] > 0 for name in ("collided", "breached", "arrived", "exits"))
    if steps > 1:
        assert seen["late"] and seen["exit_then_end"], seen
    if steps == 20:
        assert seen["two_exits"], seen


def test_a_uav_that_collided_earlier_in_the_step_cannot_collide_again():
    """UAVs 0-1 touch at substep 2, 1-2 at substep 5: 1 has left by then, so 2 flies on.
    Without the first contact, 1-2 collide."""
    from mjcorridor.events import detect
    from mjcorridor.routes import PackedRoutes

    route = mjc.make_route("c", rng=np.random.default_rng(0), test=True)
    packed = PackedRoutes(1, 1)
    packed.set_route(np.array([0]), route)
    c = route.corridors[0]
    side = c.rotation[0]
    mid = c.centerline(0.5)
    path = np.broadcast_to(mid + np.outer([-1.0, 0.0, 1.0], side), (7, 1, 3, 3))
    contacts = np.zeros((6, 1, 3, 3), dtype=bool)
    contacts[5, 0, 1, 2] = contacts[5, 0, 2, 1] = True
    index, flying = np.zeros((1, 3), np.int64), np.ones((1, 3), bool)
    late_only = detect(path, index, flying, packed, 0.4, contacts)
    contacts[2, 0, 0, 1] = contacts[2, 0, 1, 0] = True
    both = detect(path, index, flying, packed, 0.4, contacts)
    assert late_only.collided[0].tolist() == [False, True, True]
    assert both.collided[0].tolist() == [True, True, False]
    assert both.pairs[0] == 1 and both.partners[0].tolist() == [1, 1, 0]
