"""Navigate toward your own sounds: a folder of .wav files (any rate, mono or stereo,
trimmed or padded to one second) becomes a SoundBank with heard / val / unheard splits.

``python examples/own_sounds.py FOLDER``; without FOLDER a few demo sounds are written first.
"""
import os
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import scipy.io.wavfile
import torch

import sb3_davnav  # noqa: F401
from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.evaluation import AgentSpec, evaluate, markdown_tables
from sb3_davnav.model_kinds import Condition, EnvConfig
from sb3_davnav.world.sounds import SoundBank

TINY = os.environ.get("SB3_DAVNAV_EXAMPLE_TINY") == "1"  # the test suite's smoke run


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


if __name__ == "__main__":
    torch.set_num_threads(1)
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else write_demo_sounds(Path("runs/own_sounds/wav"))
    bank = SoundBank.from_folder(folder)  # or split_file=... to choose the splits yourself
    print(bank, "heard:", bank.names("heard"), "unheard:", bank.names("unheard"))

    # The oracle walks to a moving source of one of the heard sounds.
    env = gym.make("DynamicAudioGoal-v0", sounds=bank, sound_split="heard", split="val")
    obs, info = env.reset(seed=0)
    print("episode sound:", env.unwrapped.episode.sound)
    while True:
        obs, reward, terminated, truncated, info = env.step(env.unwrapped.oracle_action())
        if terminated or truncated:
            break
    print(f"oracle: success {info['success']}, DSPL {info['dspl']:.2f}")

    # Train on the heard sounds (DummyVecEnv: the bank lives in this process) ...
    config = EnvConfig("DynamicAudioGoal-v0", {"sounds": bank, "action_space": "waypoints", "maps": ["geometric"],
                                               "map_size": 32 if TINY else 64}, max_episode_steps=8 if TINY else None)
    venv = config.make_vec(n_envs=2, seed=0)  # in this process: the bank holds its clips
    model = DAVNavPPO("DAVNavPolicy", venv, policy_kwargs={"profile": "small"}, n_steps=16 if TINY else 150, seed=0)
    model.learn(32 if TINY else 20_000)
    model.save("runs/own_sounds/davnav.zip")
    # ... and evaluate on heard and unheard sounds (workers=1: the bank is not sent to other processes).
    # A plain model.save has no sb3-davnav metadata, so loading it unpickles: trust the file this
    # script has just written (sb3_davnav.model_files.save_model would need no trust).
    model_spec = AgentSpec("runs/own_sounds/davnav.zip", config, "DAV-Nav (own sounds)", trust_model_file=True)
    agents = [model_spec, AgentSpec("oracle", config)]
    results = evaluate(agents, [Condition("heard"), Condition("unheard")], num_episodes=2 if TINY else 50, workers=1)
    print(markdown_tables(results))
