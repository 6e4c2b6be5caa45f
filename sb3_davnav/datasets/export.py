"""Write scenes in the SoundSpaces 1.0 layout, so pipelines built for that layout can be
tried on the embedded scenes (and :mod:`.soundspaces` can be tested on known data).

For each exported scene (folder name: the scene's name with ``/`` replaced by ``_``), under
``out_dir``:

* ``metadata/<dataset>/<scene>/points.txt``: ``idx x y z`` (tab separated) in the mesh frame;
* ``metadata/<dataset>/<scene>/graph.pkl``: a ``networkx.Graph`` with node attribute
  ``point`` (Habitat coordinates) and one edge per open 4-neighbour move;
* ``scene_observations/<dataset>/<scene>.pkl``: ``{(node, rotation): {"depth": metres}}``,
  float32 (128, 128) depth (clipped at 10 m, as the embedded renderer) for every node and
  rotation; there is no ``rgb`` (the embedded simulator renders depth only);
* ``binaural_rirs/<dataset>/<scene>/<azimuth>/<receiver>_<source>.wav``: float32 2-channel
  RIRs for every (receiver, source) pair and the four azimuths, or the first ``max_pairs``
  pairs in (receiver, source) order. All pairs of a 100-node scene at 44.1 kHz are about
  40 000 files and 14 GB: the full layout is big by design;
* ``datasets/<dataset>/v1/<split>/<split>.json.gz``: ``episodes_per_scene`` sampled episodes
  per scene (written by :func:`sb3_davnav.datasets.episodes.save_episodes`); they also record
  which scenes belong to which split. An exported split's file is rewritten to hold the
  scenes of this export.

Coordinates. A plan point ``(x, y)`` stands on the floor at Habitat ``(x, 0, -y)`` (the
floor is Habitat's y = 0, as in episode files); the inverse of the reader's mapping
``Habitat = (x, z - h, -y)`` then puts it in the mesh at ``(x, y, h)``, ``h`` = 1.5528907 m
(Replica) or 1.5 m (MP3D), the ear height SoundSpaces' points carry. Headings are written
with the reader's conventions: the depth of rotation ``r`` is the embedded depth at heading
``r + 90``, the RIR of azimuth folder ``a`` the embedded RIR at heading ``90 - a``.

Every file is written atomically (temporary file in the same folder, then rename).
"""

from __future__ import annotations

import logging
import os
import pickle
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from sb3_davnav.common.files import atomic_open, write_bytes_atomic, write_text_atomic
from sb3_davnav.common.validation import is_int
from sb3_davnav.datasets.base import SceneSource
from sb3_davnav.datasets.embedded import EmbeddedSceneSource
from sb3_davnav.datasets.episodes import sample_episode, save_episodes
from sb3_davnav.datasets.soundspaces import MAX_DEPTH, SoundSpacesSource
from sb3_davnav.datasets.soundspaces_layout import DATASETS, habitat_to_mesh, heading_for_rotation
from sb3_davnav.world.scene import Scene

__all__ = ["export_soundspaces", "export_folder_name"]

logger = logging.getLogger(__name__)

ROTATIONS: tuple[int, ...] = (0, 90, 180, 270)
# Sound splits of the episodes written for each scene split.
_SOUND_SPLIT = {"train": "heard", "val": "val", "test": "unheard"}


def export_folder_name(scene: Scene) -> str:
    """The SoundSpaces scene folder name of an exported scene (its name, ``/`` -> ``_``)."""
    return scene.name.replace("/", "_")


def _habitat_points(scene: Scene) -> np.ndarray:
    """(N, 3) Habitat points of the nodes, on the floor y = 0."""
    x, y = scene.positions[:, 0], scene.positions[:, 1]
    return np.stack([x, np.zeros_like(x), -y], axis=1)


def _write_metadata(scene: Scene, folder: Path, dataset: str) -> None:
    try:
        import networkx as nx
    except ImportError as err:
        raise ImportError("writing graph.pkl needs networkx (pip install networkx)") from err
    habitat = _habitat_points(scene)
    mesh = habitat_to_mesh(habitat, dataset)
    # repr() keeps every bit, so the reader gets the very positions back.
    lines = "".join(f"{k}\t{x!r}\t{y!r}\t{z!r}\n" for k, (x, y, z) in enumerate(mesh.tolist()))
    write_text_atomic(folder / "points.txt", lines)

    graph = nx.Graph()
    for k, point in enumerate(habitat.tolist()):
        graph.add_node(k, point=tuple(point))
    for k, row in enumerate(scene.neighbors.tolist()):
        for nb in row:
            if nb >= 0:
                graph.add_edge(k, int(nb))
    write_bytes_atomic(folder / "graph.pkl", pickle.dumps(graph, protocol=4))


def _write_observations(scene: Scene, path: Path) -> None:
    frames = {}
    for node in range(scene.num_nodes):
        for rotation in ROTATIONS:
            depth = scene.depth(node, heading_for_rotation(rotation))
            frames[(node, rotation)] = {"depth": (depth[:, :, 0] * MAX_DEPTH).astype(np.float32)}
    write_bytes_atomic(path, pickle.dumps(frames, protocol=4))


def _write_rirs(scene: Scene, folder: Path, pairs: list[tuple[int, int]]) -> None:
    from scipy.io import wavfile

    for azimuth in ROTATIONS:
        angle_dir = folder / str(azimuth)
        angle_dir.mkdir(parents=True, exist_ok=True)  # present even without pairs: not "missing"
        heading = (90 - azimuth) % 360
        for receiver, source in pairs:
            rir = scene.binaural_rir(source, receiver, heading)
            data = np.ascontiguousarray(np.asarray(rir, dtype=np.float32).T)
            with atomic_open(angle_dir / f"{receiver}_{source}.wav") as f:
                wavfile.write(f, scene.sample_rate, data)


