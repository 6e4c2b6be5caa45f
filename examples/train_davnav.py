"""Train the small DAV-Nav on the dynamic AudioGoal task; watch it with
``tensorboard --logdir runs/example`` (nav/ and eval/ curves, eval images).

    python examples/train_davnav.py --timesteps 5000   # default 100,000 PPO steps
    python examples/train_davnav.py --timesteps 64 --n-steps 16 --map-size 32 --max-episode-steps 8 \\
        --eval-freq 32 --eval-episodes 1                # a try in seconds (the test suite's run)
"""
import argparse
from pathlib import Path

import torch

import sb3_davnav  # noqa: F401  (registers AudioGoal-v0 and DynamicAudioGoal-v0)
from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.callbacks import NavigationEvalCallback, NavigationMetricsCallback
from sb3_davnav.model_files import save_model
from sb3_davnav.model_kinds import EnvConfig

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=100_000, help="PPO steps (default 100,000)")
    parser.add_argument("--n-steps", type=int, default=150, help="steps per env per PPO rollout (default 150)")
    parser.add_argument("--map-size", type=int, default=64, help="geometric-map crop in 0.1 m cells (default 64)")
    parser.add_argument("--max-episode-steps", type=int, help="decisions per episode (default: the env's limit)")
    parser.add_argument("--eval-freq", type=int, default=10_000, help="evaluate every N steps (default 10,000)")
    parser.add_argument("--eval-episodes", type=int, default=10, help="episodes per sound split (default 10)")
    parser.add_argument("--output", default="runs/example", help="folder of davnav.zip and the TensorBoard logs")
    args = parser.parse_args()
    env = EnvConfig("DynamicAudioGoal-v0", {"action_space": "waypoints", "waypoint_grid": 3, "maps": ["geometric"],
                                            "map_size": args.map_size}, max_episode_steps=args.max_episode_steps)
    torch.set_num_threads(1)  # small models on few cores: one thread is fastest
    venv = env.make_vec(n_envs=2, seed=0)
    model = DAVNavPPO("DAVNavPolicy", venv, policy_kwargs={"profile": "small"}, n_steps=args.n_steps,
                      tensorboard_log=args.output, seed=0)
    evaluator = NavigationEvalCallback(eval_freq=args.eval_freq, n_eval_episodes=args.eval_episodes, env_config=env)
    model.learn(args.timesteps, callback=[NavigationMetricsCallback(), evaluator])
    path = save_model(model, Path(args.output) / "davnav.zip", {**env.to_json(), "label": "DAV-Nav (small)"})
    print(f"saved {path}; last evaluation: {evaluator.last_results}")
