"""The paper's evaluation protocol (section IV.B, docs/design.md section 8) as tables and plots.

    python -m eval.arrival --figures 6 --episodes 200 --policy mine=runs/t4/checkpoints/best.pt
    python -m eval.arrival --figures 4 5 6 --episodes 2000 --out results
    python -m eval.arrival --figures htransrl --out results
    python -m eval.arrival --figures networks --out results/networks

The default --out is out/figures (git-ignored); the shipped tables are regenerated with an
explicit --out results (results/networks for the networks figure).
--policy LABEL=PATH (repeatable; PATH a checkpoint file or a shipped policy's name) adds a
row under LABEL to every figure asked for, beside the models of --models (default: all
found); on the htransrl and networks figures only where its observation layout fits.

Fig. 4: each TransRL-n on random test routes of n corridors, N = 2..10 UAVs.
Fig. 5: N = 5 on random test routes of 1..4 corridors, every model.
Fig. 6: the route cttc, N = 2..10, every model, with the reference implementation's numbers.
htransrl: HTransRL's obstacle protocol, levels 20 (scenario htransrl-l20, cttcttc) and 21
(htransrl-l21, cttcttcttc) x N = 6, 9, 12, 18, 24, 36, 300 episodes per cell by default;
per-UAV arrival, obstacle-hit, collision and breach rates and mean travel time, with the
published HTransRL-T, HD-F and DS-F rows (htransrl_reference.csv here). Only models whose
observation layout fits the scenario run (the scripted baseline; a trained policy such as
assets/policies/transrl-obstacles.pt if present); the others are skipped with a note.
networks: the corridor networks (docs/design.md section 13), scenarios net-merge, net-split,
net-diamond (no obstacles) and net-diamond-obstacles (HTransRL's 4 static + 3 mobile) x
N = 6, 12, 24, 36, 300 episodes per cell by default; the scripted baseline, TransRL-4
zero-shot, TransRL-obstacles and, where assets/policies/transrl-networks.pt exists,
TransRL-networks (or the --models given). Without obstacles a trained policy flies in its
own observation settings; a policy whose observation layout does not fit a scenario is
refused there with a note. Per-UAV arrival, collision, breach, obstacle and timeout rates,
mean travel time, conflicts at the merge and split discs, and arrival per
origin-destination pair (OUT/networks.csv, .md, .png).
The scripted baseline is a row everywhere. Per-UAV arrival rate, deterministic policies.

Each cell (figure, model, route, N) is written on its own as JSON under OUT/cells/ (temp
file + rename, so a cell is never half-written); a rerun skips the cells already there, so
an interrupted sweep resumes, and recomputes those whose policy file or scenario changed
since (each row keeps a fingerprint of them). Cells run in parallel worker processes, or with
``--ray [ADDRESS]`` as tasks on a Ray cluster (helpers in mjcorridor/evaluation/ray_backend.py). The
tables (OUT/fig{4,5,6}.csv and .md, htransrl.*, networks.*) and plots (OUT/fig{4,5,6}.png,
htransrl.png, networks.png) are rebuilt from all cells.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from mjcorridor import cli, shipped
from mjcorridor.evaluation import cells
from mjcorridor.evaluation.cells import add_parallel_options, load_cells
from mjcorridor.evaluation.tables import (
    HTRANSRL,
    HTRANSRL_LEVELS,
    NETWORK_SCENARIOS,
    NETWORKS,
    write_figures,
)

UAV_COUNTS = tuple(range(2, 11))
CORRIDOR_COUNTS = (1, 2, 3, 4)
FIGURES = ("4", "5", "6", HTRANSRL, NETWORKS)
EPISODES = {HTRANSRL: 300, NETWORKS: 300}
"""Default episodes per cell of a figure (others: DEFAULT_EPISODES)."""
DEFAULT_EPISODES = 2000
HTRANSRL_UAV_COUNTS = (6, 9, 12, 18, 24, 36)
OBSTACLE_MODEL = "TransRL-obstacles"
"""Label of assets/policies/transrl-obstacles.pt, a policy trained with obstacles (htransrl
and networks figures only: it was trained in another observation layout than the paper's
figures)."""
NETWORK_MODEL = "TransRL-networks"
"""Label of assets/policies/transrl-networks.pt, a policy trained on corridor networks
(networks and, where its layout fits, htransrl figures), if the file exists."""
NETWORK_UAV_COUNTS = (6, 12, 24, 36)
NETWORK_MODELS = ("scripted", "TransRL-4", OBSTACLE_MODEL, NETWORK_MODEL)
"""The networks figure's models when --models is not given (those found)."""


