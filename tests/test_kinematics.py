"""The point-mass model, eqs. (1), (2), (13)."""

import numpy as np
import pytest

import mjcorridor as mjc
from mjcorridor.config import Limits
from mjcorridor.kinematics import (
    acceleration_to_action,
    action_to_acceleration,
    commanded_acceleration,
    integrate,
)


def test_full_thrust_reaches_exactly_v_max_and_not_more():
    lim = Limits()
    c, v = np.zeros(3), np.zeros(3)
    a = np.array([lim.a_max, 0, 0])
    speeds = []
    for _ in range(20):
        c, v = integrate(c, v, a, lim)
        speeds.append(np.linalg.norm(v))
    assert max(speeds) == pytest.approx(lim.v_max, abs=1e-15)
    assert speeds[-1] == pytest.approx(lim.v_max, abs=1e-15)
    assert speeds[3] == pytest.approx(4 * lim.a_max)       # before the cap: v = a t


def test_trapezoid_position_update():
    lim = Limits()
    c0, v0, a = np.array([1.0, 2, 3]), np.array([0.5, 0, 0]), np.array([0.1, 0.2, -0.1])
    c1, v1 = integrate(c0, v0, a, lim)
    np.testing.assert_allclose(v1, v0 + a)
    np.testing.assert_allclose(c1, c0 + (v0 + v1) / 2)


def test_action_mapping_eq13_and_inverse():
    a = action_to_acceleration(np.array([[1.0, 0.0, 0.5], [1.0, 0.5, 0.5], [1.0, 0.5, 0.75],
                                         [0.5, 1.0, 0.1]]), 0.3)
    np.testing.assert_allclose(a, [[0, 0, 0.3], [0.3, 0, 0], [0, 0.3, 0], [0, 0, -0.15]],
                               atol=1e-12)
    rng = np.random.default_rng(0)
    acts = rng.uniform(0.01, 0.99, (100, 3))
    np.testing.assert_allclose(action_to_acceleration(acceleration_to_action(
        action_to_acceleration(acts, 0.3), 0.3), 0.3), action_to_acceleration(acts, 0.3),
        atol=1e-12)


def test_acceleration_never_exceeds_a_max():
    rng = np.random.default_rng(1)
    a = action_to_acceleration(rng.random((10000, 3)), 0.3)
    assert np.linalg.norm(a, axis=-1).max() <= 0.3 + 1e-15
    v = rng.normal(size=(10000, 3))
    v *= 1.5 * rng.random((10000, 1)) / np.linalg.norm(v, axis=-1, keepdims=True)  # |v| <= v_max
    cmd = commanded_acceleration(v, a, Limits())
    assert np.all(np.linalg.norm(cmd, axis=-1) <= np.linalg.norm(a, axis=-1) + 1e-12)


def test_third_action_component_changes_the_trajectory():
    """The reference code ignores a2; here the azimuth moves the UAV."""
    finals = []
    for a2 in (0.2, 0.7):
        batch = mjc.CorridorBatch(1, 1, route="c", seed=0, test=True)
        batch.reset()
        for _ in range(3):
            batch.step(np.array([[[0.5, 0.3, a2]]]))
        finals.append(batch.positions[0, 0].copy())
    assert np.linalg.norm(finals[0] - finals[1]) > 0.1


def test_env_speed_is_capped_to_v_max_in_the_batch():
    batch = mjc.CorridorBatch(1, 1, route="c", seed=0, test=True)
    batch.reset()
    for _ in range(10):
        batch.step(np.array([[[1.0, 0.0, 0.5]]]))           # full thrust along the flow
    assert np.linalg.norm(batch.velocities[0, 0]) == pytest.approx(1.5, abs=1e-12)
