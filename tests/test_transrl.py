"""TransRL network, checkpoints and trainer: invariances, log-prob paths, resume, layout."""

import csv
import dataclasses

import numpy as np
import pytest
import torch

from mjcorridor.batch import CorridorBatch
from mjcorridor.config import EnvConfig, ObservationConfig
from mjcorridor.observations import SELF_DIM, TOKEN_DIM, layout
from mjcorridor.training.options import Args, parse_args
from mjcorridor.training.ppo import Curriculum
from mjcorridor.training.transrl import Trainer, main
from mjcorridor.transrl import (
    TransRLNet,
    TransRLPolicy,
    check_layout,
    load_checkpoint,
    load_policy,
)
from mjcorridor.transrl.model import beta_mode, evaluate_actions, obs_to_tensors


def random_inputs(m: int = 32, k: int = 6, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    own = torch.randn(m, SELF_DIM, generator=g)
    tokens = torch.randn(m, k, TOKEN_DIM, generator=g)
    mask = torch.rand(m, k, generator=g) < 0.6
    return own, tokens, mask


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    model = TransRLNet()
    with torch.no_grad():  # a non-trivial policy, not the near-uniform initial one
        model.beta_head.weight.normal_(0.0, 0.5)
    return model.eval()


@torch.no_grad()
def test_padding_tokens_do_not_change_the_output(net):
    own, tokens, mask = random_inputs()
    g = torch.Generator().manual_seed(1)  # seeded: the result must not depend on test order
    garbage = tokens.clone()
    garbage[~mask] = 1e3 * torch.randn(int((~mask).sum()), TOKEN_DIM, generator=g)
    wider = torch.cat([tokens, torch.randn(len(own), 4, TOKEN_DIM, generator=g)], dim=1)
    wider_mask = torch.cat([mask, torch.zeros(len(own), 4, dtype=torch.bool)], dim=1)
    reference = net(own, tokens, mask)
    for t, m in ((garbage, mask), (wider, wider_mask)):
        for a, b in zip(reference, net(own, t, m), strict=True):
            torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)


@torch.no_grad()
def test_permuting_neighbours_does_not_change_the_output(net):
    own, tokens, mask = random_inputs()
    perm = torch.randperm(tokens.shape[1], generator=torch.Generator().manual_seed(2))
    for a, b in zip(net(own, tokens, mask), net(own, tokens[:, perm], mask[:, perm]),
                    strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)


@torch.no_grad()
def test_zero_neighbours_is_finite_and_ignores_token_values(net):
    own, tokens, _ = random_inputs()
    none = torch.zeros(tokens.shape[:2], dtype=torch.bool)
    out = net(own, tokens, none)
    assert all(torch.isfinite(x).all() for x in out)
    for a, b in zip(out, net(own, torch.randn_like(tokens), none), strict=True):
        torch.testing.assert_close(a, b)
    value, alpha, beta = out
    assert (alpha >= 1).all() and (beta >= 1).all()


@torch.no_grad()
def test_beta_mode_maximises_the_density_and_actions_lie_in_unit_cube(net):
    own, tokens, mask = random_inputs(m=64)
    _, alpha, beta = net(own, tokens, mask)
    mode = beta_mode(alpha, beta)
    assert ((mode >= 0) & (mode <= 1)).all()
    dist = torch.distributions.Beta(alpha.double(), beta.double())
    at_mode = dist.log_prob(mode.double().clamp(1e-6, 1 - 1e-6))
    for shift in (-0.02, 0.02):
        nearby = (mode.double() + shift).clamp(1e-6, 1 - 1e-6)
        assert (dist.log_prob(nearby) <= at_mode + 1e-9).all()
    policy_obs = {"self": own.numpy(), "neighbors": tokens.numpy(),
                  "mask": mask.numpy().astype(np.int8)}
    policy = TransRLPolicy(net)
    for deterministic in (True, False):
        acts = policy.act(policy_obs, deterministic=deterministic)
        assert acts.shape == (64, 3) and ((acts >= 0) & (acts <= 1)).all()


def tiny_args(tmp_path, **kw) -> Args:
    base = dict(corridors=1, num_worlds=4, num_uavs=3, rollout_steps=16, epochs=2,
                minibatch_size=64, total_steps=4 * 16 * 2, out=str(tmp_path / "run"),
                checkpoint_every=0, progress=False, tensorboard=False, seed=3)
    base.update(kw)
    return Args(**base)