@dataclass(frozen=True)
class Cell:
    figure: int | str   # 4, 5, 6, "htransrl" or "networks"
    model: str
    route: str          # letters, or a corridor count for random routes
    num_uavs: int
    episodes: int
    seed: int
    scenario: str = ""  # a named scenario (htransrl, networks), which sets route, config, test
    fingerprint: str = ""  # of the policy file and the scenario (or env config): not in key

    @property
    def key(self) -> str:
        name = f"fig{self.figure}" if isinstance(self.figure, int) else self.figure
        where = self.scenario or self.route
        return f"{name}_{self.model}_{where}_n{self.num_uavs}_e{self.episodes}_s{self.seed}"


def available_models(policy_dir: Path, wanted: list[str] | None) -> dict[str, str]:
    """{label: 'scripted' or checkpoint path} for the scripted baseline and shipped policies."""
    models = {"scripted": "scripted"}
    for n in CORRIDOR_COUNTS:
        path = policy_dir / f"transrl-{n}.pt"
        if path.exists():
            models[f"TransRL-{n}"] = str(path)
    for label, name in ((OBSTACLE_MODEL, "transrl-obstacles.pt"),
                        (NETWORK_MODEL, "transrl-networks.pt")):
        if (policy_dir / name).exists():
            models[label] = str(policy_dir / name)
    if wanted:
        unknown = [m for m in wanted if m not in models]
        if unknown:
            raise ValueError(f"model {unknown[0]!r} not found (have: {', '.join(models)})")
        models = {m: models[m] for m in wanted}
    return models


def policy_arg(text: str) -> tuple[str, str]:
    """argparse type of --policy LABEL=PATH: (label, checkpoint path); PATH may be a shipped
    policy's name. The label names the rows and the cell files: letters, digits, '.', '-',
    '+' only (no '_': it separates the parts of a cell's key)."""
    import argparse
    import re

    label, sep, source = text.partition("=")
    if not sep or not label or not source:
        raise argparse.ArgumentTypeError(f"expected LABEL=PATH, got {text!r}")
    if not re.fullmatch(r"[A-Za-z0-9.+-]+", label):
        raise argparse.ArgumentTypeError(f"label {label!r}: letters, digits, '.', '-' and "
                                         "'+' only")
    try:
        return label, str(shipped.existing(source))
    except (ValueError, FileNotFoundError) as err:
        raise argparse.ArgumentTypeError(f"{label}: {err}") from None


def with_policies(models: dict[str, str], extra: list[tuple[str, str]]) -> dict[str, str]:
    """`models` and the --policy LABEL=PATH rows (ValueError for a label given twice or
    already a model's)."""
    out = dict(models)
    for label, source in extra:
        if label in out or label == "scripted":
            raise ValueError(f"--policy {label}=...: the label {label!r} is taken (use "
                             "another one)")
        out[label] = source
    return out


def fitting_models(models: dict[str, str], scenarios: list[str], figure: str = HTRANSRL
                   ) -> tuple[dict[str, str], list[str]]:
    """The models whose observation layout fits every scenario in `scenarios` (the scripted
    baseline always does), and a note for each one skipped from `figure`, saying why."""
    import mjcorridor as mjc
    from mjcorridor.policies import env_config_for
    from mjcorridor.scenarios import scenario

    fit, notes = {}, []
    for label, source in models.items():
        if source == "scripted":
            fit[label] = source
            continue
        policy = mjc.load_policy(source)
        try:
            for name in scenarios:
                env_config_for(policy, scenario(name).config)
        except ValueError as err:
            notes.append(f"{label}: skipped for the {figure} figure, its observation layout "
                         f"does not fit {name} ({err})")
            continue
        fit[label] = source
    return fit, notes


