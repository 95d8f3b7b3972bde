"""ModelConfig.deterministic = "mean": the deterministic action of the expected
acceleration. Its quadrature equals a fine numerical integral over the Betas, a Beta
indifferent to the azimuth averages the lateral push out (the mode does not), the network
flies it when its config says so and the mode otherwise, a run's file records it, and files
written before it fly the mode."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mjcorridor.kinematics import action_to_acceleration
from mjcorridor.training.options import Args, check_args
from mjcorridor.transrl.checkpoint import load_policy
from mjcorridor.transrl.model import (
    ModelConfig,
    TransRLNet,
    beta_mode,
    expected_action,
    sample_actions,
)


def beta_mean_of(f, a: float, b: float) -> float:
    """E[f(X)], X ~ Beta(a, b), by the midpoint rule on 200,001 points (the reference)."""
    x = (np.arange(200_001) + 0.5) / 200_001
    log_p = (a - 1) * np.log(x) + (b - 1) * np.log1p(-x)
    p = np.exp(log_p - log_p.max())
    return float((p * f(x)).sum() / p.sum())


def test_the_expected_action_is_the_action_of_the_expected_acceleration():
    rng = np.random.default_rng(0)
    alpha = torch.tensor(1.0 + rng.exponential(30.0, (40, 3)), dtype=torch.float64)
    beta = torch.tensor(1.0 + rng.exponential(30.0, (40, 3)), dtype=torch.float64)
    got = action_to_acceleration(expected_action(alpha, beta).numpy(), 1.0)
    for row in range(40):
        (a0, a1, a2), (b0, b1, b2) = alpha[row].tolist(), beta[row].tolist()
        rho = beta_mean_of(lambda x: x, a0, b0)
        sin_t = beta_mean_of(lambda x: np.sin(np.pi * x), a1, b1)
        cos_t = beta_mean_of(lambda x: np.cos(np.pi * x), a1, b1)
        sin_p = beta_mean_of(lambda x: np.sin((2 * x - 1) * np.pi), a2, b2)
        cos_p = beta_mean_of(lambda x: np.cos((2 * x - 1) * np.pi), a2, b2)
        want = rho * np.array([sin_t * cos_p, sin_t * sin_p, cos_t])
        np.testing.assert_allclose(got[row], want, atol=2e-4)


def test_an_azimuth_the_policy_is_indifferent_to_gives_no_lateral_push():
    # rho near 1, theta at pi/2 (all lateral), phi uniform: the mode pushes sideways at full
    # strength in an arbitrary direction, the expected acceleration is nearly zero
    alpha = torch.tensor([[40.0, 20.0, 1.0]], dtype=torch.float64)
    beta = torch.tensor([[1.5, 20.0, 1.0]], dtype=torch.float64)
    mean = action_to_acceleration(expected_action(alpha, beta).numpy(), 1.0)
    mode = action_to_acceleration(beta_mode(alpha, beta).numpy(), 1.0)
    assert np.linalg.norm(mode) > 0.9 and np.linalg.norm(mean) < 1e-3


@pytest.mark.parametrize("rule", ["mode", "mean"])
def test_the_network_flies_its_configured_deterministic_action(rule):
    torch.manual_seed(1)
    net = TransRLNet(ModelConfig(deterministic=rule))
    for p in net.beta_head.parameters():          # spread the Betas away from the init's 1.7
        torch.nn.init.normal_(p, std=2.0)
    own, tokens = torch.randn(64, net.config.self_dim), torch.randn(64, 4, net.config.token_dim)
    mask = torch.rand(64, 4) > 0.3
    action, _, _ = sample_actions(net, own, tokens, mask, deterministic=True)
    _, alpha, beta = net(own, tokens, mask)
    want = expected_action(alpha, beta) if rule == "mean" else beta_mode(alpha, beta)
    torch.testing.assert_close(action, want.clamp(1e-6, 1 - 1e-6))
    other = expected_action(alpha, beta) if rule == "mode" else beta_mode(alpha, beta)
    assert not torch.allclose(action, other, atol=1e-3)


def test_a_bad_rule_is_refused_in_one_line():
    with pytest.raises(ValueError, match="ModelConfig.deterministic must be one of mode, mean, "
                                         "got 'median'") as err:
        ModelConfig(deterministic="median")
    assert "\n" not in str(err.value)


def test_a_run_records_its_rule_and_the_file_flies_it(tmp_path):
    from mjcorridor.training.transrl import main

    args = Args(corridors=1, num_worlds=2, num_uavs=2, rollout_steps=4, epochs=1,
                minibatch_size=64, total_steps=8, out=str(tmp_path / "run"), progress=False,
                tensorboard=False, sync=True, validate_every=0, checkpoint_every=0,
                deterministic="mean")
    check_args(args)
    assert load_policy(main(args)["checkpoint"]).net.config.deterministic == "mean"
    assert load_policy("transrl-4").net.config.deterministic == "mode"   # files before it
