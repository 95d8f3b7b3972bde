"""Scene files: the XML with the corridor parameters, the mesh files, and reading them back.

The parameters are the ``<custom>`` elements ``uavs_body`` (text: the UAVs drawn as
``point`` spheres or as ``quadrotor`` s), ``corridor_k_type`` (text) and
``corridor_k_<field>`` (numerics, ``names.CORRIDOR_FIELDS``), written with full precision,
and, in a scene with obstacles, the numerics ``obstacle_j_home`` and ``obstacles_<field>``
(``scene.obstacles``: fixed static obstacles, settings of the mobile ones); a corridor
network's scene also holds its graph (``scene.network``: ``corridor_k_entry_disc``,
``corridor_k_exit_disc``, ``network_origins``, ``network_destinations``, ``network_path_q``)
and reads back as a ``networks.Network`` (``read_layout``, ``load_scene``).
Each mesh file's first line holds a hash of the parameters it was made from, so a mesh
left stale by an edit is detected on load, and its body must be the tube those parameters
make (a damaged mesh is refused too; obstacles have no meshes).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
from trimesh.exchange.obj import export_obj

from .. import names
from ..cli import absent
from ..config import BODIES, EnvConfig, PhysicsConfig
from ..geometry import Corridor, Cylinder, PartialTorus
from ..networks import Network
from ..routes import Route
from . import network as graph
from .mjcf import BODY_TEXT, build, corridor_fields, params_hash, stored_fields, tube_mesh
from .obstacles import PARAMS_COMMENT as OBSTACLES_COMMENT
from .obstacles import SceneObstacles, param_elements, parse_numbers
from .obstacles import read as read_obstacle_params

HASH_TAG = "# mjcorridor-params "
REGEN_HINT = "run `python -m mjcorridor.scene regen {path}`"
PARAMS_COMMENT = """
    Corridor parameters: the source of truth of this scene. After editing them run
      python -m mjcorridor.scene regen THIS_FILE
    to rebuild the meshes, discs and cameras (loading refuses stale meshes).
    cylinder: anchor = centre, direction = flow axis, radius, length.
    torus: anchor = centre of the ring, axis = its normal (the flow turns about it by the
      right-hand rule), begin / end = centres of the entry / exit discs
      (|begin - anchor| = |end - anchor| = R > radius), radius = tube radius.
    {discs}
    uavs_body: how the UAVs are drawn, point (spheres) or quadrotor (arms and rotors);
      regen keeps it (edit it and regen to switch).
  """
ROUTE_DISCS = ("Consecutive corridors must share their disc exactly (corridor k's exit = "
               "k+1's entry).")
NETWORK_DISCS = ("A corridor network: corridor_k_entry_disc / _exit_disc say which discs "
                 "each joins (below).")

def _mesh_dir(path: Path) -> Path:
    return path.with_name(f"{path.stem}_meshes")


def _write_params(custom: ET.Element, route: Route | Network, body: str,
                  obstacles: SceneObstacles | None = None) -> None:
    """The custom section in reading order, numbers in full precision (repr round-trips);
    a network's graph as integers."""
    network = route if isinstance(route, Network) else None
    for child in list(custom):
        custom.remove(child)
    custom.append(ET.Comment(PARAMS_COMMENT.format(
        discs=ROUTE_DISCS if network is None else NETWORK_DISCS)))
    if network is not None:
        custom.append(ET.Comment(graph.PARAMS_COMMENT))
    ET.SubElement(custom, "text", name=BODY_TEXT, data=body)
    for k, corridor in enumerate(route.corridors):
        kind, fields = stored_fields(corridor)
        ET.SubElement(custom, "text", name=names.corridor_field(k, "type"), data=kind)
        for field, text in fields.items():
            ET.SubElement(custom, "numeric", name=names.corridor_field(k, field), data=text)
        for name, values in graph.corridor_elements(network, k) if network is not None else ():
            ET.SubElement(custom, "numeric", name=name, data=" ".join(map(str, values)))
    for name, values in graph.graph_elements(network) if network is not None else ():
        ET.SubElement(custom, "numeric", name=name, data=" ".join(map(str, values)))
    if obstacles is not None:
        custom.append(ET.Comment(OBSTACLES_COMMENT))
        for name, values in param_elements(obstacles):
            ET.SubElement(custom, "numeric", name=name, data=" ".join(
                repr(x) if isinstance(x, int) else repr(float(x)) for x in values))