def plan(figures: list, models: dict[str, str], episodes: int | None, seed: int
         ) -> list[Cell]:
    """The cells of `figures` (4, 5, 6, "htransrl") for `models`, `episodes` per cell (None:
    each figure's default, EPISODES). The htransrl figure takes the models as given (filter
    them with fitting_models first); figures 4-6 take the paper's TransRL-1..4 and the
    scripted baseline."""
    cells = []
    for model in models:
        if HTRANSRL in figures:
            count = episodes or EPISODES[HTRANSRL]
            for name in HTRANSRL_LEVELS.values():
                route = str(scenario_route(name))
                cells += [Cell(HTRANSRL, model, route, u, count, seed, name)
                          for u in HTRANSRL_UAV_COUNTS]
        if model in (OBSTACLE_MODEL, NETWORK_MODEL):
            continue
        episodes_paper = episodes or DEFAULT_EPISODES
        trained_on = (int(model.split("-")[1]) if model.startswith("TransRL-")
                      and model.split("-")[1].isdigit() else None)
        if 4 in figures:
            for n in ([trained_on] if trained_on else CORRIDOR_COUNTS):
                cells += [Cell(4, model, str(n), u, episodes_paper, seed) for u in UAV_COUNTS]
        if 5 in figures:
            cells += [Cell(5, model, str(n), 5, episodes_paper, seed) for n in CORRIDOR_COUNTS]
        if 6 in figures:
            cells += [Cell(6, model, "cttc", u, episodes_paper, seed) for u in UAV_COUNTS]
    return cells


def network_setup(policy, name: str):
    """(route spec, EnvConfig, test mode) that `policy` (None: the scripted baseline) flies
    scenario `name` of the networks figure in: the scenario's own, except that on a
    scenario without obstacles a trained policy keeps its own observation settings (as
    eval.capacity does for route letters). ValueError where the policy's observation layout
    does not fit."""
    from dataclasses import replace

    from mjcorridor.policies import env_config_for
    from mjcorridor.scenarios import scenario

    preset = scenario(name)
    config = preset.config
    trained = getattr(policy, "env_config", None)
    if trained is not None and not config.obstacles.count:
        config = replace(config, observation=trained.observation)
    if policy is not None:
        config = env_config_for(policy, config)
    return preset.route, config, preset.test


def network_plan(models: dict[str, str], episodes: int | None, seed: int
                 ) -> tuple[list[Cell], list[str]]:
    """The cells of the networks figure: every scenario of NETWORK_SCENARIOS x
    NETWORK_UAV_COUNTS for each model whose observation layout fits it, and a note for each
    (model, scenario) refused, saying why."""
    import mjcorridor as mjc

    count = episodes or EPISODES[NETWORKS]
    cells, notes = [], []
    for label, source in models.items():
        policy = None if source == "scripted" else mjc.load_policy(source)
        for name in NETWORK_SCENARIOS:
            try:
                spec, _, _ = network_setup(policy, name)
            except ValueError as err:
                notes.append(f"{label}: refused on {name} in the {NETWORKS} figure, its "
                             f"observation layout does not fit ({err})")
                continue
            cells += [Cell(NETWORKS, label, str(spec), u, count, seed, name)
                      for u in NETWORK_UAV_COUNTS]
    return cells, notes


def network_fields(result) -> dict:
    """The networks figure's extra fields of a cell's row: junction conflicts (UAVs that
    collided near a merge / split disc; per UAV: conflict_rate), each junction's count and
    every origin-destination pair's rates."""
    pair_fields = ("uavs", "arrival_rate", "collision_rate", "breach_rate", "obstacle_rate",
                   "timeout_rate", "mean_travel_time")
    return {"merge_conflicts": result.conflicts("merge"),
            "split_conflicts": result.conflicts("split"),
            "conflict_rate": result.conflicts() / (result.num_uavs * result.episodes),
            "junctions": [{"disc": j.disc, "kind": j.kind, "conflicts": j.conflicts}
                          for j in result.junctions],
            "pairs": [{"label": p.label, "origin_disc": p.origin_disc,
                       "destination_disc": p.destination_disc,
                       **{k: getattr(p, k) for k in pair_fields}} for p in result.pairs]}


