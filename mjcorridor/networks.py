"""Corridor networks: discs joined by one-way corridors, with merges and splits.

A network is a directed acyclic graph whose nodes are discs and whose edges are corridors
(the ``Cylinder`` and ``PartialTorus`` of ``geometry``): corridor k runs from disc
``entry_disc[k]`` to disc ``exit_disc[k]``. A disc where several corridors end is a merge,
one where several start is a split. Every corridor touching a disc meets it as a chain's
corridors meet (centre, normal along the flow and radius, within ``routes.DISC_TOLERANCE``),
so each path, a corridor sequence from an origin disc to a destination disc, is a
``Route``; a route is the one-path network (``Network.from_route``).

``network(name)`` gives a named layout (``LAYOUTS``), ``make_network`` draws a random one for
training, ``PackedNetworks`` holds the networks of B worlds as arrays (its corridor table is
a ``PackedRoutes``, so a chain packs to exactly what its route packs to) and
``assign_paths`` gives each UAV an origin, a destination and a path. ``CorridorBatch``
flies a fixed network (a Network or a layout name) or ``RandomNetworks`` drawn per episode
(docs/design.md section 13). numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .config import CorridorSampling
from .geometry import Corridor, Cylinder, FloatArray, PartialTorus, cross, frame_from_axis
from .routes import (
    DISC_TOLERANCE,
    PackedRoutes,
    Route,
    check_generator,
    frames_from_axes,
    make_route,
)


class Path(NamedTuple):
    """One way through a network. origin, destination: indices into ``Network.origins`` and
    ``Network.destinations``; corridors: the corridor numbers in flight order."""

    origin: int
    destination: int
    corridors: tuple[int, ...]


def _disc_numbers(values: Sequence[int], name: str) -> tuple[int, ...]:
    out = []
    for value in values:
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise ValueError(f"{name} holds {value!r}: disc numbers are integers >= 0")
        out.append(int(value))
    return tuple(out)


@dataclass(frozen=True, eq=False)
class Network:
    """Corridors between numbered discs.

    corridors: ``Cylinder`` / ``PartialTorus`` objects. entry_disc, exit_disc: per corridor,
    the disc it starts at and the disc it ends at; discs are numbered 0..D-1 and each is
    used by some corridor. origins, destinations: disc numbers; left empty, every disc that
    no corridor ends at is an origin and every disc that no corridor starts at is a
    destination. paths: corridor-number sequences (the ways UAVs fly); left empty, every
    path from an origin to a destination, by origin, then by corridor number. They are
    stored as ``Path`` tuples.
    Derived: disc_center, disc_normal (D, 3) and disc_radius (D,), each disc as the
    lowest-numbered corridor that ends at it has it (at an origin: that starts at it).
    Bad input is a one-line ValueError naming the corridor, disc or path.
    """

    corridors: tuple[Corridor, ...]
    entry_disc: tuple[int, ...]
    exit_disc: tuple[int, ...]
    origins: tuple[int, ...] = ()
    destinations: tuple[int, ...] = ()
    paths: tuple[Path, ...] = ()
    disc_center: FloatArray = field(init=False, repr=False)
    disc_normal: FloatArray = field(init=False, repr=False)
    disc_radius: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        corridors = tuple(self.corridors)
        if not corridors:
            raise ValueError("a network needs at least one corridor")
        for k, c in enumerate(corridors):
            if not isinstance(c, Cylinder | PartialTorus):
                raise ValueError(f"corridor_{k} is a {type(c).__name__}, not a Cylinder or "
                                 "PartialTorus")
        entry = _disc_numbers(self.entry_disc, "entry_disc")
        exit_ = _disc_numbers(self.exit_disc, "exit_disc")
        for name, discs in (("entry_disc", entry), ("exit_disc", exit_)):
            if len(discs) != len(corridors):
                raise ValueError(f"{name} has {len(discs)} disc numbers for {len(corridors)} "
                                 "corridors")
        for k, (a, b) in enumerate(zip(entry, exit_, strict=True)):
            if a == b:
                raise ValueError(f"corridor_{k} starts and ends at disc_{a}")
        num_discs, used = max(entry + exit_) + 1, set(entry + exit_)
        if len(used) < num_discs:   # (the first gap is below len(used): no range of a huge D)
            unused = next(d for d in range(num_discs) if d not in used)
            raise ValueError(f"disc_{unused} is used by no corridor (discs are numbered "
                             f"0..{num_discs - 1})")
        set_ = object.__setattr__
        set_(self, "corridors", corridors)
        set_(self, "entry_disc", entry)
        set_(self, "exit_disc", exit_)
        self._check_discs()
        self._check_acyclic()
        origins = (_disc_numbers(self.origins, "origins") if self.origins
                   else tuple(d for d in range(num_discs) if d not in exit_))
        destinations = (_disc_numbers(self.destinations, "destinations") if self.destinations
                        else tuple(d for d in range(num_discs) if d not in entry))
        self._check_ends(origins, entry, "origin", "starts")
        self._check_ends(destinations, exit_, "destination", "ends")
        set_(self, "origins", origins)
        set_(self, "destinations", destinations)
        paths = (tuple(self._path(p) for p in self.paths) if self.paths
                 else self._enumerate())
        if len(set(paths)) != len(paths):
            raise ValueError("paths lists the same path twice")
        for i, disc in enumerate(origins):
            if all(p.origin != i for p in paths):
                raise ValueError(f"origin disc_{disc} has no path to a destination")
        for i, disc in enumerate(destinations):
            if all(p.destination != i for p in paths):
                raise ValueError(f"destination disc_{disc} is " + (
                    "reached by none of the paths" if self.paths
                    else "unreachable from every origin"))
        set_(self, "paths", paths)

    @classmethod
    def from_route(cls, route: Route) -> Network:
        """The chain of `route` as a network: corridor k from disc k to disc k+1, one path."""
        k = len(route)
        return cls(route.corridors, tuple(range(k)), tuple(range(1, k + 1)))

    @property
    def num_discs(self) -> int:
        return len(self.disc_radius)

    @property
    def merge_discs(self) -> tuple[int, ...]:
        """Discs where two or more corridors end."""
        return tuple(d for d in range(self.num_discs) if self.exit_disc.count(d) > 1)

    @property
    def split_discs(self) -> tuple[int, ...]:
        """Discs where two or more corridors start."""
        return tuple(d for d in range(self.num_discs) if self.entry_disc.count(d) > 1)

    def route(self, path: int) -> Route:
        """The corridors of path `path` (an index into ``paths``) as a Route."""
        return Route(tuple(self.corridors[k] for k in self.paths[path].corridors))

    def paths_between(self, origin: int, destination: int) -> tuple[int, ...]:
        """Indices into ``paths`` of the paths from origins[origin] to
        destinations[destination]; ValueError if there is none."""
        for name, value, ends in (("origin", origin, self.origins),
                                  ("destination", destination, self.destinations)):
            if not 0 <= value < len(ends):
                raise ValueError(f"{name} {value!r} is not in 0..{len(ends) - 1}")
        found = tuple(i for i, p in enumerate(self.paths)
                      if p.origin == origin and p.destination == destination)
        if not found:
            raise ValueError(f"destination disc_{self.destinations[destination]} is unreachable "
                             f"from origin disc_{self.origins[origin]}")
        return found

    def _check_discs(self) -> None:
        num_discs = max(self.entry_disc + self.exit_disc) + 1
        owner: dict[int, tuple[int, str]] = {}
        for side, discs in (("exit", self.exit_disc), ("entry", self.entry_disc)):
            for k, d in enumerate(discs):
                owner.setdefault(d, (k, side))
        center, normal, radius = np.zeros((num_discs, 3)), np.zeros((num_discs, 3)), []
        for d in range(num_discs):
            k, side = owner[d]
            center[d] = getattr(self.corridors[k], f"{side}_center")
            normal[d] = getattr(self.corridors[k], f"{side}_normal")
            radius.append(self.corridors[k].radius)
        for side, discs in (("entry", self.entry_disc), ("exit", self.exit_disc)):
            for k, d in enumerate(discs):
                c, (j, _) = self.corridors[k], owner[d]
                gap = math.dist(getattr(c, f"{side}_center"), center[d])
                turn = math.dist(getattr(c, f"{side}_normal"), normal[d])
                if gap > DISC_TOLERANCE or turn > DISC_TOLERANCE:
                    raise ValueError(f"corridor_{k}: {side} disc does not meet disc_{d} of "
                                     f"corridor_{j} (centre gap {gap:.3g}, normal gap "
                                     f"{turn:.3g})")
                if abs(c.radius - radius[d]) > DISC_TOLERANCE:
                    raise ValueError(f"corridor_{k}: radius {c.radius:g} differs from "
                                     f"corridor_{j}'s {radius[d]:g} at disc_{d}")
        object.__setattr__(self, "disc_center", center)
        object.__setattr__(self, "disc_normal", normal)
        object.__setattr__(self, "disc_radius", np.array(radius))

    def _check_acyclic(self) -> None:
        """Kahn's order over the discs; a disc left over lies on or after a cycle."""
        pending = {d: self.exit_disc.count(d) for d in range(self.num_discs)}
        ready = [d for d, n in pending.items() if n == 0]
        while ready:
            d = ready.pop()
            for k in (k for k, a in enumerate(self.entry_disc) if a == d):
                pending[self.exit_disc[k]] -= 1
                if pending[self.exit_disc[k]] == 0:
                    ready.append(self.exit_disc[k])
        left = sorted(d for d, n in pending.items() if n > 0)
        if left:
            d = left[0]
            for _ in range(self.num_discs):   # walk back along corridors until on the cycle
                d = next(a for a, b in zip(self.entry_disc, self.exit_disc, strict=True)
                         if b == d and pending[a] > 0)
            raise ValueError(f"the corridors form a cycle through disc_{d}: a network is "
                             "one-way and acyclic")

    def _check_ends(self, discs: tuple[int, ...], used: tuple[int, ...], name: str,
                    verb: str) -> None:
        if len(set(discs)) != len(discs):
            raise ValueError(f"{name}s list a disc twice: {list(discs)}")
        for d in discs:
            if d not in used:
                raise ValueError(f"{name} disc_{d} {verb} no corridor")

    def _path(self, corridors: Sequence[int] | Path) -> Path:
        """A user's path, checked: corridor numbers, connected, origin to destination."""
        seq = tuple(corridors.corridors if isinstance(corridors, Path) else corridors)
        if not seq:
            raise ValueError("a path needs at least one corridor")
        for k in seq:
            if isinstance(k, bool) or not isinstance(k, int | np.integer) or not (
                    0 <= k < len(self.corridors)):
                raise ValueError(f"path {list(seq)}: {k!r} is not a corridor number in "
                                 f"0..{len(self.corridors) - 1}")
        seq = tuple(int(k) for k in seq)
        for a, b in zip(seq, seq[1:], strict=False):
            if self.entry_disc[b] != self.exit_disc[a]:
                raise ValueError(f"path {list(seq)} is not connected: corridor_{a} ends at "
                                 f"disc_{self.exit_disc[a]}, corridor_{b} starts at "
                                 f"disc_{self.entry_disc[b]}")
        start, end = self.entry_disc[seq[0]], self.exit_disc[seq[-1]]
        if start not in self.origins:
            raise ValueError(f"path {list(seq)} starts at disc_{start}, which is not an origin")
        if end not in self.destinations:
            raise ValueError(f"path {list(seq)} ends at disc_{end}, which is not a destination")
        return Path(self.origins.index(start), self.destinations.index(end), seq)

    def _enumerate(self) -> tuple[Path, ...]:
        out: list[Path] = []

        def walk(origin: int, disc: int, seq: tuple[int, ...]) -> None:
            if seq and disc in self.destinations:
                out.append(Path(origin, self.destinations.index(disc), seq))
            for k, a in enumerate(self.entry_disc):
                if a == disc:
                    walk(origin, self.exit_disc[k], seq + (k,))

        for i, disc in enumerate(self.origins):
            walk(i, disc, ())
        return tuple(out)


