"""Shared fixtures: tiny envs with the navigation observation spaces (``tiny``), a private
scene cache (``scene_cache``), a tiny training run (``tiny_run``) and the model file it
trains (``tiny_model``).

The tests run torch on one thread: small ops on few cores are fastest that way, and the
parallel-evaluation tests start worker processes beside the test process.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_davnav.common.synthetic import SyntheticNavEnv


def pytest_configure(config: pytest.Config) -> None:
    th.set_num_threads(1)


# ---------------------------------------------------------------------------- tiny envs
class TinyEnvs:
    """Tiny random envs for the policy and algorithm tests.

    The env class is ``sb3_davnav.common.synthetic.SyntheticNavEnv`` (random float32
    channels-last observations, short random-length episodes, optional action mask); here it
    gets small shapes so that tests stay fast: the 16 kHz spectrogram (65x26x2), a 32x32
    geometric map, an 8x8 acoustic map. Depth stays 128x128 like the real sensor.
    """

    SPECTROGRAM = (65, 26, 2)
    MAP = 32
    ACOUSTIC_MAP = 8

    def env(
        self,
        policy: str = "davnav",
        action_mask: bool = True,
        episode_length: tuple[int, int] = (2, 9),
        map_size: int = MAP,
        spectrogram_shape: tuple[int, int, int] = SPECTROGRAM,
    ) -> SyntheticNavEnv:
        """One tiny env with the spaces of ``policy`` ("avnav", "avwan", "davnav")."""
        return SyntheticNavEnv(
            policy=policy,
            spectrogram_shape=spectrogram_shape,
            map_size=map_size,
            acoustic_map_size=self.ACOUSTIC_MAP,
            episode_length=episode_length,
            action_mask=action_mask,
        )

    def vec_env(self, n_envs: int = 2, seed: int = 0, **kwargs: Any) -> DummyVecEnv:
        """``n_envs`` tiny envs (:meth:`env` arguments), seeded ``seed``, ``seed + 1``, ..."""
        vec = DummyVecEnv([self._factory(kwargs) for _ in range(n_envs)])
        vec.seed(seed)
        return vec

    def _factory(self, kwargs: dict) -> Callable[[], gym.Env]:
        return lambda: self.env(**kwargs)

    def factory(self, policy: str, profile: str) -> gym.Env:
        """An ``env_factory(policy, profile)`` for ``sb3_davnav.benchmarks.train.run``."""
        return self.env(policy)

    @staticmethod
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

    def obs_tensor(self, env: SyntheticNavEnv, n: int, seed: int = 0) -> dict[str, th.Tensor]:
        """:meth:`observations` as a batch of tensors."""
        return {key: th.as_tensor(value) for key, value in self.observations(env, n, seed).items()}


@pytest.fixture(scope="session")
def tiny() -> TinyEnvs:
    """Tiny envs with the navigation observation spaces (see :class:`TinyEnvs`)."""
    return TinyEnvs()


# ---------------------------------------------------------------------------- scenes
@pytest.fixture
def scene_cache(tmp_path, monkeypatch):
    """A private, empty scene cache: ``SB3_DAVNAV_CACHE`` in ``tmp_path``, and the
    process's in-memory scene cache cleared before and after the test."""
    from sb3_davnav.datasets import embedded

    monkeypatch.setenv("SB3_DAVNAV_CACHE", str(tmp_path / "cache"))
    embedded._SCENES.clear()
    yield tmp_path / "cache"
    embedded._SCENES.clear()


# ---------------------------------------------------------------------------- training
def _tiny_run(**settings: Any):
    from sb3_davnav.training.config import train_config

    base: dict[str, Any] = dict(
        map_size=32, max_episode_steps=6, timesteps=150, n_envs=1, vec_env="dummy", eval_freq=0,
        eval_episodes=1, save_freq=150, final_episodes=0, workers=1, cloning={},
    )
    base.update(settings)
    return train_config("davnav", **base)


