"""The data-parallel trainer (train/parallel.py): two processes, half of the worlds each,
every gradient step on the union of their shares."""

import copy
import os
import signal

import numpy as np
import pytest
import torch
from test_async import assert_no_actor_left, assert_resumes_exactly, children

from mjcorridor.config import EnvConfig
from mjcorridor.training.actor import PART_SEED, Collector, Transitions, transitions
from mjcorridor.training.options import Args, check_args, parse_args, scheme
from mjcorridor.training.parallel import Partner, PartnerDied, partner_rng, share_loss
from mjcorridor.training.transrl import Trainer, main
from mjcorridor.transrl import load_checkpoint
from mjcorridor.transrl.checkpoint import save_checkpoint
from mjcorridor.transrl.model import TransRLNet, evaluate_actions


def tiny(tmp_path, **kw) -> Args:
    base = dict(corridors=1, num_worlds=4, num_uavs=3, rollout_steps=16, epochs=2,
                minibatch_size=64, total_steps=4 * 16 * 4, out=str(tmp_path / "run"),
                checkpoint_every=0, validate_every=0, progress=False, tensorboard=False, seed=3,
                parallel="data")
    base.update(kw)
    return Args(**base)


def union_loss(net: TransRLNet, args: Args, parts: list[list[torch.Tensor]]) -> torch.Tensor:
    """The PPO loss of one minibatch made of `parts`, written plainly (the --sync trainer's
    formulation): rows concatenated, advantages normalised over all of them."""
    columns = zip(*parts, strict=True)
    own, tokens, mask, actions, old_logp, adv, ret = (torch.cat(x) for x in columns)
    logp, entropy, value = evaluate_actions(net, own, tokens, mask, actions)
    ratio = (logp - old_logp).clamp(max=20.0).exp()
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    surrogate = torch.max(-adv * ratio, -adv * ratio.clamp(1 - args.clip, 1 + args.clip))
    return (surrogate.mean() + args.vf_coef * 0.5 * (value - ret).pow(2).mean()
            - args.ent_coef * entropy.mean())


def rows(data: Transitions, index: np.ndarray) -> list[torch.Tensor]:
    return [torch.as_tensor(x[index]) for x in (data.own, data.tokens, data.mask, data.actions,
                                                data.logp, data.adv, data.ret)]


def rollout(tmp_path, rank: int) -> tuple[Transitions, Args]:
    args = tiny(tmp_path, num_worlds=8, corridors=2)
    torch.manual_seed(rank)
    net = TransRLNet()
    net.fast = True
    return transitions(Collector(args, EnvConfig(), net, torch.device("cpu"),
                                 part=(rank, 2)).collect(), 0.99, 0.95, compact=True), args


def test_two_shares_give_the_loss_and_gradient_of_their_union(tmp_path):
    """Each side's share_loss (its rows summed, divided by the union's size, advantages
    normalised with the union's moments) adds up to the plain loss of the union, and so do
    the gradients."""
    a, args = rollout(tmp_path, 0)
    b, _ = rollout(tmp_path, 1)
    ia, ib = np.arange(0, len(a), 2), np.arange(1, len(b), 3)  # two shares of unequal size
    net = TransRLNet()
    net.fast = True
    both = np.concatenate([a.adv[ia], b.adv[ib]]).astype(np.float64)
    mean, std, size = both.mean(), both.std(ddof=1), len(both)
    total, stats = 0.0, 0.0
    for data, index in ((a, ia), (b, ib)):
        loss, part = share_loss(net, args, *rows(data, index), None, mean, std, size)
        total, stats = total + loss, stats + part
    total.backward()
    grads = [p.grad.clone() for p in net.parameters()]
    net.zero_grad()
    net.fast = False  # the reference network and Beta
    expected = union_loss(net, args, [rows(a, ia), rows(b, ib)])
    expected.backward()
    assert total.item() == pytest.approx(expected.item(), rel=1e-5, abs=1e-7)
    for g, p in zip(grads, net.parameters(), strict=True):
        torch.testing.assert_close(g, p.grad, rtol=1e-4, atol=1e-6)
    assert 0.0 <= stats[4].item() <= 1.0  # the clip fraction of the union


