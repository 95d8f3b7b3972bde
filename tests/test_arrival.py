"""eval/arrival.py on a tiny grid: files written, interrupted sweeps resume."""

import csv

import pytest

from eval import arrival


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
    ran = []
    real = arrival.run_local

    def spy(todo, models, out, workers):
        ran.extend(todo)
        real(todo, models, out, workers)

    monkeypatch.setattr(arrival, "run_local", spy)
    run(tmp_path)
    assert [c.key + ".json" for c in ran] == [missing.name]
    assert missing.exists()


def test_unknown_model_is_refused(tmp_path):
    with pytest.raises(ValueError, match="model 'TransRL-9' not found"):
        run(tmp_path, "--models", "TransRL-9")
