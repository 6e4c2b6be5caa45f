"""Reader for the real SoundSpaces 1.0 data: the same envs on the recorded scenes.

:class:`SoundSpacesSource` is a :class:`~sb3_davnav.datasets.base.SceneSource` over a
folder in SoundSpaces' layout (``root`` below), for ``dataset`` ``"replica"`` (0.5 m grid,
44.1 kHz) or ``"mp3d"`` (1.0 m grid, 16 kHz)::

    metadata/<dataset>/<scene>/points.txt        idx x y z, tab separated, mesh frame (Z up)
    metadata/<dataset>/<scene>/graph.pkl         networkx.Graph, node = row of points.txt
    binaural_rirs/<dataset>/<scene>/<azimuth>/<receiver>_<source>.wav   2-channel RIRs
    scene_observations/<dataset>/<scene>.pkl     {(node, rotation): {"depth": metres, ...}}
    datasets/<dataset>/v1/<split>/<split>.json.gz    episodes (also datasets/audionav/...;
                                                     per-scene files in <split>/content/)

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

Safety. ``graph.pkl`` and the observation pickles are loaded with a restricted unpickler
(:func:`load_pickle_restricted`) that admits only networkx graph and view classes, numpy
arrays, dtypes and scalars, and builtin container and number types: a pickle naming any other
global (``os.system``, ``builtins.eval``, ...) is refused with a ValueError naming the file
and the global, before anything runs. networkx is needed for ``graph.pkl`` only and imported
when a scene is first read.

Missing data. A missing, empty or unreadable RIR file is heard as silence, zeros of shape
(2, sample_rate), as SoundSpaces does (the partial download lacks pairs no agent reaches);
this is logged once per scene and counted in :attr:`SoundSpacesScene.missing_rirs`. A missing
angle folder, a missing observation pickle (users render it themselves with SoundSpaces'
``cache_observations.py``) or a malformed file raises a ValueError naming the path.

Graph. Only the largest connected component of ``graph.pkl`` is kept (as for every Scene,
so that every node reaches every other; SoundSpaces' graphs may hold stray islands or other
floors); :attr:`SoundSpacesScene.soundspaces_index` maps our node numbers to rows of
``points.txt`` (the identity when the graph is connected). Edges must join grid neighbours
along the axes: each becomes the neighbour of its end node in the edge's heading.

Memory. A scene's depth images are held as float16 (N, 4, 128, 128), 128 KiB per node; the
source keeps at most ``max_cached_scenes`` scenes.
"""

from __future__ import annotations

import gzip
import importlib
import json
import logging
import math
import os
import pickle
import struct
import zlib
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from sb3_davnav.caching import LRUCache
from sb3_davnav.datasets.base import SceneSource
from sb3_davnav.datasets.episodes import Episode, load_episodes
from sb3_davnav.validation import is_int
from sb3_davnav.world.floorplan import FloorPlan, Room
from sb3_davnav.world.headings import GRID_STEPS, HEADINGS, heading_index
from sb3_davnav.world.scene import RIR_CACHE_MB_PER_SCENE, Scene

__all__ = [
    "DATASETS",
    "DatasetSpec",
    "SoundSpacesScene",
    "SoundSpacesSource",
    "load_pickle_restricted",
    "read_points",
    "rotation_for_heading",
    "heading_for_rotation",
    "rir_azimuth_for_heading",
    "mesh_to_habitat",
    "habitat_to_mesh",
]

logger = logging.getLogger(__name__)

DEPTH_RESOLUTION = 128
MAX_DEPTH = 10.0  # metres: depth is clipped here, then divided by it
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


def _dataset(dataset: str) -> DatasetSpec:
    if dataset not in DATASETS:
        raise ValueError(f"dataset must be one of {sorted(DATASETS)}, got {dataset!r}")
    return DATASETS[dataset]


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
    h = _dataset(dataset).mesh_height
    return np.stack([p[..., 0], p[..., 2] - h, -p[..., 1]], axis=-1)


def habitat_to_mesh(points: np.ndarray, dataset: str) -> np.ndarray:
    """Habitat points (..., 3) (Y up) to mesh points ``(x, -z, y + h)``."""
    p = np.asarray(points, dtype=np.float64)
    h = _dataset(dataset).mesh_height
    return np.stack([p[..., 0], -p[..., 2], p[..., 1] + h], axis=-1)