def scenario_route(name: str) -> str | int:
    from mjcorridor.scenarios import scenario
    return scenario(name).route


_POLICIES: dict[str, object] = {}


def run_cell(cell: Cell, source: str) -> dict:
    """Evaluate one cell (in a worker process); returns its row."""
    import torch

    import mjcorridor as mjc

    torch.set_num_threads(1)
    key = (source, cell.scenario)
    if key not in _POLICIES:
        config = mjc.scenario(cell.scenario).config if cell.scenario else None
        _POLICIES[key] = (mjc.ScriptedPolicy(config) if source == "scripted"
                          else mjc.load_policy(source))
    if cell.figure == NETWORKS:
        policy = _POLICIES[key]
        spec, config, test = network_setup(None if source == "scripted" else policy,
                                           cell.scenario)
        result = mjc.evaluate(policy, route=spec, num_uavs=cell.num_uavs, config=config,
                              test=test, episodes=cell.episodes, seed=cell.seed,
                              progress=False)
        return {**asdict(cell), **{k: v for k, v in result.as_dict().items() if k.endswith(
            ("rate", "time"))}, **network_fields(result)}
    if cell.scenario:
        result = mjc.evaluate(_POLICIES[key], scenario=cell.scenario, num_uavs=cell.num_uavs,
                              episodes=cell.episodes, seed=cell.seed, progress=False)
    else:
        route = int(cell.route) if cell.route.isdigit() else cell.route
        result = mjc.evaluate(_POLICIES[key], route=route, num_uavs=cell.num_uavs,
                              episodes=cell.episodes, seed=cell.seed, test=True,
                              progress=False)
    return {**asdict(cell), **{k: v for k, v in result.as_dict().items() if k.endswith(
        ("rate", "time"))}}


def write_cell(out: Path, cell: Cell, row: dict) -> None:
    cells.write_cell(out, cell.key, row)


def run_local(todo: list[Cell], models: dict[str, str], out: Path, workers: int) -> None:
    by_key = {c.key: c for c in todo}
    cells.run_local(run_cell, {c.key: (c, models[c.model]) for c in todo},
                    lambda key, row: write_cell(out, by_key[key], row), workers)


def evaluate_task(fields: dict, source: str) -> dict:
    """The Ray task: evaluate one cell (given as plain fields, so any worker rebuilds it)."""
    return run_cell(Cell(**fields), source)


def run_ray(todo: list[Cell], models: dict[str, str], out: Path, workers: int,
            address: str) -> str | None:
    """Evaluate the cells as Ray tasks on the cluster at address (LOCAL: a new one with
    `workers` CPUs); the driver writes each cell as it arrives, as run_local does. Returns
    None, or a one-line error naming the cells that failed (all the others are written)."""
    by_key = {c.key: c for c in todo}
    return cells.run_ray(evaluate_task, {c.key: (asdict(c), models[c.model]) for c in todo},
                         lambda key, row: write_cell(out, by_key[key], row), workers, address)