# ---------------------------------------------------------------- named layouts

_SAMPLING = CorridorSampling()
RADIUS = _SAMPLING.radius
"""Tube radius r of the layouts: the paper's 2."""
LANE = _SAMPLING.l_min + _SAMPLING.dl
"""Lane length of the layouts: the test-mode cylinder length, 20."""
MAJOR = 0.5 * (_SAMPLING.major_min + _SAMPLING.major_max)
"""Major radius R of the layouts' quarter tori: the middle of the sampled range, 7.5."""
HEIGHT = _SAMPLING.altitude
"""The layouts lie in the horizontal plane z = 12 (net-city also at UPPER above it),
flowing towards +x overall."""

_UP, _DOWN = (0.0, 0.0, 1.0), (0.0, 0.0, -1.0)


def _lane(entry: tuple[float, float], direction: tuple[float, float],
          z: float = HEIGHT) -> Cylinder:
    """A horizontal lane of length LANE from the disc centred at (x, y, z)."""
    (x, y), (dx, dy) = entry, direction
    return Cylinder((x + 0.5 * LANE * dx, y + 0.5 * LANE * dy, z), (dx, dy, 0.0),
                    RADIUS, LANE)


def _turn(anchor: tuple[float, float], axis: tuple[float, float, float],
          begin: tuple[float, float], end: tuple[float, float],
          z: float = HEIGHT) -> PartialTorus:
    """A horizontal quarter torus about the vertical `axis` (up: left turn, down: right)."""
    return PartialTorus((*anchor, z), axis, (*begin, z), (*end, z), RADIUS)


