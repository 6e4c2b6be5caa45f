"""Reader for the real SoundSpaces 1.0 data: the same envs on the recorded scenes.

:class:`SoundSpacesSource` is a :class:`~sb3_davnav.datasets.base.SceneSource` over a
folder in SoundSpaces' layout, for ``dataset`` ``"replica"`` (0.5 m grid, 44.1 kHz) or
``"mp3d"`` (1.0 m grid, 16 kHz); each scene is a :class:`SoundSpacesScene`. The layout, its
frames and heading conventions and the graph reader are in
:mod:`sb3_davnav.datasets.soundspaces_layout`; ``graph.pkl`` and the observation pickles are
read with the restricted unpickler of :mod:`sb3_davnav.safety.unpickler`, so a malicious
pickle cannot run code. Their public names are importable from here too.

Missing data. A missing, empty or unreadable RIR file is heard as silence, zeros of shape
(2, sample_rate), as SoundSpaces does (the partial download lacks pairs no agent reaches);
this is logged once per scene and counted in :attr:`SoundSpacesScene.missing_rirs`. A missing
angle folder, a missing observation pickle (users render it themselves with SoundSpaces'
``cache_observations.py``) or a malformed file raises a DataError (a ValueError) naming the path.

Episodes. :meth:`SoundSpacesSource.episodes` reads a split's episode files as strictly as
SoundSpaces does:

* every start and goal position must lie within ``position_tolerance`` (default a tenth of the
  grid: 0.05 m Replica, 0.1 m MP3D) of a node of ``graph.pkl`` (SoundSpaces raises "Position
  misalignment" for any other); a position farther from every node, or on a node the reader
  drops (a second floor or an island outside the largest connected component), is refused
  with a DataError naming the file, the episode and the distance;
* the start rotation must be a turn about +Y by a multiple of 90 degrees;
* ``info.num_action`` becomes the episode's n* (:attr:`Episode.optimal_actions`), the number SNA
  divides by on this data, as in SoundSpaces. It is checked against the graph: the count of an
  episode whose ``num_action`` no shortest path on the graph gives (turns + forwards + STOP) and
  of one whose ``info.geodesic_distance`` is not the graph's (hops x grid) are reported once
  per split, in one warning (:attr:`SoundSpacesSource.episode_checks` keeps the counts), with
  the episodes whose ``num_action`` exceeds the least action count (SoundSpaces counts along
  one shortest path, not the one with fewest turns) and those without one (their n* is then the
  least action count).

A split's episodes are what ``AudioGoalEnv(scenes=source, split=..., episodes="fixed")``
replays on the task they hold (static sources for SoundSpaces' files;
:meth:`SoundSpacesSource.fixed_episodes`), on any split name (``test_telephone``,
``test_multiple_unheard``...).

Memory. A scene's depth images are held as float16 (N, 4, 128, 128), 128 KiB per node; the
source keeps at most ``max_cached_scenes`` scenes.
"""

from __future__ import annotations

import logging
import math
import os
import struct
import zlib
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sb3_davnav.common.caching import LRUCache
from sb3_davnav.common.errors import DataError
from sb3_davnav.common.validation import check_int, check_number, is_int
from sb3_davnav.datasets.base import SceneSource
from sb3_davnav.datasets.episodes import (
    Episode,
    EpisodeScenario,
    own_record,
    read_json_gz,
    read_num_action,
    shortest_path_action_range,
)
from sb3_davnav.datasets.soundspaces_layout import (
    DATASETS,
    DatasetSpec,
    build_scene_graph,
    dataset_spec,
    episodes_dir,
    footprint,
    habitat_to_mesh,
    heading_for_rotation,
    mesh_to_habitat,
    read_points,
    rir_azimuth_for_heading,
    rotation_for_heading,
    scene_id_for,
)
from sb3_davnav.safety.unpickler import load_pickle_restricted
from sb3_davnav.world.headings import HEADINGS, heading_index
from sb3_davnav.world.scene import RIR_CACHE_MB_PER_SCENE, Scene