def save(route: Route | Network, num_uavs: int, path: str | Path,
         config: EnvConfig | None = None, obstacles: SceneObstacles | None = None) -> Path:
    """Write the scene XML of a route or a corridor network at `path` and its tube meshes
    to ``<stem>_meshes/`` beside it (a network: its graph too, ``scene.network``); with
    `obstacles` (scene.obstacles.SceneObstacles), their parameters and bodies too.
    The UAVs are drawn as ``config.physics.body`` says (spheres or quadrotors)."""
    path = Path(path)
    if path.suffix != ".xml" or path.is_dir():
        raise ValueError(f"a scene is saved to a .xml file, got {path}"
                         + (" (a directory)" if path.is_dir() else ""))
    config = config or EnvConfig()
    spec = build(route, num_uavs, config, obstacles)
    mesh_dir = _mesh_dir(path)
    mesh_dir.mkdir(parents=True, exist_ok=True)
    root = ET.fromstring(spec.to_xml())
    for k, corridor in enumerate(route.corridors):
        text = export_obj(tube_mesh(corridor), include_normals=True, include_color=False,
                          include_texture=False, digits=6, header=None)
        (mesh_dir / names.mesh_file(k)).write_text(
            f"{HASH_TAG}{params_hash(*stored_fields(corridor))} {names.corridor(k)}\n{text}")
        mesh = root.find(f"asset/mesh[@name='{names.corridor(k)}']")
        for attribute in ("vertex", "normal", "face"):
            mesh.attrib.pop(attribute, None)
        mesh.set("file", names.mesh_file(k))
        geom = root.find(f"worldbody/geom[@name='{names.corridor(k)}']")
        for attribute in ("pos", "quat"):  # the mesh is in world coordinates
            geom.attrib.pop(attribute, None)
    root.find("compiler").set("meshdir", mesh_dir.name)
    _write_params(root.find("custom"), route, config.physics.body, obstacles)
    ET.indent(root, space="  ")
    path.write_text(ET.tostring(root, encoding="unicode") + "\n")
    return path


# ------------------------------------------------------------------ reading


def _parse(path: Path) -> ET.Element:
    if not path.is_file():
        raise ValueError(f"scene file {path} {absent(path)}")
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as err:
        raise ValueError(f"{path}: not a valid XML file ({err})") from None


def _corridor(k: int, kind: str, values: dict[str, np.ndarray], uav_radius: float) -> Corridor:
    name = names.corridor(k)
    radius = float(values["radius"][0])
    if radius <= uav_radius:
        raise ValueError(f"{name}: field 'radius' = {radius:g} must exceed the UAV radius "
                         f"d_safe/2 = {uav_radius:g}")
    try:
        if kind == names.CYLINDER_TYPE:
            length = float(values["length"][0])
            if length <= 0:
                raise ValueError(f"field 'length' must be positive, got {length:g}")
            return Cylinder(values["anchor"], values["direction"], radius, length)
        major = float(np.linalg.norm(values["begin"] - values["anchor"]))
        if major <= radius:
            raise ValueError(f"field 'begin' is R = {major:g} from 'anchor', which must "
                             f"exceed field 'radius' r = {radius:g}")
        return PartialTorus(values["anchor"], values["axis"], values["begin"], values["end"],
                            radius)
    except ValueError as err:
        raise ValueError(f"{name}: {err}") from None


