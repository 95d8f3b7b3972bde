"""The asynchronous actor-learner trainer (train/actor.py) and --sync.

--sync is checked against tests/data/sync_trainer.npz, what the trainer before the actor
process existed (commit 9cda1b6) did for a fixed seed: bit for bit on the machine that wrote
the file, within float32 rounding on any other (see tests/data/make_sync_fixture.py and
docs/design.md section 15).
"""

import copy
import csv
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from mjcorridor.config import EnvConfig
from mjcorridor.training.actor import ActorDied, Transitions, transitions
from mjcorridor.training.options import Args
from mjcorridor.training.ppo import BEHAVIOUR_CLIP
from mjcorridor.training.transrl import Trainer, main
from mjcorridor.transrl import load_checkpoint
from mjcorridor.transrl.checkpoint import save_checkpoint
from mjcorridor.transrl.model import TransRLNet, evaluate_actions

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "tests" / "data" / "sync_trainer.npz"
sys.path.insert(0, str(ROOT / "tests" / "data"))
import make_sync_fixture  # noqa: E402
from machine import machine, within_rounding  # noqa: E402


def tiny(tmp_path, **kw) -> Args:
    base = dict(corridors=1, num_worlds=4, num_uavs=3, rollout_steps=16, epochs=2,
                minibatch_size=64, total_steps=4 * 16 * 4, out=str(tmp_path / "run"),
                checkpoint_every=0, validate_every=0, progress=False, tensorboard=False, seed=3)
    base.update(kw)
    return Args(**base)


