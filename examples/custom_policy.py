"""A custom policy built from the package's extractors: DAV-Nav's depth, audio and fusion
encoders, plus a small encoder of AV-WaN's acoustic map, on a GRU (or LSTM) core, trained as
the cpu recipe trains: clone the shortest-path oracle first, then (optionally) PPO.

    python examples/custom_policy.py                      # 20,000 cloned decisions, as train_davnav.py
    python examples/custom_policy.py --timesteps 20000    # then 20,000 PPO steps
    python examples/custom_policy.py --decisions 100 --epochs 1 --timesteps 32 --n-steps 16 --map-size 32 \\
        --episodes 2                                      # a quick try (the test suite's run)

It prints the validation table of the policy beside the oracle's (a ceiling) and the random
baseline's. PPO alone, from scratch, stays near 0 % success in the steps a CPU affords;
cloning first is what makes the agent succeed (docs/learning.md).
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
from sb3_davnav.evaluation.evaluate import AgentSpec, evaluate, markdown_tables
from sb3_davnav.formats.model_files import save_model
from sb3_davnav.formats.zoo import scheduled
from sb3_davnav.policies import DAVNavExtractor, GRUPolicy
from sb3_davnav.training.dagger import clone_oracle
from sb3_davnav.training.recipes import recipe


class DAVNavWithAcousticMap(BaseFeaturesExtractor):
    """DAVNavExtractor's features, concatenated with an MLP embedding of the acoustic map."""

    def __init__(self, observation_space: spaces.Dict, profile: str = "small", acoustic_dim: int = 32,
                 **davnav_kwargs) -> None:
        davnav = DAVNavExtractor(observation_space, profile=profile, **davnav_kwargs)  # depth, audio, geometric map
        super().__init__(observation_space, davnav.features_dim + acoustic_dim)
        self.davnav = davnav
        cells = int(np.prod(observation_space["acoustic_map"].shape))
        self.acoustic = nn.Sequential(nn.Flatten(), nn.Linear(cells, acoustic_dim), nn.ReLU())

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        return th.cat([self.davnav(observations), self.acoustic(observations["acoustic_map"])], dim=1)


if __name__ == "__main__":  # evaluate() starts worker processes: keep the guard
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--decisions", type=int, default=20_000, help="decisions recorded for cloning (default 20,000)")
    parser.add_argument("--epochs", type=int, default=12, help="cloning epochs (default 12)")
    parser.add_argument("--timesteps", type=int, default=0, help="PPO steps after the cloning (default 0: none)")
    parser.add_argument("--n-steps", type=int, default=128, help="steps per env per PPO rollout (default 128)")
    parser.add_argument("--map-size", type=int, default=64, help="geometric-map crop in 0.1 m cells (default 64)")
    parser.add_argument("--max-episode-steps", type=int,
                        help="decisions per training episode (default: none); the evaluation is the full task")
    parser.add_argument("--episodes", type=int, default=50, help="validation episodes per sound split (default 50)")
    parser.add_argument("--workers", type=int, default=2, help="evaluation processes (default 2)")
    parser.add_argument("--output", default="runs/custom_policy/model.zip", help="where the model is saved")
    args = parser.parse_args()
    th.set_num_threads(1)
    cpu = recipe("cpu")  # its PPO settings, env kwargs (the oracle's action in info) and extractor options
    env = EnvConfig("DynamicAudioGoal-v0", {"action_space": "waypoints", "waypoint_grid": 3,
                                            "maps": ["geometric", "acoustic"], "map_size": args.map_size,
                                            **cpu.env_kwargs},
                    max_episode_steps=args.max_episode_steps)
    venv = env.make_vec(n_envs=cpu.n_envs, seed=0, subprocess=True)
    policy_kwargs = dict(
        features_extractor_class=DAVNavWithAcousticMap,
        features_extractor_kwargs=dict(profile="small", **cpu.extractor_kwargs),
        hidden_size=64,  # the GRU's units
        recurrent_type="gru",  # or "lstm"
        net_arch=dict(pi=[64], vf=[64]),  # MLPs between the core and each head
        **cpu.policy_kwargs,
    )
    hyperparams = {**scheduled(cpu.hyperparams), "n_steps": args.n_steps, "batch_size": args.n_steps * cpu.n_envs // 2}
    model = DAVNavPPO(GRUPolicy, venv, policy_kwargs=policy_kwargs, seed=0, **hyperparams)
    print(f"{type(model.policy.features_extractor).__name__}: {model.policy.features_dim} features -> "
          f"{model.policy.recurrent_core}; {sum(p.numel() for p in model.policy.parameters()):,} parameters")

    # 1. Clone the oracle (its decisions, half of them from random moves it recovers from).
    summary = clone_oracle(model, venv, {"decisions": args.decisions, "epochs": args.epochs},
                           close_env=args.timesteps == 0)
    print(f"cloned: agreement with the oracle {summary['agreement']:.2f} in {summary['seconds'] / 60:.1f} min")
    # 2. Optionally fine-tune with PPO (the recipe's: the critic first, then a cloning term that decays to 0).
    if args.timesteps:
        model.learn(args.timesteps)
        venv.close()
    path = save_model(model, args.output, {**env.to_json(), "label": "custom policy"})

    # 3. The validation table, beside the oracle (a ceiling) and random moves: the full task.
    # The file names this script's extractor class, which only unpickling rebuilds: trusted, as our own file.
    agents = [AgentSpec(str(path), env, "custom policy", trust_model_file=True), AgentSpec("random", env),
              AgentSpec("oracle", env)]
    conditions = [Condition(sounds, "clean", "val") for sounds in ("heard", "unheard")]
    print(markdown_tables(evaluate(agents, conditions, num_episodes=args.episodes, workers=args.workers)))
