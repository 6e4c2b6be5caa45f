"""Write scenes in the SoundSpaces 1.0 layout, so that SoundSpaces loads them as they are
and pipelines built for that layout can be tried on the embedded scenes (and
:mod:`.soundspaces` can be tested on known data).

For each exported scene (folder name: the scene's name with ``/`` replaced by ``_``), under
``out_dir``:

* ``metadata/<dataset>/<scene>/points.txt``: ``idx x y z`` (tab separated) in the mesh frame;
* ``metadata/<dataset>/<scene>/graph.pkl``: a ``networkx.Graph`` with node attribute
  ``point`` (Habitat coordinates, a tuple of floats) and one edge per open 4-neighbour move;
* ``scene_observations/<dataset>/<scene>.pkl``: ``{(node, rotation): {"depth": metres}}``,
  float32 (128, 128) depth (clipped at 10 m, as the embedded renderer) for every node and
  rotation; there is no ``rgb`` (the embedded simulator renders depth only);
* ``binaural_rirs/<dataset>/<scene>/<azimuth>/<receiver>_<source>.wav``: float32 2-channel
  RIRs for every (receiver, source) pair and the four azimuths, or the first ``max_pairs``
  pairs in (receiver, source) order. All pairs of a 100-node scene at 44.1 kHz are about
  40 000 files and 14 GB: the full layout is big by design;
* ``datasets/audionav/<dataset>/v1/<split>/<split>.json.gz``: the episodes of each split
  (``episodes_per_scene`` sampled per scene, or the ``episodes`` given), under SoundSpaces'
  split names (:data:`SOUNDSPACES_SPLIT_NAMES`: ``train`` -> ``train_multiple``, ``val`` ->
  ``val_multiple_unheard``, ``test`` -> ``test_multiple_unheard``, the splits whose sounds are
  the heard / val / unheard ones); they also record which scenes belong to which split. An
  exported split's file is rewritten to hold the scenes of this export.

Episodes carry exactly the keys of SoundSpaces' episode class (see
:mod:`sb3_davnav.datasets.episodes`): ``scene_id`` ``<scene>/habitat/mesh_semantic.ply``
(Replica) or ``<scene>/<scene>.glb`` (MP3D), ``info.sound`` without extension,
``info.num_action`` counted as SoundSpaces counts it, along one shortest path
(:func:`~sb3_davnav.datasets.episodes.shortest_path_action_count`), and this package's extras
under ``info["sb3_davnav"]``. The count becomes each episode's n* (``optimal_actions``), so SNA
is the same before the export and after reading it back.

Pickles SoundSpaces' environment can load: protocol 3, as 2020's ``graph.pkl`` files; the
graph is pickled as its three dicts (``graph``, ``_node``, ``_adj``, what networkx 2.x and 3.x
both build a Graph from), its points are Python floats (no numpy), and the depth arrays name
``numpy.core.multiarray`` (the module numpy 1.x has; numpy 2 still resolves it), never
``numpy._core``, which numpy before 2.0 cannot import.

Coordinates. A plan point ``(x, y)`` stands on the floor at Habitat ``(x, 0, -y)`` (the
floor is Habitat's y = 0, as in episode files); the inverse of the reader's mapping
``Habitat = (x, z - h, -y)`` then puts it in the mesh at ``(x, y, h)``, ``h`` = 1.5528907 m
(Replica) or 1.5 m (MP3D), the ear height SoundSpaces' points carry. Headings are written
with the reader's conventions: the depth of rotation ``r`` is the embedded depth at heading
``r + 90``, the RIR of azimuth folder ``a`` the embedded RIR at heading ``90 - a``.

Every file is written atomically (temporary file in the same folder, then rename).
"""

from __future__ import annotations