def _net_merge() -> Network:
    """Two lanes meet a trunk from either side (a T-shaped merge at the origin).

    North lane 0 from (-R, R+L) flowing -y to (-R, R); quarter torus 1 turning left onto +x,
    anchor (0, R), ending at the merge disc (0, 0). South lane 2 from (-R, -R-L) flowing +y;
    torus 3 turning right, anchor (0, -R), ending at (0, 0). Trunk 4 from (0, 0) to (L, 0).
    Discs: 0, 1 the origins (north, south), 2, 3 the turns, 4 the merge, 5 the destination.
    """
    r_, l_ = MAJOR, LANE
    return Network(
        (_lane((-r_, r_ + l_), (0.0, -1.0)), _turn((0.0, r_), _UP, (-r_, r_), (0.0, 0.0)),
         _lane((-r_, -r_ - l_), (0.0, 1.0)), _turn((0.0, -r_), _DOWN, (-r_, -r_), (0.0, 0.0)),
         _lane((0.0, 0.0), (1.0, 0.0))),
        entry_disc=(0, 2, 1, 3, 4), exit_disc=(2, 4, 3, 4, 5))


def _net_split() -> Network:
    """A trunk splits into a north and a south lane (the mirror image of net-merge).

    Trunk 0 from (-L, 0) to the split disc (0, 0); quarter torus 1 turning left onto +y,
    anchor (0, R), to (R, R), then lane 2 to (R, R+L); torus 3 turning right onto -y,
    anchor (0, -R), to (R, -R), then lane 4 to (R, -R-L).
    Discs: 0 the origin, 1 the split, 2, 3 the turns, 4, 5 the destinations (north, south).
    """
    r_, l_ = MAJOR, LANE
    return Network(
        (_lane((-l_, 0.0), (1.0, 0.0)), _turn((0.0, r_), _UP, (0.0, 0.0), (r_, r_)),
         _lane((r_, r_), (0.0, 1.0)), _turn((0.0, -r_), _DOWN, (0.0, 0.0), (r_, -r_)),
         _lane((r_, -r_), (0.0, -1.0))),
        entry_disc=(0, 1, 2, 1, 3), exit_disc=(1, 2, 4, 3, 5))


