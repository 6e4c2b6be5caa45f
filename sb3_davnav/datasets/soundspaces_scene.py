"""A recorded SoundSpaces 1.0 scene: its navigation graph (from the layout's metadata), its
rendered depth images and its recorded binaural RIRs (:class:`SoundSpacesScene`).

The layout, its frames and heading conventions and the graph reader are in
:mod:`sb3_davnav.datasets.soundspaces_layout`; the observation pickles are read with the
restricted unpickler of :mod:`sb3_davnav.safety.unpickler`. A missing, empty or unreadable RIR
file is heard as silence (see :mod:`sb3_davnav.datasets.soundspaces`).
"""

from __future__ import annotations

import logging
import os
import struct
from collections.abc import Hashable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_davnav.common.caching import LRUCache
from sb3_davnav.common.errors import DataError
from sb3_davnav.datasets.soundspaces_layout import (
    build_scene_graph,
    dataset_spec,
    footprint,
    heading_for_rotation,
    rir_azimuth_for_heading,
    rotation_for_heading,
)
from sb3_davnav.safety.unpickler import load_pickle_restricted
from sb3_davnav.world.headings import HEADINGS, heading_index
from sb3_davnav.world.scene import RIR_CACHE_MB_PER_SCENE, Scene

__all__ = ["DEPTH_RESOLUTION", "MAX_DEPTH", "MisplacedPosition", "SoundSpacesScene"]

# The reader's logger (sb3_davnav.datasets.soundspaces): one name for all it reports.
logger = logging.getLogger("sb3_davnav.datasets.soundspaces")

DEPTH_RESOLUTION = 128
MAX_DEPTH = 10.0  # metres: depth is clipped here, then divided by it


class MisplacedPosition(Exception):
    """A position no node of the kept graph stands on (the message says why)."""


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
        ``point``) within ``tolerance`` metres, in 3-D. Raises ``MisplacedPosition`` when no node is
        that near, or when the nearest is one the reader dropped (another floor, an island)."""
        p = np.asarray(point, dtype=np.float64).reshape(3)
        d = np.linalg.norm(self._anchor_points - p, axis=1)
        k = int(np.argmin(d))
        if d[k] <= tolerance:
            local = int(self._anchor_local[k])
            if local >= 0:
                return local
            kept = self._anchor_local >= 0
            raise MisplacedPosition(
                f"stands on node {int(self._anchor_rows[k])} of graph.pkl, which is outside the largest "
                f"connected component (another floor or an island, dropped by the reader; the nearest kept "
                f"node is {float(d[kept].min()):.3f} m away)"
            )
        near = float(d[self._anchor_local >= 0].min())
        raise MisplacedPosition(f"is {near:.3f} m from the nearest node of {self.name} (allowed {tolerance:.3f} m)")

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