def _custom(root: ET.Element, tag: str) -> dict[str, str | None]:
    """The scene's <custom><tag name=... data=...> entries by name (ValueError for one
    without a name)."""
    entries = {}
    for i, e in enumerate(root.iterfind(f"custom/{tag}")):
        if e.get("name") is None:
            raise ValueError(f"custom {tag} element {i} has no name attribute")
        entries[e.get("name")] = e.get("data")
    return entries


def _corridors(root: ET.Element, uav_radius: float) -> list[Corridor]:
    texts, numerics = _custom(root, "text"), _custom(root, "numeric")
    indices = {int(m.group(1)) for n in (*texts, *numerics)
               if (m := re.fullmatch(rf"{names.CORRIDOR_PREFIX}(\d+)_\w+", n or ""))}
    if not indices:
        raise ValueError("no corridor parameters (custom text corridor_0_type, ...) found")
    corridors = []
    for k in range(max(indices) + 1):
        name, kind = names.corridor(k), texts.get(names.corridor_field(k, "type"))
        if kind is None:
            raise ValueError(f"{name}: field 'type' is missing "
                             f"(custom text {names.corridor_field(k, 'type')})")
        kind = kind.strip()
        if kind not in names.CORRIDOR_FIELDS:
            raise ValueError(f"{name}: field 'type' is {kind!r}, which is unknown "
                             f"(use {' or '.join(map(repr, names.CORRIDOR_FIELDS))})")
        fields = dict(names.CORRIDOR_FIELDS[kind])
        prefix = names.corridor_field(k, "")
        extra = sorted(n[len(prefix):] for n in numerics if n.startswith(prefix)
                       and n[len(prefix):] not in (*fields, *graph.GRAPH_FIELDS))
        if extra:
            raise ValueError(f"{name}: field '{extra[0]}' is unknown for a {kind} "
                             f"(fields: {', '.join(fields)}; in a network scene also "
                             f"{', '.join(graph.GRAPH_FIELDS)})")
        values = {}
        for field, size in fields.items():
            text = numerics.get(names.corridor_field(k, field))
            if text is None:
                raise ValueError(f"{name}: field '{field}' is missing "
                                 f"(custom numeric {names.corridor_field(k, field)})")
            values[field] = parse_numbers(name, field, text, size)
        corridors.append(_corridor(k, kind, values, uav_radius))
    return corridors


def _disc_hint(message: str, corridors: list[Corridor]) -> str:
    """Name the fields behind a disc mismatch reported by Route (``corridor_k: ...``)."""
    match = re.match(rf"{names.CORRIDOR_PREFIX}(\d+):", message)
    if match is None:
        return message
    k = int(match.group(1))
    if " radius " in message:
        return f"{message}; set field 'radius' of both to the same value"
    before, after = (corridor_fields(corridors[j])[0] for j in (k - 1, k))
    return (f"{message}; that disc is set by fields {graph.DISC_FIELDS[before][1]} of "
            f"{names.corridor(k - 1)} and {graph.DISC_FIELDS[after][0]} of "
            f"{names.corridor(k)}")


def _in_file(path: Path, err: ValueError) -> ValueError:
    message = str(err)
    return ValueError(message if message.startswith(str(path)) else f"{path}: {message}")


def read_layout(path: str | Path, config: EnvConfig | None = None) -> Route | Network:
    """What a scene's custom parameters hold, validated: a ``Route``, or a ``Network``
    where the scene has a graph (``scene.network``); meshes are not checked."""
    path = Path(path)
    uav_radius = (config or EnvConfig()).limits.d_safe / 2
    root = _parse(path)
    try:
        corridors = _corridors(root, uav_radius)
    except ValueError as err:
        raise _in_file(path, err) from None
    numerics = {e.get("name"): e.get("data") for e in root.iterfind("custom/numeric")}
    if graph.is_network(numerics):
        try:
            return graph.read(numerics, corridors)
        except ValueError as err:
            raise _in_file(path, err) from None
    try:
        return Route(tuple(corridors))
    except ValueError as err:
        raise ValueError(f"{path}: {_disc_hint(str(err), corridors)}") from None


