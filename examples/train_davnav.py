"""Train the small DAV-Nav on the dynamic AudioGoal task; watch it with
``tensorboard --logdir runs/example`` (nav/ and eval/ curves, eval images).

    python examples/train_davnav.py --timesteps 5000   # default 100,000 PPO steps
"""
import argparse
import os

import torch

import sb3_davnav  # noqa: F401  (registers AudioGoal-v0 and DynamicAudioGoal-v0)
from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.callbacks import NavigationEvalCallback, NavigationMetricsCallback
from sb3_davnav.model_files import save_model
from sb3_davnav.model_kinds import EnvConfig

TINY = os.environ.get("SB3_DAVNAV_EXAMPLE_TINY") == "1"  # the test suite's smoke run
env = EnvConfig("DynamicAudioGoal-v0", {"action_space": "waypoints", "waypoint_grid": 3, "maps": ["geometric"],
                                        "map_size": 32 if TINY else 64}, max_episode_steps=8 if TINY else None)

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=64 if TINY else 100_000, help="PPO steps (default 100,000)")
    args = parser.parse_args()
    torch.set_num_threads(1)  # small models on few cores: one thread is fastest
    venv = env.make_vec(n_envs=2, seed=0)
    model = DAVNavPPO("DAVNavPolicy", venv, policy_kwargs={"profile": "small"}, n_steps=16 if TINY else 150,
                      tensorboard_log="runs/example", seed=0)
    evaluator = NavigationEvalCallback(
        eval_freq=32 if TINY else 10_000, n_eval_episodes=1 if TINY else 10, env_config=env
    )
    model.learn(args.timesteps, callback=[NavigationMetricsCallback(), evaluator])
    path = save_model(model, "runs/example/davnav.zip", {**env.to_json(), "label": "DAV-Nav (small)"})
    print(f"saved {path}; last evaluation: {evaluator.last_results}")