def test_rollout_and_update_give_the_same_log_prob(tmp_path):
    torch.set_num_threads(1)
    trainer = Trainer(tiny_args(tmp_path), EnvConfig())
    buf = trainer.collect()
    active = buf.active.reshape(-1)
    flat = {k: v.reshape(-1, *v.shape[3:])[active] for k, v in buf.obs.items()}
    (own, tokens, mask), _ = obs_to_tensors(flat)
    actions = torch.as_tensor(buf.actions.reshape(-1, 3)[active]).float()
    logp, _, value = evaluate_actions(trainer.net, own, tokens, mask, actions)
    np.testing.assert_allclose(logp.detach().numpy(), buf.logp.reshape(-1)[active], atol=2e-5)
    np.testing.assert_allclose(value.detach().numpy(), buf.values.reshape(-1)[active], atol=2e-5)


def test_curriculum_rises_after_fifty_episodes_at_eighty_percent():
    cur = Curriculum(start=0.1, step=0.1, rate=0.8, window=50)
    assert not cur.record(np.full(49, 1.0)) and cur.zeta == pytest.approx(0.1)
    assert cur.record(np.array([1.0])) and cur.zeta == pytest.approx(0.2)
    assert len(cur.window) == 0
    assert not cur.record(np.r_[np.full(11, 0.0), np.full(39, 1.0)])   # 78 %
    assert cur.record(np.r_[1.0, 0.0]) and cur.zeta == pytest.approx(0.3)  # window slid: 80 %
    assert len(cur.window) == 0                                         # the 0.0 was dropped
    for _ in range(10):
        cur.record(np.full(50, 1.0))
    assert cur.zeta == pytest.approx(1.0)


