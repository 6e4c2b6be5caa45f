"""The AudioGoal environments and their Gymnasium registration.

``AudioGoal-v0`` (static source) and ``DynamicAudioGoal-v0`` (moving source) are registered
when :mod:`sb3_davnav` is imported. Their kwargs ``action_space``, ``waypoint_grid`` and
``maps`` compose the wrappers of :mod:`sb3_davnav.envs.wrappers` around the bare
:class:`AudioGoalEnv`.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from typing import Any

import gymnasium as gym

from sb3_davnav.envs.audiogoal import (
    ACTION_NAMES,
    MOVE_FORWARD,
    STOP,
    TURN_LEFT,
    TURN_RIGHT,
    AudioGoalEnv,
)
from sb3_davnav.errors import InputError
from sb3_davnav.validation import check_choice, check_subset

__all__ = [
    "AudioGoalEnv",
    "make_audiogoal",
    "register_envs",
    "ENV_IDS",
    "ACTION_NAMES",
    "STOP",
    "MOVE_FORWARD",
    "TURN_LEFT",
    "TURN_RIGHT",
]

ENV_IDS = ("AudioGoal-v0", "DynamicAudioGoal-v0")
ACTION_SPACES = ("raw", "waypoints", "continuous")
MAP_KINDS = ("geometric", "acoustic")


def make_audiogoal(
    *,
    dynamic: bool = False,
    action_space: str = "raw",
    waypoint_grid: int = 3,
    maps: Sequence[str] | str = (),
    map_size: int = 200,
    acoustic_map_size: int = 20,
    reward_scale: float | None = None,
    expert_actions: bool = False,
    **kwargs: Any,
) -> gym.Env:
    """Build an :class:`AudioGoalEnv` and compose its wrappers.

    :param action_space: ``"raw"`` (Discrete(4)), ``"waypoints"`` (an S x S lattice with an
        action mask, S = ``waypoint_grid``) or ``"continuous"`` (velocity, angular velocity).
    :param waypoint_grid: S, odd, at least 3 (3 for DAV-Nav, 9 for AV-WaN).
    :param maps: a subset of ``("geometric", "acoustic")`` added as observations.
    :param map_size: side of the egocentric geometric-map crop in 0.1 m cells (200).
    :param acoustic_map_size: side of the egocentric acoustic-map crop in grid cells (20).
    :param reward_scale: the geodesic progress weight; default 1.0 raw, 0.25 waypoints.
    :param expert_actions: add the oracle's action for each observation to ``info`` (a
        training signal, see :class:`~sb3_davnav.envs.wrappers.ExpertActionInfo`).
    :param kwargs: passed to :class:`AudioGoalEnv`.
    """
    unknown = sorted(set(kwargs) - set(_ENV_PARAMETERS))
    if unknown:
        allowed = sorted({*_ENV_PARAMETERS, *_WRAPPER_PARAMETERS})
        raise InputError(f"unknown env kwarg(s) {', '.join(map(repr, unknown))}; allowed: {', '.join(allowed)}")
    check_choice("action_space", action_space, ACTION_SPACES)
    maps = check_subset("maps", (maps,) if isinstance(maps, str) else maps, MAP_KINDS)
    if reward_scale is None:
        reward_scale = 0.25 if action_space == "waypoints" else 1.0
    env: gym.Env = AudioGoalEnv(dynamic=dynamic, reward_scale=reward_scale, **kwargs)
    if maps or action_space != "raw":
        from sb3_davnav.envs import wrappers

        if "geometric" in maps:
            env = wrappers.GeometricMapObservation(env, map_size=map_size)
        if "acoustic" in maps:
            env = wrappers.AcousticMapObservation(env, map_size=acoustic_map_size)
        if action_space == "waypoints":
            env = wrappers.WaypointActions(env, grid=waypoint_grid)
        elif action_space == "continuous":
            env = wrappers.ContinuousActions(env)
    if expert_actions:
        from sb3_davnav.envs.wrappers import ExpertActionInfo

        env = ExpertActionInfo(env)
    return env


# What make_audiogoal takes itself, and what it passes on to AudioGoalEnv.
_WRAPPER_PARAMETERS = (
    "action_space", "waypoint_grid", "maps", "map_size", "acoustic_map_size", "reward_scale", "expert_actions",
)
_ENV_PARAMETERS = tuple(
    name for name in inspect.signature(AudioGoalEnv.__init__).parameters
    if name not in ("self", "dynamic", "reward_scale")
)


def _make_static(**kwargs: Any) -> gym.Env:
    return make_audiogoal(dynamic=False, **kwargs)


def _make_dynamic(**kwargs: Any) -> gym.Env:
    return make_audiogoal(dynamic=True, **kwargs)


def register_envs() -> None:
    """Register the env ids with Gymnasium (idempotent)."""
    registry = gym.envs.registration.registry
    if "AudioGoal-v0" not in registry:
        gym.register("AudioGoal-v0", entry_point="sb3_davnav.envs:_make_static")
    if "DynamicAudioGoal-v0" not in registry:
        gym.register("DynamicAudioGoal-v0", entry_point="sb3_davnav.envs:_make_dynamic")
