"""Reader for the real SoundSpaces 1.0 data: the same envs on the recorded scenes.

:class:`SoundSpacesSource` is a :class:`~sb3_davnav.datasets.base.SceneSource` over a
folder in SoundSpaces' layout, for ``dataset`` ``"replica"`` (0.5 m grid, 44.1 kHz) or
``"mp3d"`` (1.0 m grid, 16 kHz); each scene is a :class:`SoundSpacesScene`
(:mod:`sb3_davnav.datasets.soundspaces_scene`), and a split's episode files are read and
checked by :mod:`sb3_davnav.datasets.soundspaces_episodes`. The layout, its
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

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from sb3_davnav.common.caching import LRUCache
from sb3_davnav.common.errors import DataError
from sb3_davnav.common.validation import check_int, check_number, is_int
from sb3_davnav.datasets.base import SceneSource
from sb3_davnav.datasets.episodes import Episode, read_json_gz
from sb3_davnav.datasets.soundspaces_episodes import EpisodeFileCheck, read_episode_items
from sb3_davnav.datasets.soundspaces_layout import (
    DATASETS,
    DatasetSpec,
    dataset_spec,
    episodes_dir,
    habitat_to_mesh,
    heading_for_rotation,
    mesh_to_habitat,
    read_points,
    rir_azimuth_for_heading,
    rotation_for_heading,
    scene_id_for,
)
from sb3_davnav.datasets.soundspaces_scene import MAX_DEPTH, SoundSpacesScene
from sb3_davnav.safety.unpickler import load_pickle_restricted

__all__ = [
    "DATASETS",
    "MAX_DEPTH",
    "DatasetSpec",
    "EpisodeFileCheck",
    "SoundSpacesScene",
    "SoundSpacesSource",
    "habitat_to_mesh",
    "heading_for_rotation",
    "load_pickle_restricted",
    "mesh_to_habitat",
    "read_points",
    "rir_azimuth_for_heading",
    "rotation_for_heading",
    "scene_id_for",
]

POSITION_TOLERANCE = 0.1  # of the grid size: how far an episode position may lie from its node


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
            limit = None if max_episodes is None else max_episodes - len(out)
            out.extend(read_episode_items(self, path, split, check, limit))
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
        episodes = read_episode_items(self, path, split, check, None)
        check.report()
        return episodes

    def fixed_episodes(self, split: str) -> list[Episode] | None:
        """The episodes the data ships for ``split`` (:meth:`episodes`), which an env's
        ``episodes="fixed"`` replays; None when the split has no episode file."""
        episodes = self.episodes(split)
        return episodes or None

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
