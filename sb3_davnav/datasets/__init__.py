"""Scene sources behind one interface (:class:`SceneSource`): the embedded procedural
families, the real SoundSpaces 1.0 layout and an exporter of embedded scenes to that layout;
and the episodes they hold (:mod:`sb3_davnav.datasets.episodes`)."""

import importlib
from typing import TYPE_CHECKING, Any

from sb3_davnav.datasets.base import SceneSource
from sb3_davnav.datasets.embedded import (
    FAMILIES,
    SPLITS,
    EmbeddedSceneSource,
    cache_dir,
    load_scene,
    scene_count,
)

if TYPE_CHECKING:
    from sb3_davnav.datasets.export import export_soundspaces
    from sb3_davnav.datasets.soundspaces import SoundSpacesScene, SoundSpacesSource

# The SoundSpaces reader and the exporter load on first use (networkx, gzip'd json, the
# restricted unpickler), so that `import sb3_davnav` stays light for those without the data.
_ON_USE = {
    "SoundSpacesScene": "sb3_davnav.datasets.soundspaces",
    "SoundSpacesSource": "sb3_davnav.datasets.soundspaces",
    "export_soundspaces": "sb3_davnav.datasets.export",
}


def __getattr__(name: str) -> Any:
    module = _ON_USE.get(name)
    if module is None:
        raise AttributeError(f"module 'sb3_davnav.datasets' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)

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