__all__ = [
    "DATASETS",
    "DatasetSpec",
    "EpisodeFileCheck",
    "SoundSpacesScene",
    "SoundSpacesSource",
    "load_pickle_restricted",
    "read_points",
    "rotation_for_heading",
    "heading_for_rotation",
    "rir_azimuth_for_heading",
    "mesh_to_habitat",
    "habitat_to_mesh",
    "scene_id_for",
]

logger = logging.getLogger(__name__)

DEPTH_RESOLUTION = 128
MAX_DEPTH = 10.0  # metres: depth is clipped here, then divided by it
POSITION_TOLERANCE = 0.1  # of the grid size: how far an episode position may lie from its node
GEODESIC_TOLERANCE = 1e-3  # metres: info.geodesic_distance against hops x grid
_ROTATION_TOLERANCE = 1.0  # degrees off a multiple of 90


class _Misplaced(Exception):
    """A position no node of the kept graph stands on (the message says why)."""


# ---------------------------------------------------------------------- scenes
class SoundSpacesScene(Scene):
    """One SoundSpaces scene: its navigation graph, rendered depth and recorded RIRs.

    A :class:`~sb3_davnav.world.scene.Scene` in every respect an env uses (graph, hops,
    depth, binaural audio and spectrograms); ``plan`` is only a footprint of the nodes
    (there is no floor plan of a scanned mesh, so nothing is simulated).

    Its attributes beyond Scene's:

    :ivar dataset: ``"replica"`` or ``"mp3d"``.
    :ivar scene_name: the scene's folder name.
    :ivar soundspaces_index: (N,) int64, the points.txt row (SoundSpaces node) of each node.
    :ivar habitat_points: (N, 3) float64 Habitat points of the nodes (m).
    :ivar origin: (2,) float64, the plan frame's origin in Habitat's ``(x, -z)`` (m).
    :ivar missing_rirs: how many RIR reads found no usable file (heard as silence).
    """

    def __init__(self, root: str | os.PathLike, dataset: str, scene_name: str, split: str = "none",
                 index: int = 0) -> None:
        spec = dataset_spec(dataset)
        self.root = Path(root)
        self.dataset = spec.name
        self.scene_name = str(scene_name)
        graph = build_scene_graph(self.root / "metadata" / spec.name / self.scene_name, spec)
        super().__init__(
            footprint(graph.cells, spec.grid_size),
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
        self._anchor_rows = graph.anchor_rows
        self._anchor_points = graph.anchor_points
        self._anchor_local = graph.anchor_local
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

    def node_from_habitat(self, point: Sequence[float] | np.ndarray) -> int:
        """The node nearest to a Habitat point (x, y, z) (m), in 3-D (floors stay apart),
        however far it is; :meth:`place` refuses points off the graph."""
        p = np.asarray(point, dtype=np.float64).reshape(3)
        return int(np.argmin(np.linalg.norm(self.habitat_points - p, axis=1)))

    def place(self, point: Sequence[float] | np.ndarray, tolerance: float) -> int:
        """The node a Habitat point (x, y, z) stands on: the node of ``graph.pkl`` (its
        ``point``) within ``tolerance`` metres, in 3-D. Raises ``_Misplaced`` when no node is
        that near, or when the nearest is one the reader dropped (another floor, an island)."""
        p = np.asarray(point, dtype=np.float64).reshape(3)
        d = np.linalg.norm(self._anchor_points - p, axis=1)
        k = int(np.argmin(d))
        if d[k] <= tolerance:
            local = int(self._anchor_local[k])
            if local >= 0:
                return local
            kept = self._anchor_local >= 0
            raise _Misplaced(
                f"stands on node {int(self._anchor_rows[k])} of graph.pkl, which is outside the largest "
                f"connected component (another floor or an island, dropped by the reader; the nearest kept "
                f"node is {float(d[kept].min()):.3f} m away)"
            )
        near = float(d[self._anchor_local >= 0].min())
        raise _Misplaced(f"is {near:.3f} m from the nearest node of {self.name} (allowed {tolerance:.3f} m)")

    # ------------------------------------------------------------------ vision
    @property
    def observation_file(self) -> Path:
        return self.root / "scene_observations" / self.dataset / f"{self.scene_name}.pkl"

    def _load_depth(self) -> None:
        path = self.observation_file
        if not path.is_file():
            raise DataError(
                f"{path} does not exist: the depth images of {self.name} are rendered by the user "
                "(SoundSpaces' scripts/cache_observations.py) and expected there"
            )
        frames = load_pickle_restricted(path)
        if not isinstance(frames, dict):
            raise DataError(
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
                raise DataError(
                    f"{path}: key {key!r} is not a (node, rotation) pair of integers"
                ) from None
            k = local.get(node)
            if k is None:
                continue  # a node outside the kept component
            image = frame.get("depth") if isinstance(frame, dict) else None
            if image is None:
                raise DataError(f"{path}: entry {key!r} has no 'depth' image")
            image = np.asarray(image, dtype=np.float32)
            side = DEPTH_RESOLUTION
            if image.shape not in ((side, side), (side, side, 1)):
                raise DataError(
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
            raise DataError(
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
            raise DataError(
                f"{path} has sample rate {rate} Hz, expected {self.sample_rate} Hz ({self.dataset})"
            )
        if data.ndim != 2 or data.shape[1] != 2:
            raise DataError(f"{path} must hold 2 channels (left, right), got shape {data.shape}")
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
                raise DataError(f"RIR angle folder {path.parent} does not exist ({self.name})")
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


@dataclass
class EpisodeFileCheck:
    """What reading a split's episodes found against its graph (one report per split).

    :ivar split: the split.
    :ivar files: episode files read.
    :ivar episodes: episodes read.
    :ivar num_action_off_paths: episodes whose ``info.num_action`` no shortest path on the
        graph gives (turns + forwards + STOP): the file and the graph disagree.
    :ivar num_action_above_least: episodes whose ``num_action`` exceeds the least action count
        (SoundSpaces counts along one shortest path, not the one with fewest turns): SNA on this
        data divides by the file's number, as SoundSpaces', not by the least count.
    :ivar no_num_action: episodes without ``num_action`` (their n* is the least action count).
    :ivar geodesic_mismatches: episodes whose ``info.geodesic_distance`` differs from the
        graph's (hops x grid) by more than 1 mm; :attr:`worst_geodesic` is the largest gap (m).
    :ivar examples: the first episode of each kind of mismatch, as text.
    """

    split: str
    files: int = 0
    episodes: int = 0
    num_action_off_paths: int = 0
    num_action_above_least: int = 0
    no_num_action: int = 0
    geodesic_mismatches: int = 0
    worst_geodesic: float = 0.0
    examples: dict[str, str] | None = None

    def add(self, scene: SoundSpacesScene, episode_id: str, start: int, heading: int, goal: int,
            num_action: int | None, geodesic: Any) -> None:
        self.episodes += 1
        examples = self.examples if self.examples is not None else {}
        self.examples = examples
        if num_action is None:
            self.no_num_action += 1
        else:
            span = shortest_path_action_range(scene, start, heading, goal)
            assert span is not None  # both nodes are on the kept (connected) component
            if not span[0] <= num_action <= span[1]:
                self.num_action_off_paths += 1
                examples.setdefault(
                    "num_action",
                    f"episode {episode_id!r}: num_action {num_action}, shortest paths {span[0]}..{span[1]}",
                )
            elif num_action > span[0]:
                self.num_action_above_least += 1
        if geodesic is not None:
            try:
                gap = abs(float(geodesic) - scene.geodesic_distance(start, goal))
            except (TypeError, ValueError):
                gap = math.inf
            if not gap <= GEODESIC_TOLERANCE:
                self.geodesic_mismatches += 1
                self.worst_geodesic = max(self.worst_geodesic, gap)
                examples.setdefault(
                    "geodesic", f"episode {episode_id!r}: geodesic_distance {geodesic!r}, graph "
                    f"{scene.geodesic_distance(start, goal)}"
                )

    @property
    def mismatches(self) -> int:
        """Episodes whose file disagrees with the graph (num_action or geodesic)."""
        return self.num_action_off_paths + self.geodesic_mismatches

    def summary(self) -> str:
        """One line: what was read and what disagreed."""
        examples = self.examples or {}
        parts = [
            f"{self.split}: {self.episodes} episodes from {self.files} file(s)",
            f"num_action matches no shortest path of the graph in {self.num_action_off_paths}"
            + (f" (first: {examples['num_action']})" if "num_action" in examples else ""),
            f"geodesic_distance differs from the graph's in {self.geodesic_mismatches}"
            + (f" (by up to {self.worst_geodesic:.3f} m; first: {examples['geodesic']})"
               if "geodesic" in examples else ""),
            f"num_action above the least action count in {self.num_action_above_least} (SNA uses the file's)",
        ]
        if self.no_num_action:
            parts.append(f"no num_action in {self.no_num_action} (n* = the least action count)")
        return "; ".join(parts)

    def report(self) -> None:
        """Log :meth:`summary` once: a warning when the file and the graph disagree (or
        ``num_action`` is missing), else at info level."""
        if not self.episodes:
            return
        level = logging.WARNING if self.mismatches or self.no_num_action else logging.INFO
        logger.log(level, "SoundSpaces episodes %s", self.summary())


class SoundSpacesSource(SceneSource):
    """The scenes of a SoundSpaces 1.0 folder (see the module docstring for the layout).

    :param root: the folder holding ``metadata/``, ``binaural_rirs/``, ``scene_observations/``
        and ``datasets/``.
    :param dataset: ``"replica"`` (0.5 m, 44.1 kHz) or ``"mp3d"`` (1.0 m, 16 kHz).
    :param splits: ``{split: [scene names]}``; by default every ``datasets/<dataset>/v1/<split>/``
        folder with a ``<split>.json.gz`` is a split, holding the scenes its episodes (and
        ``content/<scene>.json.gz`` files) name. Scenes are indexed in sorted order.
    :param max_cached_scenes: scenes kept loaded (each holds its depth images).
    :param position_tolerance: how far (m, in 3-D) an episode's start or goal may lie from the
        node it stands on; default a tenth of the grid (0.05 m Replica, 0.1 m MP3D).

    :ivar episode_checks: ``{split: EpisodeFileCheck}``, what reading each split's episodes
        found against the graph (filled as the splits are read).
    """

    def __init__(
        self,
        root: str | os.PathLike,
        dataset: str = "replica",
        splits: Mapping[str, Sequence[str]] | None = None,
        *,
        max_cached_scenes: int = 8,
        position_tolerance: float | None = None,
    ) -> None:
        spec = dataset_spec(dataset)
        self.root = Path(root)
        if not self.root.is_dir():
            raise DataError(
                f"root must be a SoundSpaces data folder, got {str(self.root)!r} (not a folder)"
            )
        self.dataset = spec.name
        self.name = f"soundspaces/{spec.name}"
        self.grid_size = spec.grid_size
        self.sample_rate = spec.sample_rate
        self.metadata_dir = self.root / "metadata" / spec.name
        if not self.metadata_dir.is_dir():
            raise DataError(
                f"{self.metadata_dir} does not exist: no {spec.name} scene metadata under {self.root}"
            )
        self.max_cached_scenes = check_int("max_cached_scenes", max_cached_scenes, 1)
        if position_tolerance is None:
            position_tolerance = POSITION_TOLERANCE * spec.grid_size
        self.position_tolerance = check_number("position_tolerance (m)", position_tolerance, 0.0, spec.grid_size / 2)
        self.episode_checks: dict[str, EpisodeFileCheck] = {}
        self._episodes: dict[str, list[Episode]] = {}
        self._splits = self._split_scenes(splits)
        for split, names in self._splits.items():
            for name in names:
                if not (self.metadata_dir / name).is_dir():
                    raise DataError(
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
        folder = episodes_dir(self.root, self.dataset)
        if folder is None:
            raise DataError(
                f"no episode folder {self.root / 'datasets' / 'audionav' / self.dataset / 'v1'} to tell "
                "the scenes of each split: pass splits={'train': [scene names], ...}"
            )
        known = {p.name for p in self.metadata_dir.iterdir() if p.is_dir()}
        out = {}
        for split_dir in sorted(p for p in folder.iterdir() if p.is_dir()):
            index_file = split_dir / f"{split_dir.name}.json.gz"
            if not index_file.is_file():
                continue
            items = read_json_gz(index_file)["episodes"]
            for i, ep in enumerate(items):
                if not isinstance(ep, dict):
                    raise DataError(f"episode {i} of {index_file} must be a JSON object, got {type(ep).__name__}")
            found = {self._scene_name_of(str(ep.get("scene_id", "")), known, index_file) for ep in items}
            content = split_dir / "content"
            if content.is_dir():
                found |= {p.name[: -len(".json.gz")] for p in content.glob("*.json.gz")}
            out[split_dir.name] = sorted(found)
        if not out:
            raise DataError(f"{folder} holds no <split>/<split>.json.gz: pass splits={{...}} explicitly")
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
        folder = episodes_dir(self.root, self.dataset)
        if folder is None:
            return []
        split_dir = folder / split
        files = [split_dir / f"{split}.json.gz"] if (split_dir / f"{split}.json.gz").is_file() else []
        if (split_dir / "content").is_dir():
            files += sorted((split_dir / "content").glob("*.json.gz"))
        return files

    def episodes(self, split: str, max_episodes: int | None = None) -> list[Episode]:
        """The episodes of ``split`` from its episode files, as :class:`Episode` objects for
        ``AudioGoalEnv(scenes=self, split=split, episodes=...)``, read strictly (see the module
        docstring: a misplaced position is refused, ``info.num_action`` is the episode's n*,
        mismatches with the graph are reported once per split).

        Positions are placed with :meth:`SoundSpacesScene.place`, headings with
        :func:`heading_for_rotation` (the quaternion's signed angle about +Y). What SoundSpaces'
        format has no field for (seed, moving source, complex scenario) comes from the
        ``info["sb3_davnav"]`` record of files this package wrote; its nodes must agree with
        the positions. A split read whole is kept (read once); ``max_episodes`` reads only the
        first episodes.
        """
        if split in self._episodes:
            cached = self._episodes[split]
            return list(cached if max_episodes is None else cached[:max_episodes])
        check = EpisodeFileCheck(split)
        out: list[Episode] = []
        for path in self.episode_files(split):
            out.extend(self._read_file(path, split, check, None if max_episodes is None else max_episodes - len(out)))
            if max_episodes is not None and len(out) >= max_episodes:
                break
        if max_episodes is None or len(out) < max_episodes:
            self._episodes[split] = out
        self.episode_checks[split] = check
        check.report()
        return list(out)

    def read_episode_file(self, path: str | os.PathLike) -> list[Episode]:
        """The episodes of one episode file of this source's layout (its split is the folder
        it sits in: ``<split>/<split>.json.gz`` or ``<split>/content/<scene>.json.gz``), read as
        :meth:`episodes` reads them; its check is reported, not kept."""
        path = Path(path)
        split = path.parent.parent.name if path.parent.name == "content" else path.parent.name
        if split not in self._splits:
            raise DataError(f"{path} is not in the folder of a split of {self.name} ({sorted(self._splits)})")
        check = EpisodeFileCheck(split)
        episodes = self._read_file(path, split, check, None)
        check.report()
        return episodes

    def fixed_episodes(self, split: str) -> list[Episode] | None:
        """The episodes the data ships for ``split`` (:meth:`episodes`), which an env's
        ``episodes="fixed"`` replays; None when the split has no episode file."""
        episodes = self.episodes(split)
        return episodes or None

    def _read_file(self, path: Path, split: str, check: EpisodeFileCheck, limit: int | None) -> list[Episode]:
        items = read_json_gz(path)["episodes"]
        if limit is not None:
            items = items[: max(0, limit)]
        check.files += 1
        out = []
        for i, item in enumerate(items):
            if not isinstance(item, dict):
                raise DataError(f"episode {i} of {path} must be a JSON object, got {type(item).__name__}")
            out.append(self._episode_from_item(item, split, path, i, check))
        return out

    def _episode_from_item(self, item: dict, split: str, path: Path, i: int, check: EpisodeFileCheck) -> Episode:
        try:
            scene_id = str(item["scene_id"])
            start_position = np.asarray(item["start_position"], dtype=np.float64).reshape(3)
            goal_position = np.asarray(item["goals"][0]["position"], dtype=np.float64).reshape(3)
            qx, qy, qz, qw = (float(v) for v in item["start_rotation"])
            info = item["info"]
            if not isinstance(info, dict):
                raise TypeError(f"its info must be a JSON object, got {type(info).__name__}")
            sound = str(info["sound"])
            episode_id = str(item["episode_id"])
        except (KeyError, TypeError, IndexError, ValueError) as err:
            raise DataError(f"episode {i} of {path} is malformed: {type(err).__name__}: {err}") from err
        where = f"{path}: episode {episode_id!r}"
        if sound.lower().endswith(".wav"):  # SoundSpaces appends .wav itself; tolerate it here
            sound = sound[:-4]
        num_action = read_num_action(info.get("num_action"), where)
        try:
            item_split, index = self.locate(scene_id)
        except ValueError as err:
            raise DataError(f"{where}: {err}") from None
        if item_split != split:
            raise DataError(f"{where}: scene {scene_id!r} belongs to split {item_split!r}")
        scene = self.scene(split, index)
        nodes = []
        for what, position in (("start", start_position), ("goal", goal_position)):
            try:
                nodes.append(scene.place(position, self.position_tolerance))
            except _Misplaced as err:
                raise DataError(
                    f"{where}: {what} position {position.tolist()} {err}; SoundSpaces refuses it too "
                    "('Position misalignment')"
                ) from None
        start, goal = nodes
        norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        rotation = math.degrees(2.0 * math.atan2(qy, qw))  # the signed angle about +Y
        off = abs(rotation - 90.0 * round(rotation / 90.0))
        if norm == 0 or max(abs(qx), abs(qz)) > 1e-3 * norm or off > _ROTATION_TOLERANCE:
            raise DataError(
                f"{where}: start_rotation {[qx, qy, qz, qw]} is not a turn about +Y by a multiple of 90 "
                "degrees (agents face one of four headings)"
            )
        heading = heading_for_rotation(round(rotation / 90.0) * 90.0)
        own = own_record(item)
        if own is not None:
            try:
                recorded = (int(own["start_node"]), int(own["source_node"]), int(own["start_heading"]) % 360)
                dynamic, seed = bool(own["dynamic"]), int(own["seed"])
                scenario = own.get("scenario")
                scenario = None if scenario is None else EpisodeScenario.from_dict(scenario)
            except (KeyError, TypeError, ValueError, AttributeError) as err:
                raise DataError(f"{where}: info.sb3_davnav is malformed: {type(err).__name__}: {err}") from None
            if recorded != (start, goal, heading):
                raise DataError(
                    f"{where}: info.sb3_davnav records start node, goal node, heading {recorded} but the "
                    f"positions and rotation give {(start, goal, heading)}"
                )
        else:
            dynamic, seed, scenario = False, zlib.crc32(f"{path.name}/{episode_id}".encode()), None
        check.add(scene, episode_id, start, heading, goal, num_action, info.get("geodesic_distance"))
        return Episode(
            episode_id=int(episode_id) if episode_id.isdigit() else zlib.crc32(episode_id.encode()),
            scene_index=index,
            start_node=start,
            start_heading=heading,
            source_node=goal,
            sound=sound,
            dynamic=dynamic,
            seed=seed,
            scenario=scenario,
            split=split,
            optimal_actions=num_action,
        )

    def scene_id(self, scene: SoundSpacesScene) -> str:
        """The ``scene_id`` SoundSpaces' episode files give ``scene`` (:func:`scene_id_for`)."""
        return scene_id_for(self.dataset, scene.scene_name)

    def __getstate__(self) -> dict:
        # Subprocess vector envs pickle the source: send paths, not loaded scenes.
        state = dict(self.__dict__)
        state["_scenes"] = LRUCache(self.max_cached_scenes)
        return state

    def __repr__(self) -> str:
        sizes = ", ".join(f"{s} {n}" for s, n in self.splits().items())
        return f"SoundSpacesSource({str(self.root)!r}, {self.dataset!r}: {sizes})"
