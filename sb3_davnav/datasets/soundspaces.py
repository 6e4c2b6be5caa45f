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
from pathlib import Path
from typing import Any

import numpy as np

from sb3_davnav.common.caching import LRUCache
from sb3_davnav.common.errors import DataError
from sb3_davnav.common.validation import check_int, is_int
from sb3_davnav.datasets.base import SceneSource
from sb3_davnav.datasets.episodes import Episode, load_episodes, read_json_gz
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
)
from sb3_davnav.safety.unpickler import load_pickle_restricted
from sb3_davnav.world.headings import HEADINGS, heading_index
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


class SoundSpacesSource(SceneSource):
    """The scenes of a SoundSpaces 1.0 folder (see the module docstring for the layout).

    :param root: the folder holding ``metadata/``, ``binaural_rirs/``, ``scene_observations/``
        and ``datasets/``.
    :param dataset: ``"replica"`` (0.5 m, 44.1 kHz) or ``"mp3d"`` (1.0 m, 16 kHz).
    :param splits: ``{split: [scene names]}``; by default every ``datasets/<dataset>/v1/<split>/``
        folder with a ``<split>.json.gz`` is a split, holding the scenes its episodes (and
        ``content/<scene>.json.gz`` files) name. Scenes are indexed in sorted order.
    :param max_cached_scenes: scenes kept loaded (each holds its depth images).
    """

    def __init__(
        self,
        root: str | os.PathLike,
        dataset: str = "replica",
        splits: Mapping[str, Sequence[str]] | None = None,
        *,
        max_cached_scenes: int = 8,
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
                f"no episode folder {self.root / 'datasets' / self.dataset / 'v1'} to tell the scenes "
                "of each split: pass splits={'train': [scene names], ...}"
            )
        known = {p.name for p in self.metadata_dir.iterdir() if p.is_dir()}
        out = {}
        for split_dir in sorted(p for p in folder.iterdir() if p.is_dir()):
            index_file = split_dir / f"{split_dir.name}.json.gz"
            if not index_file.is_file():
                continue
            found = {self._scene_name_of(str(ep.get("scene_id", "")), known, index_file)
                     for ep in read_json_gz(index_file)["episodes"]}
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
        ``AudioGoalEnv(scenes=self, split=split, episodes=...)``.

        Positions are placed with :meth:`SoundSpacesScene.node_from_habitat`, headings with
        :func:`heading_for_rotation` (the quaternion's signed angle about +Y). Files written by
        this package (with an ``sb3_davnav`` record) are read exactly as written.
        """
        out: list[Episode] = []
        for path in self.episode_files(split):
            data = read_json_gz(path)
            items = data["episodes"]
            for i, item in enumerate(items):
                if not isinstance(item, dict):
                    raise DataError(f"episode {i} of {path} must be a JSON object, got {type(item).__name__}")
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
            raise DataError(f"episode {i} of {path} is malformed: {type(err).__name__}: {err}") from err
        item_split, index = self.locate(scene_id)
        if item_split != split:
            raise DataError(f"episode {i} of {path}: scene {scene_id!r} belongs to split {item_split!r}")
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
