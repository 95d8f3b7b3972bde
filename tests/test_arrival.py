"""eval/arrival.py on a tiny grid: files written, interrupted sweeps resume, stale cells
(policy file or scenario changed) are computed again."""

import csv
import json
import shutil
from pathlib import Path

import pytest

from mjcorridor.config import EnvConfig
from mjcorridor.evaluation import arrival, cells

POLICIES = Path(__file__).resolve().parents[1] / "assets" / "policies"


def cells_run(monkeypatch) -> list:
    """The list of the cells that eval.arrival computes from now on (it still runs them)."""
    ran, real = [], arrival.run_local

    def spy(todo, models, out, workers):
        ran.extend(todo)
        real(todo, models, out, workers)

    monkeypatch.setattr(arrival, "run_local", spy)
    return ran


def run(tmp_path, *extra):
    return arrival.main(["--figures", "5", "6", "--episodes", "3", "--models", "scripted",
                         "--workers", "1", "--out", str(tmp_path), *extra])


def test_tiny_sweep_writes_tables_and_plots_and_resumes(tmp_path, monkeypatch):
    run(tmp_path)
    for fig in (5, 6):
        assert (tmp_path / f"fig{fig}.png").stat().st_size > 1000
        md = (tmp_path / f"fig{fig}.md").read_text()
        assert "| scripted |" in md
    rows = list(csv.DictReader((tmp_path / "fig6.csv").open()))
    assert [int(r["num_uavs"]) for r in rows] == list(range(2, 11))
    assert all(0.0 <= float(r["arrival_rate"]) <= 1.0 for r in rows)
    assert "TransRL-4 (reference) | 0.93" in (tmp_path / "fig6.md").read_text()
    # an interrupted sweep: one cell missing; the rerun computes exactly that one
    cells = sorted((tmp_path / "cells").glob("*.json"))
    assert len(cells) == 4 + 9
    missing = cells[3]
    missing.unlink()
    ran = cells_run(monkeypatch)
    run(tmp_path)
    assert [c.key + ".json" for c in ran] == [missing.name]
    assert missing.exists()


def test_a_cell_of_a_changed_policy_file_is_computed_again_and_an_old_row_is_kept(
        tmp_path, monkeypatch, capsys):
    """Each row keeps the fingerprint of its policy file and env config: after the file
    under a model's label is replaced, a rerun recomputes that model's cells (and no
    other's); a row without a fingerprint (written before they were kept) is used as it
    is, with a note."""
    policies = tmp_path / "policies"
    policies.mkdir()
    shutil.copy(POLICIES / "transrl-1.pt", policies / "transrl-1.pt")
    out = tmp_path / "out"

    def sweep():
        arrival.main(["--figures", "5", "--episodes", "1", "--models", "scripted", "TransRL-1",
                      "--policies", str(policies), "--workers", "1", "--out", str(out)])

    sweep()
    rows = {p.name: json.loads(p.read_text()) for p in (out / "cells").glob("*.json")}
    assert len(rows) == 8 and all(len(r["fingerprint"]) == 16 for r in rows.values())
    assert len({r["fingerprint"] for r in rows.values()}) == 2  # one per policy file
    ran = cells_run(monkeypatch)
    sweep()
    assert not ran                                              # nothing changed
    shutil.copy(POLICIES / "transrl-2.pt", policies / "transrl-1.pt")  # other weights
    legacy = out / "cells" / next(n for n in sorted(rows) if "_scripted_" in n)
    row = json.loads(legacy.read_text())
    del row["fingerprint"]
    legacy.write_text(json.dumps(row))
    capsys.readouterr()
    sweep()
    printed = capsys.readouterr().out
    assert sorted(c.key for c in ran) == sorted(n[:-5] for n in rows if "_TransRL-1_" in n)
    assert "4 to run" in printed and "(4 of them stale: their policy file" in printed
    assert "note: 1 cell in" in printed and "has no fingerprint" in printed
    fresh = {p.name: json.loads(p.read_text()) for p in (out / "cells").glob("*.json")}
    assert {fresh[n]["fingerprint"] for n in fresh if "_TransRL-1_" in n} == {
        cells.fingerprint(str(policies / "transrl-1.pt"), EnvConfig())} != {
        rows[n]["fingerprint"] for n in rows if "_TransRL-1_" in n}


def test_a_fingerprint_follows_the_file_bytes_and_the_config(tmp_path):
    a, b = tmp_path / "a.pt", tmp_path / "b.pt"
    a.write_bytes(b"one")
    b.write_bytes(b"one")
    assert cells.fingerprint(str(a), 1) == cells.fingerprint(str(b), 1)
    assert cells.fingerprint(str(a), 1) != cells.fingerprint(str(a), 2)
    assert cells.fingerprint("scripted", 1) != cells.fingerprint(str(a), 1)
    before = cells.fingerprint(str(a), 1)
    a.write_bytes(b"two!")                                      # rewritten in place
    assert cells.fingerprint(str(a), 1) != before


def test_unknown_model_is_refused(tmp_path):
    with pytest.raises(ValueError, match="model 'TransRL-9' not found"):
        run(tmp_path, "--models", "TransRL-9")


def run_htransrl(out, *extra):
    return arrival.main(["--figures", "htransrl", "--episodes", "2", "--workers", "1",
                         "--out", str(out), *extra])


