"""Tiny random envs with the navigation observation spaces, for the policy tests.

The env class is ``sb3_davnav.benchmarks.train.SyntheticNavEnv`` (random float32
channels-last observations, short random-length episodes, optional action mask); here it
gets small shapes so that tests stay fast: the 16 kHz spectrogram (65x26x2), a 32x32
geometric map, an 8x8 acoustic map. Depth stays 128x128 like the real sensor.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_davnav.benchmarks.train import SyntheticNavEnv

TINY_SPECTROGRAM = (65, 26, 2)
TINY_MAP = 32
TINY_ACOUSTIC_MAP = 8


def make_env(
    policy: str = "davnav",
    action_mask: bool = True,
    episode_length: tuple[int, int] = (2, 9),
    map_size: int = TINY_MAP,
    spectrogram_shape: tuple[int, int, int] = TINY_SPECTROGRAM,
) -> SyntheticNavEnv:
    """One tiny env with the spaces of ``policy`` ("avnav", "avwan", "davnav")."""
    return SyntheticNavEnv(
        policy=policy,
        spectrogram_shape=spectrogram_shape,
        map_size=map_size,
        acoustic_map_size=TINY_ACOUSTIC_MAP,
        episode_length=episode_length,
        action_mask=action_mask,
    )


def make_vec_env(n_envs: int = 2, seed: int = 0, **kwargs) -> DummyVecEnv:
    """``n_envs`` tiny envs (``make_env`` arguments), seeded ``seed``, ``seed + 1``, ..."""
    vec = DummyVecEnv([_factory(kwargs) for _ in range(n_envs)])
    vec.seed(seed)
    return vec


def _factory(kwargs: dict) -> Callable[[], gym.Env]:
    return lambda: make_env(**kwargs)


def tiny_env_factory(policy: str, profile: str) -> gym.Env:
    """An ``env_factory(policy, profile)`` for ``sb3_davnav.benchmarks.train.run``."""
    return make_env(policy)


def observations(env: SyntheticNavEnv, n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """A batch of ``n`` observations of ``env`` (with 0/1 action masks), as numpy arrays."""
    obs, _ = env.reset(seed=seed)
    batch = [obs]
    while len(batch) < n:
        obs, _, terminated, truncated, _ = env.step(env.n_actions // 2)  # the centre is always valid
        if terminated or truncated:
            obs, _ = env.reset()
        batch.append(obs)
    return {key: np.stack([o[key] for o in batch]) for key in batch[0]}


def obs_tensor(env: SyntheticNavEnv, n: int, seed: int = 0) -> dict[str, th.Tensor]:
    """``observations`` as a batch of tensors."""
    return {key: th.as_tensor(value) for key, value in observations(env, n, seed).items()}
