"""The discrete-time barrier constraints of the safety filter, as half-spaces G a <= h in
each UAV's own world-frame acceleration a (docs/safety.md has the derivation).

Every constraint is a one-dimensional braking barrier along a fixed unit direction n along
which the gap shrinks: gap' = gap0 - k z and closing speed u' = u0 + dt z after the step,
with z = n . (change of acceleration: own, or own minus the other's for a pair) and
k = dt^2 / 2 (eq. 2 of the kinematic model without the speed clip, which the QP's speed
ball rules out). The barrier h = sqrt(2 b gap) - u >= 0 (Wang, Ames and Egerstedt 2017)
says the closing motion can still be braked at b before the gap closes; the discrete-time
condition h(x') >= (1 - gamma) h(x) is made linear in z by the chord of the concave
sqrt(2 b x) over the gaps the step can reach (a chord lies below a concave function, so the
linear condition implies the true one), and gap' >= 0 keeps the whole straight step, not
only its end, on the safe side of the plane normal to n.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..geometry import TORUS
from ..routes import Local

WALL, OBSTACLE, PAIR = 1, 2, 3
"""Priority groups of the constraints, kept in this order when not all can be met."""
UNUSED = 1e30
"""Right-hand side of a padding row (G = 0): never binding."""


class Rows(NamedTuple):
    """Half-spaces G a <= h per UAV: g (B, N, K, 3), h (B, N, K), group (K,) codes."""

    g: np.ndarray
    h: np.ndarray
    group: np.ndarray


class Barrier(NamedTuple):
    """One braking barrier per row: direction n (..., 3), predicted gap0 and closing speed
    u0 after a step without acceleration, current barrier value now, reach (largest |k z|),
    share of z this UAV takes, braking b; active (...,) rows only."""

    n: np.ndarray
    gap0: np.ndarray
    u0: np.ndarray
    now: np.ndarray
    reach: float
    share: float
    brake: float
    active: np.ndarray


def _unit(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors of d (..., 3) (x for zero rows) and the norms."""
    norm = np.linalg.norm(d, axis=-1)
    safe = norm > 1e-12
    unit = np.where(safe[..., None], d / np.where(safe, norm, 1.0)[..., None], 0.0)
    unit[..., 0] = np.where(safe, unit[..., 0], 1.0)
    return unit, norm


def half_space(bar: Barrier, dt: float, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """The linear condition of one barrier as (g (..., 3), h (...,)): g . a <= h."""
    k = 0.5 * dt * dt
    lo = np.maximum(bar.gap0 - bar.reach, 0.0)
    hi = np.maximum(bar.gap0 + bar.reach, lo + 1e-9)
    f_lo, f_hi = np.sqrt(2.0 * bar.brake * lo), np.sqrt(2.0 * bar.brake * hi)
    slope = (f_hi - f_lo) / (hi - lo)
    kappa = (1.0 - gamma) * bar.now
    barrier = (f_lo + slope * (bar.gap0 - lo) - bar.u0 - kappa) / (slope * k + dt)
    z_max = np.minimum(barrier, bar.gap0 / k)
    h = np.where(bar.active, bar.share * z_max, UNUSED)
    return np.where(bar.active[..., None], bar.n, 0.0), h


def _now(gap: np.ndarray, closing: np.ndarray, brake: float) -> np.ndarray:
    return np.sqrt(2.0 * brake * np.maximum(gap, 0.0)) - closing


def wall_barrier(local: Local, p: np.ndarray, v: np.ndarray, dt: float, margin: float,
                 a_max: float, brake: float, active: np.ndarray) -> Barrier:
    """The tube wall of the corridors `local` (cylinder axis or torus centre circle), taken
    at the point p + v dt a step without acceleration reaches; n points outward there."""
    ahead = p + v * dt

    def offset(point):
        q = np.einsum("...ij,...j->...i", local.rotation, point - local.anchor)
        rho = np.hypot(q[..., 0], q[..., 1])
        scale = np.where(local.kind == TORUS, local.major / np.maximum(rho, 1e-12), 0.0)
        centre = q * scale[..., None]
        centre[..., 2] = np.where(local.kind == TORUS, 0.0, q[..., 2])
        return q - centre

    n_std, dist = _unit(offset(ahead))
    n = np.einsum("...ji,...j->...i", local.rotation, n_std)
    now_dist = np.linalg.norm(offset(p), axis=-1)
    u = np.einsum("...i,...i->...", n, v)
    limit = local.radius - margin
    return Barrier(n, limit - dist, u, _now(limit - now_dist, u, a_max * brake),
                   0.5 * a_max * dt * dt, 1.0, a_max * brake, active)


def entry_barrier(centre: np.ndarray, normal: np.ndarray, p: np.ndarray, v: np.ndarray,
                  dt: float, margin: float, a_max: float, brake: float,
                  active: np.ndarray) -> Barrier:
    """The entry plane (centre, normal along the flow; (..., 3) each) of the current
    corridors: going back through it is a breach."""
    u = -np.einsum("...i,...i->...", normal, v)
    now = np.einsum("...i,...i->...", normal, p - centre) - margin
    return Barrier(-normal, now - u * dt, u, _now(now, u, a_max * brake),
                   0.5 * a_max * dt * dt, 1.0, a_max * brake, active)


def nearest(p: np.ndarray, others: np.ndarray, valid: np.ndarray, radius: float,
            count: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices (B, N, count) of the `count` nearest `others` (B, M, 3) of each p (B, N, 3)
    among `valid` (B, N, M) within `radius`, and which of them are real (B, N, count)."""
    d = np.linalg.norm(others[:, None, :, :] - p[:, :, None, :], axis=-1)
    d = np.where(valid & (d < radius), d, np.inf)
    count = min(count, d.shape[-1])
    order = np.argsort(d, axis=-1, kind="stable")[..., :count]
    return order, np.isfinite(np.take_along_axis(d, order, axis=-1))


def relative_barrier(p: np.ndarray, v: np.ndarray, q: np.ndarray, w: np.ndarray,
                     clearance: float, dt: float, a_max: float, brake: float, share: float,
                     active: np.ndarray) -> Barrier:
    """Keep p (moving at v) `clearance` from q (moving at w): n points from p to q. With
    share 1/2 (a pair) each side takes half the change and b is the pair's combined
    braking 2 a_max brake; with share 1 (an obstacle) the UAV takes it all."""
    n, dist = _unit(q - p)
    u = np.einsum("...i,...i->...", n, v - w)
    total = a_max * brake / share
    return Barrier(n, dist - clearance - u * dt, u, _now(dist - clearance, u, total),
                   0.5 * (a_max / share) * dt * dt, share, total, active)
