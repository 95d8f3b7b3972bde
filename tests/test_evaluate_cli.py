"""``mjcorridor evaluate``: counts and 95% Wilson intervals, progress only where asked, and a
layout refusal that says which shipped policy would fit; the Wilson interval itself."""

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

import mjcorridor as mjc
from mjcorridor import shipped
from mjcorridor.evaluation import cli_evaluate, intervals, retable


def table_rows(text: str) -> dict[str, list[str]]:
    """{first cell: the other cells} of the rows of a Markdown table in `text`."""
    rows = [line.strip("|").split("|") for line in text.splitlines() if line.startswith("| ")]
    return {r[0].strip(): [c.strip() for c in r[1:]] for r in rows}


@given(st.integers(1, 10_000).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_the_wilson_interval_holds_the_rate_inside_zero_one(kn):
    k, n = kn
    low, high = intervals.wilson(k, n)
    assert 0.0 <= low <= k / n <= high <= 1.0
    flipped = intervals.wilson(n - k, n)          # failures' interval: the mirror image
    assert flipped == pytest.approx((1 - high, 1 - low), abs=1e-12)


def test_the_wilson_interval_at_no_success_is_the_closed_form():
    """k = 0: the upper end solves n p = z^2 (1 - p), p = z^2 / (n + z^2) (0.2775 at n = 10),
    and it narrows as n grows."""
    z2 = intervals.Z95 ** 2
    assert intervals.wilson(0, 10) == pytest.approx((0.0, z2 / (10 + z2)))
    assert intervals.wilson(0, 10)[1] == pytest.approx(0.2775, abs=1e-4)
    assert intervals.wilson(50, 100)[1] - intervals.wilson(50, 100)[0] > \
        intervals.wilson(500, 1000)[1] - intervals.wilson(500, 1000)[0]


def test_a_rate_that_is_no_count_of_its_trials_is_refused():
    assert intervals.count_of(0.25, 8) == 2
    with pytest.raises(ValueError, match="not a count out of 8"):
        intervals.count_of(0.3, 8)
    with pytest.raises(ValueError, match="n >= 1"):
        intervals.wilson(0, 0)


def test_the_table_gives_each_rate_its_count_and_interval(capsys):
    result = cli_evaluate.main(["--policy", "scripted", "--route", "cttc", "--uavs", "3",
                                "--episodes", "4", "--no-progress"])
    rows = table_rows(capsys.readouterr().out)
    uavs = 3 * 4
    counts = 0
    for name in ("arrival", "collision", "breach", "timeout"):
        rate, count, interval = rows[name]
        k, of = (int(x) for x in count.split(" of "))
        low, high = (float(x) for x in interval.strip("[]").split(","))
        assert of == uavs and float(rate) == pytest.approx(k / uavs, abs=5e-4)
        assert low <= k / uavs <= high
        assert getattr(result, f"{name}_rate") == k / uavs
        counts += k
    assert counts == uavs                          # every UAV ends in exactly one outcome


def test_progress_shows_on_a_terminal_for_a_long_run_and_not_with_no_progress(
        capsys, monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    mjc.evaluate(mjc.ScriptedPolicy(), num_uavs=2, episodes=4, num_worlds=2)
    assert "episode" in capsys.readouterr().err
    mjc.evaluate(mjc.ScriptedPolicy(), num_uavs=2, episodes=2, num_worlds=2)
    assert capsys.readouterr().err == ""            # one chunk: not long
    cli_evaluate.main(["--uavs", "2", "--episodes", "251", "--route", "c", "--no-progress"])
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False)
    mjc.evaluate(mjc.ScriptedPolicy(), num_uavs=2, episodes=4, num_worlds=2)
    assert capsys.readouterr().err == ""            # not a terminal (a pipe, a log file)


def test_the_layout_refusal_names_policy_scenario_and_the_shipped_policies_that_fit():
    with pytest.raises(ValueError) as err:
        cli_evaluate.main(["--policy", "transrl-4", "--scenario", "htransrl-l20",
                           "--episodes", "1", "--no-progress"])
    message = str(err.value)
    assert "\n" not in message
    assert "policy transrl-4" in message and "scenario htransrl-l20" in message
    assert "max_neighbors=6" in message
    fit = message.split("shipped policies that fit: ")[1].split(", ")
    assert "transrl-obstacles" in fit and "transrl-4" not in fit


def test_the_shipped_registry_reads_each_policys_layout_from_its_file():
    layouts = shipped.layouts()
    assert {"transrl-4", "transrl-obstacles"} <= set(layouts)
    assert not any(name.startswith("benchmarl") for name in layouts)   # not TransRL files
    assert "transrl-4" in shipped.fitting(mjc.EnvConfig())
    fit = shipped.fitting(mjc.scenario("htransrl-l20").config)
    assert "transrl-obstacles" in fit and "transrl-4" not in fit
    for name in fit:
        assert mjc.load_policy(name).layout == layouts[name]


RESULTS = Path(__file__).resolve().parents[1] / "results"


def test_the_shipped_tables_are_rebuilt_from_their_csvs_without_running_an_episode(
        tmp_path, monkeypatch):
    """mjcorridor tables: each cell's interval from the counts its CSV row holds (rate x N x
    episodes); the rates written before are kept as they were, text for text."""
    for name in ("fig6.csv", "fig6.md", "htransrl.csv", "htransrl.md"):
        shutil.copy(RESULTS / name, tmp_path / name)
    for part in ("networks", "capacity"):
        shutil.copytree(RESULTS / part, tmp_path / part, ignore=shutil.ignore_patterns("cells"))
    shutil.copytree(RESULTS / "compare" / "transrl-4-n5", tmp_path / "compare")
    before = list(csv.DictReader((tmp_path / "fig6.csv").open()))

    def no_episodes(*args, **kwargs):
        raise AssertionError("an episode ran")

    monkeypatch.setattr(mjc, "evaluate", no_episodes)
    retable.main([str(tmp_path), str(tmp_path / "networks"), str(tmp_path / "capacity"),
                  str(tmp_path / "compare")])
    after = list(csv.DictReader((tmp_path / "fig6.csv").open()))
    assert [{k: r[k] for k in before[0]} for r in after] == before
    fig6 = (tmp_path / "fig6.md").read_text()
    assert "2000 episodes per cell" in fig6
    scripted = next(r for r in after if r["model"] == "scripted" and r["num_uavs"] == "10")
    assert intervals.text(scripted["arrival_rate"], 10 * 2000) in fig6
    assert "(reference) | 0.93 | 0.94 |" in fig6                      # published: no interval
    htransrl = (tmp_path / "htransrl.md").read_text()
    assert "300 episodes per cell" in htransrl and "| HTransRL-T (reference) | 0.971 |" in htransrl
    networks = (tmp_path / "networks" / "networks.md").read_text()
    assert "- TransRL-4: refused on net-diamond-obstacles" in networks     # the note is kept
    pairs = [r for r in csv.DictReader((tmp_path / "networks" / "networks.csv").open())
             if r["pair"] != "all" and int(r["uavs"])]
    assert pairs and all(float(r["arrival_rate_low"]) <= float(r["arrival_rate"])
                         <= float(r["arrival_rate_high"]) for r in pairs)
    cap = list(csv.DictReader((tmp_path / "capacity" / "capacity.csv").open()))
    assert all(float(r["arrival_rate_low"]) <= float(r["arrival_rate"]) for r in cap)
    assert "| flights |" in (tmp_path / "capacity" / "capacity.md").read_text()
    compare = list(csv.DictReader((tmp_path / "compare" / "compare.csv").open()))
    assert {r["num_uavs"] for r in compare} == {"5"}                  # from compare.md's title
    for r in compare:                # no obstacles on cttc: the UAVs of no other outcome, 0
        assert float(r["obstacle_rate"]) == pytest.approx(0.0, abs=1e-12)
    assert "| 200 | 1000 |" in (tmp_path / "compare" / "compare.md").read_text()


def test_a_folder_without_tables_is_refused_and_left_as_it_was(tmp_path):
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(ValueError, match="holds no table CSV"):
        retable.main([str(tmp_path)])
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


COMMANDS = (
    ["demo", "--episodes", "2", "--uavs", "2", "--size", "64x48"],
    ["evaluate", "--episodes", "2", "--uavs", "2"],
    ["figures", "--figures", "6", "--episodes", "1", "--models", "scripted", "--workers", "1"],
    ["capacity", "--worlds", "1", "--horizon", "60", "--warmup", "0", "--cooldown", "20",
     "--rates", "0.1", "--resolution", "0.1", "--workers", "1"],
    ["compare", "--episodes", "1", "--num-worlds", "1", "--divergence-worlds", "1",
     "--preset", "ideal"],
    ["render", "--uavs", "2", "--max-steps", "3", "--size", "64x48", "--quiet"],
    ["scene", "build"],
)
"""Every command that writes files, at small sizes, with its default outputs."""


@pytest.mark.slow
def test_no_command_overwrites_a_tracked_file_by_default(tmp_path):
    """In a clean clone, every command with its default output: git status stays empty
    (out/ and runs/ are git-ignored); the outputs are there."""
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(RESULTS.parent), str(clone)], check=True)
    script = ("import sys\nfrom mjcorridor.commands import main\n"
              f"for argv in {[list(c) for c in COMMANDS]!r}:\n"
              "    try:\n        main(argv)\n    except SystemExit as e:\n"
              "        assert not e.code, (argv, e.code)\n")
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    done = subprocess.run([sys.executable, "-c", script], cwd=clone, env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    status = subprocess.run(["git", "status", "--porcelain", "--ignored=no"], cwd=clone,
                            capture_output=True, text=True, check=True).stdout
    assert status == ""
    written = {p.relative_to(clone).as_posix() for p in (clone / "out").rglob("*.*")}
    assert {"out/demo.mp4", "out/rollout.mp4", "out/figures/fig6.md",
            "out/capacity/capacity.md", "out/compare/compare.md",
            "out/scenes/cttc.xml"} <= written


def test_safety_option_flies_the_filter_and_prints_its_figures(capsys):
    """--safety cbf: the result says so and counts interventions (the scripted baseline in
    a crowd of obstacles needs some); the safety table states them; without --safety the
    filter is off and changes nothing."""
    args = ["--policy", "scripted", "--scenario", "htransrl-l20", "--uavs", "4",
            "--episodes", "2", "--no-progress", "--seed", "5"]
    plain = cli_evaluate.main(args)
    capsys.readouterr()
    filtered = cli_evaluate.main([*args, "--safety", "cbf"])
    rows = table_rows(capsys.readouterr().out)
    assert plain.safety == "none" and plain.intervention_rate == 0.0
    assert filtered.safety == "cbf" and 0.0 < filtered.intervention_rate <= 1.0
    assert rows["safety filter"][0] == "cbf"
    assert float(rows["intervention rate"][0]) == pytest.approx(filtered.intervention_rate,
                                                                abs=5e-5)
    assert rows["episodes with a violation"][0] == f"{filtered.violation_episodes} of 2"
    assert float(rows["smallest pair separation"][0]) == pytest.approx(filtered.min_pair,
                                                                       abs=5e-4)


def test_evaluate_refuses_a_bad_safety_argument():
    with pytest.raises(ValueError, match="safety must be one of none, cbf, rta"):
        mjc.evaluate(mjc.ScriptedPolicy(), num_uavs=2, episodes=1, safety="cbf-qp")
    with pytest.raises(TypeError, match="safety must be a mode name or a SafetyConfig"):
        mjc.evaluate(mjc.ScriptedPolicy(), num_uavs=2, episodes=1, safety=3)


def test_every_result_counts_the_flying_uav_steps_and_its_violation_episodes():
    r = mjc.evaluate(mjc.ScriptedPolicy(), route="cttc", num_uavs=6, episodes=5,
                     num_worlds=2, seed=3)
    assert r.safety == "none" and r.infeasible_steps == 0
    assert r.uav_steps > 0 and r.mean_travel_time * r.arrival_rate * 30 <= r.uav_steps
    lost = r.collision_rate + r.breach_rate + r.obstacle_rate
    assert (r.violation_episodes > 0) == (lost > 0)
    assert set(r.episode_minima) == {"pair", "wall", "obstacle"}
    assert all(len(v) == 5 for v in r.episode_minima.values())
    assert r.min_pair == r.episode_minima["pair"].min()
    assert "episode_minima" not in r.as_dict()
