"""The embedded scene families: procedural stand-ins for Replica and Matterport3D.

They mirror the thesis's datasets in scale and conventions, not in content: the homes are
generated (see :mod:`sb3_davnav.world.floorplan`), not scanned.

=============  ==============  ======  ===========  ===================
family         floor area      grid    audio rate   splits (scenes)
=============  ==============  ======  ===========  ===================
replica_like   10 - 140 m^2    0.5 m   44.1 kHz     train 9, val 4, test 5
mp3d_like      50 - 1500 m^2   1.0 m   16 kHz       train 59, val 10, test 12
=============  ==============  ======  ===========  ===================

A scene is addressed as ``(family, split, index)``. Built scenes are cached on disk under
:func:`cache_dir` (``SB3_DAVNAV_CACHE`` overrides it) as ``.npz`` files written atomically
(temporary file + rename) and carrying a checksum bound to the scene's address, seed and
generator version; a corrupt or partial file, another scene's, one that would decompress
past a cap, or one whose graph breaks its invariants (a crafted file with a recomputed
checksum) is detected and rebuilt, never used.
"""

from __future__ import annotations

import hashlib
import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sb3_davnav.common.caching import LRUCache, array_bytes
from sb3_davnav.common.errors import InputError
from sb3_davnav.common.files import atomic_open, zip_size_problem
from sb3_davnav.common.validation import check_choice, is_int
from sb3_davnav.datasets.base import SceneSource
from sb3_davnav.world.floorplan import (
    Doorway,
    FloorPlan,
    Furniture,
    PlanParameters,
    Room,
    generate_floorplan,
    largest_plan_side,
)
from sb3_davnav.world.scene import Scene

__all__ = [
    "FAMILIES",
    "SPLITS",
    "EmbeddedSceneSource",
    "SceneFamily",
    "cache_dir",
    "floorplan_from_arrays",
    "floorplan_to_arrays",
    "load_scene",
    "scene_count",
]

# Bump when the generator or the graph builder changes what a seed produces.
CACHE_VERSION = 1
SPLITS: tuple[str, ...] = ("train", "val", "test")


@dataclass(frozen=True)
class SceneFamily:
    """A family of generated homes with its grid, audio rate and scene splits."""

    name: str
    params: PlanParameters
    sample_rate: int
    splits: dict[str, int]
    stands_in_for: str

    @property
    def grid_size(self) -> float:
        return self.params.grid_size


#: The embedded scene families by name (``replica_like``, ``mp3d_like``): each one's plan
#: parameters, audio rate, scene splits and the dataset it stands in for.
FAMILIES: dict[str, SceneFamily] = {
    "replica_like": SceneFamily(
        name="replica_like",
        params=PlanParameters(
            grid_size=0.5,
            min_area=10.0,
            max_area=140.0,
            max_room_area=22.0,
            min_room_side=2.0,
            door_width=1.0,
            corridor_width=1.5,
            corridor_min_area=70.0,
            ceiling_range=(2.5, 2.8),
        ),
        sample_rate=44100,
        splits={"train": 9, "val": 4, "test": 5},
        stands_in_for="Replica (SoundSpaces 1.0)",
    ),
    "mp3d_like": SceneFamily(
        name="mp3d_like",
        params=PlanParameters(
            grid_size=1.0,
            min_area=50.0,
            max_area=1500.0,
            max_room_area=45.0,
            min_room_side=3.0,
            door_width=1.0,
            corridor_width=2.0,
            corridor_min_area=150.0,
            ceiling_range=(2.5, 3.2),
        ),
        sample_rate=16000,
        splits={"train": 59, "val": 10, "test": 12},
        stands_in_for="Matterport3D (SoundSpaces 1.0)",
    ),
}


def _family(family: str) -> SceneFamily:
    return FAMILIES[check_choice("family", family, sorted(FAMILIES))]


def scene_count(family: str, split: str) -> int:
    """How many scenes ``family`` has in ``split``."""
    fam = _family(family)
    return fam.splits[check_choice("split", split, list(fam.splits))]


def scene_seed(family: str, split: str, index: int) -> int:
    """The generator seed of a scene: a stable hash of its address."""
    digest = hashlib.sha256(f"sb3-davnav/{family}/{split}/{index}".encode()).digest()
    return int.from_bytes(digest[:4], "little")


