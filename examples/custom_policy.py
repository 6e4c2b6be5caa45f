"""A custom policy built from the package's extractors: DAV-Nav's depth, audio and fusion
encoders, plus a small encoder of AV-WaN's acoustic map, on a GRU (or LSTM) core."""
import os

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

import sb3_davnav  # noqa: F401
from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.evaluation import ModelAgent, evaluate_in_process, fixed_episodes, summarize
from sb3_davnav.model_kinds import Condition, EnvConfig
from sb3_davnav.policies import DAVNavExtractor, GRUPolicy

TINY = os.environ.get("SB3_DAVNAV_EXAMPLE_TINY") == "1"  # the test suite's smoke run


class DAVNavWithAcousticMap(BaseFeaturesExtractor):
    """DAVNavExtractor's features, concatenated with an MLP embedding of the acoustic map."""

    def __init__(self, observation_space: spaces.Dict, profile: str = "small", acoustic_dim: int = 32) -> None:
        davnav = DAVNavExtractor(observation_space, profile=profile)  # reads depth, spectrogram, geometric_map
        super().__init__(observation_space, davnav.features_dim + acoustic_dim)
        self.davnav = davnav
        cells = int(np.prod(observation_space["acoustic_map"].shape))
        self.acoustic = nn.Sequential(nn.Flatten(), nn.Linear(cells, acoustic_dim), nn.ReLU())

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        return th.cat([self.davnav(observations), self.acoustic(observations["acoustic_map"])], dim=1)


if __name__ == "__main__":
    th.set_num_threads(1)
    env = EnvConfig("DynamicAudioGoal-v0", {"action_space": "waypoints", "waypoint_grid": 3,
                                            "maps": ["geometric", "acoustic"], "map_size": 32 if TINY else 64},
                    max_episode_steps=8 if TINY else None)
    venv = env.make_vec(n_envs=2, seed=0)
    policy_kwargs = dict(
        features_extractor_class=DAVNavWithAcousticMap,
        features_extractor_kwargs=dict(profile="small"),
        hidden_size=64,  # the GRU's units
        recurrent_type="gru",  # or "lstm"
        net_arch=dict(pi=[64], vf=[64]),  # MLPs between the core and each head
    )
    model = DAVNavPPO(GRUPolicy, venv, policy_kwargs=policy_kwargs, n_steps=16 if TINY else 150, seed=0)
    print(f"{type(model.policy.features_extractor).__name__}: {model.policy.features_dim} features -> "
          f"{model.policy.recurrent_core}; {sum(p.numel() for p in model.policy.parameters()):,} parameters")
    model.learn(32 if TINY else 20_000)
    config = env.for_condition(Condition("heard", "clean", "val"))
    records, _ = evaluate_in_process(ModelAgent(model), config, fixed_episodes(config, 2 if TINY else 50))
    print("validation, heard sounds:", summarize(records))
