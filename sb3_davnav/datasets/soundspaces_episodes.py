"""The episodes of a SoundSpaces 1.0 split read as strictly as SoundSpaces reads them, and
what reading them found against the scene's graph (:class:`EpisodeFileCheck`): the rules are
in :mod:`sb3_davnav.datasets.soundspaces`' docstring, the source that reads a split's files is
its :class:`~sb3_davnav.datasets.soundspaces.SoundSpacesSource`.
"""

from __future__ import annotations

import logging
import math
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_davnav.common.errors import DataError
from sb3_davnav.datasets.episodes import (
    Episode,
    EpisodeScenario,
    own_record,
    read_json_gz,
    read_num_action,
    shortest_path_action_range,
)
from sb3_davnav.datasets.soundspaces_layout import heading_for_rotation
from sb3_davnav.datasets.soundspaces_scene import MisplacedPosition, SoundSpacesScene

if TYPE_CHECKING:  # pragma: no cover
    from sb3_davnav.datasets.soundspaces import SoundSpacesSource

__all__ = ["GEODESIC_TOLERANCE", "EpisodeFileCheck", "read_episode_items"]

# The reader's logger (sb3_davnav.datasets.soundspaces): one name for all it reports.
logger = logging.getLogger("sb3_davnav.datasets.soundspaces")

GEODESIC_TOLERANCE = 1e-3  # metres: info.geodesic_distance against hops x grid
_ROTATION_TOLERANCE = 1.0  # degrees off a multiple of 90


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


# ---------------------------------------------------------------------- reading
def read_episode_items(
    source: SoundSpacesSource, path: Path, split: str, check: EpisodeFileCheck, limit: int | None
) -> list[Episode]:
    """The episodes of one episode file of ``source``'s split ``split`` (its first ``limit``
    when given), each added to ``check``."""
    items = read_json_gz(path)["episodes"]
    if limit is not None:
        items = items[: max(0, limit)]
    check.files += 1
    out = []
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise DataError(f"episode {i} of {path} must be a JSON object, got {type(item).__name__}")
        out.append(_episode_from_item(source, item, split, path, i, check))
    return out


def _episode_from_item(
    source: SoundSpacesSource, item: dict, split: str, path: Path, i: int, check: EpisodeFileCheck
) -> Episode:
    scene_id, start_position, goal_position, quaternion, info, sound, episode_id = _item_fields(item, path, i)
    where = f"{path}: episode {episode_id!r}"
    if sound.lower().endswith(".wav"):  # SoundSpaces appends .wav itself; tolerate it here
        sound = sound[:-4]
    num_action = read_num_action(info.get("num_action"), where)
    try:
        item_split, index = source.locate(scene_id)
    except ValueError as err:
        raise DataError(f"{where}: {err}") from None
    if item_split != split:
        raise DataError(f"{where}: scene {scene_id!r} belongs to split {item_split!r}")
    scene = source.scene(split, index)
    start = _node_of(scene, "start", start_position, source.position_tolerance, where)
    goal = _node_of(scene, "goal", goal_position, source.position_tolerance, where)
    heading = _start_heading(quaternion, where)
    own = own_record(item)
    if own is not None:
        dynamic, seed, scenario = _own_extras(own, (start, goal, heading), where)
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


def _item_fields(
    item: dict, path: Path, i: int
) -> tuple[str, np.ndarray, np.ndarray, tuple[float, ...], dict, str, str]:
    """An episode's scene_id, start and goal positions, start rotation (x, y, z, w), info,
    sound and episode_id; a missing or malformed one is refused naming the episode."""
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
    return scene_id, start_position, goal_position, (qx, qy, qz, qw), info, sound, episode_id


def _node_of(scene: SoundSpacesScene, what: str, position: np.ndarray, tolerance: float, where: str) -> int:
    """The node ``position`` stands on (:meth:`SoundSpacesScene.place`), or a DataError."""
    try:
        return scene.place(position, tolerance)
    except MisplacedPosition as err:
        raise DataError(
            f"{where}: {what} position {position.tolist()} {err}; SoundSpaces refuses it too "
            "('Position misalignment')"
        ) from None


def _start_heading(quaternion: tuple[float, ...], where: str) -> int:
    """The heading of a start rotation that turns about +Y by a multiple of 90 degrees."""
    qx, qy, qz, qw = quaternion
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    rotation = math.degrees(2.0 * math.atan2(qy, qw))  # the signed angle about +Y
    off = abs(rotation - 90.0 * round(rotation / 90.0))
    if norm == 0 or max(abs(qx), abs(qz)) > 1e-3 * norm or off > _ROTATION_TOLERANCE:
        raise DataError(
            f"{where}: start_rotation {[qx, qy, qz, qw]} is not a turn about +Y by a multiple of 90 "
            "degrees (agents face one of four headings)"
        )
    return heading_for_rotation(round(rotation / 90.0) * 90.0)


def _own_extras(
    own: dict, placed: tuple[int, int, int], where: str
) -> tuple[bool, int, EpisodeScenario | None]:
    """(dynamic, seed, scenario) from a file of this package's ``info.sb3_davnav`` record, whose
    start node, goal node and heading must be ``placed``'s."""
    try:
        recorded = (int(own["start_node"]), int(own["source_node"]), int(own["start_heading"]) % 360)
        dynamic, seed = bool(own["dynamic"]), int(own["seed"])
        scenario = own.get("scenario")
        scenario = None if scenario is None else EpisodeScenario.from_dict(scenario)
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise DataError(f"{where}: info.sb3_davnav is malformed: {type(err).__name__}: {err}") from None
    if recorded != placed:
        raise DataError(
            f"{where}: info.sb3_davnav records start node, goal node, heading {recorded} but the "
            f"positions and rotation give {placed}"
        )
    return dynamic, seed, scenario
