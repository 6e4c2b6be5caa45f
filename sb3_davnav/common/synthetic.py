"""SyntheticNavEnv: random observations with the spaces of the navigation envs, for testing
and measuring learners without the simulator (the tests' fixtures, ``sb3-davnav bench train
--env synthetic``).

    env = SyntheticNavEnv(policy="davnav", map_size=64)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_davnav.common.validation import check_choice

__all__ = ["ACOUSTIC_MAP_SIZE", "ACTION_MAP_SIZES", "FULL_MAP_SIZE", "REPLICA_SPECTROGRAM_SHAPE", "SyntheticNavEnv"]

# Waypoint lattice side of each model's actions (None: the four raw actions).
ACTION_MAP_SIZES: dict[str, int | None] = {"avnav": None, "avwan": 9, "davnav": 3}
REPLICA_SPECTROGRAM_SHAPE = (65, 69, 2)  # 44.1 kHz
FULL_MAP_SIZE = 200  # cells of 0.1 m
ACOUSTIC_MAP_SIZE = 20


class SyntheticNavEnv(gym.Env):
    """Random observations with the spaces of the navigation envs, for measuring and
    testing learners without the simulator.

    Observations (float32, channels last): "depth" (D, D, 1) in [0, 1], "spectrogram"
    (F, T, 2) in [0, 10], and per ``policy``: AV-Nav nothing more, raw actions
    Discrete(4); AV-WaN "geometric_map" (M, M, 2), "acoustic_map" (A, A, 1) and
    "action_mask" over 9x9 waypoints; DAV-Nav "geometric_map" and "action_mask" over 3x3.
    The mask keeps the centre (STOP) valid and drops each other waypoint with probability
    ``invalid_fraction``. Episodes last a uniform number of steps in ``episode_length``
    and end truncated with probability ``truncate_probability``, else terminated.
    Rewards are standard normal. ``invalid_actions`` counts actions taken that the last
    mask forbade. ``action_mask=False`` drops the mask (the waypoints stay).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012  # Gymnasium declares it so

    def __init__(
        self,
        policy: str = "davnav",
        spectrogram_shape: tuple[int, int, int] = REPLICA_SPECTROGRAM_SHAPE,
        map_size: int = FULL_MAP_SIZE,
        acoustic_map_size: int = ACOUSTIC_MAP_SIZE,
        depth_size: int = 128,
        episode_length: tuple[int, int] = (5, 60),
        invalid_fraction: float = 0.3,
        truncate_probability: float = 0.5,
        action_mask: bool = True,
    ) -> None:
        check_choice("policy", policy, ACTION_MAP_SIZES)
        if not 1 <= episode_length[0] <= episode_length[1]:
            raise ValueError(f"episode_length={episode_length} must be (min, max) with 1 <= min <= max")
        if not 0.0 <= invalid_fraction < 1.0:
            raise ValueError(f"invalid_fraction={invalid_fraction} must be in [0, 1)")
        self.policy = policy
        self.episode_length = episode_length
        self.invalid_fraction = invalid_fraction
        self.truncate_probability = truncate_probability
        boxes: dict[str, spaces.Space] = {
            "depth": spaces.Box(0.0, 1.0, (depth_size, depth_size, 1), np.float32),
            "spectrogram": spaces.Box(0.0, 10.0, spectrogram_shape, np.float32),
        }
        if policy in ("avwan", "davnav"):
            boxes["geometric_map"] = spaces.Box(0.0, 1.0, (map_size, map_size, 2), np.float32)
        if policy == "avwan":
            boxes["acoustic_map"] = spaces.Box(0.0, 1.0, (acoustic_map_size, acoustic_map_size, 1), np.float32)
        side = ACTION_MAP_SIZES[policy]
        self.n_actions = 4 if side is None else side * side
        if side is not None and action_mask:
            boxes["action_mask"] = spaces.Box(0.0, 1.0, (self.n_actions,), np.float32)
        self.observation_space: spaces.Dict = spaces.Dict(boxes)
        self.action_space = spaces.Discrete(self.n_actions)
        self.invalid_actions = 0
        self.actions_taken = 0
        self._length = 0
        self._t = 0
        self._mask: np.ndarray | None = None

    def _observation(self) -> dict[str, np.ndarray]:
        obs = {}
        for key, box in self.observation_space.spaces.items():
            assert isinstance(box, spaces.Box)
            if key == "action_mask":
                mask = (self.np_random.random(self.n_actions) >= self.invalid_fraction).astype(np.float32)
                mask[self.n_actions // 2] = 1.0  # STOP is always possible
                self._mask = mask
                obs[key] = mask
            else:
                obs[key] = self.np_random.random(box.shape, dtype=np.float32) * box.high.flat[0]
        return obs

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        self._t = 0
        self._length = int(self.np_random.integers(self.episode_length[0], self.episode_length[1] + 1))
        return self._observation(), {}

    def step(self, action: int) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        action = int(action)
        if not 0 <= action < self.n_actions:
            raise ValueError(f"action={action} is outside Discrete({self.n_actions})")
        self.actions_taken += 1
        if self._mask is not None and self._mask[action] < 0.5:
            self.invalid_actions += 1
        self._t += 1
        done = self._t >= self._length
        truncated = done and bool(self.np_random.random() < self.truncate_probability)
        reward = float(self.np_random.standard_normal())
        return self._observation(), reward, done and not truncated, truncated, {}
