"""Corridor networks in scene files: the graph stored next to the corridor parameters.

A network scene has, besides each corridor's ``corridor_k_type`` and ``corridor_k_<field>``,

- ``corridor_k_entry_disc`` and ``corridor_k_exit_disc`` (numerics, one integer each): the
  discs corridor k flows from and to (``Network.entry_disc[k]``, ``exit_disc[k]``);
- ``network_origins`` and ``network_destinations`` (numerics, disc numbers): where UAVs
  start and where they arrive; one left out takes the ``Network`` default (the discs no
  corridor ends at / starts at);
- ``network_path_q`` (numerics, corridor numbers in flight order), q = 0, 1, ... without
  gaps: the paths UAVs fly; with none, every path from an origin to a destination.

A scene with none of these elements is a route scene. The graph is read back through
``networks.Network``, whose one-line errors become the scene's, with the element and the
fields to change added (files.py adds the file).
"""

from __future__ import annotations

import math
import re

from .. import names
from ..geometry import Corridor, Cylinder
from ..networks import Network
from .obstacles import parse_numbers

ENTRY_DISC = "entry_disc"
EXIT_DISC = "exit_disc"
GRAPH_FIELDS = (ENTRY_DISC, EXIT_DISC)
"""Per corridor: the custom numerics ``corridor_k_<field>`` of a network scene's graph."""
NETWORK = "network"
"""The name of the graph's network-wide numerics (``network_<field>``) in messages."""
NETWORK_PREFIX = f"{NETWORK}_"
ORIGINS = "origins"
DESTINATIONS = "destinations"
PATH = "path"

DISC_FIELDS = {names.CYLINDER_TYPE: ("'anchor', 'direction', 'length'",) * 2,
               names.TORUS_TYPE: ("'begin', 'axis'", "'end', 'axis'")}
"""Per corridor type: the fields that place a corridor's (entry disc, exit disc)."""

PARAMS_COMMENT = """
    Network graph: corridor_k_entry_disc / corridor_k_exit_disc = the discs corridor k
    flows from and to (numbered 0.. without gaps). All corridors at one disc must meet
    there as consecutive corridors of a route do (same centre, normal and radius).
    network_origins / network_destinations = the disc numbers where UAVs start / arrive.
    network_path_q (q = 0, 1, ... without gaps) = one path UAVs fly: corridor numbers in
    flight order from an origin to a destination, each corridor starting at the disc the
    one before it ends at; every origin needs a path, every destination a path to it.
    Run regen after editing.
  """


def network_field(field: str) -> str:
    """Custom numeric ``network_<field>``: ``origins``, ``destinations`` or ``path_q``."""
    return f"{NETWORK_PREFIX}{field}"


def path_field(q: int) -> str:
    """The field of path q: its custom numeric is ``network_field(path_field(q))``."""
    return f"{PATH}_{q}"


def is_network(numerics: dict[str, str]) -> bool:
    """Whether a scene's custom numerics (name -> data) hold a network graph."""
    graph = re.compile(rf"{names.CORRIDOR_PREFIX}\d+_({'|'.join(GRAPH_FIELDS)})")
    return any((n or "").startswith(NETWORK_PREFIX) or graph.fullmatch(n or "")
               for n in numerics)


def corridor_elements(network: Network, k: int) -> list[tuple[str, list[int]]]:
    """(custom numeric name, [disc]) of corridor k's entry and exit disc."""
    return [(names.corridor_field(k, ENTRY_DISC), [network.entry_disc[k]]),
            (names.corridor_field(k, EXIT_DISC), [network.exit_disc[k]])]


def graph_elements(network: Network) -> list[tuple[str, list[int]]]:
    """(custom numeric name, integers) of a network's origins, destinations and paths, in
    reading order (``corridor_elements`` gives each corridor's discs)."""
    return ([(network_field(ORIGINS), list(network.origins)),
             (network_field(DESTINATIONS), list(network.destinations))]
            + [(network_field(path_field(q)), list(p.corridors))
               for q, p in enumerate(network.paths)])


def _integers(name: str, field: str, text: str, what: str, size: int | None = None
              ) -> tuple[int, ...]:
    """Integers >= 0 from the numeric of `field` of `name` (`size` of them, or >= 1)."""
    count = len(text.split()) if size is None else size
    if count == 0:
        raise ValueError(f"{name}: field '{field}' needs at least one number, got none")
    values = parse_numbers(name, field, text, count)
    for value in values:
        if value < 0 or value != math.floor(value):
            raise ValueError(f"{name}: field '{field}' holds {value:g}, which is not a "
                             f"{what} (an integer >= 0)")
    return tuple(int(v) for v in values)