# ---------------------------------------------------------------------- safe pickles
_BUILTIN_TYPES = frozenset(
    {"object", "dict", "list", "tuple", "set", "frozenset", "int", "float", "complex", "bool",
     "str", "bytes", "bytearray", "slice", "range"}
)
_OTHER_GLOBALS = frozenset(
    {
        ("numpy", "ndarray"),
        ("numpy", "dtype"),
        ("numpy._core.multiarray", "_reconstruct"),
        ("numpy._core.multiarray", "scalar"),
        ("numpy._core.numeric", "_frombuffer"),
        # Python 2 style object pickles; the classes they build must pass this list too.
        ("copyreg", "_reconstructor"),
        # Protocol 2 pickles store bytes as latin-1 text plus this call.
        ("_codecs", "encode"),
    }
)
_NETWORKX_MODULES = frozenset(
    {
        "networkx.classes.graph",
        "networkx.classes.digraph",
        "networkx.classes.multigraph",
        "networkx.classes.multidigraph",
        # Graph pickles of networkx 2.x and 3.x carry their cached node/edge/adjacency views.
        "networkx.classes.reportviews",
        "networkx.classes.coreviews",
    }
)


class _ForbiddenGlobal(pickle.UnpicklingError):
    def __init__(self, qualified: str) -> None:
        super().__init__(qualified)
        self.qualified = qualified


class _RestrictedUnpickler(pickle.Unpickler):
    """An unpickler that resolves only allowlisted globals; see :func:`load_pickle_restricted`."""

    def find_class(self, module: str, name: str) -> Any:
        module = {"__builtin__": "builtins", "copy_reg": "copyreg"}.get(module, module)
        if module.startswith("numpy.core."):  # numpy 1.x module paths, renamed in numpy 2
            module = "numpy._core." + module[len("numpy.core."):]
        if module == "builtins" and name in _BUILTIN_TYPES:
            return super().find_class(module, name)
        if (module, name) in _OTHER_GLOBALS:
            return super().find_class(module, name)
        if module in _NETWORKX_MODULES:
            try:
                obj = getattr(importlib.import_module(module), name)
            except ImportError as err:
                raise ImportError(
                    "reading SoundSpaces graph.pkl files needs networkx (pip install networkx)"
                ) from err
            except AttributeError:
                obj = None
            if isinstance(obj, type):  # classes only: their functions stay out
                return obj
        raise _ForbiddenGlobal(f"{module}.{name}")


def load_pickle_restricted(path: str | os.PathLike) -> Any:
    """Unpickle ``path`` admitting only networkx graph/view classes, numpy arrays, dtypes and
    scalars, and builtin container and number types; no other code can run.

    Raises:
        ValueError: naming the file when it is missing, not a pickle, or names any other
            global (the message names that global).
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            return _RestrictedUnpickler(f, encoding="latin1").load()
    except _ForbiddenGlobal as err:
        raise ValueError(
            f"{path}: refusing to unpickle: it names the global {err.qualified!r}, which is not a "
            "networkx graph class, a numpy array type or a builtin type (loading it could run "
            "arbitrary code)"
        ) from None
    except FileNotFoundError:
        raise ValueError(f"{path} does not exist") from None
    except (pickle.UnpicklingError, EOFError, OSError, AttributeError, TypeError, ValueError,
            IndexError, KeyError, MemoryError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not a readable pickle: {type(err).__name__}: {err}") from err


# ---------------------------------------------------------------------- metadata files
def read_points(path: str | os.PathLike) -> np.ndarray:
    """The mesh points of a ``points.txt`` (rows ``idx x y z``, whitespace separated), float64
    (N, 3). Node ``k`` is row ``k``; the idx column is not used (as in SoundSpaces).

    Raises:
        ValueError: naming the file (and line) when it is missing, empty or malformed.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ValueError(f"{path} does not exist") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not readable: {err}") from err
    rows = []
    for line_no, line in enumerate(text.splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) != 4:
            raise ValueError(
                f"{path} line {line_no}: expected 4 fields 'idx x y z', got {len(fields)}: {line!r}"
            )
        try:
            values = [float(v) for v in fields]
        except ValueError:
            raise ValueError(f"{path} line {line_no}: fields must be numbers, got {line!r}") from None
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"{path} line {line_no}: fields must be finite, got {line!r}")
        rows.append(values[1:])
    if not rows:
        raise ValueError(f"{path} holds no points")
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
        raise ValueError(f"{path} does not hold a networkx graph, got {type(graph).__name__}")
    try:
        node_data = list(graph.nodes(data=True))
        edges = list(graph.edges())
    except Exception as err:  # a networkx object in an unusable state
        raise ValueError(f"{path}: cannot read the graph's nodes and edges: {err}") from err
    nodes, points = [], {}
    for node, data in node_data:
        if not is_int(node) or not 0 <= node < num_points:
            raise ValueError(
                f"{path}: node {node!r} is not a row of points.txt (an integer in [0, {num_points - 1}])"
            )
        nodes.append(int(node))
        if isinstance(data, dict) and "point" in data:
            points[int(node)] = data["point"]
    if not nodes:
        raise ValueError(f"{path} holds no nodes")
    return np.array(sorted(nodes), dtype=np.int64), [(int(a), int(b)) for a, b in edges], points


