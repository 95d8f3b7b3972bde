"""95% Wilson score intervals of the per-UAV rates, from the counts behind them.

A rate of the paper's protocol is k of n UAVs (n = N x episodes; a flow cell's n is its
measured flights), so every table can give the interval from what its cells store: k is
``round(rate * n)``, exact for any count a sweep reaches. Each UAV is taken as one trial;
the UAVs of one episode share its route and meet each other, so the interval says how
precisely these draws pin the rate, not how it would vary over independent episodes.
"""

from __future__ import annotations

import math

Z95 = 1.959963984540054
"""The standard normal quantile of 0.975: a two-sided 95% interval."""


def count_of(rate: float, n: int) -> int:
    """The count k behind a rate k / n (ValueError where `rate` is no such fraction)."""
    if n < 1:
        raise ValueError(f"an interval needs n >= 1 trials, got {n}")
    k = round(float(rate) * n)
    if not 0 <= k <= n or abs(k - float(rate) * n) > 1e-6 * n:
        raise ValueError(f"rate {rate!r} is not a count out of {n} trials")
    return k


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """(low, high): the Wilson score interval of k successes in n trials (default 95%);
    it lies in [0, 1] and holds k / n, also at k = 0 and k = n."""
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"an interval needs 0 <= k <= n and n >= 1, got k={k}, n={n}")
    p, q = k / n, z * z / n
    centre = (p + q / 2) / (1 + q)
    half = z / (1 + q) * math.sqrt(p * (1 - p) / n + q / (4 * n))
    return max(0.0, centre - half) if k else 0.0, min(1.0, centre + half) if k < n else 1.0


def rate_interval(rate: float, n: int) -> tuple[float, float]:
    """The 95% Wilson interval of a rate k / n."""
    return wilson(count_of(rate, n), n)


def text(rate: float | str, n: int, digits: int = 3) -> str:
    """``0.987 [0.983, 0.990]``: a rate of n trials with its 95% interval ("" for none)."""
    if rate == "" or rate is None or (isinstance(rate, float) and math.isnan(rate)):
        return ""
    low, high = rate_interval(float(rate), n)
    return f"{float(rate):.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def columns(row: dict, n: int, names: tuple[str, ...] = ("arrival_rate",)) -> dict:
    """The CSV columns ``<name>_low``, ``<name>_high`` of the rates `names` of a row of n
    trials (NaN or missing rates give empty columns)."""
    out = {}
    for name in names:
        rate = row.get(name, "")
        if rate == "" or rate is None or math.isnan(float(rate)):
            out[f"{name}_low"] = out[f"{name}_high"] = ""
            continue
        out[f"{name}_low"], out[f"{name}_high"] = rate_interval(float(rate), n)
    return out
