"""mjcorridor.bench's options beyond the tables' rows (those are in test_cli.py): the scaling
plot, the training table built from the trainer's benchmark lines, --plot's usage error."""

import subprocess
import sys

import pytest

from mjcorridor import bench

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_the_scaling_plot_is_a_png_with_numpy_stopping_early(tmp_path, capsys):
    """numpy has no row past its cap; the figure is still written, in a new folder."""
    table = [(36, {"numpy": (40_000.0, 50.0), "numba": (80_000.0, 180.0)}),
             (3000, {"numpy": (2_000.0, 900.0), "numba": (70_000.0, 250.0)}),
             (10000, {"numba": (35_000.0, 200.0)})]
    path = tmp_path / "figures" / "scaling.png"
    bench.plot_scaling(table, path, 10, 3)
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    assert capsys.readouterr().out.strip() == f"wrote {path}"


def test_plot_without_the_scaling_rows_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        bench.main(["--mode", "kinematic", "--plot", str(tmp_path / "x.png")])
    assert stop.value.code == 2
    assert "--plot needs the scaling rows" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_the_help_names_the_training_table_and_the_plot(capsys):
    with pytest.raises(SystemExit):
        bench.main(["--help"])
    out = capsys.readouterr().out
    assert "--mode {kinematic,physics,both,scaling,train,all}" in out
    assert "--plot PATH" in out


def test_the_training_table_runs_sync_per_backend_and_divides_by_the_collection_share(
        monkeypatch, capsys):
    """Each run is `train --sync --backend <b>`; the collection rate is env steps/s over the
    collection share, each a median over the runs of its backend."""
    commands = []
    results = {"numpy": [(1000, 30), (1200, 40), (1100, 20)],
               "numba": [(1500, 20), (1500, 25), (1500, 15)]}

    def run(batch):
        (command,) = batch
        commands.append(command)
        backend = command[command.index("--backend") + 1]
        rate, share = results[backend][sum(c[-1] == backend for c in commands) - 1]
        return [{"rate": rate, "split": f"{share}/{100 - share}/0"}]

    monkeypatch.setattr(bench.speed, "run", run)
    bench.bench_train(4096, 3, "both", ("--num-worlds", "16"))
    assert [c[-1] for c in commands] == ["numpy", "numba"] * 3           # alternating
    for c in commands:
        assert "--sync" in c and c[c.index("--total-steps") + 1] == "4096"
        assert c[c.index("--num-worlds") + 1] == "16"
    assert len({c[c.index("--out") + 1] for c in commands}) == 6          # a fresh folder each
    lines = capsys.readouterr().out.splitlines()
    rows = {line[:27].strip(): line[27:].split() for line in lines[2:]}
    assert rows["env steps/s"] == ["1,100", "1,500", "1.36x"]
    assert rows["collection % of the time"] == ["30", "20"]
    # 1100 / 0.30 and 1500 / 0.20
    assert rows["collection env steps/s"] == ["3,667", "7,500", "2.05x"]


@pytest.mark.slow
def test_quick_scaling_rows_with_the_plot(tmp_path):
    """The quick scaling run names its rows by N, and --plot writes the figure of them."""
    path = tmp_path / "scaling.png"
    result = subprocess.run([sys.executable, "-m", "mjcorridor.bench", "--mode", "scaling",
                             "--quick", "--plot", str(path)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    rows = [line.split() for line in result.stdout.splitlines()]
    sizes = [int(r[0]) for r in rows if len(r) == 3 and r[0].isdigit()]
    assert sizes == list(bench.QUICK_SCALING_N)
    assert path.read_bytes()[:8] == PNG_SIGNATURE