def _scene_indices(
    scenes: Mapping[str, Sequence[int]] | Sequence[int] | None, source: SceneSource, split: str
) -> list[int]:
    count = source.count(split)
    if scenes is None:
        return list(range(count))
    chosen = scenes.get(split, []) if isinstance(scenes, Mapping) else scenes
    out = []
    for index in chosen:
        if not is_int(index) or not 0 <= int(index) < count:
            raise ValueError(
                f"scenes: index {index!r} of split {split!r} must be an integer in [0, {count - 1}]"
            )
        out.append(int(index))
    return sorted(set(out))


def export_soundspaces(
    source_or_family: SceneSource | str,
    out_dir: str | os.PathLike,
    splits: Sequence[str] = ("train", "val", "test"),
    scenes: Mapping[str, Sequence[int]] | Sequence[int] | None = None,
    max_pairs: int | None = None,
    dataset_name: str = "replica",
    *,
    episodes_per_scene: int = 1,
    sounds: Sequence[str] | None = None,
    seed: int = 0,
) -> SoundSpacesSource:
    """Write scenes of ``source_or_family`` to ``out_dir`` in the SoundSpaces 1.0 layout.

    :param source_or_family: a :class:`SceneSource` or an embedded family name.
    :param out_dir: the data folder to write (created if needed).
    :param splits: the source's splits to export.
    :param scenes: scene indices to export, per split (``{"train": [0, 2]}``) or the same list
        for every split; None exports every scene.
    :param max_pairs: RIRs for only the first ``max_pairs`` (receiver, source) pairs (in
        receiver-major order) per scene; None writes all N^2 pairs.
    :param dataset_name: ``"replica"`` or ``"mp3d"``; the source's grid size and sample rate
        must be that dataset's (0.5 m / 44.1 kHz or 1.0 m / 16 kHz).
    :param episodes_per_scene: episodes sampled per scene for the split files (0: none, then
        read the folder back with explicit ``splits``).
    :param sounds: sound names of the episodes; default the procedural bank's heard / val /
        unheard sounds for train / val / test.
    :param seed: seed of the episode draws.

    :return: a :class:`SoundSpacesSource` over ``out_dir`` with the exported scenes as its splits.
    """
    if isinstance(source_or_family, str):
        source: SceneSource = EmbeddedSceneSource(source_or_family)
    elif isinstance(source_or_family, SceneSource):
        source = source_or_family
    else:
        raise ValueError(
            f"source_or_family must be a SceneSource or a family name, got {source_or_family!r}"
        )
    if dataset_name not in DATASETS:
        raise ValueError(f"dataset_name must be one of {sorted(DATASETS)}, got {dataset_name!r}")
    spec = DATASETS[dataset_name]
    if abs(source.grid_size - spec.grid_size) > 1e-9 or int(source.sample_rate) != spec.sample_rate:
        raise ValueError(
            f"dataset_name {dataset_name!r} means a {spec.grid_size} m grid at {spec.sample_rate} Hz; "
            f"{source.name} has {source.grid_size} m at {source.sample_rate} Hz"
        )
    if isinstance(splits, str):
        raise ValueError(f"splits must be a sequence of split names, got the string {splits!r}")
    for split in splits:
        source.count(split)  # raises naming the allowed splits
    if max_pairs is not None and (not is_int(max_pairs) or max_pairs < 0):
        raise ValueError(f"max_pairs must be None or an integer >= 0, got {max_pairs!r}")
    if not is_int(episodes_per_scene) or episodes_per_scene < 0:
        raise ValueError(f"episodes_per_scene must be an integer >= 0, got {episodes_per_scene!r}")

    out = Path(out_dir)
    exported: dict[str, list[str]] = {}
    for split in splits:
        names = []
        for index in _scene_indices(scenes, source, split):
            scene = source.scene(split, index)
            name = export_folder_name(scene)
            n = scene.num_nodes
            pairs = [(r, s) for r in range(n) for s in range(n)]
            if max_pairs is not None:
                pairs = pairs[: int(max_pairs)]
            logger.info("exporting %s as %s: %d nodes, %d RIR pairs", scene.name, name, n, len(pairs))
            _write_metadata(scene, out / "metadata" / dataset_name / name, dataset_name)
            _write_observations(scene, out / "scene_observations" / dataset_name / f"{name}.pkl")
            _write_rirs(scene, out / "binaural_rirs" / dataset_name / name, pairs)
            names.append(name)
        exported[split] = names

    reader = SoundSpacesSource(out, dataset_name, splits=exported)
    if episodes_per_scene > 0:
        if sounds is None:
            from sb3_davnav.world.sounds import SoundBank

            bank = SoundBank.default()
        for split in splits:
            if sounds is not None:
                names_for_split = list(sounds)
            else:
                names_for_split = bank.names(_SOUND_SPLIT.get(split, "heard"))
            if not names_for_split:
                raise ValueError(f"sounds must not be empty (split {split!r})")
            rng = np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(split.encode())]))
            episodes: list = []
            for index in range(reader.count(split)):
                for _ in range(int(episodes_per_scene)):
                    episodes.append(
                        sample_episode(
                            rng, reader.scene(split, index), index, names_for_split, dynamic=False,
                            complex_scenarios=None, episode_id=len(episodes), split=split,
                        )
                    )
            path = out / "datasets" / dataset_name / "v1" / split / f"{split}.json.gz"
            save_episodes(episodes, path, reader)
    return reader