def main(argv: list[str] | None = None) -> Path:
    parser = cli.ArgumentParser(prog="mjcorridor figures", description=__doc__)
    parser.add_argument("--figures", nargs="+", choices=FIGURES, default=["4", "5", "6"],
                        help="which figures to compute: the paper's 4, 5, 6, htransrl "
                             "(HTransRL's obstacle protocol) or networks (corridor networks)")
    parser.add_argument("--episodes", type=cli.positive_int, default=None,
                        help=f"episodes per cell (default {DEFAULT_EPISODES}, htransrl "
                             f"{EPISODES[HTRANSRL]}, networks {EPISODES[NETWORKS]})")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed of every cell")
    parser.add_argument("--models", nargs="+", default=None,
                        help="subset of models (scripted, TransRL-1..4, TransRL-obstacles, "
                             "TransRL-networks); default: all found (networks figure: "
                             "scripted, TransRL-4, TransRL-obstacles, TransRL-networks, "
                             "those found)")
    parser.add_argument("--policies", type=Path, default=shipped.policy_dir(),
                        help="folder holding transrl-{1,2,3,4}.pt, transrl-obstacles.pt, "
                             "transrl-networks.pt (your own checkpoint: --policy)")
    parser.add_argument("--policy", type=policy_arg, action="append", default=[],
                        metavar="LABEL=PATH",
                        help="add the checkpoint PATH (or a shipped policy's name) as a row "
                             "labelled LABEL to every figure (repeatable)")
    add_parallel_options(parser)
    parser.add_argument("--out", type=Path, default=Path("out") / "figures",
                        help="output folder (the shipped tables: --out results, and "
                             "results/networks for the networks figure)")
    args = parser.parse_args(argv)
    if not args.policies.is_dir():
        parser.error(f"--policies {args.policies} is not a folder")
    found = available_models(args.policies, None)
    if args.policies != shipped.policy_dir() and len(found) == 1:
        parser.error(f"--policies {args.policies} holds none of transrl-{{1,2,3,4}}.pt, "
                     "transrl-obstacles.pt, transrl-networks.pt (for a checkpoint of your "
                     "own: --policy LABEL=PATH)")
    if args.ray is not None:
        from mjcorridor.evaluation import ray_backend  # noqa: F401  (no Ray: one error line, before any work)
    figures = [int(f) if f.isdigit() else f for f in args.figures]
    models = with_policies(available_models(args.policies, args.models), args.policy)
    planned = plan([f for f in figures if f not in (HTRANSRL, NETWORKS)], models, args.episodes,
                 args.seed)
    notes: dict[str, list[str]] = {}
    if HTRANSRL in figures:
        fit, notes[HTRANSRL] = fitting_models(models, list(HTRANSRL_LEVELS.values()))
        planned += plan([HTRANSRL], fit, args.episodes, args.seed)
    if NETWORKS in figures:
        own = {label for label, _ in args.policy}
        chosen = models if args.models else {m: s for m, s in models.items()
                                             if m in NETWORK_MODELS or m in own}
        more, notes[NETWORKS] = network_plan(chosen, args.episodes, args.seed)
        planned += more
    for note in (n for figure_notes in notes.values() for n in figure_notes):
        print(note)
    planned = [replace(c, fingerprint=cell_fingerprint(c, models[c.model])) for c in planned]
    done = {row_key(r): r for r in load_cells(args.out)}
    todo = [c for c in planned if c.key not in done or cells.stale(done[c.key], c.fingerprint)]
    changed = sum(c.key in done for c in todo)
    where = {None: f"{args.workers} workers", "local": f"a local Ray cluster of {args.workers} "
             "CPUs"}.get(args.ray, f"the Ray cluster at {args.ray}")
    print(f"{len(planned)} cells, {len(planned) - len(todo)} already done, {len(todo)} to run "
          f"on {where}" + (f" ({changed} of them stale: their policy file or scenario "
                           "changed since)" if changed else ""))
    note = cells.unfingerprinted_note(
        sum("fingerprint" not in done[c.key] for c in planned if c.key in done), args.out)
    if note:
        print(note)
    error = None
    if todo and args.ray is None:
        run_local(todo, models, args.out, args.workers)
    elif todo:
        error = run_ray(todo, models, args.out, args.workers, args.ray)
    write_figures(load_cells(args.out), figures, args.out,
                  {figure: tuple(n) for figure, n in notes.items()})
    print(f"tables and plots in {args.out}/")
    if error:
        raise SystemExit(error)
    return args.out


def cell_fingerprint(cell: Cell, source: str) -> str:
    """The fingerprint of a cell's policy file and of the scenario (or, for the paper's
    figures, the default env config) it flies in."""
    from mjcorridor.config import EnvConfig
    from mjcorridor.scenarios import scenario

    return cells.fingerprint(source, scenario(cell.scenario) if cell.scenario else EnvConfig())


def row_key(row: dict) -> str:
    """The key of a cell's row (rows written before a field existed take its default)."""
    return Cell(**{f.name: row[f.name] for f in fields(Cell) if f.name in row}).key