def test_htransrl_plan_is_two_levels_by_six_counts_of_300_episodes():
    cells = arrival.plan(["htransrl"], {"scripted": "scripted"}, None, 0)
    assert [(c.scenario, c.num_uavs) for c in cells] == [
        (s, n) for s in ("htransrl-l20", "htransrl-l21") for n in (6, 9, 12, 18, 24, 36)]
    assert {c.episodes for c in cells} == {300}
    assert [c.route for c in cells[::6]] == ["cttcttc", "cttcttcttc"]
    assert {c.episodes for c in arrival.plan([6], {"scripted": "scripted"}, None, 0)} == {2000}


def test_htransrl_figure_is_reproducible_and_resumes(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(arrival, "HTRANSRL_UAV_COUNTS", (6,))           # a 2-cell grid
    run_htransrl(tmp_path / "a", "--models", "scripted", "TransRL-1")
    assert "TransRL-1: skipped for the htransrl figure" in capsys.readouterr().out
    run_htransrl(tmp_path / "b", "--models", "scripted")
    first = (tmp_path / "a" / "htransrl.csv").read_text()
    assert first == (tmp_path / "b" / "htransrl.csv").read_text()
    rows = list(csv.DictReader(first.splitlines()))
    ours = [r for r in rows if r["source"] == "this repository"]
    assert [(r["model"], r["scenario"], r["num_uavs"]) for r in ours] == [
        ("scripted", "htransrl-l20", "6"), ("scripted", "htransrl-l21", "6")]
    for r in ours:
        rates = [float(r[k]) for k in ("arrival_rate", "obstacle_rate", "collision_rate",
                                       "breach_rate", "timeout_rate")]
        assert all(0.0 <= x <= 1.0 for x in rates) and sum(rates) == pytest.approx(1.0)
    reference = [r for r in rows if r["source"] != "this repository"]
    assert len(reference) == 3 * 2 * 6
    assert {r["model"] for r in reference} == {"HTransRL-T (reference)", "HD-F (reference)",
                                               "DS-F (reference)"}
    md = (tmp_path / "a" / "htransrl.md").read_text()
    assert "| HTransRL-T (reference) | 0.971 | 0.969 |" in md and "| scripted |" in md
    assert "- TransRL-1: skipped for the htransrl figure" in md     # the note says why
    travel = md.split("## Mean travel time")[1]
    assert "| HTransRL-T (reference) | 65.7 | 65.2 |" in travel
    assert (tmp_path / "a" / "htransrl.png").stat().st_size > 1000
    # an interrupted sweep: one cell missing; the rerun computes exactly that one, same CSV
    cells = sorted((tmp_path / "a" / "cells").glob("*.json"))
    assert len(cells) == 2
    cells[1].unlink()
    ran = cells_run(monkeypatch)
    run_htransrl(tmp_path / "a", "--models", "scripted")
    assert [c.key + ".json" for c in ran] == [cells[1].name]
    assert (tmp_path / "a" / "htransrl.csv").read_text() == first


def test_a_policy_given_as_label_path_adds_its_rows_to_the_figure(tmp_path):
    """eval.arrival --policy LABEL=PATH: the checkpoint's cells under LABEL, beside the
    models asked for (the issue: --policies DIR quietly gave a scripted-only table)."""
    run(tmp_path, "--figures", "6", "--episodes", "1", "--policy",
        f"mine={POLICIES / 'transrl-4.pt'}")
    rows = list(csv.DictReader((tmp_path / "fig6.csv").open()))
    assert sorted({r["model"] for r in rows}) == ["mine", "scripted"]
    assert [int(r["num_uavs"]) for r in rows if r["model"] == "mine"] == list(range(2, 11))
    assert "| mine | " in (tmp_path / "fig6.md").read_text()


@pytest.mark.parametrize("value, why", [("mine", "expected LABEL=PATH"),
                                        ("my_run=transrl-4", "letters, digits"),
                                        ("mine=transrl-9", "unknown policy 'transrl-9'")])
def test_a_bad_policy_option_is_one_usage_line(tmp_path, capsys, value, why):
    with pytest.raises(SystemExit) as exit_:
        run(tmp_path, "--policy", value)
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_.value.code == 2 and why in err[-1]
    assert not (tmp_path / "cells").exists()                       # nothing ran


def test_a_policy_label_that_is_taken_is_refused(tmp_path):
    with pytest.raises(ValueError, match="the label 'scripted' is taken"):
        run(tmp_path, "--policy", "scripted=transrl-4")


def test_a_policies_folder_without_policy_files_is_refused(tmp_path, capsys):
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "best.pt").write_bytes(b"x")
    with pytest.raises(SystemExit):
        run(tmp_path / "out", "--policies", str(tmp_path / "checkpoints"))
    assert "--policy LABEL=PATH" in capsys.readouterr().err


def test_the_figure_tables_give_the_episodes_and_a_wilson_interval_per_cell(tmp_path):
    from mjcorridor.evaluation import intervals

    run(tmp_path)
    md = (tmp_path / "fig6.md").read_text()
    assert "3 episodes per cell" in md and "95% Wilson interval" in md
    rows = list(csv.DictReader((tmp_path / "fig6.csv").open()))
    for r in rows:
        n = int(r["num_uavs"]) * int(r["episodes"])
        k = intervals.count_of(float(r["arrival_rate"]), n)
        assert (float(r["arrival_rate_low"]), float(r["arrival_rate_high"])) == \
            pytest.approx(intervals.wilson(k, n))
        assert intervals.text(r["arrival_rate"], n) in md


def test_the_default_output_is_under_out_not_the_shipped_results(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = arrival.main(["--figures", "5", "--episodes", "1", "--models", "scripted",
                        "--workers", "1"])
    assert out == Path("out") / "figures" and (tmp_path / out / "fig5.md").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
