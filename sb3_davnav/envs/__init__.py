"""The AudioGoal environments and their Gymnasium registration.

``AudioGoal-v0`` (static source) and ``DynamicAudioGoal-v0`` (moving source) are registered
when :mod:`sb3_davnav` is imported. Their kwargs ``action_space``, ``waypoint_grid`` and
``maps`` compose the wrappers of :mod:`sb3_davnav.envs.wrappers` around the bare
:class:`AudioGoalEnv`.

Beside them, one id per thesis model, profile and task carries that model's env
configuration (:data:`MODEL_ENV_IDS`), so that ``gymnasium.make(id)`` alone builds the env a
model acts in: ``AVNav-Dynamic-v0``, ``AVWaN-Static-v0``, ``DAVNav-Small-Dynamic-v0``...
(``-Small-``: the small profile's 64-cell map crop; without it the thesis's 200 cells). Tools
that make an env from its id and nothing else (rl-zoo's evaluation env, its Optuna trials)
get the right observation and action spaces this way.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from typing import Any

import gymnasium as gym

from sb3_davnav.common.errors import InputError
from sb3_davnav.common.validation import check_choice, check_subset
from sb3_davnav.envs.actions import ACTION_NAMES, MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT
from sb3_davnav.envs.audiogoal import AudioGoalEnv
from sb3_davnav.envs.reward import default_reward_scale

__all__ = [
    "ACTION_NAMES",
    "ENV_IDS",
    "MODEL_ENV_IDS",
    "MODEL_ENV_KWARGS",
    "MOVE_FORWARD",
    "PROFILE_MAP_SIZE",
    "STOP",
    "TURN_LEFT",
    "TURN_RIGHT",
    "AudioGoalEnv",
    "make_audiogoal",
    "model_env_id",
    "register_envs",
]

ENV_IDS = ("AudioGoal-v0", "DynamicAudioGoal-v0")
ACTION_SPACES = ("raw", "waypoints", "continuous")
MAP_KINDS = ("geometric", "acoustic")

# The env kwargs of each thesis model (action space and maps), keyed by the model kind's name
# (sb3_davnav.envs.kinds.MODEL_KINDS reads them from here, so that the registered ids and
# the model kinds cannot disagree).
MODEL_ENV_KWARGS: dict[str, dict[str, Any]] = {
    "avnav": {"action_space": "raw"},
    "avwan": {"action_space": "waypoints", "waypoint_grid": 9, "maps": ["geometric", "acoustic"]},
    "davnav": {"action_space": "waypoints", "waypoint_grid": 3, "maps": ["geometric"]},
}
# The geometric-map crop of each profile (0.1 m cells): the thesis's 200 (20 m) for the full
# model; 64 (6.4 m) for the small one, whose fusion CNN would otherwise dominate CPU time.
PROFILE_MAP_SIZE: dict[str, int] = {"full": 200, "small": 64}
_MODEL_ID_NAMES = {"avnav": "AVNav", "avwan": "AVWaN", "davnav": "DAVNav"}
_TASK_ID_NAMES = {"static": "Static", "dynamic": "Dynamic"}


def model_env_id(model: str, task: str, profile: str = "full") -> str:
    """The registered id of ``model``'s env (``avnav``, ``avwan``, ``davnav``) on ``task``
    (``static``, ``dynamic``) with ``profile``'s map crop (``full``, ``small``)."""
    check_choice("model", model, _MODEL_ID_NAMES)
    check_choice("task", task, _TASK_ID_NAMES)
    check_choice("profile", profile, PROFILE_MAP_SIZE)
    small = "-Small" if profile == "small" else ""
    return f"{_MODEL_ID_NAMES[model]}{small}-{_TASK_ID_NAMES[task]}-v0"


def _model_env_kwargs(model: str, profile: str) -> dict[str, Any]:
    kwargs = {key: list(value) if isinstance(value, list) else value for key, value in MODEL_ENV_KWARGS[model].items()}
    if "geometric" in kwargs.get("maps", ()):
        kwargs["map_size"] = PROFILE_MAP_SIZE[profile]
    return kwargs


# id -> (model, task, profile) of every model env id.
MODEL_ENV_IDS: dict[str, tuple[str, str, str]] = {
    model_env_id(model, task, profile): (model, task, profile)
    for model in MODEL_ENV_KWARGS
    for profile in PROFILE_MAP_SIZE
    for task in _TASK_ID_NAMES
}