import copyreg
import dataclasses
import io
import logging
import os
import pickle
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_davnav.common.files import atomic_open, write_bytes_atomic, write_text_atomic
from sb3_davnav.common.validation import is_int
from sb3_davnav.datasets.base import SceneSource
from sb3_davnav.datasets.embedded import EmbeddedSceneSource
from sb3_davnav.datasets.episodes import (
    Episode,
    sample_episode,
    save_episodes,
    shortest_path_action_count,
    split_role,
)
from sb3_davnav.datasets.soundspaces import SoundSpacesSource
from sb3_davnav.datasets.soundspaces_layout import DATASETS, habitat_to_mesh, heading_for_rotation
from sb3_davnav.datasets.soundspaces_scene import MAX_DEPTH
from sb3_davnav.world.scene import Scene

__all__ = ["PICKLE_PROTOCOL", "SOUNDSPACES_SPLIT_NAMES", "dumps_compatible", "export_folder_name", "export_soundspaces"]

logger = logging.getLogger(__name__)

ROTATIONS: tuple[int, ...] = (0, 90, 180, 270)
# The sound split of the episodes sampled for each scene split role.
_SOUND_SPLIT = {"train": "heard", "val": "val", "test": "unheard"}
#: The SoundSpaces split name each of the embedded families' splits is written under: the
#: multiple-sound splits whose sounds are the heard (train), val and unheard (test) ones.
SOUNDSPACES_SPLIT_NAMES: dict[str, str] = {
    "train": "train_multiple",
    "val": "val_multiple_unheard",
    "test": "test_multiple_unheard",
}
#: The pickle protocol of the exported pickles: 3, what 2020's SoundSpaces files use.
PICKLE_PROTOCOL = 3


# pickle's Python pickler (the C one gives no hook on how globals are written).
_PythonPickler: Any = pickle._Pickler


class _CompatiblePickler(_PythonPickler):
    """Pickles that numpy 1.x and networkx 2.x load: numpy's ``numpy._core`` globals are
    written as ``numpy.core`` (the module of numpy 1.x, still resolved by numpy 2), and a
    networkx graph as its class and its three dicts only (no cached views)."""

    def save_global(self, obj: Any, name: str | None = None) -> None:
        module = getattr(obj, "__module__", None)
        if isinstance(module, str) and (module == "numpy._core" or module.startswith("numpy._core.")):
            qualified = name or obj.__qualname__
            legacy = "numpy.core" + module[len("numpy._core"):]
            self.write(pickle.GLOBAL + legacy.encode() + b"\n" + qualified.encode() + b"\n")
            self.memoize(obj)
            return
        super().save_global(obj, name)

    def reducer_override(self, obj: Any) -> Any:
        cls = type(obj)
        if cls.__module__.startswith("networkx.") and all(hasattr(obj, a) for a in ("_node", "_adj", "graph")):
            state = {"graph": dict(obj.graph), "_node": obj._node, "_adj": obj._adj}
            return (copyreg.__newobj__, (cls,), state)  # type: ignore[attr-defined]
        return NotImplemented


def dumps_compatible(obj: Any) -> bytes:
    """``obj`` pickled with protocol :data:`PICKLE_PROTOCOL` for numpy 1.x and networkx 2.x
    (see the module docstring)."""
    buffer = io.BytesIO()
    _CompatiblePickler(buffer, protocol=PICKLE_PROTOCOL).dump(obj)
    return buffer.getvalue()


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
    write_bytes_atomic(folder / "graph.pkl", dumps_compatible(graph))


def _write_observations(scene: Scene, path: Path) -> None:
    frames = {}
    for node in range(scene.num_nodes):
        for rotation in ROTATIONS:
            depth = scene.depth(node, heading_for_rotation(rotation))
            frames[(node, rotation)] = {"depth": (depth[:, :, 0] * MAX_DEPTH).astype(np.float32)}
    write_bytes_atomic(path, dumps_compatible(frames))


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


def _source_of(source_or_family: SceneSource | str) -> SceneSource:
    if isinstance(source_or_family, str):
        return EmbeddedSceneSource(source_or_family)
    if isinstance(source_or_family, SceneSource):
        return source_or_family
    raise ValueError(
        f"source_or_family must be a SceneSource or a family name, got {source_or_family!r}"
    )


