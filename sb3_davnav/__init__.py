"""sb3-davnav: audio-visual navigation toward static and moving sound sources for
Stable-Baselines3, with an embedded simulator.

Importing the package registers the Gymnasium ids ``AudioGoal-v0`` and
``DynamicAudioGoal-v0``, and the ids that carry each model's env configuration
(``DAVNav-Small-Dynamic-v0``...; see :mod:`sb3_davnav.envs`).
"""

from typing import TYPE_CHECKING, Any

from sb3_davnav.common.versions import __version__
from sb3_davnav.datasets.base import SceneSource
from sb3_davnav.datasets.embedded import FAMILIES, EmbeddedSceneSource, load_scene
from sb3_davnav.envs import AudioGoalEnv, make_audiogoal, register_envs
from sb3_davnav.world.scene import Scene

register_envs()

# Policies, callbacks and evaluation import torch and SB3 (about 2 s): they load on first
# use, so that env worker processes and rl-zoo's --gym-packages import stays light.
_LAZY = {
    "AVNavPolicy": "sb3_davnav.policies",
    "AVWaNPolicy": "sb3_davnav.policies",
    "DAVNavPolicy": "sb3_davnav.policies",
    "GRUPolicy": "sb3_davnav.policies",
    "AVNavExtractor": "sb3_davnav.policies",
    "AVWaNExtractor": "sb3_davnav.policies",
    "DAVNavExtractor": "sb3_davnav.policies",
    "DAVNavPPO": "sb3_davnav.algorithms",
    "NavigationMetricsCallback": "sb3_davnav.evaluation.callbacks",
    "NavigationEvalCallback": "sb3_davnav.evaluation.callbacks",
    "UpdateCheckpointCallback": "sb3_davnav.evaluation.callbacks",
    "NavigationProgressCallback": "sb3_davnav.evaluation.callbacks",
    "StartDistanceCurriculum": "sb3_davnav.evaluation.callbacks",
    "CloneOracleCallback": "sb3_davnav.training.dagger",
    "HParamsCallback": "sb3_davnav.evaluation.callbacks",
    "EnvConfig": "sb3_davnav.envs.kinds",
    "Condition": "sb3_davnav.envs.kinds",
    "env_config_for": "sb3_davnav.envs.kinds",
    "AgentSpec": "sb3_davnav.evaluation.evaluate",
    "evaluate": "sb3_davnav.evaluation.evaluate",
    "markdown_tables": "sb3_davnav.evaluation.evaluate",
    "write_results": "sb3_davnav.evaluation.evaluate",
    "save_model": "sb3_davnav.formats.model_files",
    "load_model": "sb3_davnav.formats.model_files",
    "read_env_config": "sb3_davnav.formats.model_files",
    "SoundBank": "sb3_davnav.world.sounds",
}

if TYPE_CHECKING:  # what the lazy names are, for type checkers and IDEs (not run)
    from sb3_davnav.algorithms import DAVNavPPO
    from sb3_davnav.envs.kinds import Condition, EnvConfig, env_config_for
    from sb3_davnav.evaluation.callbacks import (
        HParamsCallback,
        NavigationEvalCallback,
        NavigationMetricsCallback,
        NavigationProgressCallback,
        StartDistanceCurriculum,
        UpdateCheckpointCallback,
    )
    from sb3_davnav.evaluation.evaluate import AgentSpec, evaluate, markdown_tables, write_results
    from sb3_davnav.formats.model_files import load_model, read_env_config, save_model
    from sb3_davnav.policies import (
        AVNavExtractor,
        AVNavPolicy,
        AVWaNExtractor,
        AVWaNPolicy,
        DAVNavExtractor,
        DAVNavPolicy,
        GRUPolicy,
    )
    from sb3_davnav.training.dagger import CloneOracleCallback
    from sb3_davnav.world.sounds import SoundBank


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'sb3_davnav' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


# Listed in full (not built from _LAZY) so that linters and type checkers read it.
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
    "AVNavPolicy",
    "AVWaNPolicy",
    "DAVNavPolicy",
    "GRUPolicy",
    "AVNavExtractor",
    "AVWaNExtractor",
    "DAVNavExtractor",
    "DAVNavPPO",
    "NavigationMetricsCallback",
    "NavigationEvalCallback",
    "UpdateCheckpointCallback",
    "NavigationProgressCallback",
    "StartDistanceCurriculum",
    "CloneOracleCallback",
    "HParamsCallback",
    "EnvConfig",
    "Condition",
    "env_config_for",
    "AgentSpec",
    "evaluate",
    "markdown_tables",
    "write_results",
    "save_model",
    "load_model",
    "read_env_config",
    "SoundBank",
]