def _net_diamond() -> Network:
    """A trunk splits into two branches that merge again onto one trunk.

    Trunk 0 from (-L, 0) to the split disc (0, 0). North branch (corridors 1-5): quarter
    tori left (anchor (0, R)) and right (anchor (2R, R)) to (2R, 2R) flowing +x, a lane to
    (2R+L, 2R), quarter tori right (anchor (2R+L, R)) and left (anchor (4R+L, R)) down to
    the merge disc (4R+L, 0). South branch (6-10): its mirror image in y = 0. Trunk 11 from
    (4R+L, 0) to (4R+2L, 0). Discs: 0 the origin, 1 the split, 2-5 the north branch's,
    6-9 the south branch's, 10 the merge, 11 the destination.
    """
    corridors = [_lane((-LANE, 0.0), (1.0, 0.0)), *_diamond(0.0, HEIGHT),
                 _lane((4 * MAJOR + LANE, 0.0), (1.0, 0.0))]
    return Network(tuple(corridors), entry_disc=(0, 1, 2, 3, 4, 5, 1, 6, 7, 8, 9, 10),
                   exit_disc=(1, 2, 3, 4, 5, 10, 6, 7, 8, 9, 10, 11))


def _diamond(x: float, z: float) -> list[Corridor]:
    """net-diamond's two branches from the split disc (x, 0, z) to the merge disc
    (x + 4R + L, 0, z): the north one (five corridors), then its mirror image in y = 0."""
    r_, l_ = MAJOR, LANE
    out: list[Corridor] = []
    for s in (1.0, -1.0):            # north, then its mirror image
        left, right = (_UP, _DOWN) if s > 0 else (_DOWN, _UP)
        out += [_turn((x + 0.0, s * r_), left, (x + 0.0, 0.0), (x + r_, s * r_), z),
                _turn((x + 2 * r_, s * r_), right, (x + r_, s * r_), (x + 2 * r_, s * 2 * r_), z),
                _lane((x + 2 * r_, s * 2 * r_), (1.0, 0.0), z),
                _turn((x + 2 * r_ + l_, s * r_), right, (x + 2 * r_ + l_, s * 2 * r_),
                      (x + 3 * r_ + l_, s * r_), z),
                _turn((x + 4 * r_ + l_, s * r_), left, (x + 3 * r_ + l_, s * r_),
                      (x + 4 * r_ + l_, 0.0), z)]
    return out


