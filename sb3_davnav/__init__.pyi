# The package's public names, written once: type checkers and IDEs read this stub, and
# `sb3_davnav/__init__.py` reads it at import to load each name on first use (SPEC 1's
# lazy-loading stub, as scikit-image and NetworkX do). Add a name here and it is exported.
from sb3_davnav.algorithms import DAVNavPPO as DAVNavPPO
from sb3_davnav.common.versions import __version__ as __version__
from sb3_davnav.datasets.base import SceneSource as SceneSource
from sb3_davnav.datasets.embedded import FAMILIES as FAMILIES
from sb3_davnav.datasets.embedded import EmbeddedSceneSource as EmbeddedSceneSource
from sb3_davnav.datasets.embedded import load_scene as load_scene
from sb3_davnav.envs import AudioGoalEnv as AudioGoalEnv
from sb3_davnav.envs import make_audiogoal as make_audiogoal
from sb3_davnav.envs import register_envs as register_envs
from sb3_davnav.envs.kinds import Condition as Condition
from sb3_davnav.envs.kinds import EnvConfig as EnvConfig
from sb3_davnav.envs.kinds import env_config_for as env_config_for
from sb3_davnav.evaluation.callbacks import HParamsCallback as HParamsCallback
from sb3_davnav.evaluation.callbacks import NavigationEvalCallback as NavigationEvalCallback
from sb3_davnav.evaluation.callbacks import NavigationMetricsCallback as NavigationMetricsCallback
from sb3_davnav.evaluation.callbacks import NavigationProgressCallback as NavigationProgressCallback
from sb3_davnav.evaluation.callbacks import StartDistanceCurriculum as StartDistanceCurriculum
from sb3_davnav.evaluation.callbacks import UpdateCheckpointCallback as UpdateCheckpointCallback
from sb3_davnav.evaluation.evaluate import AgentSpec as AgentSpec
from sb3_davnav.evaluation.evaluate import evaluate as evaluate
from sb3_davnav.evaluation.evaluate import markdown_tables as markdown_tables
from sb3_davnav.evaluation.evaluate import write_results as write_results
from sb3_davnav.formats.model_files import load_model as load_model
from sb3_davnav.formats.model_files import read_env_config as read_env_config
from sb3_davnav.formats.model_files import save_model as save_model
from sb3_davnav.policies import AVNavExtractor as AVNavExtractor
from sb3_davnav.policies import AVNavPolicy as AVNavPolicy
from sb3_davnav.policies import AVWaNExtractor as AVWaNExtractor
from sb3_davnav.policies import AVWaNPolicy as AVWaNPolicy
from sb3_davnav.policies import DAVNavExtractor as DAVNavExtractor
from sb3_davnav.policies import DAVNavPolicy as DAVNavPolicy
from sb3_davnav.policies import GRUPolicy as GRUPolicy
from sb3_davnav.training.dagger import CloneOracleCallback as CloneOracleCallback
from sb3_davnav.world.scene import Scene as Scene
from sb3_davnav.world.sounds import SoundBank as SoundBank

__all__: list[str]