def test_an_update_equals_the_plain_loop_over_the_unions_of_both_shares(tmp_path):
    """One data-parallel update (2 epochs, several steps) against a plain loop in this
    process: the partner's rollout flown again here (its seeds), each epoch both sides'
    permutations split into the same number of shares, one Adam step per union."""
    torch.set_num_threads(1)
    args = tiny(tmp_path, epochs=2, minibatch_size=48)
    trainer = Trainer(args, EnvConfig())
    assert trainer.scheme == "data" and trainer.collector.num_worlds == 2
    initial = copy.deepcopy(trainer.net.state_dict())
    order = copy.deepcopy(trainer.rng.bit_generator.state)
    zeta = trainer.curriculum.zeta
    with trainer.partner_running():
        mine, _, _ = trainer.next_rollout()
        theirs_size = trainer.partner_size
        trainer.update(mine, 0.0)
    assert_no_actor_left()
    net = TransRLNet(trainer.model_config)
    net.load_state_dict(initial)
    net.fast = True
    torch.manual_seed(args.seed + PART_SEED)  # the partner, again
    partner = Collector(args, EnvConfig(), net, torch.device("cpu"), part=(1, 2))
    partner.set_zeta(zeta)
    theirs = transitions(partner.collect(), args.gamma, args.gae_lambda, compact=True)
    assert len(theirs) == theirs_size > 0 and len(mine) > 0
    net.fast = False
    opt = torch.optim.Adam(net.parameters(), lr=args.lr, eps=1e-5)
    rng0, rng1 = np.random.default_rng(), partner_rng(args.seed, 0)
    rng0.bit_generator.state = order
    shares = int(np.ceil((len(mine) + len(theirs)) / args.minibatch_size))
    assert shares > 1
    for _ in range(args.epochs):
        split0 = np.array_split(rng0.permutation(len(mine)), shares)
        split1 = np.array_split(rng1.permutation(len(theirs)), shares)
        for i0, i1 in zip(split0, split1, strict=True):
            loss = union_loss(net, args, [rows(mine, i0), rows(theirs, i1)])
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), args.max_grad_norm)
            opt.step()
    moved = 0.0
    for name, p in net.state_dict().items():
        torch.testing.assert_close(trainer.net.state_dict()[name], p, rtol=1e-4, atol=2e-5)
        moved = max(moved, (p - initial[name]).abs().max().item())
    assert moved > 1e-3  # the update did move the weights


def test_the_halves_fly_alternate_worlds_of_a_mix_and_the_curriculum_sees_both(tmp_path):
    args = tiny(tmp_path, num_worlds=6, uav_mix="2,3,5")
    net = TransRLNet()
    halves = [Collector(args, EnvConfig(), net, torch.device("cpu"), part=(r, 2))
              for r in range(2)]
    assert [h.uavs.tolist() for h in halves] == [[2, 3, 5], [2, 3, 5]]
    assert not halves[0].live_curriculum
    learner = halves[0]
    learner.curriculum.window = type(learner.curriculum.window)(maxlen=4)
    episodes = [{"zeta": 0.1, "arrival": x} for x in (1.0, 1.0)]
    episodes += [{"zeta": 0.2, "arrival": 0.0}]  # drawn at another level: not counted
    learner.advance(episodes)
    assert learner.curriculum.zeta == 0.1 and list(learner.curriculum.window) == [1.0, 1.0]
    learner.advance([{"zeta": 0.1, "arrival": 1.0}, {"zeta": 0.1, "arrival": 0.5}])
    assert learner.curriculum.zeta == pytest.approx(0.2)  # 3.5 / 4 >= 0.8: one level up
    assert learner.batch.difficulty == pytest.approx(0.2)


def test_a_data_parallel_run_resumes_exactly(tmp_path):
    assert_resumes_exactly(tmp_path, "partner", parallel="data")


