"""The per-UAV safety QP, vectorised over rows: min |a - a_nom|^2 subject to half-spaces
G a <= h and two balls (|a| <= a_max, |v + a dt| <= v_max), by Dykstra's alternating
projections (each projection in closed form), and the check of a candidate.

Dykstra's method converges to the exact projection of a_nom onto the intersection of
closed convex sets (Boyle and Dykstra 1986), so on a feasible row it is the QP's minimiser;
on an infeasible one it does not settle and ``violation`` stays above the tolerance.
"""

from __future__ import annotations

import numpy as np

TOLERANCE = 1e-9
"""Largest constraint excess (acceleration units) of an accepted solution."""


def _ball(x: np.ndarray, centre: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Project rows x (R, 3) onto the balls |x - centre| <= radius."""
    d = x - centre
    norm = np.sqrt(np.einsum("ri,ri->r", d, d))
    scale = np.where(norm > radius, radius / np.maximum(norm, 1e-300), 1.0)
    return centre + d * scale[:, None]


def violation(a: np.ndarray, g: np.ndarray, h: np.ndarray, v: np.ndarray, a_max: float,
              v_max: float, dt: float) -> np.ndarray:
    """(R,) largest excess of a (R, 3) over the half-spaces (G (R, K, 3), h (R, K)) and the
    two balls; <= 0 where a satisfies them all."""
    half = np.max(np.einsum("rki,ri->rk", g, a) - h, axis=1, initial=-np.inf)
    accel = np.linalg.norm(a, axis=1) - a_max
    speed = (np.linalg.norm(v + a * dt, axis=1) - v_max) / dt
    return np.maximum(half, np.maximum(accel, speed))


def project(a_nom: np.ndarray, g: np.ndarray, h: np.ndarray, v: np.ndarray, a_max: float,
            v_max: float, dt: float, iterations: int, backend: str = "numpy") -> np.ndarray:
    """Rows of the closest point to a_nom (R, 3) in {G a <= h} and both balls, after at most
    `iterations` Dykstra sweeps (a row stops once a sweep moves it by no more than
    1e-13).

    g: (R, K, 3); h: (R, K); v: (R, 3) velocities. Unused rows of g may be zero with a
    large h. The result is finite for any input (an infeasible row ends somewhere bounded).
    backend "numba": the same sweeps, compiled row by row (safety.compiled).
    """
    if backend == "numba":
        from .compiled import project_rows
        return project_rows(*(np.ascontiguousarray(x, dtype=float) for x in (a_nom, g, h, v)),
                            a_max, v_max, dt, iterations)
    rows, k = h.shape
    x = a_nom.copy()
    norms2 = np.maximum(np.einsum("rki,rki->rk", g, g), 1e-300)
    incr = np.zeros((k + 2, rows, 3))
    live = np.arange(rows)
    for _ in range(iterations):
        xs, start = x[live], x[live]
        inc, gl, hl, nl = incr[:, live], g[live], h[live], norms2[live]
        for j in range(k + 2):
            y = xs + inc[j]
            if j < k:
                excess = np.maximum(np.einsum("ri,ri->r", gl[:, j], y) - hl[:, j], 0.0)
                new = y - (excess / nl[:, j])[:, None] * gl[:, j]
            elif j == k:
                new = _ball(y, np.zeros_like(y), np.full(len(y), a_max))
            else:
                new = _ball(y, -v[live] / dt, np.full(len(y), v_max / dt))
            inc[j] = y - new
            xs = new
        x[live], incr[:, live] = xs, inc
        live = live[np.max(np.abs(xs - start), axis=1) > 1e-13]
        if not len(live):
            break
    return x