def _graph_fields(numerics: dict[str, str], num_corridors: int
                  ) -> tuple[list[int], list[int], dict[str, tuple[int, ...]],
                             list[tuple[int, ...]]]:
    """(entry discs, exit discs, {origins/destinations given}, paths) as written."""
    discs: dict[str, list[int]] = {ENTRY_DISC: [], EXIT_DISC: []}
    for k in range(num_corridors):
        for field, out in discs.items():
            key = names.corridor_field(k, field)
            if key not in numerics:
                raise ValueError(f"{names.corridor(k)}: field '{field}' is missing (custom "
                                 f"numeric {key}: a network scene gives every corridor its "
                                 f"{ENTRY_DISC} and {EXIT_DISC})")
            out.append(_integers(names.corridor(k), field, numerics[key], "disc number", 1)[0])
    found = {n[len(NETWORK_PREFIX):]: t for n, t in numerics.items()
             if (n or "").startswith(NETWORK_PREFIX)}
    path_re = re.compile(rf"{PATH}_(\d+)")
    unknown = sorted(f for f in found if f not in (ORIGINS, DESTINATIONS)
                     and not path_re.fullmatch(f))
    if unknown:
        raise ValueError(f"{NETWORK}: field '{unknown[0]}' is unknown (fields: {ORIGINS}, "
                         f"{DESTINATIONS}, {path_field(0)}, {path_field(1)}, ...)")
    ends = {f: _integers(NETWORK, f, found[f], "disc number") for f in (ORIGINS, DESTINATIONS)
            if f in found}
    numbers = sorted(int(m.group(1)) for f in found if (m := path_re.fullmatch(f)))
    paths = []
    for q in range(numbers[-1] + 1 if numbers else 0):
        if path_field(q) not in found:
            raise ValueError(f"{NETWORK}: field '{path_field(q)}' is missing (custom numeric "
                             f"{network_field(path_field(q))}; paths are numbered from 0 "
                             "without gaps: renumber them)")
        paths.append(_integers(NETWORK, path_field(q), found[path_field(q)],
                               "corridor number"))
    return discs[ENTRY_DISC], discs[EXIT_DISC], ends, paths


def read(numerics: dict[str, str], corridors: list[Corridor]) -> Network:
    """The network of a scene's custom numerics (name -> data) and its `corridors` (read and
    checked one by one); a bad graph is a one-line ValueError naming the corridor or the
    network field and what to change."""
    entry, exit_, ends, paths = _graph_fields(numerics, len(corridors))
    try:
        return Network(tuple(corridors), tuple(entry), tuple(exit_),
                       ends.get(ORIGINS, ()), ends.get(DESTINATIONS, ()), tuple(paths))
    except ValueError as err:
        raise ValueError(_hint(str(err), corridors, entry, exit_, paths)) from None


def _type(corridor: Corridor) -> str:
    return names.CYLINDER_TYPE if isinstance(corridor, Cylinder) else names.TORUS_TYPE


def _hint(message: str, corridors: list[Corridor], entry: list[int], exit_: list[int],
          paths: list[tuple[int, ...]]) -> str:
    """A Network error with the scene element it is about and the fields to change."""
    if m := re.match(rf"{names.CORRIDOR_PREFIX}(\d+): (entry|exit) disc does not meet "
                     rf"disc_(\d+) of {names.CORRIDOR_PREFIX}(\d+)", message):
        k, side, d, j = int(m.group(1)), m.group(2), int(m.group(3)), int(m.group(4))
        other = "exit" if d in exit_ else "entry"
        fields = {s: DISC_FIELDS[_type(corridors[c])][s == "exit"]
                  for c, s in ((k, side), (j, other))}
        return (f"{message}; that disc is set by fields {fields[side]} of "
                f"{names.corridor(k)} and {fields[other]} of {names.corridor(j)}, or "
                f"{names.corridor_field(k, f'{side}_disc')} names the wrong disc")
    if re.match(rf"{names.CORRIDOR_PREFIX}\d+: radius ", message):
        return f"{message}; set field 'radius' of both to the same value"
    if m := re.match(r"path (\[[\d, ]*\])", message):
        seq = tuple(int(x) for x in re.findall(r"\d+", m.group(1)))
        q = paths.index(seq) if seq in paths else None
        return message if q is None else f"{network_field(path_field(q))}: {message}"
    if message.startswith("paths lists the same path twice"):
        q = next(q for q in range(len(paths)) if paths[q] in paths[:q])
        return (f"{network_field(path_field(paths.index(paths[q])))} and "
                f"{network_field(path_field(q))} are the same path {list(paths[q])}: "
                "delete one (and renumber)")
    if re.match(r"origin disc_\d+ has no path", message):
        return (f"{message}; add a {network_field(PATH)}_q from it, or remove it from "
                f"{network_field(ORIGINS)}" if paths else
                f"{message}; no corridors lead from it to a destination")
    if re.match(r"destination disc_\d+ is ", message):
        return (f"{message}; add a {network_field(PATH)}_q to it, or remove it from "
                f"{network_field(DESTINATIONS)}")
    if re.match(r"(origin|destination)s? ", message):
        field = ORIGINS if message.startswith("origin") else DESTINATIONS
        return f"{NETWORK}: field '{field}': {message}"
    if re.match(r"disc_\d+ is used by no corridor", message):
        return (f"{message}: renumber the corridors' fields '{ENTRY_DISC}' and "
                f"'{EXIT_DISC}'")
    return message


def describe(network: Network) -> list[str]:
    """Lines for ``check``: origins, destinations, merges and splits, then one per path."""
    def discs(numbers: tuple[int, ...]) -> str:
        return ", ".join(f"disc_{d}" for d in numbers) or "none"

    lines = [f"{NETWORK:<12} graph    origins {discs(network.origins)}; destinations "
             f"{discs(network.destinations)}; merges {discs(network.merge_discs)}; splits "
             f"{discs(network.split_discs)}"]
    for q, p in enumerate(network.paths):
        lines.append(f"{path_field(q):<12} path     "
                     f"disc_{network.origins[p.origin]} -> "
                     f"disc_{network.destinations[p.destination]}: corridors "
                     + " ".join(map(str, p.corridors)))
    return lines

