"""A custom policy built from the package's extractors: DAV-Nav's depth, audio and fusion
encoders, plus a small encoder of AV-WaN's acoustic map, on a GRU (or LSTM) core.

    python examples/custom_policy.py                      # 20,000 PPO steps, 50 episodes
    python examples/custom_policy.py --timesteps 32 --n-steps 16 --map-size 32 --max-episode-steps 8 --episodes 2
"""
import argparse

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

import sb3_davnav  # noqa: F401
from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.envs.kinds import Condition, EnvConfig
from sb3_davnav.evaluation.evaluate import ModelAgent, evaluate_in_process, fixed_episodes, summarize
from sb3_davnav.policies import DAVNavExtractor, GRUPolicy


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
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=20_000, help="PPO steps (default 20,000)")
    parser.add_argument("--n-steps", type=int, default=150, help="steps per env per PPO rollout (default 150)")
    parser.add_argument("--map-size", type=int, default=64, help="geometric-map crop in 0.1 m cells (default 64)")
    parser.add_argument("--max-episode-steps", type=int, help="decisions per episode (default: the env's limit)")
    parser.add_argument("--episodes", type=int, default=50, help="validation episodes (default 50)")
    args = parser.parse_args()
    th.set_num_threads(1)
    env = EnvConfig("DynamicAudioGoal-v0", {"action_space": "waypoints", "waypoint_grid": 3,
                                            "maps": ["geometric", "acoustic"], "map_size": args.map_size},
                    max_episode_steps=args.max_episode_steps)
    venv = env.make_vec(n_envs=2, seed=0)
    policy_kwargs = dict(
        features_extractor_class=DAVNavWithAcousticMap,
        features_extractor_kwargs=dict(profile="small"),
        hidden_size=64,  # the GRU's units
        recurrent_type="gru",  # or "lstm"
        net_arch=dict(pi=[64], vf=[64]),  # MLPs between the core and each head
    )
    model = DAVNavPPO(GRUPolicy, venv, policy_kwargs=policy_kwargs, n_steps=args.n_steps, seed=0)
    print(f"{type(model.policy.features_extractor).__name__}: {model.policy.features_dim} features -> "
          f"{model.policy.recurrent_core}; {sum(p.numel() for p in model.policy.parameters()):,} parameters")
    model.learn(args.timesteps)
    config = env.for_condition(Condition("heard", "clean", "val"))
    records, _ = evaluate_in_process(ModelAgent(model), config, fixed_episodes(config, args.episodes))
    print("validation, heard sounds:", summarize(records))