@dataclass
class _SceneGraph:
    soundspaces_index: np.ndarray  # (N,) points.txt rows
    habitat_points: np.ndarray  # (N, 3)
    origin: np.ndarray  # (2,)
    cells: np.ndarray
    positions: np.ndarray
    neighbors: np.ndarray


def _lattice_axis(u: np.ndarray) -> tuple[float, np.ndarray]:
    """Sub-cell phase (grid units, in [-0.5, 0.5)) and cell indices of coordinates ``u``
    (grid units) lying near the centres ``phase + k + 0.5``."""
    angle = np.angle(np.exp(2j * np.pi * (u - 0.5)).mean()) / (2 * np.pi)
    phase = round(float(angle) * 1e6) / 1e6  # exact 0 for an exact half-grid lattice
    return phase, np.round(u - 0.5 - phase).astype(np.int64)


def _build_scene_graph(folder: Path, dataset: DatasetSpec) -> _SceneGraph:
    points_file, graph_file = folder / "points.txt", folder / "graph.pkl"
    mesh = read_points(points_file)
    habitat = mesh_to_habitat(mesh, dataset.name)
    plan = np.stack([habitat[:, 0], -habitat[:, 2]], axis=1)  # = the mesh's (x, y)
    nodes, edges, graph_points = _read_graph(graph_file, len(mesh))
    for node, point in graph_points.items():
        try:
            p = np.asarray(point, dtype=np.float64).reshape(3)
        except (TypeError, ValueError):
            raise ValueError(f"{graph_file}: node {node} has a malformed 'point' {point!r}") from None
        if np.hypot(p[0] - habitat[node, 0], p[2] - habitat[node, 2]) > _GRAPH_POINT_TOLERANCE:
            raise ValueError(
                f"{graph_file}: node {node} 'point' {p.tolist()} disagrees with row {node} of "
                f"{points_file} (Habitat {habitat[node].tolist()})"
            )

    # Largest connected component, in points.txt order.
    g = dataset.grid_size
    local = -np.ones(len(mesh), dtype=np.int64)
    local[nodes] = np.arange(len(nodes))
    pairs = []
    for a, b in edges:
        if a == b:
            continue
        if local[a] < 0 or local[b] < 0:
            raise ValueError(f"{graph_file}: edge ({a}, {b}) names a node the graph does not hold")
        pairs.append((a, b))
    src = np.array([local[a] for a, _ in pairs], dtype=np.int64)
    dst = np.array([local[b] for _, b in pairs], dtype=np.int64)
    adj = csr_matrix((np.ones(len(pairs)), (src, dst)), shape=(len(nodes), len(nodes)))
    _, labels = connected_components(adj, directed=False)
    keep = nodes[labels == np.bincount(labels).argmax()]
    index_of = -np.ones(len(mesh), dtype=np.int64)
    index_of[keep] = np.arange(len(keep))

    # Grid cells of the plan frame (see the module docstring).
    xy = plan[keep]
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
        raise ValueError(
            f"{points_file}: row {int(keep[k])} at plan {xy[k].tolist()} is {stray[k]:.3f} m off the "
            f"{g} m grid of the other points (allowed {_LATTICE_TOLERANCE * g:.3f} m)"
        )
    seen: dict[tuple[int, int], int] = {}
    for k, cell in enumerate(map(tuple, cells.tolist())):
        if cell in seen:
            raise ValueError(
                f"{points_file}: rows {int(keep[seen[cell]])} and {int(keep[k])} of one connected "
                f"graph component fall on the same {g} m grid cell"
            )
        seen[cell] = k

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
            raise ValueError(
                f"{graph_file}: edge ({a}, {b}) is {length:.3f} m long at {angle:.1f} degrees; edges "
                f"must join {g} m grid neighbours along the axes"
            )
        for u, v, hu in ((ia, ib, h), (ib, ia, (h + 2) % 4)):
            if tuple(cells[v] - cells[u]) != GRID_STEPS[hu]:
                raise ValueError(f"{graph_file}: edge ({a}, {b}) does not join neighbouring grid cells")
            if neighbors[u, hu] not in (-1, v):
                raise ValueError(
                    f"{graph_file}: node {int(keep[u])} has two neighbours at heading {HEADINGS[hu]}"
                )
            neighbors[u, hu] = v
    return _SceneGraph(keep, habitat[keep], origin, cells, positions.astype(np.float64), neighbors)


