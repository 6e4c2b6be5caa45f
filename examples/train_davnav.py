"""Train the small DAV-Nav on the dynamic AudioGoal task as the cpu recipe does: clone the
shortest-path oracle, then (optionally) fine-tune with PPO; watch it with
``tensorboard --logdir runs/example`` (cloning/ curves, then nav/ and eval/ of the PPO phase);
it ends with the validation table of the model beside the oracle's and random moves'.

    python examples/train_davnav.py                     # 20,000 decisions, no PPO: ~6 min on 2 cores
    python examples/train_davnav.py --timesteps 120000  # then 120,000 PPO steps (~14 min more)
    python examples/train_davnav.py --decisions 200 --epochs 1 --timesteps 64 --n-steps 16 --map-size 32 \\
        --max-episode-steps 8 --eval-freq 32 --eval-episodes 1   # a try in seconds (the test suite's run)

PPO alone, from scratch, stays near 0 % success in the steps a CPU affords; cloning first
is what makes the agent succeed (docs/learning.md).
"""
import argparse
from pathlib import Path

import torch

import sb3_davnav  # noqa: F401  (registers AudioGoal-v0 and DynamicAudioGoal-v0)
from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.envs.kinds import Condition, EnvConfig
from sb3_davnav.evaluation.callbacks import NavigationEvalCallback, NavigationMetricsCallback
from sb3_davnav.evaluation.evaluate import AgentSpec, evaluate, markdown_tables
from sb3_davnav.formats.model_files import save_model
from sb3_davnav.formats.zoo import scheduled
from sb3_davnav.training.dagger import clone_oracle
from sb3_davnav.training.recipes import recipe

if __name__ == "__main__":  # evaluate() starts worker processes: keep the guard
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--decisions", type=int, default=20_000, help="decisions recorded for cloning (default 20,000)")
    parser.add_argument("--epochs", type=int, default=12, help="cloning epochs (default 12)")
    parser.add_argument("--timesteps", type=int, default=0, help="PPO steps after the cloning (default 0: none)")
    parser.add_argument("--n-steps", type=int, default=128, help="steps per env per PPO rollout (default 128)")
    parser.add_argument("--map-size", type=int, default=64, help="geometric-map crop in 0.1 m cells (default 64)")
    parser.add_argument("--max-episode-steps", type=int, help="decisions per episode (default: the env's limit)")
    parser.add_argument("--eval-freq", type=int, default=10_000, help="evaluate every N PPO steps (default 10,000)")
    parser.add_argument("--eval-episodes", type=int, default=10, help="episodes per sound split (default 10)")
    parser.add_argument("--output", default="runs/example", help="folder of davnav.zip and the TensorBoard logs")
    args = parser.parse_args()

    cpu = recipe("cpu")  # its PPO settings, env kwargs (the oracle's action in info) and policy options
    env = EnvConfig("DynamicAudioGoal-v0", {"action_space": "waypoints", "waypoint_grid": 3, "maps": ["geometric"],
                                            "map_size": args.map_size, **cpu.env_kwargs},
                    max_episode_steps=args.max_episode_steps)
    torch.set_num_threads(1)  # small models on few cores: one thread is fastest
    venv = env.make_vec(n_envs=cpu.n_envs, seed=0, subprocess=True)
    policy_kwargs = {"profile": "small", "features_extractor_kwargs": dict(cpu.extractor_kwargs), **cpu.policy_kwargs}
    hyperparams = {**scheduled(cpu.hyperparams), "n_steps": args.n_steps, "batch_size": args.n_steps * cpu.n_envs // 2}
    model = DAVNavPPO("DAVNavPolicy", venv, policy_kwargs=policy_kwargs, tensorboard_log=args.output, seed=0,
                      **hyperparams)

    # 1. Clone the oracle: record its decisions (half of them random moves it recovers from), then learn them.
    summary = clone_oracle(model, venv, {"decisions": args.decisions, "epochs": args.epochs}, eval_env=env,
                           eval_episodes=args.eval_episodes, close_env=args.timesteps == 0)
    print(f"cloned: agreement with the oracle {summary['agreement']:.2f} in {summary['seconds'] / 60:.1f} min")

    # 2. Optionally fine-tune with PPO (the recipe's: the critic first, then a cloning term that decays to 0).
    evaluator = None
    if args.timesteps:
        evaluator = NavigationEvalCallback(eval_freq=args.eval_freq, n_eval_episodes=args.eval_episodes, env_config=env)
        model.learn(args.timesteps, callback=[NavigationMetricsCallback(), evaluator])
        venv.close()
    path = save_model(model, Path(args.output) / "davnav.zip", {**env.to_json(), "label": "DAV-Nav (small)"})
    last = evaluator.last_results if evaluator is not None else summary.get("validation_curve", [{}])[-1]
    print(f"saved {path}; last evaluation: {last}")

    # 3. The validation table, beside the oracle (a ceiling) and random moves: the full task, untruncated.
    agents = [AgentSpec(str(path), env, "DAV-Nav (small)"), AgentSpec("random", env), AgentSpec("oracle", env)]
    conditions = [Condition(sounds, "clean", "val") for sounds in ("heard", "unheard")]
    print(markdown_tables(evaluate(agents, conditions, num_episodes=args.eval_episodes, workers=2)))