def _check_export(
    source: SceneSource, dataset_name: str, splits: Sequence[str], max_pairs: int | None, episodes_per_scene: int
) -> None:
    """The source's grid and rate are ``dataset_name``'s, its ``splits`` exist, the counts are integers >= 0."""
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


def _file_splits(splits: Sequence[str], split_names: Mapping[str, str] | None) -> dict[str, str]:
    """The SoundSpaces split name (a folder name, one per split) each exported split is written under."""
    names_of = dict(SOUNDSPACES_SPLIT_NAMES if split_names is None else split_names)
    file_split = {split: str(names_of.get(split, split)) for split in splits}
    for split, name in file_split.items():
        if not name or "/" in name or name in (".", ".."):
            raise ValueError(f"split_names: {name!r} (for split {split!r}) is not a folder name")
    if len(set(file_split.values())) != len(file_split):
        raise ValueError(f"split_names must give each exported split its own name, got {file_split}")
    return file_split


def _rir_pair_list(
    scene: Scene, max_pairs: int | None, rir_pairs: Callable[[Scene], Iterable[tuple[int, int]]] | None
) -> list[tuple[int, int]]:
    """The (receiver, source) pairs whose RIRs to write for ``scene``: ``rir_pairs``' (checked)
    or the first ``max_pairs`` in receiver-major order (all without a limit)."""
    n = scene.num_nodes
    if rir_pairs is not None:
        pairs = sorted({(int(r), int(s)) for r, s in rir_pairs(scene)})
        bad = next(((r, s) for r, s in pairs if not (0 <= r < n and 0 <= s < n)), None)
        if bad is not None:
            raise ValueError(f"rir_pairs: {bad} of {scene.name} is not a pair of nodes in [0, {n - 1}]")
        return pairs
    pairs = [(r, s) for r in range(n) for s in range(n)]
    if max_pairs is not None:
        pairs = pairs[: int(max_pairs)]
    return pairs


def _write_scene(scene: Scene, out: Path, dataset_name: str, pairs: list[tuple[int, int]]) -> str:
    """Write one scene's metadata, depth and RIRs; its folder name."""
    name = export_folder_name(scene)
    logger.info("exporting %s as %s: %d nodes, %d RIR pairs", scene.name, name, scene.num_nodes, len(pairs))
    _write_metadata(scene, out / "metadata" / dataset_name / name, dataset_name)
    _write_observations(scene, out / "scene_observations" / dataset_name / f"{name}.pkl")
    _write_rirs(scene, out / "binaural_rirs" / dataset_name / name, pairs)
    return name


def _given_episodes(
    episodes: Sequence[Episode], split: str, name: str, index_of: dict[int, int]
) -> list[Episode]:
    """The given episodes of source split ``split`` on the exported split ``name`` and its scene indices."""
    chosen = []
    for k, ep in enumerate(episodes):
        if not isinstance(ep, Episode):
            raise ValueError(f"episodes[{split!r}][{k}] must be an Episode, got {type(ep).__name__}")
        if ep.split != split or ep.scene_index not in index_of:
            raise ValueError(
                f"episodes[{split!r}][{k}] is on scene {ep.split}/{ep.scene_index}, which this export "
                f"does not write (exported: {split} {sorted(index_of)})"
            )
        chosen.append(dataclasses.replace(ep, split=name, scene_index=index_of[ep.scene_index]))
    return chosen


def _sampled_episodes(
    reader: SoundSpacesSource, split: str, name: str, sounds: Sequence[str] | None, seed: int, per_scene: int
) -> list[Episode]:
    """``per_scene`` episodes drawn on each scene of the exported split ``name`` (source split
    ``split``), with ``sounds`` or the default bank's sounds of the split's role."""
    if sounds is not None:
        names_for_split = list(sounds)
    else:
        from sb3_davnav.world.sounds import SoundBank

        bank = SoundBank.default()
        names_for_split = bank.names(_SOUND_SPLIT.get(split_role(split) or "train", "heard"))
    if not names_for_split:
        raise ValueError(f"sounds must not be empty (split {split!r})")
    rng = np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(split.encode())]))
    chosen: list[Episode] = []
    for index in range(reader.count(name)):
        for _ in range(int(per_scene)):
            chosen.append(
                sample_episode(
                    rng, reader.scene(name, index), index, names_for_split, dynamic=False,
                    complex_scenarios=None, episode_id=len(chosen), split=name,
                )
            )
    return chosen