def _footprint(cells: np.ndarray, grid: float) -> FloorPlan:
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


# ---------------------------------------------------------------------- scenes
class SoundSpacesScene(Scene):
    """One SoundSpaces scene: its navigation graph, rendered depth and recorded RIRs.

    A :class:`~sb3_davnav.world.scene.Scene` in every respect an env uses (graph, hops,
    depth, binaural audio and spectrograms); ``plan`` is only a footprint of the nodes
    (there is no floor plan of a scanned mesh, so nothing is simulated).

    Attributes (beyond Scene's):
        dataset: ``"replica"`` or ``"mp3d"``; scene_name: the scene's folder name.
        soundspaces_index: (N,) int64, the points.txt row (SoundSpaces node) of each node.
        habitat_points: (N, 3) float64 Habitat points of the nodes (m).
        origin: (2,) float64, the plan frame's origin in Habitat's ``(x, -z)`` (m).
        missing_rirs: how many RIR reads found no usable file (heard as silence).
    """

    def __init__(self, root: str | os.PathLike, dataset: str, scene_name: str, split: str = "none",
                 index: int = 0) -> None:
        spec = _dataset(dataset)
        self.root = Path(root)
        self.dataset = spec.name
        self.scene_name = str(scene_name)
        graph = _build_scene_graph(self.root / "metadata" / spec.name / self.scene_name, spec)
        super().__init__(
            _footprint(graph.cells, spec.grid_size),
            grid_size=spec.grid_size,
            sample_rate=spec.sample_rate,
            family=f"soundspaces-{spec.name}",
            split=split,
            index=index,
            positions=graph.positions,
            cells=graph.cells,
            neighbors=graph.neighbors,
        )
        self.name = f"{spec.name}/{self.scene_name}"
        self.soundspaces_index = graph.soundspaces_index
        self.habitat_points = graph.habitat_points
        self.origin = graph.origin
        self.missing_rirs = 0
        # Process-unique cache identity: two roots may hold scenes of the same name.
        self._cache_id = ("soundspaces", str(self.root.resolve()), spec.name, self.scene_name)
        self._depth: np.ndarray | None = None  # (N, 4, 128, 128) float16, depth / 10 m
        self._depth_present: np.ndarray | None = None  # (N, 4) bool
        self._angle_dirs_checked: set[int] = set()
        rir_bytes = 2 * spec.sample_rate * 4
        self._rirs = LRUCache(max(1, int(RIR_CACHE_MB_PER_SCENE * 1e6 // rir_bytes)))

    # ------------------------------------------------------------------ frames
    def habitat_to_plan(self, points: np.ndarray) -> np.ndarray:
        """Habitat points (..., 3) to plan coordinates (..., 2) of this scene (m)."""
        p = np.asarray(points, dtype=np.float64)
        return np.stack([p[..., 0] - self.origin[0], -p[..., 2] - self.origin[1]], axis=-1)

    def node_from_habitat(self, point: Sequence[float]) -> int:
        """The node nearest to a Habitat point (x, y, z) (m), in 3-D (floors stay apart)."""
        p = np.asarray(point, dtype=np.float64).reshape(3)
        return int(np.argmin(np.linalg.norm(self.habitat_points - p, axis=1)))

    # ------------------------------------------------------------------ vision
    @property
    def observation_file(self) -> Path:
        return self.root / "scene_observations" / self.dataset / f"{self.scene_name}.pkl"

    def _load_depth(self) -> None:
        path = self.observation_file
        if not path.is_file():
            raise ValueError(
                f"{path} does not exist: the depth images of {self.name} are rendered by the user "
                "(SoundSpaces' scripts/cache_observations.py) and expected there"
            )
        frames = load_pickle_restricted(path)
        if not isinstance(frames, dict):
            raise ValueError(
                f"{path} must hold a dict keyed by (node, rotation), got {type(frames).__name__}"
            )
        n = self.num_nodes
        local = {int(s): k for k, s in enumerate(self.soundspaces_index.tolist())}
        depth = np.zeros((n, 4, DEPTH_RESOLUTION, DEPTH_RESOLUTION), dtype=np.float16)
        present = np.zeros((n, 4), dtype=bool)
        for key, frame in frames.items():
            try:
                node, rotation = (int(v) for v in key)
                h = heading_index(heading_for_rotation(rotation))
            except (TypeError, ValueError):
                raise ValueError(
                    f"{path}: key {key!r} is not a (node, rotation) pair of integers"
                ) from None
            k = local.get(node)
            if k is None:
                continue  # a node outside the kept component
            image = frame.get("depth") if isinstance(frame, dict) else None
            if image is None:
                raise ValueError(f"{path}: entry {key!r} has no 'depth' image")
            image = np.asarray(image, dtype=np.float32)
            side = DEPTH_RESOLUTION
            if image.shape not in ((side, side), (side, side, 1)):
                raise ValueError(
                    f"{path}: depth of {key!r} has shape {image.shape}, expected "
                    f"({DEPTH_RESOLUTION}, {DEPTH_RESOLUTION}) metres"
                )
            metres = np.nan_to_num(image.reshape(side, side))
            depth[k, h] = np.clip(metres, 0.0, MAX_DEPTH) / MAX_DEPTH
            present[k, h] = True
        self._depth, self._depth_present = depth, present

    def depth(self, node: int, heading: float) -> np.ndarray:
        """The rendered depth image at ``node`` facing ``heading``: float32 (128, 128, 1) in
        [0, 1] (metres clipped to [0, 10], divided by 10). The scene's observation pickle is
        read on first use."""
        node, h = self._check_node(node), heading_index(heading)
        if self._depth is None:
            self._load_depth()
        assert self._depth is not None and self._depth_present is not None
        if not self._depth_present[node, h]:
            raise ValueError(
                f"{self.observation_file} has no depth for SoundSpaces node "
                f"{int(self.soundspaces_index[node])} at rotation {rotation_for_heading(HEADINGS[h])}"
            )
        return self._depth[node, h, :, :, None].astype(np.float32)

    # ------------------------------------------------------------------ hearing
    @property
    def hearing(self) -> Any:
        raise AttributeError(
            f"{self.name} is a recorded SoundSpaces scene: it hears through its RIR files "
            "(binaural_rir, hear_audio), there is no simulated BinauralHearing"
        )

    def rir_file(self, source_node: int, receiver_node: int, heading: float) -> Path:
        """The wav file of the RIR from ``source_node`` to ``receiver_node`` facing ``heading``."""
        s = int(self.soundspaces_index[self._check_node(source_node, "source_node")])
        r = int(self.soundspaces_index[self._check_node(receiver_node, "receiver_node")])
        angle = rir_azimuth_for_heading(heading)
        return self.root / "binaural_rirs" / self.dataset / self.scene_name / str(angle) / f"{r}_{s}.wav"

    def _read_rir(self, path: Path) -> np.ndarray | None:
        from scipy.io import wavfile

        try:
            rate, data = wavfile.read(path)
        except (OSError, ValueError, EOFError, struct.error):  # missing or unreadable: silence
            return None
        if data.size == 0:
            return None
        if rate != self.sample_rate:
            raise ValueError(
                f"{path} has sample rate {rate} Hz, expected {self.sample_rate} Hz ({self.dataset})"
            )
        if data.ndim != 2 or data.shape[1] != 2:
            raise ValueError(f"{path} must hold 2 channels (left, right), got shape {data.shape}")
        if data.dtype.kind == "i":
            data = data / float(-np.iinfo(data.dtype).min)
        elif data.dtype.kind == "u":
            data = (data - 128.0) / 128.0
        return np.ascontiguousarray(data.T, dtype=np.float32)

    def binaural_rir(self, source_node: int, receiver_node: int, heading: float) -> np.ndarray:
        """The recorded binaural RIR from ``source_node`` to a listener on ``receiver_node``
        facing ``heading``: float32 (2, n) at :attr:`sample_rate`, channel 0 = left ear;
        zeros (2, sample_rate) where the file is missing or unreadable."""
        path = self.rir_file(source_node, receiver_node, heading)
        angle = rir_azimuth_for_heading(heading)
        if angle not in self._angle_dirs_checked:
            if not path.parent.is_dir():
                raise ValueError(f"RIR angle folder {path.parent} does not exist ({self.name})")
            self._angle_dirs_checked.add(angle)
        key = (int(source_node), int(receiver_node), angle)
        rir = self._rirs.get(key)
        if rir is None:
            rir = self._read_rir(path)
            if rir is None:
                if self.missing_rirs == 0:
                    logger.warning(
                        "%s: RIR file %s is missing or unreadable; heard as silence (further "
                        "missing files of this scene are counted in missing_rirs, not logged)",
                        self.name, path,
                    )
                self.missing_rirs += 1
                rir = np.zeros((2, self.sample_rate), dtype=np.float32)
            rir.setflags(write=False)
            self._rirs.put(key, rir)
        return rir

    def hear_audio(
        self, sound_key: Hashable, clip: np.ndarray, source_node: int, receiver_node: int, heading: float
    ) -> np.ndarray:
        """``clip`` (samples at :attr:`sample_rate`) played on ``source_node`` as heard on
        ``receiver_node`` facing ``heading``: float32 (2, len(clip)), the full convolution
        with the recorded RIR, first len(clip) samples (as SoundSpaces)."""
        from scipy.signal import fftconvolve

        clip = np.asarray(clip, dtype=np.float64)
        if clip.ndim != 1 or len(clip) == 0:
            raise ValueError(f"clip must be a non-empty 1-D array of samples, got shape {clip.shape}")
        rir = self.binaural_rir(source_node, receiver_node, heading)
        out = fftconvolve(clip[None, :], rir.astype(np.float64), axes=1)[:, : len(clip)]
        return np.ascontiguousarray(out, dtype=np.float32)

    def __repr__(self) -> str:
        return (
            f"SoundSpacesScene({self.name!r}, nodes={self.num_nodes}, grid={self.grid_size} m, "
            f"rate={self.sample_rate} Hz, root={str(self.root)!r})"
        )


# ---------------------------------------------------------------------- the source
def _episodes_dir(root: Path, dataset: str) -> Path | None:
    for candidate in (root / "datasets" / dataset / "v1", root / "datasets" / "audionav" / dataset / "v1"):
        if candidate.is_dir():
            return candidate
    return None


def _read_json_gz(path: Path) -> dict:
    try:
        with gzip.open(path, "rt") as f:
            data = json.load(f)
    except (OSError, EOFError, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"episode file {path} is not gzipped JSON: {err}") from err
    if not isinstance(data, dict) or not isinstance(data.get("episodes"), list):
        raise ValueError(f"episode file {path} has no 'episodes' list")
    return data


class SoundSpacesSource(SceneSource):
    """The scenes of a SoundSpaces 1.0 folder (see the module docstring for the layout).

    Args:
        root: the folder holding ``metadata/``, ``binaural_rirs/``, ``scene_observations/``
            and ``datasets/``.
        dataset: ``"replica"`` (0.5 m, 44.1 kHz) or ``"mp3d"`` (1.0 m, 16 kHz).
        splits: ``{split: [scene names]}``; by default every ``datasets/<dataset>/v1/<split>/``
            folder with a ``<split>.json.gz`` is a split, holding the scenes its episodes (and
            ``content/<scene>.json.gz`` files) name. Scenes are indexed in sorted order.
        max_cached_scenes: scenes kept loaded (each holds its depth images).
    """

    def __init__(
        self,
        root: str | os.PathLike,
        dataset: str = "replica",
        splits: Mapping[str, Sequence[str]] | None = None,
        *,
        max_cached_scenes: int = 8,
    ) -> None:
        spec = _dataset(dataset)
        self.root = Path(root)
        if not self.root.is_dir():
            raise ValueError(
                f"root must be a SoundSpaces data folder, got {str(self.root)!r} (not a folder)"
            )
        self.dataset = spec.name
        self.name = f"soundspaces/{spec.name}"
        self.grid_size = spec.grid_size
        self.sample_rate = spec.sample_rate
        self.metadata_dir = self.root / "metadata" / spec.name
        if not self.metadata_dir.is_dir():
            raise ValueError(
                f"{self.metadata_dir} does not exist: no {spec.name} scene metadata under {self.root}"
            )
        if int(max_cached_scenes) < 1:
            raise ValueError(f"max_cached_scenes must be >= 1, got {max_cached_scenes!r}")
        self.max_cached_scenes = int(max_cached_scenes)
        self._splits = self._split_scenes(splits)
        for split, names in self._splits.items():
            for name in names:
                if not (self.metadata_dir / name).is_dir():
                    raise ValueError(
                        f"scene {name!r} of split {split!r} has no metadata folder "
                        f"{self.metadata_dir / name}"
                    )
        self._scenes = LRUCache(self.max_cached_scenes)

    def _split_scenes(self, splits: Mapping[str, Sequence[str]] | None) -> dict[str, list[str]]:
        if splits is not None:
            if not isinstance(splits, Mapping) or not splits:
                raise ValueError(
                    f"splits must be a non-empty dict {{split: [scene names]}}, got {splits!r}"
                )
            out = {}
            for split, names in splits.items():
                if isinstance(names, str) or not all(isinstance(n, str) and n for n in names):
                    raise ValueError(f"splits[{split!r}] must be a list of scene names, got {names!r}")
                out[str(split)] = sorted(set(names))
            return out
        folder = _episodes_dir(self.root, self.dataset)
        if folder is None:
            raise ValueError(
                f"no episode folder {self.root / 'datasets' / self.dataset / 'v1'} to tell the scenes "
                "of each split: pass splits={'train': [scene names], ...}"
            )
        known = {p.name for p in self.metadata_dir.iterdir() if p.is_dir()}
        out = {}
        for split_dir in sorted(p for p in folder.iterdir() if p.is_dir()):
            index_file = split_dir / f"{split_dir.name}.json.gz"
            if not index_file.is_file():
                continue
            names = {self._scene_name_of(str(ep.get("scene_id", "")), known, index_file)
                     for ep in _read_json_gz(index_file)["episodes"]}
            content = split_dir / "content"
            if content.is_dir():
                names |= {p.name[: -len(".json.gz")] for p in content.glob("*.json.gz")}
            out[split_dir.name] = sorted(names)
        if not out:
            raise ValueError(f"{folder} holds no <split>/<split>.json.gz: pass splits={{...}} explicitly")
        return out

    def _scene_name_of(
        self, scene_id: str, known: set[str] | None = None, where: Path | None = None
    ) -> str:
        """The scene folder name in an episode's ``scene_id`` ('replica/apartment_0/habitat/
        mesh_semantic.ply', 'mp3d/X/X.glb', 'replica/apartment_0', or 'apartment_0')."""
        if known is None:
            known = {n for names in self._splits.values() for n in names}
        parts = [p for p in scene_id.replace("\\", "/").split("/") if p]
        if self.dataset in parts[:-1]:
            candidate = parts[parts.index(self.dataset) + 1]
            if candidate in known:
                return candidate
        for part in parts:
            if part in known:
                return part
        stem = parts[-1].split(".")[0] if parts else ""
        if stem in known:
            return stem
        place = f" in {where}" if where is not None else ""
        raise ValueError(
            f"scene_id {scene_id!r}{place} names no {self.dataset} scene under {self.metadata_dir}"
        )

    # ------------------------------------------------------------------ SceneSource
    def splits(self) -> dict[str, int]:
        return {split: len(names) for split, names in self._splits.items()}

    def scene_names(self, split: str) -> list[str]:
        """The scene folder names of ``split``, in index order."""
        self.count(split)
        return list(self._splits[split])

    def scene(self, split: str, index: int) -> SoundSpacesScene:
        count = self.count(split)
        if not is_int(index) or not 0 <= int(index) < count:
            raise ValueError(
                f"index for {self.name}/{split} must be an integer in [0, {count - 1}], got {index!r}"
            )
        key = (split, int(index))
        scene = self._scenes.get(key)
        if scene is None:
            name = self._splits[split][int(index)]
            scene = SoundSpacesScene(self.root, self.dataset, name, split, int(index))
            self._scenes.put(key, scene)
        return scene

    def locate(self, scene_id: str) -> tuple[str, int]:
        name = self._scene_name_of(str(scene_id))
        for split, names in self._splits.items():
            if name in names:
                return split, names.index(name)
        raise ValueError(f"scene_id {scene_id!r} is not a scene of {self.name}")  # pragma: no cover

    # ------------------------------------------------------------------ episodes
    def episode_files(self, split: str) -> list[Path]:
        """The episode files of ``split``: ``<split>.json.gz`` and ``content/*.json.gz``."""
        self.count(split)
        folder = _episodes_dir(self.root, self.dataset)
        if folder is None:
            return []
        split_dir = folder / split
        files = [split_dir / f"{split}.json.gz"] if (split_dir / f"{split}.json.gz").is_file() else []
        if (split_dir / "content").is_dir():
            files += sorted((split_dir / "content").glob("*.json.gz"))
        return files

    def episodes(self, split: str, max_episodes: int | None = None) -> list[Episode]:
        """The episodes of ``split`` from its episode files, as :class:`Episode` objects for
        ``AudioGoalEnv(scenes=self, split=split, episodes=...)``.

        Positions are placed with :meth:`SoundSpacesScene.node_from_habitat`, headings with
        :func:`heading_for_rotation` (the quaternion's signed angle about +Y). Files written by
        this package (with an ``sb3_davnav`` record) are read exactly as written.
        """
        out: list[Episode] = []
        for path in self.episode_files(split):
            data = _read_json_gz(path)
            items = data["episodes"]
            if items and all("sb3_davnav" in item for item in items):
                out.extend(load_episodes(path, self))
            else:
                for i, item in enumerate(items):
                    out.append(self._episode_from_item(item, split, path, i, Episode))
            if max_episodes is not None and len(out) >= max_episodes:
                return out[:max_episodes]
        return out

    def _episode_from_item(
        self, item: dict, split: str, path: Path, i: int, episode_cls: type
    ) -> Episode:
        try:
            scene_id = str(item["scene_id"])
            start_position = np.asarray(item["start_position"], dtype=np.float64).reshape(3)
            goal_position = np.asarray(item["goals"][0]["position"], dtype=np.float64).reshape(3)
            _, qy, _, qw = (float(v) for v in item["start_rotation"])
            sound = os.path.splitext(str(item["info"]["sound"]))[0]
            episode_id = str(item["episode_id"])
        except (KeyError, TypeError, IndexError, ValueError) as err:
            raise ValueError(f"episode {i} of {path} is malformed: {type(err).__name__}: {err}") from err
        item_split, index = self.locate(scene_id)
        if item_split != split:
            raise ValueError(f"episode {i} of {path}: scene {scene_id!r} belongs to split {item_split!r}")
        scene = self.scene(split, index)
        rotation = math.degrees(2.0 * math.atan2(qy, qw))  # the signed angle about +Y
        return episode_cls(
            episode_id=int(episode_id) if episode_id.isdigit() else zlib.crc32(episode_id.encode()),
            scene_index=index,
            start_node=scene.node_from_habitat(start_position),
            start_heading=heading_for_rotation(round(rotation / 90.0) * 90.0),
            source_node=scene.node_from_habitat(goal_position),
            sound=sound,
            dynamic=False,
            seed=zlib.crc32(f"{path.name}/{episode_id}".encode()),
            split=split,
        )

    def __getstate__(self) -> dict:
        # Subprocess vector envs pickle the source: send paths, not loaded scenes.
        state = dict(self.__dict__)
        state["_scenes"] = LRUCache(self.max_cached_scenes)
        return state

    def __repr__(self) -> str:
        sizes = ", ".join(f"{s} {n}" for s, n in self.splits().items())
        return f"SoundSpacesSource({str(self.root)!r}, {self.dataset!r}: {sizes})"