def read_route(path: str | Path, config: EnvConfig | None = None) -> Route:
    """The route stored in a scene's custom parameters, validated; meshes are not checked.
    A network scene is refused (read it with read_layout or load_scene)."""
    layout = read_layout(path, config)
    if isinstance(layout, Network):
        raise ValueError(f"{path}: a corridor network scene ({len(layout.corridors)} "
                         f"corridors, {len(layout.paths)} paths), not a route: read it with "
                         "scene.read_layout or scene.load_scene")
    return layout


def stale_meshes(path: str | Path, route: Route | Network) -> list[str]:
    """One message per corridor whose mesh file is missing, made from other parameters, or
    damaged (not text, or not the tube of its corridor: ``mesh_damage``)."""
    path = Path(path)
    root = _parse(path)
    compiler = root.find("compiler")
    mesh_dir = path.parent / (compiler.get("meshdir", "") if compiler is not None else "")
    hint = REGEN_HINT.format(path=path)
    problems = []
    for k, corridor in enumerate(route.corridors):
        name = names.corridor(k)
        element = root.find(f"asset/mesh[@name='{name}']")
        if element is None or element.get("file") is None:
            problems.append(f"{path}: {name} has no mesh file: {hint}")
            continue
        mesh_path = mesh_dir / element.get("file")
        if not mesh_path.is_file():
            problems.append(f"{path}: mesh file {mesh_path} of {name} is missing: {hint}")
            continue
        try:
            text = mesh_path.read_bytes().decode("utf-8")
        except UnicodeDecodeError:
            problems.append(f"{path}: mesh file {mesh_path} of {name} is damaged (not a "
                            f"text OBJ file): {hint}")
            continue
        if text.split("\n", 1)[0].split()[2:3] != [_stored_hash(root, k, corridor)]:
            problems.append(f"{path}: mesh of {name} is stale (its parameters were edited "
                            f"after the mesh was made): {hint}")
        elif (why := mesh_damage(text, corridor)) is not None:
            problems.append(f"{path}: mesh file {mesh_path} of {name} is damaged ({why}): "
                            f"{hint}")
    return problems


def _canonical(token: str) -> str:
    """A number of the file as ``stored_fields`` writes it ("2" and "2.0" alike: decimal
    text to float rounds correctly on every CPU, and repr gives it back exactly)."""
    try:
        return repr(float(token))
    except ValueError:
        return token


def _stored_hash(root: ET.Element, k: int, corridor: Corridor) -> str:
    """params_hash of corridor k's parameters as the scene file holds them: their text,
    each number in its canonical spelling (``_canonical``)."""
    texts, numerics = _custom(root, "text"), _custom(root, "numeric")
    kind = (texts.get(names.corridor_field(k, "type")) or "").strip()
    fields = stored_fields(corridor)[1]
    return params_hash(kind, {f: " ".join(map(_canonical, (numerics.get(
        names.corridor_field(k, f)) or "").split())) for f in fields})


MESH_TOLERANCE = 1e-5
"""How far a stored vertex or normal may be from the tube's (the files keep 6 decimals)."""