def _ramp(begin: tuple[float, float, float], direction: tuple[float, float],
          rise: float) -> list[PartialTorus]:
    """Two quarter tori in the vertical plane of the horizontal `direction`: from the disc
    at `begin` (flow along it) up (`rise` +1) or down (-1) by 2R, flowing along it again
    2R further on; the flow is vertical at the disc between them."""
    d, up = np.array([*direction, 0.0]), np.array([0.0, 0.0, rise])
    side = cross(np.array(_UP), d)                   # horizontal, left of the flow
    axis = rise * side + 0.0                         # (+ 0.0: no -0 in a scene file)
    start = np.array(begin)
    middle = start + MAJOR * (d + up)
    return [PartialTorus(start + MAJOR * up, -axis + 0.0, start, middle, RADIUS),
            PartialTorus(middle + MAJOR * d, axis, middle, middle + MAJOR * (d + up), RADIUS)]


UPPER = HEIGHT + 2 * MAJOR
"""net-city's upper altitude layer, z = 27: one ramp (two quarter tori) above z = 12."""


def _net_city() -> Network:
    """A two-layer city: four origins merge in turn onto an upper trunk, which passes a
    diamond and splits to three destinations; 29 corridors, 12 origin-destination pairs
    with 21 paths (those through the diamond have two).

    The trunk flows +x along y = 0 on the upper layer z = U = 27 (Z = 12 below, U = Z + 2R):
    origin A's lane from (0, 0, U) to the merge disc M1 (20, 0, U); origin B's lane from
    (-15, 0, Z) to (5, 0, Z) and a ramp up into M1; a lane to M2 (40, 0, U), where origin C's
    lane, from (40-R, L+R, U) flowing -y, turns left onto the trunk; a lane to the split S1
    (60, 0, U), net-diamond's two branches (out by 2R = 15 either side) to the merge J
    (110, 0, U), a lane to M3 (130, 0, U), which origin D's lane from (95, 0, Z) to
    (115, 0, Z) and a ramp up also reach; a lane to the split S2 (150, 0, U). From S2:
    destination 1 a lane on to (170, 0, U), destination 2 a ramp down and a lane from
    (165, 0, Z) to (185, 0, Z), destination 3 a right turn onto -y and a lane from
    (150+R, -R, U) to (150+R, -R-L, U). So B's paths cross three merges in sequence. Discs
    are numbered in order of first use by the corridors (entry before exit).
    """
    r_, l_, z, u = MAJOR, LANE, HEIGHT, UPPER
    east = (1.0, 0.0)
    corridors: list[Corridor] = [
        _lane((0.0, 0.0), east, u),                                        # A
        _lane((5.0 - l_, 0.0), east, z), *_ramp((5.0, 0.0, z), east, 1.0),  # B
        _lane((20.0, 0.0), east, u),
        _lane((40.0 - r_, r_ + l_), (0.0, -1.0), u),                       # C
        _turn((40.0, r_), _UP, (40.0 - r_, r_), (40.0, 0.0), u),
        _lane((40.0, 0.0), east, u),
        *_diamond(60.0, u),
        _lane((60.0 + 4 * r_ + l_, 0.0), east, u),
        _lane((115.0 - l_, 0.0), east, z), *_ramp((115.0, 0.0, z), east, 1.0),  # D
        _lane((130.0, 0.0), east, u),
        _lane((150.0, 0.0), east, u),                                      # to 1
        *_ramp((150.0, 0.0, u), east, -1.0), _lane((150.0 + 2 * r_, 0.0), east, z),  # to 2
        _turn((150.0, -r_), _DOWN, (150.0, 0.0), (150.0 + r_, -r_), u),     # to 3
        _lane((150.0 + r_, -r_), (0.0, -1.0), u)]
    return _numbered(corridors)


def _numbered(corridors: list[Corridor]) -> Network:
    """The network of `corridors` whose discs are where their ends meet: disc numbers in
    order of first use (each corridor's entry before its exit), ends matched by centre
    (rounded to 1e-9; Network checks the normals)."""
    discs: dict[tuple[float, ...], int] = {}

    def disc(center: FloatArray) -> int:
        return discs.setdefault(tuple(np.round(center, 9).tolist()), len(discs))

    ends = [(disc(c.entry_center), disc(c.exit_center)) for c in corridors]
    return Network(tuple(corridors), tuple(a for a, _ in ends), tuple(b for _, b in ends))


LAYOUTS = {"net-merge": _net_merge, "net-split": _net_split, "net-diamond": _net_diamond,
           "net-city": _net_city}
"""The named layouts' builders (r = 2, lanes of 20, quarter tori of R = 7.5, at z = 12, and
net-city's upper layer at z = 27); each docstring gives the geometry, with R = MAJOR and
L = LANE."""


def network(name: str) -> Network:
    """A new copy of the layout called `name`; ValueError listing the known names otherwise."""
    if name not in LAYOUTS:
        raise ValueError(f"unknown network layout {name!r}: use one of {', '.join(LAYOUTS)}")
    return LAYOUTS[name]()