def test_tiny_run_writes_a_checkpoint_that_load_policy_flies(tmp_path):
    result = main(tiny_args(tmp_path, validate_every=1, validate_episodes=3))
    ckpt = load_checkpoint(result["checkpoint"])
    assert ckpt["layout"] == layout(EnvConfig().observation)
    assert ckpt["counters"]["global_step"] == 4 * 16 * 2
    assert all(not v.is_cuda for v in ckpt["model"].values())
    run = tmp_path / "run"
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["best.pt", "final.pt"]
    assert (run / "fig3.png").stat().st_size > 0
    with (run / "progress.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 and all(r["reward_arrival"] != "" for r in rows)
    validations = [float(r["validation_arrival"]) for r in rows]
    best = load_checkpoint(run / "checkpoints" / "best.pt")["counters"]["best_validation"]
    assert best == max(validations) == result["best_validation"]
    policy = load_policy(result["checkpoint"], env_config=EnvConfig())
    assert policy.env_config == EnvConfig()
    batch = CorridorBatch(num_worlds=3, num_uavs=4, route="ct", seed=0)
    obs, _ = batch.reset()
    start = batch.positions.copy()
    for _ in range(5):
        actions = policy.act(obs)
        assert actions.shape == (3, 4, 3) and ((actions >= 0) & (actions <= 1)).all()
        obs, *_ = batch.step(actions)
    flew = batch.flight_steps > 0
    assert flew.all() and (np.linalg.norm(batch.positions - start, axis=-1) > 0).all()


def test_resume_gives_the_same_parameters_as_an_uninterrupted_run(tmp_path):
    straight = main(tiny_args(tmp_path / "a", total_steps=4 * 16 * 4, checkpoint_every=2))
    first = tmp_path / "a" / "run" / "checkpoints" / "update_000002.pt"
    resumed = main(tiny_args(tmp_path / "b", total_steps=4 * 16 * 4, resume=str(first)))
    a, b = load_checkpoint(straight["checkpoint"]), load_checkpoint(resumed["checkpoint"])
    assert b["counters"] == a["counters"]
    for name, tensor in a["model"].items():
        assert torch.equal(tensor, b["model"][name]), name
    assert a["curriculum"] == b["curriculum"]


def test_mismatched_observation_layout_is_refused(tmp_path):
    trained = layout(ObservationConfig(max_neighbors=6))
    other = EnvConfig(observation=ObservationConfig(max_neighbors=8))
    with pytest.raises(ValueError, match="trained with max_neighbors=6, the env has 8"):
        check_layout(trained, other)
    result = main(tiny_args(tmp_path, total_steps=1))
    no_lookahead = EnvConfig(observation=dataclasses.replace(ObservationConfig(),
                                                             lookahead=False))
    with pytest.raises(ValueError, match="lookahead=True, the env has False"):
        load_policy(result["checkpoint"], env_config=no_lookahead)


def test_every_option_has_help_and_the_defaults_round_trip():
    assert all(f.metadata["help"].strip() for f in dataclasses.fields(Args))
    assert parse_args([]) == Args()
    parsed = parse_args(["--corridors", "2", "--no-lookahead", "--resume", "x.pt"])
    assert (parsed.corridors, parsed.lookahead, parsed.resume) == (2, False, "x.pt")


def test_act_takes_any_leading_dims_and_refuses_a_wrong_feature_size(net):
    own, tokens, mask = random_inputs(m=24)
    flat = {"self": own.numpy(), "neighbors": tokens.numpy(), "mask": mask.numpy()}
    nested = {k: v.reshape(2, 3, 4, *v.shape[1:]) for k, v in flat.items()}
    policy = TransRLPolicy(net)
    np.testing.assert_allclose(policy.act(nested).reshape(24, 3), policy.act(flat), atol=1e-6)
    with pytest.raises(ValueError, match="self dim 19"):
        policy.act({**flat, "self": flat["self"][:, :19]})


def test_tensorboard_logs_every_reward_term_by_name(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from mjcorridor.rewards import TERMS
    main(tiny_args(tmp_path, total_steps=1, tensorboard=True))
    events = EventAccumulator(str(tmp_path / "run" / "tensorboard"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {f"reward/{t}" for t in TERMS} | {"charts/zeta", "losses/approx_kl"} <= tags


# ---------------------------------------------------------------------- obstacle scenarios
def test_a_tiny_htransrl_train_run_flies_level_20_and_refuses_an_env_without_obstacle_tokens(
        tmp_path):
    import mjcorridor as mjc
    from mjcorridor.observations import token_dim

    result = main(tiny_args(tmp_path, scenario="htransrl-train", uav_mix="2,3",
                            validate_every=1, validate_episodes=2))
    ckpt = load_checkpoint(result["checkpoint"])
    level20 = mjc.scenario("htransrl-l20").config
    assert ckpt["layout"] == layout(level20.observation)      # what the scenario observes
    assert ckpt["model_config"]["token_dim"] == token_dim(level20.observation) == TOKEN_DIM + 3
    trained = ckpt["env_config"]["obstacles"]
    assert (trained["static"], trained["mobile"]) == (4, 3)
    with (tmp_path / "run" / "progress.csv").open() as f:
        assert all(r["validation_arrival"] != "nan" for r in csv.DictReader(f))
    policy = load_policy(result["checkpoint"], env_config=level20)
    outcome = mjc.evaluate(policy, scenario="htransrl-l20", num_uavs=3, episodes=2,
                           num_worlds=2)
    rates = (outcome.arrival_rate, outcome.obstacle_rate, outcome.collision_rate,
             outcome.breach_rate, outcome.timeout_rate)
    assert outcome.episodes == 2 and sum(rates) == pytest.approx(1.0)
    batch = CorridorBatch(num_worlds=2, num_uavs=3, scenario="htransrl-l20", seed=0)
    obs, _ = batch.reset()
    start = batch.positions.copy()
    for _ in range(5):
        obs, *_ = batch.step(policy.act(obs))
    assert (np.linalg.norm(batch.positions - start, axis=-1) > 0).all()
    # an env without obstacle tokens (even with the same token budget) is refused, by name
    untyped = EnvConfig(observation=ObservationConfig(max_neighbors=10))
    with pytest.raises(ValueError, match="trained with token_fields=.*'type'"):
        load_policy(result["checkpoint"], env_config=untyped)
    # evaluate flies it there in its own observation settings (no obstacles need them)
    assert mjc.evaluate(policy, route="cttc", num_uavs=3, episodes=1, config=untyped,
                        num_worlds=1).episodes == 1
    with pytest.raises(ValueError, match="max_neighbors=10, the env has 6"):    # obstacles
        mjc.evaluate(policy, route="cttc", num_uavs=3, episodes=1,
                     config=dataclasses.replace(level20, observation=ObservationConfig()))
    with pytest.raises(ValueError, match="trained with max_neighbors=10, the env has 6"):
        load_policy(result["checkpoint"], env_config=EnvConfig())


def test_a_mixed_batch_steps_each_group_as_its_own_corridor_batch():
    """MixedBatch (--uav-mix) against plain CorridorBatches of each count (group g seeded
    seed + g), stepped with the same actions: equal observations, rewards and ends, and the
    padding slots stay empty."""
    from mjcorridor.scenarios import scenario
    from mjcorridor.training.actor import PADDING, MixedBatch

    config = scenario("htransrl-train").config
    common = {"route": 2, "mode": "kinematic", "config": config, "test": False,
              "difficulty": 0.5}
    counts = [2, 2, 4]
    mixed = MixedBatch(counts, seed=3, **common)
    plain = [CorridorBatch(num_worlds=2, num_uavs=2, seed=3, auto_reset=True, **common),
             CorridorBatch(num_worlds=1, num_uavs=4, seed=4, auto_reset=True, **common)]
    mixed.reset()
    for b in plain:
        b.reset()
    rng = np.random.default_rng(0)
    finished = 0
    for _ in range(60):
        actions = rng.random((3, 4, 3))
        got = mixed.step(actions)
        want = [plain[0].step(actions[:2, :2]), plain[1].step(actions[2:, :4])]
        for g, (worlds, n) in enumerate(((slice(0, 2), 2), (slice(2, 3), 4))):
            for k in ("self", "neighbors", "mask"):
                np.testing.assert_array_equal(got[0][k][worlds, :n], want[g][0][k])
            for i in (1, 2, 3):
                np.testing.assert_array_equal(got[i][worlds, :n], want[g][i])
            np.testing.assert_array_equal(got[4]["done_worlds"][worlds],
                                          want[g][4]["done_worlds"])
        assert not got[0]["mask"][:2, 2:].any() and not got[4]["active"][:2, 2:].any()
        assert (mixed.status[:2, 2:] == PADDING).all()
        if got[4]["done_worlds"].any():
            finished += 1
            expected = [list(row) for w in want if "final_status" in w[4]
                        for row in w[4]["final_status"]]
            assert [list(r[r != PADDING]) for r in got[4]["final_status"]] == expected
    assert finished  # worlds ended and restarted during the comparison
    state = mixed.state_dict()
    again = MixedBatch(counts, seed=99, **common)
    again.reset()
    again.load_state_dict(state)
    np.testing.assert_array_equal(again.observation()["self"], mixed.observation()["self"])
    with pytest.raises(ValueError, match="--uav-mix"):
        MixedBatch([2, 3, 4], seed=0, **common).load_state_dict(state)


def test_uav_mix_splits_the_worlds_evenly_and_bad_mixes_are_named():
    from mjcorridor.training.options import check_args, uav_counts

    assert uav_counts(Args(num_worlds=7, uav_mix="6,36")) == [6] * 4 + [36] * 3
    assert uav_counts(Args(num_worlds=3, num_uavs=4)) == [4, 4, 4]
    for mix, message in (("6,x", "comma-separated integers"), ("0,3", ">= 1"),
                         ("1,2,3,4,5", "5 counts for 4 worlds")):
        with pytest.raises(ValueError, match=message):
            check_args(Args(num_worlds=4, uav_mix=mix))
    with pytest.raises(ValueError, match="unknown scenario 'nowhere'"):
        check_args(Args(scenario="nowhere"))


def test_a_policy_without_type_flags_starts_an_obstacle_run_computing_what_it_did():
    """initial_state (--init-policy into a scenario with token types): the new type columns
    enter with zero weights, so on any token the widened network equals the original on the
    token without its flags; other layout differences are refused."""
    from mjcorridor.observations import token_dim
    from mjcorridor.scenarios import scenario
    from mjcorridor.transrl.checkpoint import initial_state
    from mjcorridor.transrl.model import ModelConfig

    config = scenario("htransrl-train").config
    ckpt = load_checkpoint("assets/policies/transrl-4.pt")
    original = TransRLNet(ModelConfig(**ckpt["model_config"]))
    original.load_state_dict(ckpt["model"])
    widened = TransRLNet(ModelConfig(**{**ckpt["model_config"],
                                        "token_dim": token_dim(config.observation)}))
    widened.load_state_dict(initial_state(ckpt, config))
    own, tokens, mask = random_inputs(k=10)
    flags = torch.nn.functional.one_hot(torch.randint(0, 3, mask.shape), 3).float()
    for a, b in zip(widened(own, torch.cat([tokens, flags], -1), mask),
                    original(own, tokens, mask), strict=True):
        torch.testing.assert_close(a, b)
    no_lookahead = dataclasses.replace(config, observation=dataclasses.replace(
        config.observation, lookahead=False))
    with pytest.raises(ValueError, match="lookahead=True, the env has False"):
        initial_state(ckpt, no_lookahead)
    typed = {**ckpt, "layout": layout(config.observation)}
    with pytest.raises(ValueError, match="only fields appended at the end"):
        initial_state(typed, EnvConfig())
