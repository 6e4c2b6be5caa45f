"""sb3-davnav: audio-visual navigation toward static and moving sound sources for
Stable-Baselines3, with an embedded simulator.

Importing the package registers the Gymnasium ids ``AudioGoal-v0`` and
``DynamicAudioGoal-v0``.
"""

from sb3_davnav.datasets.embedded import FAMILIES, EmbeddedSceneSource, SceneSource, load_scene
from sb3_davnav.envs import AudioGoalEnv, make_audiogoal, register_envs
from sb3_davnav.world.scene import Scene

__version__ = "0.1.0"

register_envs()

__all__ = [
    "FAMILIES",
    "AudioGoalEnv",
    "EmbeddedSceneSource",
    "Scene",
    "SceneSource",
    "load_scene",
    "make_audiogoal",
    "register_envs",
    "__version__",
]
