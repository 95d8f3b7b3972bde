"""mjcorridor.training.speed (python -m train.speed): the side-by-side benchmark of the
trainer schemes runs each scheme's real trainer, sums a pair, and names a run that fails."""

import pytest

from mjcorridor.training import speed


def test_the_table_gives_medians_and_ratios_to_sync():
    runs = {"sync": [{"rate": 1000, "split": "30/70/0"}, {"rate": 3000, "split": "31/69/0"}],
            "actor": [{"rate": 3000, "split": "50/99/1"}, {"rate": 5000, "split": "51/99/1"}]}
    lines = speed.table(runs).splitlines()
    assert lines[2] == "| sync | 1,000, 3,000 | 2,000 | 1.00x | 31/69/0 |"
    assert lines[3] == "| actor | 3,000, 5,000 | 4,000 | 2.00x | 51/99/1 |"


def test_each_scheme_is_its_own_trainer_options():
    cmd = speed.command("actor", 4096, 3, "out", ["--num-worlds", "8"])
    assert cmd[1:4] == ["-m", "mjcorridor", "train"]
    assert cmd[cmd.index("--total-steps") + 1] == "4096" and cmd[cmd.index("--seed") + 1] == "3"
    assert cmd[cmd.index("--parallel") + 1] == "actor" and cmd[-2:] == ["--num-worlds", "8"]
    assert "--sync" in speed.command("sync-pair", 1, 0, "o", [])


@pytest.mark.slow
def test_a_tiny_comparison_runs_sync_and_a_pair(tmp_path, capsys):
    """One update of 8 worlds each: the pair's rate is the sum of two runs' rates."""
    runs = speed.main(["--schemes", "sync", "sync-pair", "--rounds", "1", "--steps", "128",
                       "--train-options", "--num-worlds 8 --rollout-steps 16"])
    printed = capsys.readouterr().out
    assert runs["sync"][0]["rate"] > 0 and runs["sync-pair"][0]["rate"] > 0
    assert "round 1/1 sync-pair" in printed and " + " in printed
    assert "| sync | " in printed and "| 1.00x |" in printed


def test_a_run_that_fails_is_one_error_line(capsys):
    with pytest.raises(SystemExit) as exit_:
        speed.main(["--schemes", "sync", "--rounds", "1", "--steps", "64",
                    "--train-options", "--lr x"])
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_.value.code == 1 and len(err) == 1
    assert err[0].startswith("error: -m mjcorridor train --corridors ... exited with status 2: "
                             "error: argument --lr")


def test_the_parts_bound_is_the_even_split_of_the_pieces():
    text = speed.parts_text({"collection (64 worlds)": 0.3, "--sync update": 0.7,
                             "fast gradient steps": 0.6, "proximal pass": 0.1}).splitlines()
    assert text[4] == "--sync per update: collection + update = 1.000 s"
    assert text[5] == ("all of it split evenly over 2 cores at no cost: 0.500 s with the "
                       "proximal pass (2.00x --sync), 0.450 s without it (2.22x)")


@pytest.mark.slow
def test_parts_times_every_piece_of_an_update_on_a_trained_policys_rollout(capsys):
    pieces = speed.main(["--parts", "--rounds", "1"])
    assert list(pieces) == ["collection (64 worlds)", "--sync update", "fast gradient steps",
                            "proximal pass"]
    assert all(seconds > 0 for seconds in pieces.values())
    first = capsys.readouterr().out.splitlines()[0]
    transitions = int(first.split()[2])
    assert 64 * 5 < transitions <= 64 * 64 * 5          # flying UAVs of one 64-step rollout


@pytest.mark.parametrize("extra", ["--out /tmp/x", "--sync", "--seed=3", "--max-minutes 1"])
def test_train_options_the_benchmark_sets_itself_are_refused(extra, capsys):
    with pytest.raises(SystemExit) as exit_:
        speed.main([f"--train-options={extra}"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "is set by train.speed itself" in err
