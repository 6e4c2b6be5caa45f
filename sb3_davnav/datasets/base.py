"""The interface every scene source implements: where an env takes its scenes from.

A :class:`SceneSource` names its scenes by split and index and builds (or reads) each as a
:class:`~sb3_davnav.world.scene.Scene`. The embedded families
(:class:`~sb3_davnav.datasets.embedded.EmbeddedSceneSource`) and the reader of the real
SoundSpaces data (:class:`~sb3_davnav.datasets.soundspaces.SoundSpacesSource`) are two
implementations; an env and the episode files (:mod:`sb3_davnav.datasets.episodes`) see
only this interface.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING

from sb3_davnav.common.validation import check_choice
from sb3_davnav.world.scene import Scene

if TYPE_CHECKING:  # pragma: no cover
    from sb3_davnav.datasets.episodes import Episode

__all__ = ["SceneSource"]


class SceneSource(ABC):
    """Where an env takes its scenes from: a family's splits of :class:`Scene` objects.

    The embedded families are sources (``EmbeddedSceneSource("replica_like")``); the
    SoundSpaces reader provides another behind the same small interface.
    """

    name: str
    grid_size: float
    sample_rate: int

    @abstractmethod
    def splits(self) -> dict[str, int]:
        """The number of scenes of each split, e.g. ``{"train": 9, "val": 4, "test": 5}``."""

    def count(self, split: str) -> int:
        """The number of scenes of ``split`` (one of :meth:`splits`)."""
        counts = self.splits()
        return counts[check_choice("split", split, counts)]

    @abstractmethod
    def scene(self, split: str, index: int) -> Scene:
        """The ``index``-th scene of ``split``."""

    def largest_plan(self) -> tuple[float, float]:
        """(width, length) in metres that every scene's plan of every split fits in: what
        an env pads its rendered frames to, so that they keep one size across scenes. This
        reads every scene; a source that knows a bound without that overrides it."""
        sizes = [
            (self.scene(split, index).plan.width, self.scene(split, index).plan.length)
            for split, count in self.splits().items()
            for index in range(count)
        ]
        return max(w for w, _ in sizes), max(length for _, length in sizes)

    def fixed_episodes(self, split: str) -> list[Episode] | None:
        """The evaluation episodes this source ships for ``split`` (a dataset's own episode
        files), which an env's ``episodes="fixed"`` replays; None (this default) when it ships
        none, and the env draws its seeded fixed set instead."""
        return None

    def locate(self, scene_id: str) -> tuple[str, int]:
        """``(split, index)`` of a scene name as written in episode files."""
        for split, count in self.splits().items():
            for index in range(count):
                if self.scene(split, index).name == scene_id:
                    return split, index
        raise ValueError(f"scene_id {scene_id!r} is not a scene of {self.name}")
