"""sb3-davnav: audio-visual navigation toward static and moving sound sources for
Stable-Baselines3, with an embedded simulator."""

from sb3_davnav.datasets.embedded import FAMILIES, load_scene
from sb3_davnav.world.scene import Scene

__version__ = "0.1.0"

__all__ = ["FAMILIES", "Scene", "load_scene", "__version__"]