# ---------------------------------------------------------------- random networks


def make_network(corridors: int, merges: int = 0, splits: int = 0, *,
                 rng: np.random.Generator, difficulty: float = 1.0, test: bool = False,
                 sampling: CorridorSampling | None = None) -> Network:
    """A random network of `corridors` corridors with `merges` merge and `splits` split discs.

    A trunk chain starts at disc 0 (drawn as ``make_route`` draws a route: random types,
    curriculum `difficulty`, `test` mode, `sampling`). Each junction is a distinct interior
    disc of the trunk: a merge gets a feeder chain from a new origin ending there, a split
    a branch chain from there to a new destination. The side corridor at a junction is a
    torus bending at least 90 degrees away from the trunk's torus there (any way beside a
    lane). The corridors beyond the minimum (a trunk of merges + splits + 1, one per side
    chain) are spread at random over the trunk and the side chains. So the network has
    1 + merges origins, 1 + splits destinations, at most (1 + merges) (1 + splits) paths of
    at most `corridors` corridors. With no junction it is make_route's route for the same
    rng. Valid by construction (discs shared to rounding); side chains are not kept clear
    of other corridors away from their junction.
    """
    for name, value, low in (("corridors", corridors, 1), ("merges", merges, 0),
                             ("splits", splits, 0)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
            raise ValueError(f"make_network {name} must be an integer >= {low}, got {value!r}")
    check_generator(rng, "make_network")
    junctions = int(merges + splits)
    if corridors < 2 * junctions + 1:
        raise ValueError(f"make_network corridors={corridors} is too few for {merges} merges "
                         f"and {splits} splits: it needs at least {2 * junctions + 1}")
    draw = {"rng": rng, "difficulty": difficulty, "test": test,
            "sampling": sampling or CorridorSampling()}
    if junctions == 0:
        return Network.from_route(make_route(int(corridors), **draw))
    sizes = 1 + rng.multinomial(corridors - 2 * junctions - 1, np.full(junctions + 1,
                                                                       1 / (junctions + 1)))
    trunk = make_route(int(sizes[0]) + junctions, **draw).corridors
    at = np.sort(rng.choice(np.arange(1, len(trunk)), size=junctions, replace=False))
    is_merge = rng.permutation(np.arange(junctions) < merges)
    out, entry, exit_ = list(trunk), list(range(len(trunk))), list(range(1, len(trunk) + 1))
    for disc, merge, size in zip(at.tolist(), is_merge.tolist(), sizes[1:].tolist(),
                                 strict=True):
        new = len(out) + 1     # the next free disc: trunk + 1, then one per side corridor
        if merge:
            beside = trunk[disc - 1]
            side = _side_chain(size, beside.exit_center, -beside.exit_normal, beside, draw)
            out += [_reversed(c) for c in reversed(side)]
            entry += list(range(new, new + size))
            exit_ += list(range(new + 1, new + size)) + [disc]
        else:
            beside = trunk[disc]
            out += _side_chain(size, beside.entry_center, beside.entry_normal, beside, draw)
            entry += [disc] + list(range(new, new + size - 1))
            exit_ += list(range(new, new + size))
    return Network(tuple(out), tuple(entry), tuple(exit_))


@dataclass(frozen=True)
class RandomNetworks:
    """A batch's route spec for random networks: every episode each world draws
    ``make_network(corridors, merges, splits)`` with the batch's difficulty and test flag
    (so every world has `corridors` corridors and 1 + merges origins)."""

    corridors: int
    merges: int = 0
    splits: int = 0

    def __post_init__(self) -> None:
        make_network(self.corridors, self.merges, self.splits,    # raises on bad counts
                     rng=np.random.default_rng(0))

    @property
    def num_origins(self) -> int:
        return 1 + self.merges


def graph_arrays(net: Network) -> dict[str, NDArray[np.int64]]:
    """The graph of `net` as int arrays (entry_disc, exit_disc, origins, destinations and
    paths padded with -1): with its corridor table, what ``from_graph_arrays`` rebuilds it
    from (a batch's saved state)."""
    paths = np.full((len(net.paths), max(len(p.corridors) for p in net.paths)), -1)
    for q, path in enumerate(net.paths):
        paths[q, :len(path.corridors)] = path.corridors
    return {"entry_disc": np.array(net.entry_disc), "exit_disc": np.array(net.exit_disc),
            "origins": np.array(net.origins), "destinations": np.array(net.destinations),
            "paths": paths}


def from_graph_arrays(packed: PackedRoutes, b: int, graph: dict) -> Network:
    """The network of world b of `packed` with the graph `graph_arrays` gave."""
    corridors = tuple(packed.corridor(b, k) for k in range(len(graph["entry_disc"])))
    return Network(corridors, tuple(graph["entry_disc"].tolist()),
                   tuple(graph["exit_disc"].tolist()), tuple(graph["origins"].tolist()),
                   tuple(graph["destinations"].tolist()),
                   tuple(tuple(k for k in row if k >= 0) for row in graph["paths"].tolist()))


def _side_chain(size: int, center: FloatArray, normal: FloatArray, beside: Corridor,
                draw: dict) -> list[Corridor]:
    """`size` corridors from the disc (center, normal), the first a torus bending away from
    `beside` (the trunk corridor leaving that disc, seen in this chain's flow)."""
    rng = draw["rng"]
    spec = "t" + "".join(rng.choice(["c", "t"], size=size - 1))
    drawn = make_route(spec, **draw).corridors
    first = drawn[0]
    if isinstance(beside, PartialTorus):
        u = (beside.anchor - center) / beside.major
        angle = rng.uniform(0.5 * np.pi, 1.5 * np.pi)
    else:
        u = frame_from_axis(normal)[0]
        angle = rng.uniform(0.0, 2.0 * np.pi)
    toward = np.cos(angle) * u + np.sin(angle) * cross(normal, u)
    src = (first.anchor - first.entry_center) / first.major
    rotation = _basis(normal, toward) @ _basis(first.entry_normal, src).T
    return [_moved(c, rotation, first.entry_center, center) for c in drawn]


def _basis(normal: FloatArray, toward: FloatArray) -> FloatArray:
    """Columns: normal, toward (perpendicular to it) and their cross product."""
    return np.stack([normal, toward, cross(normal, toward)], axis=1)


def _moved(c: Corridor, rotation: FloatArray, old: FloatArray, new: FloatArray) -> Corridor:
    """Corridor c moved rigidly by p -> new + rotation (p - old)."""
    def place(p: FloatArray) -> FloatArray:
        return new + rotation @ (p - old)

    if isinstance(c, PartialTorus):
        return PartialTorus(place(c.anchor), rotation @ c.axis, place(c.entry_center),
                            place(c.exit_center), c.radius)
    return Cylinder(place(c.anchor), rotation @ c.direction, c.radius, c.length)


def _reversed(c: Corridor) -> Corridor:
    """The same tube flown the other way."""
    if isinstance(c, PartialTorus):
        return PartialTorus(c.anchor, -c.axis, c.exit_center, c.entry_center, c.radius)
    return Cylinder(c.anchor, -c.direction, c.radius, c.length)


# ---------------------------------------------------------------- arrays for the batch


class Assignment(NamedTuple):
    """Per UAV (N,) int64: indices into Network.origins, .destinations and .paths."""

    origin: NDArray[np.int64]
    destination: NDArray[np.int64]
    path: NDArray[np.int64]


def assign_paths(network: Network, num_uavs: int, rng: np.random.Generator) -> Assignment:
    """An origin, a destination and a path for each of `num_uavs` UAVs, seeded by `rng`.

    Shared out evenly: UAV slot i takes origin i % O and, among that origin's paths, the
    next in turn, so origin counts differ by at most one (the first origins take the
    remainder) and so do the path counts of one origin; then the slots are dealt to the
    UAVs in random order. Draws from `rng` only where there is a choice: a network with one
    path (a chain) leaves `rng` untouched.
    """
    if not isinstance(network, Network):
        raise TypeError(f"assign_paths needs a Network (networks.network(name) for a layout), "
                        f"got {type(network).__name__}")
    check_generator(rng, "assign_paths")
    if isinstance(num_uavs, bool) or not isinstance(num_uavs, int | np.integer) or num_uavs < 1:
        raise ValueError(f"num_uavs must be a positive integer, got {num_uavs!r}")
    slot = np.arange(num_uavs)
    origin = slot % len(network.origins)
    by_origin = np.array(sorted(range(len(network.paths)),
                                key=lambda q: network.paths[q].origin), dtype=np.int64)
    counts = np.bincount([p.origin for p in network.paths], minlength=len(network.origins))
    first = np.cumsum(counts) - counts
    path = by_origin[first[origin] + (slot // len(network.origins)) % counts[origin]]
    if len(network.paths) > 1:
        order = rng.permutation(num_uavs)
        origin, path = origin[order], path[order]
    destination = np.array([p.destination for p in network.paths], dtype=np.int64)[path]
    return Assignment(origin.astype(np.int64), destination, path)


class UavPaths(NamedTuple):
    """Each UAV's path gathered from PackedNetworks: corridors (B, N, P), the rest (B, N)."""

    corridors: NDArray[np.int64]
    length: NDArray[np.int64]
    origin: NDArray[np.int64]
    destination: NDArray[np.int64]


class PackedNetworks:
    """Networks of B worlds as arrays, padded to C corridors, Q paths of up to P corridors
    and O origins.

    corridors: a PackedRoutes (B, C), the same table a route packs to; its entry_frame is
    the first origin's. paths (B, Q, P): corridor numbers, padded with C (the zero row of
    ``corridors.shape_table()``, the lookahead's 'no next corridor'). path_length,
    path_origin, path_destination (B, Q): padding rows 0, -1, -1. origin_center (B, O, 3)
    and origin_frame (B, O, 3, 3) (frames_from_axes of the origin disc's normal: where and
    how UAVs spawn). num_corridors, num_paths, num_origins (B,).
    """

    def __init__(self, num_worlds: int, num_corridors: int, max_paths: int,
                 max_path_length: int, max_origins: int):
        b, c, q, o = num_worlds, num_corridors, max_paths, max_origins
        self.corridors = PackedRoutes(b, c)
        self.paths = np.full((b, q, max_path_length), c, dtype=np.int64)
        self.path_length = np.zeros((b, q), dtype=np.int64)
        self.path_origin = np.full((b, q), -1, dtype=np.int64)
        self.path_destination = np.full((b, q), -1, dtype=np.int64)
        self.origin_center = np.zeros((b, o, 3))
        self.origin_frame = np.tile(np.eye(3), (b, o, 1, 1))
        self.num_corridors = np.zeros(b, dtype=np.int64)
        self.num_paths = np.zeros(b, dtype=np.int64)
        self.num_origins = np.zeros(b, dtype=np.int64)
        self._rows = np.arange(b)[:, None]

    @classmethod
    def of(cls, networks: Sequence[Network]) -> PackedNetworks:
        """World b holds networks[b]; the padding is the largest of each count."""
        packed = cls(len(networks), max(len(n.corridors) for n in networks),
                     max(len(n.paths) for n in networks),
                     max(len(p.corridors) for n in networks for p in n.paths),
                     max(len(n.origins) for n in networks))
        for b, net in enumerate(networks):
            packed.set_network(np.array([b]), net)
        return packed

    def set_network(self, worlds: NDArray[np.int64], network: Network) -> None:
        """Give every world in `worlds` the same network (ValueError if it does not fit)."""
        (_, q, p), o = self.paths.shape, self.origin_center.shape[1]
        c = self.corridors.num_corridors
        for what, need, room in (("corridors", len(network.corridors), c),
                                 ("paths", len(network.paths), q),
                                 ("corridors on a path", max(len(x.corridors)
                                                             for x in network.paths), p),
                                 ("origins", len(network.origins), o)):
            if need > room:
                raise ValueError(f"the network has {need} {what}, the packing holds {room}")
        worlds = np.asarray(worlds)
        self.corridors.copy_rows(PackedRoutes(len(worlds), c), np.arange(len(worlds)), worlds)
        for k, corridor in enumerate(network.corridors):
            self.corridors.set_corridor(worlds, k, corridor)
        self.paths[worlds], self.path_length[worlds] = c, 0
        self.path_origin[worlds], self.path_destination[worlds] = -1, -1
        for i, path in enumerate(network.paths):
            self.paths[worlds, i, :len(path.corridors)] = path.corridors
            self.path_length[worlds, i] = len(path.corridors)
            self.path_origin[worlds, i] = path.origin
            self.path_destination[worlds, i] = path.destination
        starts = [network.entry_disc.index(d) for d in network.origins]
        normals = np.array([network.corridors[k].entry_normal for k in starts])
        self.origin_center[worlds] = 0.0
        self.origin_frame[worlds] = np.eye(3)
        self.origin_center[worlds, :len(starts)] = [network.corridors[k].entry_center
                                                    for k in starts]
        self.origin_frame[worlds, :len(starts)] = frames_from_axes(normals)
        self.corridors.entry_frame[worlds] = self.origin_frame[worlds, 0]
        self.num_corridors[worlds] = len(network.corridors)
        self.num_paths[worlds] = len(network.paths)
        self.num_origins[worlds] = len(network.origins)

    def uav_paths(self, path_index: NDArray[np.int64]) -> UavPaths:
        """Gather path `path_index[w, i]` of world w for every UAV: the (B, N, P) corridor
        numbers the batch indexes its corridor table with, and lengths, origins and
        destinations (B, N)."""
        rows, idx = self._rows, path_index
        return UavPaths(self.paths[rows, idx], self.path_length[rows, idx],
                        self.path_origin[rows, idx], self.path_destination[rows, idx])
