"""What each UAV observes (docs/design.md section 5), vectorised over worlds and UAVs.

Own state (``self``, float32 ``(B, N, SELF_DIM)``) in the current corridor's standard
frame; neighbour tokens (``neighbors``, float32 ``(B, N, K, TOKEN_DIM)``) of the other
flying UAVs within the sensing radius, nearest first, in the observer's standard frame;
``mask`` (int8 ``(B, N, K)``) is 1 for a real token and 0 for padding.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .config import EnvConfig, ObservationConfig
from .geometry import FloatArray
from .obstacles import squared_distances, worlds_last
from .routes import Local, Measure

SELF_FIELDS: tuple[tuple[str, int], ...] = (
    ("position", 3),        # standard frame / position_scale
    ("velocity", 3),        # standard frame / v_max
    ("kind", 2),            # one-hot: cylinder, torus
    ("shape", 3),           # [r, l, 0] or [r, R, mu], scaled
    ("route_position", 2),  # [is first corridor, is last corridor]
    ("wall_distance", 1),   # / r, negative inside
    ("remaining", 1),       # 1 - progress along the current corridor
    ("next_kind", 2),       # one-hot of the next corridor, zeros on the last (or no lookahead)
    ("next_shape", 3),      # scaled shape of the next corridor, zeros likewise
)
TOKEN_FIELDS: tuple[tuple[str, int], ...] = (
    ("rel_position", 3),    # neighbour minus observer, observer's standard frame / sensing_radius
    ("rel_velocity", 3),    # likewise / v_max
    ("distance", 1),        # / sensing_radius
)
TYPE_FIELDS: tuple[tuple[str, int], ...] = (
    ("type", 3),            # one-hot: UAV, static obstacle, mobile obstacle (token_types only)
)
SELF_DIM = sum(n for _, n in SELF_FIELDS)
TOKEN_DIM = sum(n for _, n in TOKEN_FIELDS)
"""Token width without type flags; ``token_dim(cfg)`` in general."""


def field_slices(fields: tuple[tuple[str, int], ...]) -> dict[str, slice]:
    """{name: slice of its columns} of a (name, width) layout such as SELF_FIELDS."""
    slices, start = {}, 0
    for name, width in fields:
        slices[name] = slice(start, start + width)
        start += width
    return slices


SELF_SLICES = field_slices(SELF_FIELDS)
"""Columns of each own-state field, e.g. ``own[..., SELF_SLICES["velocity"]]``."""
TOKEN_SLICES = field_slices(TOKEN_FIELDS + TYPE_FIELDS)
"""Columns of each neighbour-token field (``type`` only where cfg.token_types)."""


def token_fields(cfg: ObservationConfig) -> tuple[tuple[str, int], ...]:
    """The token layout: TOKEN_FIELDS, then the type flags if cfg.token_types."""
    return TOKEN_FIELDS + (TYPE_FIELDS if cfg.token_types else ())


def token_dim(cfg: ObservationConfig) -> int:
    """Width of a neighbour token under cfg."""
    return sum(n for _, n in token_fields(cfg))


def _span(slices: dict[str, slice], first: str, last: str) -> slice:
    """The columns from field `first` to field `last` (adjacent in the layout)."""
    return slice(slices[first].start, slices[last].stop)


_S = SELF_SLICES
_KIND_SHAPE = _span(_S, "kind", "shape")                 # what shape_features gives, 5 wide
_NEXT_KIND_SHAPE = _span(_S, "next_kind", "next_shape")
_FIRST, _LAST = _S["route_position"].start, _S["route_position"].start + 1
_WALL, _REMAINING = _S["wall_distance"].start, _S["remaining"].start
_MOTION = _span(TOKEN_SLICES, "rel_position", "rel_velocity")
_DISTANCE = TOKEN_SLICES["distance"].start
_TYPE = TOKEN_SLICES["type"]
_TYPE_FLAGS = np.eye(TYPE_FIELDS[0][1], dtype=np.float32)
"""Row t: the type flags of a token of type t (0 UAV, 1 static, 2 mobile obstacle)."""


def layout(cfg: ObservationConfig) -> dict:
    """Everything a trained policy depends on, for checkpoints to compare against an env
    (the shapes and scales; not obstacle_slots, which changes which tokens fill the budget,
    not what they are)."""
    return {
        "self_fields": [list(f) for f in SELF_FIELDS],
        "token_fields": [list(f) for f in token_fields(cfg)],
        "max_neighbors": cfg.max_neighbors,
        "lookahead": cfg.lookahead,
        "sensing_radius": cfg.sensing_radius,
        "position_scale": cfg.position_scale,
        "radius_scale": cfg.radius_scale,
        "major_scale": cfg.major_scale,
        "length_scale": cfg.length_scale,
    }


OBSERVATION_KEYS = ("self", "neighbors", "mask")
"""The arrays of an observation (what a policy's act takes)."""


def check_observation(obs, caller: str) -> None:
    """TypeError (one line) unless `obs` is a mapping with the observation's arrays."""
    if not hasattr(obs, "keys") or any(k not in obs for k in OBSERVATION_KEYS):
        have = sorted(obs.keys()) if hasattr(obs, "keys") else type(obs).__name__
        raise TypeError(f"{caller} takes an observation dict with keys "
                        f"{', '.join(OBSERVATION_KEYS)} (as env.reset / batch.step return), "
                        f"got {have}")


def check_layout(checkpoint_layout: dict, env_config: EnvConfig) -> None:
    """Raise ValueError naming the first field where a checkpoint's observation layout
    differs from what env_config produces."""
    env_layout = layout(env_config.observation)
    for name in sorted(set(checkpoint_layout) | set(env_layout)):
        ours, theirs = checkpoint_layout.get(name), env_layout.get(name)
        if ours != theirs:
            raise ValueError(f"checkpoint was trained with {name}={ours!r}, the env has "
                             f"{theirs!r}")


class Observation(NamedTuple):
    self: NDArray[np.float32]
    neighbors: NDArray[np.float32]
    mask: NDArray[np.int8]

    def as_dict(self) -> dict[str, np.ndarray]:
        return {"self": self.self, "neighbors": self.neighbors, "mask": self.mask}


def shape_weights(cfg: ObservationConfig) -> FloatArray:
    """(6, 5): routes.shape_table rows [cyl, torus, r, l, R, mu] -> the observed
    [one-hot kind (2), r, l or R, mu] scaled to order 1 (l and R never both non-zero)."""
    w = np.zeros((6, 5))
    w[0, 0] = w[1, 1] = 1.0
    w[2, 2] = 1.0 / cfg.radius_scale
    w[3, 3] = 1.0 / cfg.length_scale
    w[4, 3] = 1.0 / cfg.major_scale
    w[5, 4] = 1.0 / (0.5 * np.pi)
    return w


def shape_features(shape_table: FloatArray, cfg: ObservationConfig) -> FloatArray:
    """(B, K+1, 5): the observed kind and shape of every corridor of routes.shape_table
    (row K, the 'next corridor' of the last one, stays zeros)."""
    return shape_table @ shape_weights(cfg)


class PathPosition(NamedTuple):
    """Where each UAV is on its own path through a network, (B, N) each: its current and
    next corridor as numbers into the world's corridor table (next: the table's zero row
    K after the path's last corridor), and whether the current one is the path's first or
    last."""

    corridor: NDArray[np.int64]
    following: NDArray[np.int64]
    first: NDArray[np.bool_]
    last: NDArray[np.bool_]


def own_state(velocities: FloatArray, corridor_index: NDArray[np.int64], local: Local,
              where: Measure, features: FloatArray, cfg: ObservationConfig,
              v_max: float, path: PathPosition | None = None) -> NDArray[np.float32]:
    """(B, N, SELF_DIM) own-state vectors.

    velocities: (B, N, 3) world frame. corridor_index: (B, N). local/where: the current
    corridors and the measure of the positions in them. features: shape_features (B, K+1, 5)
    of these worlds. path: on a network, each UAV's place on its own path (then the
    corridor index is the position along that path); None on a route, whose corridor k is
    followed by k + 1.
    """
    b, n = corridor_index.shape
    num_corridors = features.shape[1] - 1
    if path is None:
        path = PathPosition(corridor_index, corridor_index + 1, corridor_index == 0,
                            corridor_index == num_corridors - 1)
    last = path.last
    table = features.reshape(-1, features.shape[-1])      # corridor k of world b: row b (K+1) + k
    rows = np.arange(b)[:, None] * (num_corridors + 1)
    nxt = np.where(last | (not cfg.lookahead), num_corridors, path.following)
    own = np.empty((b, n, SELF_DIM), dtype=np.float32)
    own[..., _S["position"]] = where.q * (1.0 / cfg.position_scale)
    own[..., _S["velocity"]] = (np.einsum("...ij,...j->...i", local.rotation, velocities)
                                * (1.0 / v_max))
    own[..., _KIND_SHAPE] = table.take(rows + path.corridor, axis=0)
    own[..., _FIRST] = path.first
    own[..., _LAST] = last
    own[..., _WALL] = where.wall / local.radius
    own[..., _REMAINING] = 1.0 - where.progress
    own[..., _NEXT_KIND_SHAPE] = table.take(rows + nxt, axis=0)
    return own


def no_tokens(b: int, n: int, cfg: ObservationConfig, extra: int = 0
              ) -> tuple[NDArray[np.float32], NDArray[np.int8]]:
    """All-padding tokens and mask for (b, n) UAVs: what UAVs see when none of them flies
    (`extra` slots wider than the budget: neighbor_tokens' room to reserve obstacles)."""
    k = cfg.max_neighbors + extra
    return (np.zeros((b, n, k, token_dim(cfg)), dtype=np.float32),
            np.zeros((b, n, k), dtype=np.int8))


@functools.lru_cache(maxsize=32)
def directed_pairs(b: int, n: int) -> tuple[NDArray[np.int64], ...]:
    """The B N(N-1) ordered UAV pairs of B worlds (observer i, other UAV j != i), grouped by
    observer, as rows of the (B N) UAVs of all worlds: the observer's row, the other's
    row and the other's index j in its world (read-only)."""
    observer, other = np.nonzero(np.arange(n)[:, None] != np.arange(n)[None, :])
    start = (np.arange(b) * n)[:, None]
    rows = ((start + observer).reshape(-1), (start + other).reshape(-1), other)
    for a in rows:
        a.flags.writeable = False
    return rows


class Others(NamedTuple):
    """Entities other than UAVs that UAVs observe: (B, M, 3) positions and velocities
    (world frame) and (M,) types (1 static, 2 mobile obstacle: the token's type flag)."""

    positions: FloatArray
    velocities: FloatArray
    types: NDArray[np.int64]


def neighbor_tokens(positions: FloatArray, velocities: FloatArray, flying: NDArray[np.bool_],
                    rotation: FloatArray, cfg: ObservationConfig, v_max: float,
                    others: Others | None = None, backend: str = "numpy"
                    ) -> tuple[NDArray[np.float32], NDArray[np.int8]]:
    """Tokens (B, N, K, token_dim) and mask (B, N, K) of what each flying UAV sees within the
    sensing radius, nearest first, in the observer's standard frame (`rotation`,
    (B, N, 3, 3)): the other flying UAVs and the `others` (obstacles), with type flags if
    cfg.token_types.

    The candidates of an observer are the other UAVs in index order, then the obstacles;
    the K nearest visible ones are kept, ties to the earlier candidate. The UAV pairs are
    selected first; only the observers that see an obstacle then merge the obstacles into
    their selection (`_merge_obstacles`), which gives the same tokens as selecting from
    all candidates at once. With cfg.obstacle_slots = s > 0 the merge is made s tokens
    wider and then cut to K by `_reserve_obstacles` (the s nearest seen obstacles kept).

    backend: "numpy" selects the UAV pairs from all of them (``_nearest_numpy``), "numba"
    makes the same tokens by the compiled kernels (``_tokens_numba``, in O(N))."""
    b, n, _ = positions.shape
    m = min(n - 1, cfg.max_neighbors)
    if backend == "numba":
        return _tokens_numba(positions, velocities, flying, rotation, cfg, v_max, others, m)
    # scaled first, so that differences and distances come out in token units
    state = np.concatenate([positions * (1.0 / cfg.sensing_radius), velocities * (1.0 / v_max)],
                           axis=-1).reshape(b * n, 6)
    near, mask, picked_dist2 = _nearest_numpy(state, flying, b, n, m)
    own_row = np.repeat(np.arange(b * n), m)
    picked = state.take(near, axis=0)
    picked -= state.take(own_row, axis=0)      # padding pairs the observer with itself: 0
    turned = np.matmul(picked.reshape(b, n, 2 * m, 3),
                       np.ascontiguousarray(np.swapaxes(rotation, -1, -2)))
    del picked                                     # freed before the tokens are allocated
    picked_dist2 = picked_dist2.reshape(b, n, m)
    obstacles = others is not None and others.positions.shape[1] > 0
    reserve = cfg.obstacle_slots if obstacles else 0
    tokens, full_mask = no_tokens(b, n, cfg, extra=reserve)
    tokens[:, :, :m, _MOTION] = turned.reshape(b, n, m, 6)
    tokens[:, :, :m, _DISTANCE] = np.sqrt(picked_dist2)
    full_mask[:, :, :m] = mask.reshape(b, n, m)
    if cfg.token_types:
        tokens[:, :, :m, _TYPE.start] = full_mask[:, :, :m]                 # UAV flag
    if obstacles:
        placed = _merge_obstacles(tokens, full_mask, state.reshape(b, n, 6), flying, rotation,
                                  np.where(mask.reshape(b, n, m), picked_dist2, np.inf), others,
                                  cfg, v_max)
        if reserve:
            return _reserve_obstacles(tokens, full_mask, placed, reserve)
    return tokens, full_mask


def _nearest_numpy(state: FloatArray, flying: NDArray[np.bool_], b: int, n: int, m: int
                   ) -> tuple[NDArray[np.int64], NDArray[np.bool_], FloatArray]:
    """The m nearest flying UAVs of each flying observer within the sensing radius, from all
    pairs: (near (B N m,) rows of the neighbours, the observer's own row as padding; mask
    (B N m,); their squared distances, 0 for padding). state: (B N, 6) scaled."""
    c = n - 1                                      # UAV candidates per observer
    observer, other, other_uav = directed_pairs(b, n)
    # the squared distances of all pairs by coordinate (the 6-wide differences of all pairs
    # would be the largest temporaries of a step)
    gap = [x.take(other) - x.take(observer) for x in state[:, :3].T]      # j - i
    dist2 = (gap[0] * gap[0] + gap[1] * gap[1] + gap[2] * gap[2]).reshape(b, n, c)
    seen = (flying[:, :, None] & flying.take(other_uav, axis=1).reshape(b, n, c)
            & (dist2 < 1.0))
    order = np.argsort(np.where(seen, dist2, np.inf), axis=-1, kind="stable")[..., :m]
    pick = (order + (np.arange(b * n) * c).reshape(b, n, 1)).reshape(-1)
    mask = seen.take(pick)
    near = np.where(mask, other.take(pick), observer.take(pick))
    return near, mask, np.where(mask, dist2.take(pick), 0.0)


_NO_OTHERS = (np.zeros((1, 0, 3)), np.zeros((1, 0, 3)), np.zeros(0, dtype=np.int64))


def _tokens_numba(positions: FloatArray, velocities: FloatArray, flying: NDArray[np.bool_],
                  rotation: FloatArray, cfg: ObservationConfig, v_max: float,
                  others: Others | None, m: int
                  ) -> tuple[NDArray[np.float32], NDArray[np.int8]]:
    """neighbor_tokens by the compiled kernels (the same bits): kernels.pair_gaps (the
    neighbours by the cell list and their differences), numpy's matmul of them into the
    observers' frames, as neighbor_tokens makes it (BLAS's sums, which a compiled loop
    need not reproduce), then kernels.tokens (the tokens, the obstacles merged in and the
    obstacle slots reserved)."""
    from .kernels import pair_gaps, tokens
    b, n, _ = positions.shape
    inv_range, inv_speed = 1.0 / cfg.sensing_radius, 1.0 / v_max
    state, seen, dist2, picked = pair_gaps(positions, velocities, np.ascontiguousarray(flying),
                                           inv_range, inv_speed, b, n, m)
    turned = np.matmul(picked.reshape(b, n, 2 * m, 3),
                       np.ascontiguousarray(np.swapaxes(rotation, -1, -2)))
    obstacle = _NO_OTHERS if others is None else others
    return tokens(turned, seen, dist2, state, flying, rotation, *obstacle, inv_range, inv_speed,
                  cfg.max_neighbors, cfg.obstacle_slots, token_dim(cfg), cfg.token_types)


def _reserve_obstacles(tokens: NDArray[np.float32], full_mask: NDArray[np.int8],
                       placed: NDArray[np.int64], reserve: int
                       ) -> tuple[NDArray[np.float32], NDArray[np.int8]]:
    """Cut merged tokens (B, N, K + reserve, ...), nearest first, to K per observer: its
    first `reserve` obstacle tokens (`placed`: their flat slots) and the first K - (those)
    of the others, in their order. The merged tokens of an observer are its first slots,
    so one with at most K of them keeps them as they are: only the others are cut slot by
    slot."""
    b, n, wide, width = tokens.shape
    k, rows = wide - reserve, b * n
    out_tokens = np.ascontiguousarray(tokens[:, :, :k]).reshape(rows, k, width)
    out_mask = np.ascontiguousarray(full_mask[:, :, :k]).reshape(rows, k)
    over = full_mask.reshape(rows, wide)[:, k:].any(axis=1)     # more than K tokens
    seeing = np.flatnonzero(over)
    if len(seeing):
        placed = placed[over[placed // wide]]      # those of the observers to cut
        obstacle = np.zeros((len(seeing), wide), dtype=bool)
        obstacle[np.searchsorted(seeing, placed // wide), placed % wide] = True
        real = full_mask.reshape(rows, wide)[seeing] != 0
        kept = obstacle & (np.cumsum(obstacle, axis=1) <= reserve)
        rest = real & ~kept
        keep = kept | (rest & (np.cumsum(rest, axis=1)
                               <= k - kept.sum(axis=1, keepdims=True)))
        row, column = np.nonzero(keep)
        slot = np.cumsum(keep, axis=1)[row, column] - 1
        picked = tokens.reshape(rows, wide, width)[seeing]
        out_tokens[seeing] = 0.0
        out_mask[seeing] = 0
        out_tokens[seeing[row], slot] = picked[row, column]
        out_mask[seeing[row], slot] = 1
    return out_tokens.reshape(b, n, k, width), out_mask.reshape(b, n, k)


def _merge_obstacles(tokens: NDArray[np.float32], full_mask: NDArray[np.int8], state: FloatArray,
                     flying: NDArray[np.bool_], rotation: FloatArray, uav_key: FloatArray,
                     others: Others, cfg: ObservationConfig, v_max: float) -> NDArray[np.int64]:
    """Merge the obstacles within the sensing radius into the UAV tokens, in place.

    tokens, full_mask: the UAV tokens, nearest first, m = uav_key.shape[-1] of them per
    observer. state: (B, N, 6) the UAVs' scaled positions and velocities. uav_key: (B, N, m)
    the squared distances of those tokens (inf for padding).

    The result is what one stable sort of all of an observer's candidates by distance
    gives (the other UAVs, then the obstacles, in index order). A seen obstacle's merged
    slot is the number of its observer's UAV tokens no farther than it plus its rank among
    the observer's seen obstacles (by distance, then index); a UAV token moves back by the
    number of obstacles before it (those with at most its slot of UAV tokens before them).
    Tokens are made only for the seen obstacles with a slot below K (K = tokens.shape[2]);
    returns their flat slots (observer row x K + slot). The UAV-obstacle distances come
    from (N, M, B) arrays, worlds last (obstacles.squared_distances); the rest works on flat
    arrays (numpy's per-call cost dominates at these sizes).
    """
    b, n, m = uav_key.shape
    mo = others.positions.shape[1]
    k, width = tokens.shape[2:]
    rows = b * n
    # squared distances from the relative positions as the UAV pairs' (scaled first, then
    # j - i), by coordinate
    obstacle_positions = worlds_last(others.positions, 1.0 / cfg.sensing_radius)  # (3, M, B)
    dist2 = squared_distances(obstacle_positions, worlds_last(state[..., :3]))  # (N, M, B)
    seen = dist2 < 1.0
    seen &= flying.T[:, None]
    pair = np.flatnonzero(seen)                       # flat (observer, obstacle, world)
    if not len(pair):
        return pair
    d2 = np.take(dist2, pair)
    i, column = np.divmod(pair, mo * b)
    j, w = np.divmod(column, b)
    row = w * n + i                                   # the observer's row of B * N
    # UAV tokens no farther than each obstacle: those before it in the merged order
    uav_key_t = np.ascontiguousarray(uav_key.reshape(rows, m).T)          # (m, B * N)
    before = (np.take(uav_key_t, row, axis=1) <= d2).sum(axis=0)
    # and the observer's seen obstacles before it: nearer, or as near with a lower index
    # (the observer flies, and those it does not see are not nearer: dist2 >= 1 > d2)
    key = np.take(dist2, (pair - j * b) + (np.arange(mo) * b)[:, None])   # (M, P)
    slot = before + (key < d2).sum(axis=0)
    tie = key == d2                                   # itself, and exact ties
    if np.count_nonzero(tie) > len(pair):
        slot += (tie & (np.arange(mo)[:, None] < j)).sum(axis=0)
    # UAV token s moves back by its observer's obstacles with before <= s
    shift = np.bincount(before * rows + row, minlength=(m + 1) * rows)[:m * rows]
    shift = shift.reshape(m, rows)
    for s in range(1, m):                             # (m, B * N): a cumulative sum over s
        shift[s] += shift[s - 1]
    dest = shift + np.arange(m)[:, None]
    moves = np.flatnonzero((shift > 0) & (dest < k) & (uav_key_t < np.inf))
    s, r = np.divmod(moves, rows)
    flat_tokens = tokens.reshape(rows * k, width)
    flat_mask = full_mask.reshape(rows * k)
    at = r * k + np.take(dest, moves)
    flat_tokens[at] = np.take(flat_tokens, r * k + s, axis=0)
    flat_mask[at] = 1
    keep = slot < k
    if not keep.all():
        row, column, j, w, d2, slot = (row[keep], column[keep], j[keep], w[keep], d2[keep],
                                       slot[keep])
    # the obstacle tokens, made as the UAV pair tokens are, (width, P) first
    count = len(row)
    rel = np.empty((6, count))                        # scaled, minus the observer's state
    np.take(obstacle_positions.reshape(3, -1), column, axis=1, out=rel[:3])
    np.multiply(np.take(others.velocities.reshape(-1, 3), w * mo + j, axis=0).T, 1.0 / v_max,
                out=rel[3:])
    rel -= np.take(state.reshape(rows, 6), row, axis=0).T
    rel = rel.reshape(2, 3, count)                    # [position, velocity], axis, pair
    rot = np.take(rotation.reshape(rows, 9), row, axis=0).T                 # (9, P)
    token = np.zeros((width, count), dtype=np.float32)
    for a in range(3):                                # rotated = rotation @ relative
        token[_MOTION][a::3] = (rel[:, 0] * rot[3 * a] + rel[:, 1] * rot[3 * a + 1]
                                + rel[:, 2] * rot[3 * a + 2])
    token[_DISTANCE] = np.sqrt(d2)
    if cfg.token_types:
        token[_TYPE] = np.take(_TYPE_FLAGS, np.take(others.types, j), axis=0).T
    at = row * k + slot
    flat_tokens[at] = token.T
    flat_mask[at] = 1
    return at