def mesh_damage(text: str, corridor: Corridor) -> str | None:
    """Why the body of a mesh file's text (after its header line) is not the tube of
    `corridor` (``tube_mesh``), in a few words; None when it is: the same vertices and
    normals within MESH_TOLERANCE and the same triangles."""
    rows: dict[str, list] = {"v": [], "vn": [], "f": []}
    for number, line in enumerate(text.splitlines()[1:], start=2):
        tokens = line.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        if tokens[0] not in rows or len(tokens) != 4:
            return f"line {number} is not a vertex, normal or triangle"
        try:
            values = ([float(t) for t in tokens[1:]] if tokens[0] != "f" else
                      [int(i) for t in tokens[1:] for i in t.split("//")])
        except ValueError:
            return f"line {number} holds something other than numbers"
        if len(values) != (6 if tokens[0] == "f" else 3):
            return f"line {number} is not a vertex, normal or triangle"
        rows[tokens[0]].append(values)
    tube = tube_mesh(corridor)
    faces = np.repeat(tube.faces + 1, 2, axis=1)          # OBJ: "f v//vn ..." from 1
    checks = (("vertices", rows["v"], tube.vertices, MESH_TOLERANCE),
              ("normals", rows["vn"], tube.vertex_normals, MESH_TOLERANCE),
              ("triangles", rows["f"], faces, 0))
    for what, stored, expected, tolerance in checks:
        stored = np.asarray(stored, dtype=float)
        if stored.shape != expected.shape:
            return f"{len(stored)} {what}, the tube has {len(expected)}"
        if not np.allclose(stored, expected, rtol=0, atol=tolerance):
            return f"its {what} are not the tube's"
    return None


def _load_layout(path: str | Path, config: EnvConfig | None) -> Route | Network:
    layout = read_layout(path, config)
    problems = stale_meshes(path, layout)
    if problems:
        raise ValueError(problems[0])
    return layout


def load_route(path: str | Path, config: EnvConfig | None = None) -> Route:
    """The route of a scene file; refuses invalid parameters and stale meshes (ValueError),
    and a network scene (use load_scene)."""
    route = read_route(path, config)
    problems = stale_meshes(path, route)
    if problems:
        raise ValueError(problems[0])
    return route


def read_obstacles(path: str | Path, route: Route | Network | None = None
                   ) -> SceneObstacles | None:
    """The obstacles stored in a scene file (None if it has none), validated against its
    `route` or network (None: the file's own, read_layout); a bad edit raises a one-line
    ValueError naming the file, obstacle and field."""
    path = Path(path)
    if route is None:
        route = read_layout(path)
    numerics = {e.get("name"): e.get("data") for e in _parse(path).iterfind("custom/numeric")}
    try:
        return read_obstacle_params(numerics, route)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def load_scene(path: str | Path, config: EnvConfig | None = None
               ) -> tuple[Route | Network, SceneObstacles | None]:
    """What a scene file flies, a ``Route`` or, for a network scene, a ``Network`` (checked
    as load_route checks a route: parameters, graph, meshes), and its obstacles (as
    read_obstacles)."""
    layout = _load_layout(path, config)
    return layout, read_obstacles(path, layout)


def read_body(path: str | Path) -> str:
    """How a scene file draws its UAVs: its custom text uavs_body, a PhysicsConfig body
    ("point" if the file has none: scenes written before it existed); ValueError (one
    line) for an unknown one."""
    path = Path(path)
    texts = {e.get("name"): e.get("data") for e in _parse(path).iterfind("custom/text")}
    body = (texts.get(BODY_TEXT) or "point").strip()
    if body not in BODIES:
        raise ValueError(f"{path}: {BODY_TEXT} is {body!r}, which is unknown (use "
                         f"{' or '.join(map(repr, BODIES))})")
    return body


def scene_uavs(path: str | Path) -> int:
    """How many UAV bodies (``uav_i``) a scene file has."""
    pattern = re.compile(rf"{names.UAV_PREFIX}\d+")
    return sum(1 for b in _parse(Path(path)).iter("body") if pattern.fullmatch(b.get("name", "")))


def regen(path: str | Path, config: EnvConfig | None = None) -> Route | Network:
    """Rebuild a scene (XML and meshes) from its (edited) corridor and obstacle parameters,
    its network graph if it has one, and its UAV body (``read_body``: the file's, whatever
    config.physics says); everything is read and validated before anything is written.
    Returns the route or network."""
    route = read_layout(path, config)
    obstacles = read_obstacles(path, route)
    body = read_body(path)
    config = config or EnvConfig()
    if config.physics.body != body:
        config = replace(config, physics=PhysicsConfig(body=body))
    save(route, max(1, scene_uavs(path)), path, config, obstacles)
    return route