def make_audiogoal(
    *,
    dynamic: bool = False,
    action_space: str = "raw",
    waypoint_grid: int | None = None,
    maps: Sequence[str] | str = (),
    map_size: int | None = None,
    acoustic_map_size: int | None = None,
    reward_scale: float | None = None,
    oracle_actions: bool = False,
    **kwargs: Any,
) -> gym.Env:
    """Build an :class:`AudioGoalEnv` and compose its wrappers.

    :param action_space: ``"raw"`` (Discrete(4)), ``"waypoints"`` (an S x S lattice with an
        action mask, S = ``waypoint_grid``) or ``"continuous"`` (velocity, angular velocity).
    :param waypoint_grid: S, odd, at least 3 (3 for DAV-Nav, 9 for AV-WaN; default 3); only
        with ``action_space="waypoints"``.
    :param maps: a subset of ``("geometric", "acoustic")`` added as observations.
    :param map_size: side of the egocentric geometric-map crop in 0.1 m cells (default 200);
        only with the geometric map.
    :param acoustic_map_size: side of the egocentric acoustic-map crop in grid cells
        (default 20); only with the acoustic map.
    :param reward_scale: the geodesic progress weight; default
        :func:`~sb3_davnav.envs.reward.default_reward_scale` (1.0 raw, 0.25 waypoints).
    :param oracle_actions: add the oracle's action for each observation to ``info`` (a
        training signal, see :class:`~sb3_davnav.envs.oracle.OracleActionInfo`).
    :param kwargs: passed to :class:`AudioGoalEnv`.
    """
    unknown = sorted(set(kwargs) - set(_ENV_PARAMETERS))
    if unknown:
        allowed = sorted({*_ENV_PARAMETERS, *_WRAPPER_PARAMETERS})
        raise InputError(f"unknown env kwarg(s) {', '.join(map(repr, unknown))}; allowed: {', '.join(allowed)}")
    check_choice("action_space", action_space, ACTION_SPACES)
    maps = check_subset("maps", (maps,) if isinstance(maps, str) else maps, MAP_KINDS)
    # A setting of a part the env does not have would be ignored: refuse it instead.
    for name, value, needs, present in (
        ("waypoint_grid", waypoint_grid, "action_space='waypoints'", action_space == "waypoints"),
        ("map_size", map_size, "maps including 'geometric'", "geometric" in maps),
        ("acoustic_map_size", acoustic_map_size, "maps including 'acoustic'", "acoustic" in maps),
    ):
        if value is not None and not present:
            raise InputError(f"{name}={value!r} needs {needs} (got action_space={action_space!r}, maps={list(maps)})")
    waypoint_grid = 3 if waypoint_grid is None else waypoint_grid
    map_size = 200 if map_size is None else map_size
    acoustic_map_size = 20 if acoustic_map_size is None else acoustic_map_size
    if reward_scale is None:
        reward_scale = default_reward_scale(action_space)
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
    if oracle_actions:
        from sb3_davnav.envs.oracle import OracleActionInfo

        env = OracleActionInfo(env)
    return env


# What make_audiogoal takes itself, and what it passes on to AudioGoalEnv.
_WRAPPER_PARAMETERS = (
    "action_space", "waypoint_grid", "maps", "map_size", "acoustic_map_size", "reward_scale", "oracle_actions",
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
    """Register the env ids with Gymnasium (idempotent): the two tasks, and each model's
    env on each task and profile (kwargs given to ``gymnasium.make`` override the
    registered ones)."""
    registry = gym.envs.registration.registry
    if "AudioGoal-v0" not in registry:
        gym.register("AudioGoal-v0", entry_point="sb3_davnav.envs:_make_static")
    if "DynamicAudioGoal-v0" not in registry:
        gym.register("DynamicAudioGoal-v0", entry_point="sb3_davnav.envs:_make_dynamic")
    for env_id, (model, task, profile) in MODEL_ENV_IDS.items():
        if env_id not in registry:
            entry_point = "sb3_davnav.envs:_make_dynamic" if task == "dynamic" else "sb3_davnav.envs:_make_static"
            gym.register(env_id, entry_point=entry_point, kwargs=_model_env_kwargs(model, profile))
