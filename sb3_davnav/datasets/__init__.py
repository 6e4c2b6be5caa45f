"""Scene sources: the embedded procedural families (and, later, the real SoundSpaces layout)."""

from sb3_davnav.datasets.embedded import FAMILIES, SPLITS, cache_dir, load_scene, scene_count

__all__ = ["FAMILIES", "SPLITS", "cache_dir", "load_scene", "scene_count"]