def cache_dir() -> Path:
    """The on-disk cache folder: ``$SB3_DAVNAV_CACHE``, else ``$XDG_CACHE_HOME/sb3-davnav``,
    else ``~/.cache/sb3-davnav``."""
    env = os.environ.get("SB3_DAVNAV_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "sb3-davnav"


# ------------------------------------------------------------------ serialisation
def floorplan_to_arrays(plan: FloorPlan) -> dict[str, np.ndarray]:
    """A floor plan as plain arrays (for ``np.savez``); inverse of :func:`floorplan_from_arrays`."""
    return {
        "rooms": np.array([[r.x0, r.y0, r.x1, r.y1] for r in plan.rooms], dtype=np.float64),
        "room_kinds": np.array([r.kind for r in plan.rooms]),
        "walls": plan.walls.astype(np.float64),
        "wall_rooms": plan.wall_rooms.astype(np.int64),
        "doorways": plan.doorway_array(),
        "doorway_rooms": np.array([d.rooms for d in plan.doorways], dtype=np.int64).reshape(-1, 2),
        "furniture": plan.furniture_array(),
        "furniture_kinds": np.array([f.kind for f in plan.furniture] or [""])[: len(plan.furniture)],
        "scalars": np.array([plan.ceiling_height, plan.width, plan.length, plan.seed], dtype=np.float64),
    }


def floorplan_from_arrays(a: dict[str, np.ndarray]) -> FloorPlan:
    """Rebuild a :class:`FloorPlan` from :func:`floorplan_to_arrays`' output."""
    rooms = tuple(
        Room(*map(float, r), kind=str(k))  # type: ignore[misc, arg-type]
        for r, k in zip(a["rooms"], a["room_kinds"])
    )
    doors = tuple(
        Doorway(*map(float, d), rooms=(int(r[0]), int(r[1])))  # type: ignore[misc, arg-type]
        for d, r in zip(a["doorways"], a["doorway_rooms"])
    )
    furniture = tuple(
        Furniture(*map(float, f[:4]), height=float(f[4]), kind=str(k))  # type: ignore[misc, arg-type]
        for f, k in zip(a["furniture"], a["furniture_kinds"])
    )
    ceiling, width, length, seed = a["scalars"].tolist()
    return FloorPlan(
        rooms=rooms,
        walls=np.asarray(a["walls"], dtype=np.float64),
        wall_rooms=np.asarray(a["wall_rooms"], dtype=np.int64),
        doorways=doors,
        furniture=furniture,
        ceiling_height=float(ceiling),
        width=float(width),
        length=float(length),
        seed=int(seed),
    )


def _checksum(arrays: dict[str, np.ndarray], address: str = "") -> str:
    h = hashlib.sha256()
    h.update(address.encode())  # binds the file to what it caches (another scene's file fails)
    for key in sorted(arrays):
        value = np.ascontiguousarray(arrays[key])
        h.update(key.encode())
        h.update(str(value.dtype).encode())
        h.update(str(value.shape).encode())
        h.update(value.tobytes())
    return h.hexdigest()


# The most a cache file may decompress to (the largest mp3d_like scene holds about 1 MB).
MAX_CACHE_BYTES = 256 * 1024**2


def write_npz_atomic(path: Path, arrays: dict[str, np.ndarray], address: str = "") -> None:
    """Write ``arrays`` plus their checksum (bound to ``address``, what the file caches) to
    ``path`` atomically (temp file + rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = dict(arrays)
    payload["checksum"] = np.array(_checksum(arrays, address))
    buf = io.BytesIO()
    np.savez_compressed(buf, **payload)  # type: ignore[arg-type]
    with atomic_open(path, sync=True) as f:
        f.write(buf.getvalue())


def read_npz_checked(path: Path, address: str = "") -> dict[str, np.ndarray] | None:
    """The arrays of a cache file, or None when it is missing, partial, corrupt, larger than
    :data:`MAX_CACHE_BYTES` once decompressed (checked on the sizes its zip declares, before
    decompressing anything), or not the file of ``address``."""
    try:
        with np.load(path, allow_pickle=False) as data:
            if zip_size_problem(data.zip, MAX_CACHE_BYTES, MAX_CACHE_BYTES) is not None:
                return None
            arrays = {k: data[k] for k in data.files}
    except Exception:  # any read error (zlib.error, a bad CRC, a torn header...) means rebuild
        return None
    stored = arrays.pop("checksum", None)
    if stored is None or str(stored) != _checksum(arrays, address):
        return None
    return arrays


_SCENE_ARRAYS = (
    "rooms", "room_kinds", "walls", "wall_rooms", "doorways", "doorway_rooms", "furniture", "furniture_kinds",
    "scalars", "positions", "cells", "neighbors",
)


def _scene_address(family: str, split: str, index: int) -> str:
    """What a scene's cache file is bound to: the scene, its seed and the generator version."""
    return f"sb3_davnav scene {family}/{split}/{index} seed {scene_seed(family, split, index)} v{CACHE_VERSION}"


def _valid_graph(arrays: dict[str, np.ndarray], fam: SceneFamily, split: str, index: int) -> bool:
    """Whether a cache file's arrays hold a navigation graph of this scene: every array there
    with its shape and kind, the scene's seed, nodes on distinct cells inside the plan at
    their cells' centres, and neighbours that are in range, adjacent cells, and mutual (a
    crafted file with a recomputed checksum is still checked)."""
    if any(key not in arrays for key in _SCENE_ARRAYS):
        return False
    scalars, cells, positions, neighbors = (arrays[k] for k in ("scalars", "cells", "positions", "neighbors"))
    n = len(cells)
    shapes_ok = (
        scalars.shape == (4,) and scalars.dtype.kind == "f" and np.isfinite(scalars).all()
        and cells.ndim == 2 and cells.shape[1] == 2 and cells.dtype.kind == "i" and n >= 1
        and positions.shape == (n, 2) and positions.dtype.kind == "f"
        and neighbors.shape == (n, 4) and neighbors.dtype.kind == "i"
    )
    if not shapes_ok or int(scalars[3]) != scene_seed(fam.name, split, index):
        return False
    nx, ny = int(round(scalars[1] / fam.grid_size)), int(round(scalars[2] / fam.grid_size))
    if cells.min() < 0 or cells[:, 0].max() >= nx or cells[:, 1].max() >= ny:
        return False
    if len(np.unique(cells[:, 0] * ny + cells[:, 1])) != n:
        return False
    if not np.allclose(positions, (cells + 0.5) * fam.grid_size):
        return False
    if neighbors.min() < -1 or neighbors.max() >= n:
        return False
    from sb3_davnav.world.headings import GRID_STEPS

    for h, step in enumerate(GRID_STEPS):
        nodes = np.nonzero(neighbors[:, h] >= 0)[0]
        others = neighbors[nodes, h]
        if not (np.array_equal(cells[others] - cells[nodes], np.broadcast_to(step, (len(nodes), 2)))
                and np.array_equal(neighbors[others, (h + 2) % 4], nodes)):
            return False
    return True


# ------------------------------------------------------------------ scenes
_SCENES = LRUCache(64, group="scenes")


def _scene_path(family: str, split: str, index: int) -> Path:
    return cache_dir() / "scenes" / f"v{CACHE_VERSION}" / f"{family}-{split}-{index:03d}.npz"


def _build(family: SceneFamily, split: str, index: int) -> Scene:
    plan = generate_floorplan(family.params, scene_seed(family.name, split, index))
    return Scene(
        plan,
        grid_size=family.grid_size,
        sample_rate=family.sample_rate,
        family=family.name,
        split=split,
        index=index,
    )


def load_scene(family: str, split: str, index: int, *, use_cache: bool = True) -> Scene:
    """The embedded scene ``(family, split, index)``.

    :raises ValueError: for an unknown family or split, or an index out of range; the message
        names the allowed values.
    """
    fam = _family(family)
    count = scene_count(family, split)
    if not is_int(index) or not 0 <= int(index) < count:
        raise InputError(
            f"index for {family}/{split} must be an integer in [0, {count - 1}], got {index!r}"
        )
    index = int(index)
    key = (family, split, index)
    scene = _SCENES.get(key) if use_cache else None
    if scene is not None:
        return scene
    path = _scene_path(family, split, index)
    address = _scene_address(family, split, index)
    arrays = read_npz_checked(path, address) if use_cache else None
    scene = None
    if arrays is not None and _valid_graph(arrays, fam, split, index):
        scene = _scene_of_arrays(arrays, fam, split, index)
    if scene is None:
        scene = _build(fam, split, index)
        if use_cache:
            arrays = floorplan_to_arrays(scene.plan)
            arrays.update(positions=scene.positions, cells=scene.cells, neighbors=scene.neighbors)
            try:
                write_npz_atomic(path, arrays, address)
            except OSError:
                pass  # A read-only cache folder costs speed only, never correctness.
    if use_cache:
        # Its size with the all-pairs hops it computes on first use (N x N int32).
        _SCENES.put(key, scene, array_bytes(scene) + 4 * scene.num_nodes**2)
    return scene


def _scene_of_arrays(arrays: dict[str, np.ndarray], fam: SceneFamily, split: str, index: int) -> Scene | None:
    """The scene of a checked cache file's arrays; None when its plan cannot be rebuilt."""
    try:
        return Scene(
            floorplan_from_arrays(arrays),
            grid_size=fam.grid_size,
            sample_rate=fam.sample_rate,
            family=fam.name,
            split=split,
            index=index,
            positions=arrays["positions"],
            cells=arrays["cells"],
            neighbors=arrays["neighbors"],
        )
    except (KeyError, ValueError, TypeError, IndexError):  # a plan the arrays cannot give: rebuild
        return None


class EmbeddedSceneSource(SceneSource):
    """The generated scenes of one embedded family."""

    def __init__(self, family: str) -> None:
        fam = _family(family)
        self.name = fam.name
        self.grid_size = fam.grid_size
        self.sample_rate = fam.sample_rate
        self._family = fam

    def splits(self) -> dict[str, int]:
        return dict(self._family.splits)

    def scene(self, split: str, index: int) -> Scene:
        return load_scene(self.name, split, index)

    def largest_plan(self) -> tuple[float, float]:
        # The family's bound, without generating its scenes (either side may be the long one).
        side = largest_plan_side(self._family.params)
        return side, side

    def locate(self, scene_id: str) -> tuple[str, int]:
        parts = scene_id.split("/")
        if len(parts) == 3 and parts[0] == self.name and parts[1] in self._family.splits:
            index = int(parts[2])
            if 0 <= index < self._family.splits[parts[1]]:
                return parts[1], index
        raise ValueError(f"scene_id {scene_id!r} is not a scene of {self.name}")

    def __repr__(self) -> str:
        return f"EmbeddedSceneSource({self.name!r})"