def test_a_partner_killed_mid_update_stops_the_run_with_a_checkpoint_that_resumes(
        tmp_path, monkeypatch):
    """SIGKILL in the second gradient step of update 4 (after one Adam step of it): one
    line naming the checkpoint of update 3, which resumes as if nothing had happened."""
    straight = main(tiny(tmp_path / "a", total_steps=4 * 16 * 5))
    killed, now = [], {"update": -1, "steps": 0}
    step, update = Partner.step, Partner.update

    def update_and_count(self, parts, index):
        now.update(update=index, steps=0)
        return update(self, parts, index)

    def step_then_die(self, part):
        now["steps"] += 1
        if now["update"] == 3 and now["steps"] == 2:
            killed.append(self.process.pid)
            os.kill(self.process.pid, signal.SIGKILL)
        return step(self, part)

    monkeypatch.setattr(Partner, "update", update_and_count)
    monkeypatch.setattr(Partner, "step", step_then_die)
    with pytest.raises(PartnerDied) as err:
        main(tiny(tmp_path / "b", total_steps=4 * 16 * 5))
    message = str(err.value)
    assert killed and "\n" not in message and "killed by signal SIGKILL" in message
    assert "during update 4" in message
    path = tmp_path / "b" / "run" / "checkpoints" / "update_000003.pt"
    assert f"--resume {path}" in message and load_checkpoint(path)["counters"]["updates"] == 3
    assert_no_actor_left(killed)
    monkeypatch.undo()
    resumed = main(tiny(tmp_path / "c", total_steps=4 * 16 * 5, resume=str(path)))
    a, b = load_checkpoint(straight["checkpoint"]), load_checkpoint(resumed["checkpoint"])
    assert b["counters"]["updates"] == 5
    for name, tensor in a["model"].items():
        assert torch.equal(tensor, b["model"][name]), name
    assert_no_actor_left()


def test_a_partner_that_fails_reports_its_error(tmp_path):
    """A partner that cannot restore its half: its error in one line, no process left."""
    args = tiny(tmp_path)
    trainer = Trainer(args, EnvConfig())
    trainer.partner_snapshot = trainer.collector.snapshot()  # of 2 worlds
    trainer.args = Args(**{**args.__dict__, "num_worlds": 6})  # the partner flies 3
    with pytest.raises(PartnerDied, match="^the partner process failed: ValueError: saved "
                                          "batch has num_worlds=2, this batch 3$"):
        with trainer.partner_running():
            trainer.next_rollout()
    assert_no_actor_left()


def test_checkpoints_move_between_the_data_parallel_trainer_and_the_actor(tmp_path, capsys):
    """The split of the worlds is one of the run's settings (kept on resume); a run of
    another split cannot go on with the saved episodes: they restart (with a note), the
    weights, optimiser, curriculum and counters carry over."""
    first = main(tiny(tmp_path / "a", total_steps=4 * 16 * 2, checkpoint_every=1))
    capsys.readouterr()
    again = main(tiny(tmp_path / "b", total_steps=4 * 16 * 3, resume=first["checkpoint"],
                      parallel="actor"))
    assert again["updates"] == 3 and "data-parallel" in capsys.readouterr().out
    ckpt = load_checkpoint(first["checkpoint"])
    ckpt["args"]["parallel"] = "actor"
    moved = save_checkpoint(tmp_path / "actor.pt", ckpt)
    later = main(tiny(tmp_path / "c", total_steps=4 * 16 * 3, resume=str(moved)))
    out = capsys.readouterr().out
    assert later["updates"] == 3 and "actor process" in out
    assert "episodes in progress restart" in out
    assert "partner" not in load_checkpoint(later["checkpoint"])["env"]
    assert_no_actor_left()


def test_data_parallel_is_an_option_and_bad_settings_are_one_line(tmp_path):
    assert scheme(parse_args([])) == "actor"
    assert scheme(parse_args(["--parallel", "data"])) == "data"
    assert scheme(parse_args(["--parallel", "data", "--sync"])) == "sync"
    with pytest.raises(ValueError, match="^--parallel data needs --num-worlds >= 2"):
        check_args(tiny(tmp_path, num_worlds=1, parallel="data"))
    check_args(tiny(tmp_path, num_worlds=1, parallel="actor"))
    with pytest.raises(ValueError, match="^--parallel data runs on the CPU"):
        check_args(tiny(tmp_path, device="cuda", parallel="data"))
    with pytest.raises(SystemExit):
        parse_args(["--parallel", "threads"])


def test_a_run_leaves_no_process_and_reports_the_split(tmp_path, capsys):
    before = set(children(os.getpid()))
    result = main(tiny(tmp_path, total_steps=4 * 16 * 2))
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert "data-parallel, 2 processes" in line and "waiting" in line
    assert result["updates"] == 2
    assert_no_actor_left()
    left = [p for p in set(children(os.getpid())) - before]
    assert all("resource_tracker" in open(f"/proc/{p}/cmdline").read() for p in left)
