"""The SoundSpaces 1.0 folder layout and its conventions: dataset grids, frames, headings,
and the readers of a scene's ``points.txt`` and ``graph.pkl`` into a grid graph.

A SoundSpaces data folder (``root``) holds, for ``dataset`` ``"replica"`` (0.5 m grid,
44.1 kHz) or ``"mp3d"`` (1.0 m grid, 16 kHz)::

    metadata/<dataset>/<scene>/points.txt        idx x y z, tab separated, mesh frame (Z up)
    metadata/<dataset>/<scene>/graph.pkl         networkx.Graph, node = row of points.txt
    binaural_rirs/<dataset>/<scene>/<azimuth>/<receiver>_<source>.wav   2-channel RIRs
    scene_observations/<dataset>/<scene>.pkl     {(node, rotation): {"depth": metres, ...}}
    datasets/audionav/<dataset>/v1/<split>/<split>.json.gz   episodes (per-scene files in
                                                 <split>/content/<scene>.json.gz; the older
                                                 datasets/<dataset>/v1/ of this package's
                                                 earlier exports is read too)

An episode's ``scene_id`` is ``<scene>/habitat/mesh_semantic.ply`` (Replica) or
``<scene>/<scene>.glb`` (MP3D), relative to SoundSpaces' ``scene_datasets/<dataset>``:
:func:`scene_id_for` writes it, and the reader takes the scene folder name out of any path
that holds it.

Frames. Mesh points ``(x, y, z)`` are Habitat points ``(x, z - h, -y)`` (``h`` = 1.5528907 m
for Replica, 1.5 m for MP3D). The plan frame of this package has x east, y north; it is
Habitat's ``(x, -z)``, i.e. the mesh's own ``(x, y)``, translated by :attr:`SoundSpacesScene.origin`
so that, as in every :class:`~sb3_davnav.world.scene.Scene`, node positions are the centres
``(cells + 0.5) * grid`` of non-negative grid cells. The translation is the sub-cell phase of
the points' lattice plus whole cells only where some cell index would be negative, so data
exported by :func:`sb3_davnav.datasets.export.export_soundspaces` reads back in the very
frame it was written from (origin 0). Use :meth:`SoundSpacesScene.habitat_to_plan` and
:meth:`SoundSpacesScene.node_from_habitat` to place Habitat positions; :meth:`SoundSpacesSource.episodes`
reads episode files that way.

Headings. Ours are degrees counter-clockwise from east. A Habitat agent at rotation 0 faces
-Z, and its rotation angle ``r`` turns it counter-clockwise about +Y (up): its forward
vector is ``R_y(r) (0, 0, -1) = (-sin r, 0, -cos r)``, which in the plan frame ``(x, -z)`` is
``(-sin r, cos r) = (cos(r + 90), sin(r + 90))``. Hence heading ``h = r + 90``: rotation 0
faces north (90). SoundSpaces' own forward rule agrees: it moves to the neighbour whose
direction ``atan2(dz, dx)`` equals ``270 - r``; in the plan that direction is
``-(270 - r) = r + 90``. The rendered observations are keyed by ``(node, r)``. The RIR
folders are *not* named by ``r``: SoundSpaces indexes them by the azimuth ``(-r) mod 360``,
clockwise from the mesh's +Y (north), so folder ``a = (90 - h) mod 360``:

==========  ========  ===================  ==============
heading h   facing    rotation r (obs key)  RIR folder a
==========  ========  ===================  ==============
0           east      270                  90
90          north     0                    0
180         west      90                   270
270         south     180                  180
==========  ========  ===================  ==============

Graph. Only the largest connected component of ``graph.pkl`` is kept (as for every Scene,
so that every node reaches every other; SoundSpaces' graphs may hold stray islands or other
floors); :attr:`SoundSpacesScene.soundspaces_index` maps our node numbers to rows of
``points.txt`` (the identity when the graph is connected). Edges must join grid neighbours
along the axes: each becomes the neighbour of its end node in the edge's heading.

Every reader here raises :class:`~sb3_davnav.common.errors.DataError` (a ValueError) naming the file
and, where it can, the line or node that is broken.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from sb3_davnav.common.errors import DataError
from sb3_davnav.common.validation import check_choice, is_int
from sb3_davnav.safety.unpickler import load_pickle_restricted
from sb3_davnav.world.floorplan import FloorPlan, Room
from sb3_davnav.world.headings import GRID_STEPS, HEADINGS, heading_index

__all__ = [
    "DATASETS",
    "DatasetSpec",
    "habitat_to_mesh",
    "heading_for_rotation",
    "mesh_to_habitat",
    "read_points",
    "rir_azimuth_for_heading",
    "rotation_for_heading",
    "scene_id_for",
]

# How far data may stray from an ideal grid before it is called broken.
_LATTICE_TOLERANCE = 0.1  # of the grid size, per axis
_EDGE_LENGTH_TOLERANCE = 0.1  # of the grid size
_EDGE_ANGLE_TOLERANCE = 1.0  # degrees
_GRAPH_POINT_TOLERANCE = 0.05  # metres, graph 'point' vs points.txt, horizontally


@dataclass(frozen=True)
class DatasetSpec:
    """Grid (m), audio rate (Hz) and ear height ``h`` (m, mesh z = Habitat y + h) of a dataset."""

    name: str
    grid_size: float
    sample_rate: int
    mesh_height: float


DATASETS: dict[str, DatasetSpec] = {
    "replica": DatasetSpec("replica", 0.5, 44100, 1.5528907),
    "mp3d": DatasetSpec("mp3d", 1.0, 16000, 1.5),
}


def dataset_spec(dataset: str) -> DatasetSpec:
    """The :class:`DatasetSpec` of ``"replica"`` or ``"mp3d"``."""
    return DATASETS[check_choice("dataset", dataset, sorted(DATASETS))]


# ---------------------------------------------------------------------- conventions
def rotation_for_heading(heading: float) -> int:
    """SoundSpaces' rotation angle (degrees about +Y from -Z; observation key, episode
    quaternion) of our ``heading`` (degrees counter-clockwise from east): ``h - 90``."""
    return (HEADINGS[heading_index(heading)] - 90) % 360


def heading_for_rotation(rotation: float) -> int:
    """Our heading of a SoundSpaces rotation angle: ``r + 90`` (inverse of :func:`rotation_for_heading`)."""
    return HEADINGS[heading_index(float(rotation) + 90.0)]


def rir_azimuth_for_heading(heading: float) -> int:
    """The RIR folder angle of a listener facing ``heading``: the azimuth clockwise from
    north, ``(90 - h) mod 360`` (= SoundSpaces' ``-rotation mod 360``)."""
    return (90 - HEADINGS[heading_index(heading)]) % 360


def mesh_to_habitat(points: np.ndarray, dataset: str) -> np.ndarray:
    """Mesh points (..., 3) (Z up, as in points.txt) to Habitat points ``(x, z - h, -y)``."""
    p = np.asarray(points, dtype=np.float64)
    h = dataset_spec(dataset).mesh_height
    return np.stack([p[..., 0], p[..., 2] - h, -p[..., 1]], axis=-1)


def habitat_to_mesh(points: np.ndarray, dataset: str) -> np.ndarray:
    """Habitat points (..., 3) (Y up) to mesh points ``(x, -z, y + h)``."""
    p = np.asarray(points, dtype=np.float64)
    h = dataset_spec(dataset).mesh_height
    return np.stack([p[..., 0], -p[..., 2], p[..., 1] + h], axis=-1)


# ---------------------------------------------------------------------- metadata files
def read_points(path: str | os.PathLike) -> np.ndarray:
    """The mesh points of a ``points.txt`` (rows ``idx x y z``, whitespace separated), float64
    (N, 3). Node ``k`` is row ``k``; the idx column is not used (as in SoundSpaces).

    :raises DataError: (a ValueError) naming the file (and line) when it is missing, empty
        or malformed.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise DataError(f"{path} does not exist") from None
    except (OSError, UnicodeDecodeError) as err:
        raise DataError(f"{path} is not readable: {err}") from err
    rows = []
    for line_no, line in enumerate(text.splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) != 4:
            raise DataError(
                f"{path} line {line_no}: expected 4 fields 'idx x y z', got {len(fields)}: {line!r}"
            )
        try:
            values = [float(v) for v in fields]
        except ValueError:
            raise DataError(f"{path} line {line_no}: fields must be numbers, got {line!r}") from None
        if not all(math.isfinite(v) for v in values):
            raise DataError(f"{path} line {line_no}: fields must be finite, got {line!r}")
        rows.append(values[1:])
    if not rows:
        raise DataError(f"{path} holds no points")
    return np.array(rows, dtype=np.float64)


def _read_graph(path: Path, num_points: int) -> tuple[np.ndarray, list[tuple[int, int]], dict[int, Any]]:
    """Nodes, edges and 'point' attributes of a graph.pkl whose nodes index points.txt rows."""
    try:
        import networkx  # noqa: F401  (the unpickler needs its classes)
    except ImportError as err:
        raise ImportError(
            f"reading {path} needs networkx, which is not installed (pip install networkx)"
        ) from err
    graph = load_pickle_restricted(path)
    if not all(hasattr(graph, a) for a in ("nodes", "edges")):
        raise DataError(f"{path} does not hold a networkx graph, got {type(graph).__name__}")
    try:
        node_data = list(graph.nodes(data=True))
        edges = list(graph.edges())
    except Exception as err:  # a networkx object in an unusable state
        raise DataError(f"{path}: cannot read the graph's nodes and edges: {err}") from err
    nodes, points = [], {}
    for node, data in node_data:
        if not is_int(node) or not 0 <= node < num_points:
            raise DataError(
                f"{path}: node {node!r} is not a row of points.txt (an integer in [0, {num_points - 1}])"
            )
        nodes.append(int(node))
        if isinstance(data, dict) and "point" in data:
            points[int(node)] = data["point"]
    if not nodes:
        raise DataError(f"{path} holds no nodes")
    return np.array(sorted(nodes), dtype=np.int64), [(int(a), int(b)) for a, b in edges], points


@dataclass
class _SceneGraph:
    soundspaces_index: np.ndarray  # (N,) points.txt rows
    habitat_points: np.ndarray  # (N, 3)
    origin: np.ndarray  # (2,)
    cells: np.ndarray
    positions: np.ndarray
    neighbors: np.ndarray
    # Every node of graph.pkl, the dropped ones included: where episode positions are placed.
    anchor_rows: np.ndarray  # (M,) points.txt rows
    anchor_points: np.ndarray  # (M, 3) Habitat points: graph.pkl's 'point', else points.txt's
    anchor_local: np.ndarray  # (M,) our node of each, -1 where the reader dropped it


def _lattice_axis(u: np.ndarray) -> tuple[float, np.ndarray]:
    """Sub-cell phase (grid units, in [-0.5, 0.5)) and cell indices of coordinates ``u``
    (grid units) lying near the centres ``phase + k + 0.5``."""
    angle = np.angle(np.exp(2j * np.pi * (u - 0.5)).mean()) / (2 * np.pi)
    phase = round(float(angle) * 1e6) / 1e6  # exact 0 for an exact half-grid lattice
    return phase, np.round(u - 0.5 - phase).astype(np.int64)


def _check_graph_points(graph_points: dict[int, Any], habitat: np.ndarray, graph_file: Path, points_file: Path) -> None:
    """Every 'point' of graph.pkl is well formed and on its points.txt row (in the floor plane)."""
    for node, point in graph_points.items():
        try:
            p = np.asarray(point, dtype=np.float64).reshape(3)
        except (TypeError, ValueError):
            raise DataError(f"{graph_file}: node {node} has a malformed 'point' {point!r}") from None
        if np.hypot(p[0] - habitat[node, 0], p[2] - habitat[node, 2]) > _GRAPH_POINT_TOLERANCE:
            raise DataError(
                f"{graph_file}: node {node} 'point' {p.tolist()} disagrees with row {node} of "
                f"{points_file} (Habitat {habitat[node].tolist()})"
            )


def _largest_component(
    nodes: np.ndarray, edges: list[tuple[int, int]], num_points: int, graph_file: Path
) -> tuple[list[tuple[int, int]], np.ndarray, np.ndarray]:
    """The graph's edges (no self-loops), the points.txt rows of its largest connected
    component in points.txt order, and each row's index among them (-1 outside)."""
    local = -np.ones(num_points, dtype=np.int64)
    local[nodes] = np.arange(len(nodes))
    pairs = []
    for a, b in edges:
        if a == b:
            continue
        if local[a] < 0 or local[b] < 0:
            raise DataError(f"{graph_file}: edge ({a}, {b}) names a node the graph does not hold")
        pairs.append((a, b))
    src = np.array([local[a] for a, _ in pairs], dtype=np.int64)
    dst = np.array([local[b] for _, b in pairs], dtype=np.int64)
    adj = csr_matrix((np.ones(len(pairs)), (src, dst)), shape=(len(nodes), len(nodes)))
    _, labels = connected_components(adj, directed=False)
    keep = nodes[labels == np.bincount(labels).argmax()]
    index_of = -np.ones(num_points, dtype=np.int64)
    index_of[keep] = np.arange(len(keep))
    return pairs, keep, index_of


def _grid_cells(
    xy: np.ndarray, g: float, keep: np.ndarray, points_file: Path
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The grid cells (see the module docstring) of the kept nodes' plan points ``xy``, the plan
    frame's origin and the cell centres; a point off the grid or two on one cell is refused."""
    phase_x, cx = _lattice_axis(xy[:, 0] / g)
    phase_y, cy = _lattice_axis(xy[:, 1] / g)
    cells = np.stack([cx, cy], axis=1)
    shift = np.minimum(cells.min(axis=0), 0)
    cells = cells - shift
    origin = (np.array([phase_x, phase_y]) + shift) * g
    positions = (cells + 0.5) * g
    stray = np.abs(xy - origin - positions).max(axis=1)
    if stray.max() > _LATTICE_TOLERANCE * g:
        k = int(np.argmax(stray))
        raise DataError(
            f"{points_file}: row {int(keep[k])} at plan {xy[k].tolist()} is {stray[k]:.3f} m off the "
            f"{g} m grid of the other points (allowed {_LATTICE_TOLERANCE * g:.3f} m)"
        )
    seen: dict[tuple[int, int], int] = {}
    for k, cell in enumerate(map(tuple, cells.tolist())):
        if cell in seen:
            raise DataError(
                f"{points_file}: rows {int(keep[seen[cell]])} and {int(keep[k])} of one connected "
                f"graph component fall on the same {g} m grid cell"
            )
        seen[cell] = k
    return cells, origin, positions


def _neighbour_table(
    pairs: list[tuple[int, int]], plan: np.ndarray, cells: np.ndarray, index_of: np.ndarray, keep: np.ndarray,
    g: float, graph_file: Path,
) -> np.ndarray:
    """(N, 4) neighbour of each kept node per heading index from the graph's edges, each checked
    to join grid neighbours along an axis; -1 where there is none."""
    neighbors = -np.ones((len(keep), 4), dtype=np.int64)
    for a, b in pairs:
        ia, ib = index_of[a], index_of[b]
        if ia < 0:
            continue  # an edge of another component (both ends are outside)
        d = plan[b] - plan[a]
        length = float(np.hypot(*d))
        angle = math.degrees(math.atan2(d[1], d[0])) % 360.0
        h = int(round(angle / 90.0)) % 4
        off = abs((angle - 90.0 * h + 180.0) % 360.0 - 180.0)
        if abs(length - g) > _EDGE_LENGTH_TOLERANCE * g or off > _EDGE_ANGLE_TOLERANCE:
            raise DataError(
                f"{graph_file}: edge ({a}, {b}) is {length:.3f} m long at {angle:.1f} degrees; edges "
                f"must join {g} m grid neighbours along the axes"
            )
        for u, v, hu in ((ia, ib, h), (ib, ia, (h + 2) % 4)):
            if tuple(cells[v] - cells[u]) != GRID_STEPS[hu]:
                raise DataError(f"{graph_file}: edge ({a}, {b}) does not join neighbouring grid cells")
            if neighbors[u, hu] not in (-1, v):
                raise DataError(
                    f"{graph_file}: node {int(keep[u])} has two neighbours at heading {HEADINGS[hu]}"
                )
            neighbors[u, hu] = v
    return neighbors


def build_scene_graph(folder: Path, dataset: DatasetSpec) -> _SceneGraph:
    """The navigation graph of a scene's metadata ``folder`` (points.txt and graph.pkl) on
    ``dataset``'s grid: its largest connected component, in points.txt order."""
    points_file, graph_file = folder / "points.txt", folder / "graph.pkl"
    mesh = read_points(points_file)
    habitat = mesh_to_habitat(mesh, dataset.name)
    plan = np.stack([habitat[:, 0], -habitat[:, 2]], axis=1)  # = the mesh's (x, y)
    nodes, edges, graph_points = _read_graph(graph_file, len(mesh))
    _check_graph_points(graph_points, habitat, graph_file, points_file)
    g = dataset.grid_size
    pairs, keep, index_of = _largest_component(nodes, edges, len(mesh), graph_file)
    cells, origin, positions = _grid_cells(plan[keep], g, keep, points_file)
    neighbors = _neighbour_table(pairs, plan, cells, index_of, keep, g, graph_file)
    anchors = habitat[nodes].copy()
    for k, node in enumerate(nodes.tolist()):
        if node in graph_points:
            anchors[k] = np.asarray(graph_points[node], dtype=np.float64).reshape(3)
    return _SceneGraph(
        keep, habitat[keep], origin, cells, positions.astype(np.float64), neighbors,
        anchor_rows=nodes, anchor_points=anchors, anchor_local=index_of[nodes],
    )


def footprint(cells: np.ndarray, grid: float) -> FloorPlan:
    """A stand-in floor plan: one 'room' per run of node cells along x, no walls or
    furniture. Real scenes are meshes; this carries the extent and a drawable footprint."""
    rooms = []
    for j in np.unique(cells[:, 1]).tolist():
        xs = np.sort(cells[cells[:, 1] == j, 0])
        breaks = np.flatnonzero(np.diff(xs) > 1)
        for a, b in zip(np.r_[xs[0], xs[breaks + 1]].tolist(), np.r_[xs[breaks], xs[-1]].tolist()):
            rooms.append(Room(a * grid, j * grid, (b + 1) * grid, (j + 1) * grid))
    return FloorPlan(
        rooms=tuple(rooms),
        walls=np.zeros((0, 4)),
        wall_rooms=np.zeros((0, 2), dtype=np.int64),
        doorways=(),
        furniture=(),
        ceiling_height=float("nan"),  # unknown: nothing here may depend on it
        width=float((cells[:, 0].max() + 1) * grid),
        length=float((cells[:, 1].max() + 1) * grid),
        meta={"footprint": True},
    )


# ---------------------------------------------------------------------- episode files
def episodes_dir(root: Path, dataset: str) -> Path | None:
    """The folder of a dataset's episode splits: SoundSpaces' ``datasets/audionav/<dataset>/v1``,
    else ``datasets/<dataset>/v1`` (earlier exports of this package); None when neither exists."""
    for candidate in (root / "datasets" / "audionav" / dataset / "v1", root / "datasets" / dataset / "v1"):
        if candidate.is_dir():
            return candidate
    return None


def scene_id_for(dataset: str, scene: str) -> str:
    """The ``scene_id`` SoundSpaces' episode files give a scene: ``<scene>/habitat/mesh_semantic.ply``
    for Replica, ``<scene>/<scene>.glb`` for MP3D (joined with ``scene_datasets/<dataset>`` on load)."""
    spec = dataset_spec(dataset)
    return f"{scene}/habitat/mesh_semantic.ply" if spec.name == "replica" else f"{scene}/{scene}.glb"
