"""Navigate toward your own sounds: a folder of .wav files (any rate, mono or stereo,
trimmed or padded to one second) becomes a SoundBank with heard / val / unheard splits; the
small DAV-Nav learns on the heard ones as the cpu recipe trains (it clones the shortest-path
oracle, then optionally PPO) and is evaluated on heard and unheard ones.

    python examples/own_sounds.py FOLDER      # without FOLDER a few demo sounds are written first
    python examples/own_sounds.py --decisions 100 --epochs 1 --timesteps 32 --n-steps 16 --map-size 32 \\
        --episodes 2                          # a quick try (the test suite's run)

The folder is named by path (``sounds=FOLDER``), as a zoo file's ``env_kwargs`` or
``sb3-davnav train --sounds FOLDER`` would: each process, the evaluation's workers
included, reads it once. PPO alone, from scratch, stays near 0 % success in the steps a CPU
affords; cloning first is what makes the agent succeed (docs/learning.md).
"""
import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
import scipy.io.wavfile
import torch

import sb3_davnav  # noqa: F401
from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.envs.kinds import Condition, EnvConfig
from sb3_davnav.evaluation.evaluate import AgentSpec, evaluate, markdown_tables
from sb3_davnav.formats.model_files import save_model
from sb3_davnav.formats.zoo import scheduled
from sb3_davnav.training.dagger import clone_oracle
from sb3_davnav.training.recipes import recipe
from sb3_davnav.world.sounds import SoundBank


def write_demo_sounds(folder: Path, count: int = 12, rate: int = 22050) -> Path:
    """Tones, chirps and noise bursts as 16-bit wav files (stand-ins for real recordings)."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    t = np.arange(rate) / rate
    for i in range(count):
        f0 = 200.0 * 2 ** (i / 4)
        kind = ("tone", "chirp", "noise")[i % 3]
        if kind == "tone":
            x = np.sin(2 * np.pi * f0 * t) * (1 + 0.5 * np.sin(2 * np.pi * 3 * t))
        elif kind == "chirp":
            x = np.sin(2 * np.pi * (f0 * t + 2 * f0 * t**2))
        else:
            x = rng.standard_normal(rate) * (np.sin(2 * np.pi * (2 + i) * t) > 0)
        samples = (0.5 * x / np.abs(x).max() * 32767).astype(np.int16)
        scipy.io.wavfile.write(folder / f"{kind}_{i:02d}.wav", rate, samples)
    return folder


if __name__ == "__main__":  # evaluate() starts worker processes: keep the guard
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", nargs="?", help="a folder of .wav files (default: write demo sounds)")
    parser.add_argument("--decisions", type=int, default=20_000, help="decisions recorded for cloning (default 20,000)")
    parser.add_argument("--epochs", type=int, default=12, help="cloning epochs (default 12)")
    parser.add_argument("--timesteps", type=int, default=0, help="PPO steps after the cloning (default 0: none)")
    parser.add_argument("--n-steps", type=int, default=128, help="steps per env per PPO rollout (default 128)")
    parser.add_argument("--map-size", type=int, default=64, help="geometric-map crop in 0.1 m cells (default 64)")
    parser.add_argument("--max-episode-steps", type=int,
                        help="decisions per training episode (default: none); the evaluation is the full task")
    parser.add_argument("--episodes", type=int, default=50, help="test episodes per sound split (default 50)")
    parser.add_argument("--workers", type=int, default=2, help="evaluation processes (default 2)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    folder = Path(args.folder) if args.folder else write_demo_sounds(Path("runs/own_sounds/wav"))
    bank = SoundBank.from_path(folder)  # what sounds=FOLDER reads; SoundBank.from_folder(folder, split_file=...)
    print(bank, "heard:", bank.names("heard"), "unheard:", bank.names("unheard"))

    # The oracle walks to a moving source of one of the heard sounds.
    env = gym.make("DynamicAudioGoal-v0", sounds=str(folder), sound_split="heard", split="val")
    obs, info = env.reset(seed=0)
    print("episode sound:", env.unwrapped.episode.sound)
    while True:
        obs, reward, terminated, truncated, info = env.step(env.unwrapped.oracle_action())
        if terminated or truncated:
            break
    print(f"oracle: success {info['success']}, DSPL {info['dspl']:.2f}")

    # Train on the heard sounds as the cpu recipe does: clone the oracle, then (optionally) PPO ...
    cpu = recipe("cpu")  # its PPO settings, env kwargs (the oracle's action in info) and policy options
    config = EnvConfig("DynamicAudioGoal-v0", {"sounds": str(folder), "action_space": "waypoints", "waypoint_grid": 3,
                                               "maps": ["geometric"], "map_size": args.map_size, **cpu.env_kwargs},
                       max_episode_steps=args.max_episode_steps)
    venv = config.make_vec(n_envs=cpu.n_envs, seed=0, subprocess=True)
    policy_kwargs = {"profile": "small", "features_extractor_kwargs": dict(cpu.extractor_kwargs), **cpu.policy_kwargs}
    hyperparams = {**scheduled(cpu.hyperparams), "n_steps": args.n_steps, "batch_size": args.n_steps * cpu.n_envs // 2}
    model = DAVNavPPO("DAVNavPolicy", venv, policy_kwargs=policy_kwargs, seed=0, **hyperparams)
    summary = clone_oracle(model, venv, {"decisions": args.decisions, "epochs": args.epochs},
                           close_env=args.timesteps == 0)
    print(f"cloned: agreement with the oracle {summary['agreement']:.2f} in {summary['seconds'] / 60:.1f} min")
    if args.timesteps:
        model.learn(args.timesteps)
        venv.close()
    path = save_model(model, "runs/own_sounds/davnav.zip", {**config.to_json(), "label": "DAV-Nav (own sounds)"})
    # ... and evaluate on heard and unheard sounds (test scenes, the full task), in worker processes (the file
    # keeps the folder's path), beside the oracle (a ceiling) and random moves.
    agents = [AgentSpec(str(path), config, "DAV-Nav (own sounds)"), AgentSpec("random", config),
              AgentSpec("oracle", config)]
    conditions = [Condition("heard"), Condition("unheard")]
    results = evaluate(agents, conditions, num_episodes=args.episodes, workers=args.workers)
    print(markdown_tables(results))
