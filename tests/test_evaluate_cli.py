"""``mjcorridor evaluate``: counts and 95% Wilson intervals, progress only where asked, and a
layout refusal that says which shipped policy would fit; the Wilson interval itself."""

import sys

import pytest
from hypothesis import given
from hypothesis import strategies as st

import mjcorridor as mjc
from mjcorridor import shipped
from mjcorridor.evaluation import cli_evaluate, intervals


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