def alive(pid: int) -> bool:
    """True while pid runs (a zombie, dead but not reaped, counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def children(pid: int) -> list[int]:
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                pids.append(int(entry.name))
    return pids


def assert_no_actor_left(pids=()) -> None:
    assert not multiprocessing.active_children()
    assert not [p for p in pids if alive(p)]


# ---------------------------------------------------------------------- --sync, bit for bit
SCALE_TOLERANCE = (("rollout", 1e-5), ("update", 1e-5), ("run/progress", 1e-4),
                   ("run/env", 1e-4), ("run/ep_return", 1e-4), ("run/", 1e-2),
                   ("trainer/", 1e-2))
"""Across CPUs, float32 results differ in their last bits (summation order, FMA, vector
width) and the differences grow with every Adam step. Each float array must agree to this
share of its largest magnitude (per column for progress.csv): about 25x what an Intel (AMX)
and an AMD (AVX2) machine differ by (4e-7 in the rollouts, 9e-6 in progress.csv, 4.3e-4 in
the weights after the run's 12 updates). Integers, booleans and rewards must be equal."""


def agree_in_float32(key: str, got: np.ndarray, want: np.ndarray) -> None:
    if key.endswith("rewards"):      # float64 sums of event rewards: the same everywhere
        np.testing.assert_array_equal(got, want, err_msg=key, strict=True)
        return
    share = next(tol for prefix, tol in SCALE_TOLERANCE if key.startswith(prefix))
    within_rounding(key, got, want, share, axis=0 if key == "run/progress" else None)


def test_sync_reproduces_the_trainer_before_the_actor():
    """Bit for bit where it can be (on the machine that wrote the fixture, and between two
    runs in this process), within float32 rounding on any other machine."""
    want = dict(np.load(FIXTURE))
    written_by = str(want.pop("machine"))
    got = make_sync_fixture.record()
    again = make_sync_fixture.record()
    assert sorted(got) == sorted(want) == sorted(again)
    for key in got:
        np.testing.assert_array_equal(again[key], got[key], err_msg=key, strict=True)
    columns = list(got["run/columns"])  # the trainer now logs more columns than it did
    got["run/progress"] = got["run/progress"][:, [columns.index(c) for c in want["run/columns"]]]
    got["run/columns"] = np.asarray(columns)[[columns.index(c) for c in want["run/columns"]]]
    for key in sorted(want):
        if written_by == machine():
            np.testing.assert_array_equal(got[key], want[key], err_msg=key, strict=True)
        else:
            agree_in_float32(key, got[key], want[key])


# ---------------------------------------------------------------------- the behaviour policy
def logp_of(net: TransRLNet, data: Transitions) -> np.ndarray:
    with torch.no_grad():
        return evaluate_actions(net, *(torch.as_tensor(x) for x in (
            data.own, data.tokens, data.mask, data.actions)))[0].numpy()


def test_async_weights_use_the_behaviour_policys_log_probs_and_are_truncated(tmp_path):
    torch.set_num_threads(1)
    trainer = Trainer(tiny(tmp_path, minibatch_size=4096, epochs=1), EnvConfig())
    behaviour = copy.deepcopy(trainer.net)
    with trainer.actor_running():
        first, _, _ = trainer.next_rollout()
        trainer.update(first, 0.0)
        trainer.publish()
        with torch.no_grad():  # a deliberately stale behaviour policy: the learner moved on
            trainer.net.beta_head.weight.add_(0.3 * torch.randn_like(trainer.net.beta_head.weight))
        second, _, _ = trainer.next_rollout()  # collected with the initial weights too
    assert isinstance(second, Transitions) and second.adv is None and len(second) > 0
    np.testing.assert_allclose(second.logp, logp_of(behaviour, second), atol=2e-5)
    proximal = logp_of(trainer.net, second)
    ratio = np.exp(proximal.astype(np.float64) - second.logp)  # pi_proximal / pi_behaviour
    assert np.abs(ratio - 1).max() > 0.5 and np.mean(ratio > BEHAVIOUR_CLIP) > 0.05
    with torch.no_grad():
        values = evaluate_actions(trainer.net, *(torch.as_tensor(x) for x in (
            second.own, second.tokens, second.mask, second.actions)))[2].numpy()
    adv = second.with_values(values, trainer.args.gamma, trainer.args.gae_lambda).adv
    adv = (adv - adv.mean()) / (adv.std(ddof=1) + 1e-8)
    stats = trainer.update(second, 0.0)  # one minibatch, from the proximal weights: ratio 1
    assert stats["lag_truncated"] == pytest.approx(np.mean(ratio > BEHAVIOUR_CLIP))
    assert stats["lag_kl"] == pytest.approx(np.mean((ratio - 1) - np.log(ratio)), rel=1e-3)
    weights = np.minimum(ratio, BEHAVIOUR_CLIP)  # the truncation acts, in the loss
    assert stats["policy_loss"] == pytest.approx(-np.mean(weights * adv), rel=1e-4, abs=1e-6)
    assert stats["policy_loss"] != pytest.approx(-np.mean(adv), rel=1e-2, abs=1e-4)
    assert_no_actor_left()


def test_the_first_async_update_is_the_sync_one(tmp_path):
    """Same seed: the actor's first rollout is the in-process one (same weights, RNG and
    episodes), and its weights are all 1: the asynchronous trainer starts where --sync
    does."""
    torch.set_num_threads(1)
    sync = Trainer(tiny(tmp_path, sync=True), EnvConfig())
    expected = transitions(sync.collect(), sync.args.gamma, sync.args.gae_lambda)
    trainer = Trainer(tiny(tmp_path), EnvConfig())
    with trainer.actor_running():
        data, _, _ = trainer.next_rollout()
    for name in ("own", "tokens", "mask", "actions"):
        np.testing.assert_array_equal(getattr(data, name), getattr(expected, name), name)
    data, weights, lag = trainer._proximal(data)
    for name in ("logp", "adv", "ret"):  # the fast network (closed-form Beta): rounding
        np.testing.assert_allclose(getattr(data, name), getattr(expected, name), atol=2e-5)
    np.testing.assert_allclose(weights, 1.0, atol=1e-4)
    assert lag["lag_kl"] == pytest.approx(0.0, abs=1e-6) and lag["lag_truncated"] == 0.0
    assert trainer.global_step == sync.global_step


# ---------------------------------------------------------------------- resume, death
def assert_resumes_exactly(tmp_path, held: str, **kw) -> None:
    """5 updates straight = 2, a checkpoint holding the episode state `held`, then 3."""
    straight = main(tiny(tmp_path / "a", total_steps=4 * 16 * 5, checkpoint_every=2, **kw))
    middle = tmp_path / "a" / "run" / "checkpoints" / "update_000002.pt"
    assert held in load_checkpoint(middle)["env"]
    resumed = main(tiny(tmp_path / "b", total_steps=4 * 16 * 5, resume=str(middle), **kw))
    a, b = load_checkpoint(straight["checkpoint"]), load_checkpoint(resumed["checkpoint"])
    assert b["counters"] == a["counters"] and b["counters"]["updates"] == 5
    for name, tensor in a["model"].items():
        assert torch.equal(tensor, b["model"][name]), name
    assert a["curriculum"] == b["curriculum"]
    assert_no_actor_left()


def test_async_resume_continues_exactly(tmp_path):
    assert_resumes_exactly(tmp_path, "behaviour")


def test_a_sync_run_resumes_sync_and_an_older_checkpoint_with_the_actor(tmp_path, capsys):
    """--sync is one of the run's settings (kept on resume); a checkpoint written before the
    actor existed (no "sync" in its args, no "behaviour") resumes with it."""
    first = main(tiny(tmp_path / "a", sync=True, total_steps=4 * 16 * 2, checkpoint_every=1))
    ckpt = load_checkpoint(first["checkpoint"])
    assert "behaviour" not in ckpt["env"] and ckpt["args"]["sync"]
    capsys.readouterr()
    again = main(tiny(tmp_path / "b", total_steps=4 * 16 * 3, resume=first["checkpoint"]))
    assert again["updates"] == 3 and "synchronous" in capsys.readouterr().out
    del ckpt["args"]["sync"]
    older = tmp_path / "older.pt"
    save_checkpoint(older, ckpt)
    later = main(tiny(tmp_path / "c", total_steps=4 * 16 * 4, resume=str(older)))
    assert later["updates"] == 4 and "actor process" in capsys.readouterr().out
    assert "behaviour" in load_checkpoint(later["checkpoint"])["env"]
    assert_no_actor_left()


def kill_actor_after(update: int, monkeypatch) -> list[int]:
    """Kill the actor process with SIGKILL right after the learner's `update`-th update."""
    killed: list[int] = []
    original = Trainer.update

    def update_then_kill(self, data, progress):
        stats = original(self, data, progress)
        if self.updates == update and self.actor is not None:
            killed.append(self.actor.process.pid)
            os.kill(self.actor.process.pid, signal.SIGKILL)
            self.actor.process.join(5)
        return stats

    monkeypatch.setattr(Trainer, "update", update_then_kill)
    return killed


def test_a_killed_actor_stops_the_run_with_one_line_and_a_checkpoint_that_resumes(
        tmp_path, monkeypatch):
    straight = main(tiny(tmp_path / "a", total_steps=4 * 16 * 5))
    killed = kill_actor_after(3, monkeypatch)
    with pytest.raises(ActorDied) as err:
        main(tiny(tmp_path / "b", total_steps=4 * 16 * 5))
    message = str(err.value)
    assert "\n" not in message and "killed by signal SIGKILL" in message
    assert isinstance(err.value, RuntimeError)
    path = tmp_path / "b" / "run" / "checkpoints" / "update_000003.pt"
    assert f"--resume {path}" in message
    assert_no_actor_left(killed)
    monkeypatch.undo()
    resumed = main(tiny(tmp_path / "c", total_steps=4 * 16 * 5, resume=str(path)))
    a, b = load_checkpoint(straight["checkpoint"]), load_checkpoint(resumed["checkpoint"])
    assert b["counters"]["updates"] == 5
    for name, tensor in a["model"].items():  # as if nothing had happened
        assert torch.equal(tensor, b["model"][name]), name
    assert_no_actor_left()


def test_an_actor_that_fails_reports_its_error(tmp_path, monkeypatch):
    """An actor that cannot build its batch: its error in one line, no process left."""
    args = tiny(tmp_path, total_steps=64)
    trainer = Trainer(args, EnvConfig())
    trainer.args = Args(**{**args.__dict__, "num_worlds": 5})  # refuses the 4 worlds' state
    with pytest.raises(ActorDied, match="^the actor process failed: ValueError: saved batch "
                                        "has num_worlds=4, this batch 5$"):
        with trainer.actor_running():
            trainer.next_rollout()
    assert_no_actor_left()


@pytest.mark.slow
@pytest.mark.parametrize("parallel, who", [("actor", "actor"), ("data", "partner")])
def test_cli_prints_one_error_line_when_the_second_process_is_killed(tmp_path, parallel,
                                                                       who):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "train.transrl", "--corridors", "1", "--num-worlds", "4",
           "--num-uavs", "3", "--rollout-steps", "16", "--minibatch-size", "64",
           "--total-steps", "100000000", "--validate-every", "0", "--checkpoint-every", "0",
           "--no-progress", "--no-tensorboard", "--out", str(out), "--parallel", parallel]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 120
        while not (out / "progress.csv").exists():  # training: the second process is up
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.2)
        spawned = children(proc.pid)
        actors = [p for p in spawned if "spawn_main" in Path(f"/proc/{p}/cmdline").read_text()]
        assert len(actors) == 1
        os.kill(actors[0], signal.SIGKILL)
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1
    lines = stderr.strip().splitlines()
    assert lines[-1].startswith(f"error: the {who} process (pid ") and "--resume" in lines[-1]
    assert not any("Traceback" in line for line in lines)
    time.sleep(1.0)
    assert not [p for p in spawned if alive(p)]  # nor the actor, nor a resource tracker
    path = lines[-1].split("--resume ")[1]
    assert load_checkpoint(path)["counters"]["updates"] >= 1


