"""Training with the safety filter in the loop (``--safety``, training/actor.py): the worlds
fly the filter's action while the rollout keeps the policy's own and its log-probability,
the "intervention" reward term is -weight x correction / a_max, the filter's rates are
logged per update in every collection scheme, checkpoints keep the option and a bad value is
refused in one line."""

import csv
import dataclasses

import numpy as np
import pytest
import torch

from mjcorridor.batch import CorridorBatch
from mjcorridor.observations import token_dim
from mjcorridor.training.actor import Collector, intervention_penalty, transitions
from mjcorridor.training.logs import tensorboard_tag
from mjcorridor.training.options import Args, check_args, training_terms
from mjcorridor.training.transrl import cli_main, main, training_env_config
from mjcorridor.transrl import load_checkpoint
from mjcorridor.transrl.model import ModelConfig, TransRLNet, evaluate_actions

STEPS = 4 * 16


def tiny(out, **kw) -> Args:
    base = dict(corridors=1, num_worlds=4, num_uavs=3, rollout_steps=16, epochs=1,
                minibatch_size=64, total_steps=2 * STEPS, out=str(out), checkpoint_every=0,
                validate_every=0, progress=False, tensorboard=False, seed=3, sync=True,
                safety="cbf", d_model=16, heads=1, ff=32, hidden=32)
    base.update(kw)
    return Args(**base)


SETUPS = {"routes": {}, "uav_mix": {"uav_mix": "2,4"},
          "mixture": {"mixture": True, "mixture_groups": 2, "num_worlds": 4}}


def collector(args: Args) -> Collector:
    env_config = training_env_config(args)
    net = TransRLNet(ModelConfig(token_dim=token_dim(env_config.observation), d_model=16,
                                 heads=1, ff=32, hidden=32))
    torch.manual_seed(args.seed)
    return Collector(args, env_config, net, torch.device("cpu"))


def groups(c: Collector) -> list[CorridorBatch]:
    """The CorridorBatches of a collector's batch, in world order."""
    return c.batch.batches if hasattr(c.batch, "batches") else [c.batch]


@pytest.mark.parametrize("setup", sorted(SETUPS))
def test_the_worlds_fly_the_filtered_action_and_the_rollout_keeps_the_policys_own(setup):
    c = collector(tiny("unused", **SETUPS[setup]))
    records = []   # per filter call: (group, the action it was given, the action it returned)
    for g, batch in enumerate(groups(c)):
        assert batch.config.safety.mode == "cbf"
        flt = batch._safety

        def record(b, actions, g=g, flt=flt):
            result = flt(b, actions)
            records.append((g, actions.copy(), result.actions.copy(), result.changed.copy()))
            return result

        batch._safety = record
    buf = c.collect()
    sizes = [b.num_worlds for b in groups(c)]
    starts = np.cumsum([0, *sizes])
    assert len(records) == len(sizes) * len(buf.actions)
    changed = 0
    for k, (g, given, flown, was_changed) in enumerate(records):
        step, n = k // len(sizes), given.shape[1]
        own = buf.actions[step, starts[g]:starts[g + 1], :n]
        np.testing.assert_array_equal(given, own)       # the filter got the policy's action
        active = buf.active[step, starts[g]:starts[g + 1], :n]
        changed += int((was_changed & active).sum())
        assert np.all(np.any(flown != given, axis=-1)[was_changed & active])
    assert changed > 0                                  # ... and flew another one
    data = transitions(buf, 0.99, 0.95)
    with torch.no_grad():
        logp, _, _ = evaluate_actions(c.net, *(torch.as_tensor(x) for x in (
            data.own, data.tokens, data.mask, data.actions)))
    np.testing.assert_allclose(data.logp, logp.numpy(), rtol=1e-4, atol=1e-4)
    assert buf.safety[0] == buf.active.sum() and buf.safety[1] == changed