def _write_split_episodes(
    reader: SoundSpacesSource, out: Path, dataset_name: str, name: str, chosen: list[Episode]
) -> None:
    """Write an exported split's episode file, each episode's n* counted as SoundSpaces counts
    it, along one shortest path: the ``num_action`` the file carries."""
    chosen = [
        dataclasses.replace(
            ep,
            optimal_actions=shortest_path_action_count(
                reader.scene(name, ep.scene_index), ep.start_node, ep.start_heading, ep.source_node
            ),
        )
        for ep in chosen
    ]
    path = out / "datasets" / "audionav" / dataset_name / "v1" / name / f"{name}.json.gz"
    save_episodes(chosen, path, reader, scene_id=lambda scene: reader.scene_id(scene))  # type: ignore[arg-type]


def export_soundspaces(
    source_or_family: SceneSource | str,
    out_dir: str | os.PathLike,
    splits: Sequence[str] = ("train", "val", "test"),
    scenes: Mapping[str, Sequence[int]] | Sequence[int] | None = None,
    max_pairs: int | None = None,
    dataset_name: str = "replica",
    *,
    episodes_per_scene: int = 1,
    episodes: Mapping[str, Sequence[Episode]] | None = None,
    sounds: Sequence[str] | None = None,
    seed: int = 0,
    split_names: Mapping[str, str] | None = None,
    rir_pairs: Callable[[Scene], Iterable[tuple[int, int]]] | None = None,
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
    :param episodes: instead of sampling, the episodes to write, per source split (``{"val":
        env.fixed_episode_set()}``), on the source's scene indices; their scenes must be
        exported. Splits it does not name are sampled.
    :param sounds: sound names of the sampled episodes; default the procedural bank's heard /
        val / unheard sounds for train / val / test splits.
    :param seed: seed of the episode draws.
    :param split_names: the SoundSpaces split name of each source split; default
        :data:`SOUNDSPACES_SPLIT_NAMES` (a split it does not name keeps its own name).
    :param rir_pairs: ``rir_pairs(scene)`` -> the ``(receiver, source)`` node pairs whose RIRs
        to write for a scene, instead of ``max_pairs``' first pairs (e.g. the pairs a set of
        trajectories hears).

    :return: a :class:`SoundSpacesSource` over ``out_dir`` with the exported scenes as its
        splits, under their SoundSpaces names. Its ``episodes(name)`` are the written episodes
        with each scene index and split of the export, and n* (``optimal_actions``) the written
        ``num_action``.
    """
    source = _source_of(source_or_family)
    _check_export(source, dataset_name, splits, max_pairs, episodes_per_scene)
    file_split = _file_splits(splits, split_names)
    given = dict(episodes or {})
    unknown = sorted(set(given) - set(splits))
    if unknown:
        raise ValueError(f"episodes: split(s) {unknown} are not among the exported splits {list(splits)}")

    out = Path(out_dir)
    exported: dict[str, list[str]] = {}
    index_of: dict[str, dict[int, int]] = {}
    for split in splits:
        names: list[str] = []
        index_of[split] = {}
        for index in _scene_indices(scenes, source, split):
            scene = source.scene(split, index)
            names.append(_write_scene(scene, out, dataset_name, _rir_pair_list(scene, max_pairs, rir_pairs)))
            index_of[split][index] = len(names) - 1
        exported[file_split[split]] = names

    reader = SoundSpacesSource(out, dataset_name, splits=exported)
    for split in splits:
        name = file_split[split]
        if split in given:
            chosen = _given_episodes(given[split], split, name, index_of[split])
        elif episodes_per_scene > 0:
            chosen = _sampled_episodes(reader, split, name, sounds, seed, episodes_per_scene)
        else:
            continue
        _write_split_episodes(reader, out, dataset_name, name, chosen)
    return reader
