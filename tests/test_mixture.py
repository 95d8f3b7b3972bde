"""The scenario mixture of train --mixture: its draws keep the stated ranges, every family
flies, the mixture batch is its groups' CorridorBatches side by side, runs are determined
by their seed, and a resumed run equals an unbroken one bit for bit (--sync)."""

import dataclasses

import numpy as np
import pytest
import torch

from mjcorridor.batch import CorridorBatch
from mjcorridor.observations import layout
from mjcorridor.training import mixture
from mjcorridor.training.mixture import (
    FAMILY_KEYS,
    PADDING,
    MixtureBatch,
    MixtureConfig,
    draw_family,
    family_setup,
    mixture_env_config,
    validation_families,
)
from mjcorridor.training.options import Args, check_args
from mjcorridor.training.transrl import main
from mjcorridor.transrl import load_checkpoint

MIX = MixtureConfig()
BASE = mixture_env_config()


def draws(zeta: float, count: int = 400, seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    return [draw_family(MIX, rng, zeta) for _ in range(count)]


@pytest.mark.parametrize("zeta", [0.1, 0.5, 0.7, 1.0])
def test_every_draw_lies_in_the_stated_ranges(zeta):
    n_cap, m_cap, r_cap = MIX.caps(zeta)
    assert 2 <= n_cap <= 48 and 0 <= m_cap <= 7 and 0.05 <= r_cap <= 0.8
    for f in draws(zeta):
        assert set(f) == set(FAMILY_KEYS)
        if f["kind"] == "route":
            assert 1 <= f["corridors"] <= 10 and f["merges"] == f["splits"] == 0
        else:
            junctions = f["merges"] + f["splits"]
            assert f["kind"] == "network" and 3 <= f["corridors"] <= 12
            assert 1 <= junctions <= 3 and 2 * junctions + 1 <= f["corridors"]
        assert 0 <= f["static"] + f["mobile"] <= m_cap
        assert f["static"] == 0 or zeta >= MIX.static_from
        assert 2 <= f["uavs"] <= n_cap
        assert f["schedule"] in ("together", "waves", "poisson")
        assert 0.05 <= f["rate"] <= r_cap
        if f["schedule"] == "waves":
            assert 1 <= f["size"] <= 4 and f["size"] / f["interval"] <= f["rate"]


def test_at_full_difficulty_the_draws_reach_both_ends_of_every_range():
    full = draws(1.0, count=3000)
    routes = [f["corridors"] for f in full if f["kind"] == "route"]
    networks = [f for f in full if f["kind"] == "network"]
    assert (min(routes), max(routes)) == (1, 10)
    assert {f["corridors"] for f in networks} >= {3, 12}
    assert {f["merges"] for f in networks} >= {0, 3} and {f["splits"] for f in networks} >= {0, 3}
    obstacles = [f["static"] + f["mobile"] for f in full]
    assert (min(obstacles), max(obstacles)) == (0, 7)
    assert max(f["static"] for f in full) == 7 and max(f["mobile"] for f in full) == 7
    uavs = [f["uavs"] for f in full]
    assert (min(uavs), max(uavs)) == (2, 48)
    rates = [f["rate"] for f in full if f["schedule"] == "poisson"]
    assert min(rates) < 0.1 and max(rates) > 0.75               # continuous flow near capacity
    shares = np.bincount([("together", "waves", "poisson").index(f["schedule"]) for f in full])
    np.testing.assert_allclose(shares / len(full), MIX.schedules, atol=0.03)
    assert abs(len(networks) / len(full) - MIX.network_share) < 0.03


def test_the_draws_are_determined_by_the_seed():
    assert draws(0.6, 50, seed=4) == draws(0.6, 50, seed=4)
    assert draws(0.6, 50, seed=4) != draws(0.6, 50, seed=5)


@pytest.mark.parametrize("zeta", [0.1, MIX.static_from, 1.0])
def test_every_drawn_family_resets_and_flies_in_the_unified_layout(zeta):
    rng = np.random.default_rng(11)
    for seed, family in enumerate(draws(zeta, count=24, seed=int(zeta * 10))):
        spec, config = family_setup(family, BASE, MIX.horizon)
        assert layout(config.observation) == layout(BASE.observation)
        batch = CorridorBatch(num_worlds=4, num_uavs=family["uavs"], route=spec, config=config,
                              seed=seed, difficulty=zeta, auto_reset=True)
        obs, _ = batch.reset()
        assert obs["neighbors"].shape[2:] == (10, 10)
        for _ in range(3):
            batch.step(rng.random((4, family["uavs"], 3)))


def test_a_mixture_batch_steps_each_group_as_its_own_corridor_batch():
    mix = dataclasses.replace(MIX, groups=3, redraw_every=1)
    batch = MixtureBatch(mix, num_worlds=7, seed=2, base=BASE, difficulty=1.0)
    singles = []
    for family, size in zip(batch.families, batch.sizes, strict=True):
        spec, config = family_setup(family, BASE, mix.horizon)
        singles.append(CorridorBatch(num_worlds=size, num_uavs=family["uavs"], route=spec,
                                     config=config, test=False, seed=family["seed"],
                                     auto_reset=True))
    obs, _ = batch.reset()
    parts = [b.reset()[0] for b in singles]
    starts = np.cumsum([0, *batch.sizes])
    for g, part in enumerate(parts):
        np.testing.assert_array_equal(obs["self"][starts[g]:starts[g + 1], :part["self"].shape[1]],
                                      part["self"])
    rng = np.random.default_rng(0)
    for _ in range(40):
        actions = rng.random((7, batch.num_uavs, 3))
        got = batch.step(actions)
        expected = [b.step(actions[s:s + b.num_worlds, :b.num_uavs])
                    for b, s in zip(singles, starts, strict=False)]
        for g, (b, (o, r, term, trunc, info)) in enumerate(zip(singles, expected, strict=True)):
            rows, n = slice(starts[g], starts[g + 1]), b.num_uavs
            for k in o:
                np.testing.assert_array_equal(got[0][k][rows, :n], o[k])
                assert not got[0][k][rows, n:].any()                   # padding slots
            np.testing.assert_array_equal(got[1][rows, :n], r)
            np.testing.assert_array_equal(got[2][rows, :n], term)
            np.testing.assert_array_equal(got[3][rows, :n], trunc)
            np.testing.assert_array_equal(got[4]["status"][rows, :n], info["status"])
            assert (got[4]["status"][rows, n:] == PADDING).all()
            if "flights" in info:             # the stream's flights, in this batch's worlds
                mine = got[4]["flights"].world
                mine = (mine >= starts[g]) & (mine < starts[g + 1])
                np.testing.assert_array_equal(got[4]["flights"].world[mine] - starts[g],
                                              info["flights"].world)
                np.testing.assert_array_equal(got[4]["flights"].outcome[mine],
                                              info["flights"].outcome)
    assert batch.counts.tolist() == np.repeat([f["uavs"] for f in batch.families],
                                              batch.sizes).tolist()


def test_a_mixture_batch_redraws_every_redraw_every_rollouts_and_restores_its_state():
    mix = dataclasses.replace(MIX, groups=2, redraw_every=2)
    batch = MixtureBatch(mix, num_worlds=4, seed=9, base=BASE, difficulty=0.5)
    batch.reset()
    first = [dict(f) for f in batch.families]
    assert [batch.begin_rollout() for _ in range(5)] == [False, False, True, False, True]
    assert batch.families != first
    batch.reset()
    batch.step(np.full((4, batch.num_uavs, 3), 0.5))
    state = batch.state_dict()
    copy = MixtureBatch(mix, num_worlds=4, seed=123, base=BASE, difficulty=0.1)
    copy.load_state_dict(state)
    assert copy.families == batch.families and copy.difficulty == 0.5
    for _ in range(3):
        assert copy.begin_rollout() == batch.begin_rollout()
    assert copy.families == batch.families
    with pytest.raises(ValueError, match="does not have 3 families"):
        MixtureBatch(dataclasses.replace(mix, groups=3), 4, 0, BASE, 0.5).load_state_dict(state)


def test_the_validation_families_are_fixed_and_drawn_at_full_difficulty():
    held_out = validation_families(MIX)
    assert held_out == validation_families(MIX) and len(held_out) == MIX.validation_cells
    assert held_out != draws(1.0, MIX.validation_cells, seed=0)    # not a training draw
    n_cap, m_cap, _ = MIX.caps(1.0)
    assert all(f["uavs"] <= n_cap and f["static"] + f["mobile"] <= m_cap for f in held_out)


def tiny(tmp_path, name, **kw) -> Args:
    base = dict(mixture=True, mixture_groups=2, mixture_redraw=2, num_worlds=4,
                rollout_steps=8, epochs=1, minibatch_size=256, total_steps=4 * 8 * 5,
                out=str(tmp_path / name), checkpoint_every=0, progress=False,
                tensorboard=False, seed=3, sync=True, validate_every=0)
    base.update(kw)
    return Args(**base)


def test_a_resumed_mixture_run_equals_an_unbroken_one_bit_for_bit(tmp_path):
    straight = main(tiny(tmp_path, "a", checkpoint_every=3))
    middle = tmp_path / "a" / "checkpoints" / "update_000003.pt"      # between two redraws
    resumed = main(tiny(tmp_path, "b", resume=str(middle)))
    a, b = load_checkpoint(straight["checkpoint"]), load_checkpoint(resumed["checkpoint"])
    assert a["counters"] == b["counters"] and a["curriculum"] == b["curriculum"]
    for name, tensor in a["model"].items():
        assert torch.equal(tensor, b["model"][name]), name
    assert a["env"]["batch"]["families"] == b["env"]["batch"]["families"]
    again = load_checkpoint(main(tiny(tmp_path, "c"))["checkpoint"])          # same seed
    assert all(torch.equal(t, again["model"][k]) for k, t in a["model"].items())
    other = load_checkpoint(main(tiny(tmp_path, "d", seed=4))["checkpoint"])
    assert not all(torch.equal(t, other["model"][k]) for k, t in a["model"].items())
    assert a["layout"] == layout(BASE.observation)              # the unified layout
    assert a["env_config"]["obstacles"]["static"] == 0          # flies the paper's episodes


def test_a_resumed_mixture_run_with_the_actor_process_equals_an_unbroken_one(tmp_path):
    straight = main(tiny(tmp_path, "a", sync=False, checkpoint_every=3))
    middle = tmp_path / "a" / "checkpoints" / "update_000003.pt"
    resumed = main(tiny(tmp_path, "b", sync=False, resume=str(middle)))
    a, b = load_checkpoint(straight["checkpoint"]), load_checkpoint(resumed["checkpoint"])
    assert a["counters"] == b["counters"]
    for name, tensor in a["model"].items():
        assert torch.equal(tensor, b["model"][name]), name


def test_a_mixture_run_validates_on_the_held_out_families(tmp_path, monkeypatch):
    flown = []
    real = mixture.validate

    def spy(policy, mix, base, episodes, backend):
        flown.append(episodes)
        return real(policy, dataclasses.replace(mix, validation_cells=2, horizon=20),
                    base, episodes, backend)

    monkeypatch.setattr(mixture, "validate", spy)
    result = main(tiny(tmp_path, "v", total_steps=4 * 8 * 2, validate_every=1,
                       validate_episodes=2))
    assert flown == [2, 2] and 0.0 <= result["best_validation"] <= 1.0
    assert (tmp_path / "v" / "checkpoints" / "best.pt").is_file()


@pytest.mark.parametrize("option, message", [
    ({"scenario": "htransrl-train"}, "--mixture and --scenario exclude each other"),
    ({"uav_mix": "2,3"}, "--mixture and --uav-mix exclude each other"),
    ({"traffic": "poisson"}, "--mixture and --traffic exclude each other"),
    ({"mode": "physics"}, "--mixture and --mode exclude each other"),
    ({"sync": False, "parallel": "data"}, "--mixture runs with --sync or --parallel actor"),
    ({"num_worlds": 1}, r"--mixture needs --num-worlds >= --mixture-groups \(2\), got 1"),
])
def test_options_the_mixture_cannot_take_are_refused_in_one_line(tmp_path, option, message):
    with pytest.raises(ValueError, match=message) as err:
        check_args(tiny(tmp_path, "x", **option))
    assert "\n" not in str(err.value)