def test_progress_csv_has_the_split_and_the_lag(tmp_path):
    main(tiny(tmp_path, total_steps=4 * 16 * 3, validate_every=2, validate_episodes=2))
    with (tmp_path / "run" / "progress.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3
    for column in ("collect_s", "update_s", "wait_s", "validate_s", "lag_kl",
                   "lag_truncated"):
        assert all(r[column] != "" for r in rows), column
    assert float(rows[1]["validate_s"]) > 0 and float(rows[0]["validate_s"]) == 0
    assert float(rows[0]["lag_kl"]) == pytest.approx(0.0, abs=1e-4)  # weights 0 both
    assert float(rows[2]["lag_kl"]) != 0.0  # rollout 3: collected with weights 1


def test_device_cuda_goes_to_the_learner_and_the_actor_stays_on_the_cpu(tmp_path,
                                                                       monkeypatch):
    """No GPU here: the device is followed instead. The learner's network and every tensor
    of its update go to --device, the reference network is kept there (the fast one is for
    CPUs), and the actor is sent CPU weights and collects on the CPU."""
    moved, requested = [], set()
    monkeypatch.setattr(TransRLNet, "to", lambda self, device: moved.append(str(device)) or self)
    trainer = Trainer(tiny(tmp_path, device="cuda"), EnvConfig())
    assert moved == ["cuda"] and trainer.device.type == "cuda" and not trainer.net.fast
    with trainer.actor_running():
        data, _, _ = trainer.next_rollout()  # from the actor: it never touched "cuda"
        assert all(v.device.type == "cpu" for v in trainer.actor.behaviour.values())
    assert data.counts is None  # no grouped minibatches for a GPU learner
    as_tensor = torch.as_tensor

    def on(x, *args, device=None, **kw):  # the tensors stay on the CPU, the request is kept
        requested.add(str(device))
        return as_tensor(x, *args, **kw)

    monkeypatch.setattr(torch, "as_tensor", on)
    trainer.update(data, 0.0)
    assert requested == {"cuda"}
    assert_no_actor_left()


def test_sync_is_an_option_and_a_run_leaves_no_process(tmp_path):
    from mjcorridor.training.options import parse_args
    assert parse_args(["--sync"]).sync and not parse_args([]).sync
    before = set(children(os.getpid()))
    main(tiny(tmp_path, total_steps=64))
    assert_no_actor_left()
    left = [p for p in set(children(os.getpid())) - before if alive(p)]
    assert all("resource_tracker" in Path(f"/proc/{p}/cmdline").read_text() for p in left)

