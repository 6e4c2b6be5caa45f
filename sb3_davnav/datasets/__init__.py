"""Scene sources behind one interface (:class:`SceneSource`): the embedded procedural
families, the real SoundSpaces 1.0 layout and an exporter of embedded scenes to that layout;
and the episodes they hold (:mod:`sb3_davnav.datasets.episodes`)."""

from sb3_davnav.datasets.base import SceneSource
from sb3_davnav.datasets.embedded import (
    FAMILIES,
    SPLITS,
    EmbeddedSceneSource,
    cache_dir,
    load_scene,
    scene_count,
)
from sb3_davnav.datasets.export import export_soundspaces
from sb3_davnav.datasets.soundspaces import SoundSpacesScene, SoundSpacesSource

__all__ = [
    "FAMILIES",
    "SPLITS",
    "EmbeddedSceneSource",
    "SceneSource",
    "SoundSpacesScene",
    "SoundSpacesSource",
    "cache_dir",
    "export_soundspaces",
    "load_scene",
    "scene_count",
]