@pytest.fixture(scope="session")
def tiny_run() -> Callable[..., Any]:
    """``tiny_run(**settings)``: the TrainConfig of a few-step small DAV-Nav run in one
    DummyVecEnv (a 32-cell map, six-decision episodes, no evaluation, PPO only: no learning
    from the oracle); ``settings`` are TrainConfig fields."""
    return _tiny_run


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory):
    """A DAV-Nav model file trained for one rollout (with its env in the file)."""
    from sb3_davnav.training.run import run_training

    log_dir = tmp_path_factory.mktemp("tiny_run")
    result = run_training(_tiny_run(), log_dir, progress=False)
    return result.model_path


@pytest.fixture(scope="session")
def tiny_zoo_run(tmp_path_factory):
    """An rl-zoo run folder as ``rl_zoo3.train`` leaves it, ``logs/ppo_lstm/AudioGoal-v0_2``
    (an older ``_1`` beside it): the final ``AudioGoal-v0.zip``, ``best_model.zip``, two
    checkpoints and ``AudioGoal-v0/config.yml`` and ``args.yml``, of an untrained small DAV-Nav (plain
    ``model.save``, no sb3-davnav metadata)."""
    import shutil
    from collections import OrderedDict

    import yaml

    from sb3_davnav.algorithms import DAVNavPPO
    from sb3_davnav.envs.kinds import env_config_for

    logs = tmp_path_factory.mktemp("logs")
    env_kwargs = {"action_space": "waypoints", "maps": ["geometric"], "map_size": 24, "scenes": "replica_like"}
    config = env_config_for("davnav", map_size=24)
    agent = DAVNavPPO("DAVNavPolicy", config.make_vec(1), n_steps=8, policy_kwargs={"profile": "small"})
    for run in (logs / "ppo_lstm" / "AudioGoal-v0_1", logs / "ppo_lstm" / "AudioGoal-v0_2"):
        (run / "AudioGoal-v0").mkdir(parents=True)
        (run / "AudioGoal-v0" / "config.yml").write_text(yaml.dump(OrderedDict([("env_kwargs", env_kwargs)])))
        # As `--env-kwargs action_space:"'waypoints'" ...` leaves them on rl-zoo's command line.
        (run / "AudioGoal-v0" / "args.yml").write_text(yaml.dump(OrderedDict([("env_kwargs", env_kwargs)])))
        agent.save(run / "AudioGoal-v0.zip")
        for name in ("best_model.zip", "rl_model_100_steps.zip", "rl_model_1000_steps.zip"):
            shutil.copy(run / "AudioGoal-v0.zip", run / name)
    return logs / "ppo_lstm" / "AudioGoal-v0_2"


# ---------------------------------------------------------------------------- own sounds
@pytest.fixture(scope="session")
def wav_folder(tmp_path_factory):
    """A folder of nine short 8 kHz wav files, three classes of three (``tone_01``...), as a
    user's own sounds: split by class, one class per split."""
    import scipy.io.wavfile

    folder = tmp_path_factory.mktemp("wavs")
    t = np.arange(800) / 8000
    for k, kind in enumerate(("tone", "hum", "whistle")):
        for i in range(1, 4):
            x = np.sin(2 * np.pi * (150 * (k + 1) + 40 * i) * t)
            scipy.io.wavfile.write(folder / f"{kind}_{i:02d}.wav", 8000, (0.5 * x * 32767).astype(np.int16))
    return folder


def _run_oracle(env, seed=None, options=None):
    """Play one episode with the env's shortest-path oracle: (last obs, return, steps, last info)."""
    obs, info = env.reset(seed=seed, options=options)
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(env.unwrapped.oracle_action())
        total += reward
        steps += 1
        if terminated or truncated:
            return obs, total, steps, info


@pytest.fixture(scope="session")
def run_oracle() -> Callable[..., Any]:
    """Plays one episode with the raw oracle (``run_oracle(env, seed=..., options=...)``)."""
    return _run_oracle

