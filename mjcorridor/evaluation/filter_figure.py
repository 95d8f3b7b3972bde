"""Arrival and violation rates against N, per policy, with and without the safety filter:
the plot and the row labels shared by the net-city figure (city.py) and the safety runs'
N sweep (safety_runs.py).

A row is one (policy, filter, N) cell: its policy under `model` (a key given by the
caller), ``safety`` (a SafetyConfig.mode), the N under `x`, and ``arrival_rate`` and
``violation_rate`` with their 95% interval ends ``<rate>_low`` and ``<rate>_high`` (NaN:
nothing measured; such a row is not drawn).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

RATES = (("arrival_rate", "arrival rate"),
         ("violation_rate", "violation rate (collision, breach, obstacle)"))
"""The two panels: the rate's key and its title."""
STYLES = (("none", "o-"), ("cbf", "s--"), ("rta", "^:"))
"""The marker and line of each safety mode (a colour per policy)."""


def policy_name(row: dict, model: str = "model") -> str:
    """A row's policy as the tables name it: its label, '+cbf' (+rta) with the filter."""
    return row[model] if row["safety"] == "none" else f"{row[model]}+{row['safety']}"


def ci(row: dict, rate: str) -> str:
    """'rate [low, high]' to 3 decimals; '-' where nothing was measured."""
    if math.isnan(row[rate]):
        return "-"
    return f"{row[rate]:.3f} [{row[rate + '_low']:.3f}, {row[rate + '_high']:.3f}]"


def plot(rows: list[dict], path: Path, x: str, title: str, xlabel: str,
         model: str = "model") -> None:
    """Two panels, arrival and violation rate against row[x]: a colour per policy, a line
    style per filter (STYLES), the 95% intervals as error bars; a PNG at `path`."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    models = list(dict.fromkeys(r[model] for r in rows))
    for ax, (rate, panel) in zip(axes, RATES, strict=True):
        for k, policy in enumerate(models):
            for safety, style in STYLES:
                mine = [r for r in rows if (r[model], r["safety"]) == (policy, safety)
                        and not math.isnan(r[rate])]
                if not mine:
                    continue
                y = np.array([r[rate] for r in mine])
                err = np.array([[v - r[f"{rate}_low"], r[f"{rate}_high"] - v]
                                for v, r in zip(y, mine, strict=True)]).T
                ax.errorbar([r[x] for r in mine], y, yerr=err, fmt=style, ms=4, capsize=3,
                            color=f"C{k}", label=policy_name(mine[0], model))
        ax.set(title=f"{title}: {panel}", xlabel=xlabel, ylabel=panel.split(" (")[0])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