def test_the_intervention_term_is_minus_the_weight_times_the_correction_over_a_max():
    args = tiny("unused", safety_penalty=2.5, reward_scale=0.01)
    c = collector(args)
    step, steps = c.batch.step, []

    def record(actions):
        out = step(actions)
        steps.append((out[1].copy(), out[4]))
        return out

    c.batch.step = record
    buf = c.collect()
    a_max = c.batch.config.limits.a_max
    total = np.zeros(buf.active.shape[1:])
    for t, (rewards, info) in enumerate(steps):
        penalty = -2.5 * info["safety"]["correction"] / a_max * info["active"]
        np.testing.assert_array_equal(intervention_penalty(info, 2.5, a_max), penalty)
        np.testing.assert_allclose(buf.rewards[t], (rewards + penalty) * 0.01, rtol=1e-6,
                                   atol=1e-9)
        assert np.all(penalty[~info["active"]] == 0)
        total += penalty
        assert not info["done_worlds"].any()    # (so every sum below is the episode's so far)
    assert total.min() < 0
    assert training_terms(args)[-1] == "intervention"
    np.testing.assert_allclose(c.ep_terms[..., -1], total, rtol=1e-12)


@pytest.mark.parametrize("scheme", [{"sync": True}, {"sync": False, "parallel": "actor"},
                                    {"sync": False, "parallel": "data"}])
def test_a_run_with_the_filter_logs_its_term_and_rates_and_its_checkpoint_keeps_it(tmp_path,
                                                                                  scheme):
    out = tmp_path / "run"
    result = main(tiny(out, **scheme))
    rows = list(csv.DictReader((out / "progress.csv").open()))
    assert len(rows) == 2
    for r in rows:
        assert 0 < float(r["intervention_rate"]) <= 1
        assert 0 <= float(r["infeasible_rate"]) <= float(r["intervention_rate"])
        assert "reward_intervention" in r
    ckpt = load_checkpoint(result["checkpoint"])
    assert ckpt["args"]["safety"] == "cbf" and ckpt["args"]["safety_penalty"] == 1.0
    assert ckpt["env_config"]["safety"]["mode"] == "none"   # the policy's own env
    if scheme["sync"]:
        resumed = main(Args(resume=result["checkpoint"], out=str(tmp_path / "resumed"),
                            total_steps=3 * STEPS, progress=False, tensorboard=False))
        assert load_checkpoint(resumed["checkpoint"])["args"]["safety"] == "cbf"
        more = list(csv.DictReader((tmp_path / "resumed" / "progress.csv").open()))
        assert [int(r["update"]) for r in more] == [3] and float(more[0]["intervention_rate"]) > 0


def test_a_run_without_the_filter_logs_no_safety_columns(tmp_path):
    out = tmp_path / "run"
    main(tiny(out, safety="none", total_steps=STEPS))
    header = (out / "progress.csv").read_text().splitlines()[0].split(",")
    assert "reward_time" in header
    assert not {"reward_intervention", "intervention_rate", "infeasible_rate"} & set(header)


def test_the_filters_columns_have_their_tensorboard_groups():
    assert tensorboard_tag("reward_intervention") == "reward/intervention"
    assert tensorboard_tag("intervention_rate") == "safety/intervention_rate"
    assert tensorboard_tag("infeasible_rate") == "safety/infeasible_rate"


def test_a_bad_safety_option_is_refused_in_one_line(tmp_path, capsys):
    for bad, message in (({"safety": "cbx"}, "--safety must be one of none, cbf, rta, got "
                                             "'cbx'"),
                         ({"safety_penalty": -1.0}, "--safety-penalty must be a finite "
                                                    "number >= 0, got -1.0")):
        with pytest.raises(ValueError) as err:
            check_args(dataclasses.replace(tiny(tmp_path), **bad))
        assert str(err.value) == message
    with pytest.raises(SystemExit) as exit_:
        cli_main(["--safety", "cbx", "--out", str(tmp_path / "run")])
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: argument --safety: invalid choice")
