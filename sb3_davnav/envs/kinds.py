"""The thesis's model kinds and the envs they act in: what training and evaluation both read.

* :data:`MODEL_KINDS`: AV-Nav (raw actions), AV-WaN (9 x 9 waypoints, geometric and
  acoustic maps) and DAV-Nav (3 x 3 waypoints, geometric map), each with its policy name,
  env kwargs and entropy coefficient; :data:`PROFILE_MAP_SIZE` the map crop of each model
  profile.
* :data:`TASKS`: the static and dynamic tasks and their env ids; the ids that carry a
  model's env configuration (``DAVNav-Small-Dynamic-v0``...) belong to their task too
  (:func:`task_of`).
* :class:`EnvConfig`: how to build an env (id, kwargs, time limit), as a model file stores
  it; :func:`env_config_for` gives a thesis agent's training env.
* :class:`Condition`: which episodes an agent is evaluated on (scene split, heard or unheard
  sounds, clean or complex audio); :meth:`EnvConfig.for_condition` applies one.

A model kind is what is trained; :mod:`sb3_davnav.evaluation.evaluate`'s agents are what acts in an
episode (a loaded model or a baseline).
"""

from __future__ import annotations

import functools
import json
import os
from dataclasses import dataclass, field, replace
from typing import Any

import gymnasium as gym

from sb3_davnav.common.errors import InputError
from sb3_davnav.common.threads import one_thread_in_workers
from sb3_davnav.common.validation import check_choice, check_int
from sb3_davnav.datasets.embedded import FAMILIES
from sb3_davnav.datasets.episodes import split_role
from sb3_davnav.envs import MODEL_ENV_IDS, MODEL_ENV_KWARGS, PROFILE_MAP_SIZE, model_env_id, register_envs
from sb3_davnav.world.sound_augment import AUGMENTATION_KWARGS
from sb3_davnav.world.sounds import SPLITS as SOUND_SPLITS
from sb3_davnav.world.sounds import check_fold

__all__ = [
    "KIND_OF_POLICY",
    "MODEL_KINDS",
    "PROFILE_MAP_SIZE",
    "SCENARIOS",
    "SCENE_FAMILIES",
    "SCENE_SPLITS",
    "SOUNDS",
    "TASKS",
    "TRAINING_ONLY_KEYS",
    "Condition",
    "EnvConfig",
    "ModelKind",
    "env_config_for",
    "env_id_for_task",
    "known_env_ids",
    "model_env_id",
    "primary_metric",
    "task_env_id",
    "task_of",
]

TASKS: dict[str, str] = {"static": "AudioGoal-v0", "dynamic": "DynamicAudioGoal-v0"}
SOUNDS: tuple[str, ...] = ("heard", "unheard")
SCENARIOS: tuple[str, ...] = ("clean", "complex")
SCENE_SPLITS: tuple[str, ...] = ("val", "test")  # the splits with fixed evaluation sets
SCENE_FAMILIES: tuple[str, ...] = tuple(FAMILIES)
# The env kwargs an evaluation condition decides; a model's own values for them are dropped.
_CONDITION_KEYS = (
    "split", "sounds", "sound_split", "episodes", "episode_seed", "dynamic_fraction", "complex_scenarios",
)
# Env kwargs of a training recipe (reward shaping, curriculum, augmentation) that evaluation
# leaves out: the evaluated task is always the thesis's.
TRAINING_ONLY_KEYS = ("slack_reward", "success_reward", "wrong_stop_reward", "start_hops", "oracle_actions",
                      "pitch_range", *AUGMENTATION_KWARGS)


# ---------------------------------------------------------------------------- model kinds
@dataclass(frozen=True)
class ModelKind:
    """One agent of the thesis: its policy (a name in :mod:`sb3_davnav.policies`), the env
    kwargs it needs (action space and maps) and its entropy coefficient."""

    name: str
    label: str
    policy: str
    env_kwargs: dict
    ent_coef: float


MODEL_KINDS: dict[str, ModelKind] = {
    "avnav": ModelKind("avnav", "AV-Nav", "AVNavPolicy", MODEL_ENV_KWARGS["avnav"], 0.2),
    "avwan": ModelKind("avwan", "AV-WaN", "AVWaNPolicy", MODEL_ENV_KWARGS["avwan"], 0.02),
    "davnav": ModelKind("davnav", "DAV-Nav", "DAVNavPolicy", MODEL_ENV_KWARGS["davnav"], 0.02),
}
# The model kind of each thesis policy class name.
KIND_OF_POLICY: dict[str, str] = {kind.policy: kind.name for kind in MODEL_KINDS.values()}


def known_env_ids() -> list[str]:
    """Every env id of this package: the two tasks', then the models'."""
    return list(TASKS.values()) + list(MODEL_ENV_IDS)


def task_env_id(task: str) -> str:
    """The env id of ``task`` (``static``, ``dynamic`` or a registered env id itself)."""
    if task in TASKS:
        return TASKS[task]
    if task in TASKS.values() or task in MODEL_ENV_IDS:
        return task
    allowed = list(TASKS) + known_env_ids()
    raise InputError(f"unknown task or env id {task!r}; allowed: {', '.join(allowed)}")


def task_of(env_id: str) -> str:
    """``static`` or ``dynamic``: the task of a registered env id."""
    for task, known in TASKS.items():
        if env_id == known:
            return task
    if env_id in MODEL_ENV_IDS:
        return MODEL_ENV_IDS[env_id][1]
    raise InputError(f"unknown env id {env_id!r}; allowed: {', '.join(known_env_ids())}")


def primary_metric(task: str) -> str:
    """The tables' main path metric of ``task``: ``dspl`` on the dynamic task, ``spl`` on the
    static one."""
    return "dspl" if task == "dynamic" else "spl"


def env_id_for_task(env_id: str, task: str) -> str:
    """The id of ``env_id``'s env on another ``task`` (``static``, ``dynamic`` or an env id):
    a model's id stays that model's (``DAVNav-Dynamic-v0`` -> ``DAVNav-Static-v0``)."""
    target = task_env_id(task)
    if env_id in MODEL_ENV_IDS and task in TASKS:
        model, _, profile = MODEL_ENV_IDS[env_id]
        return model_env_id(model, task, profile)
    return target


# ---------------------------------------------------------------------------- env configs
@dataclass
class EnvConfig:
    """How to build an env: ``gymnasium.make(env_id, max_episode_steps=..., **kwargs)``.

    ``max_episode_steps`` is gymnasium's ``TimeLimit`` (decisions); the env itself also ends
    an episode after 500 primitive steps.
    """

    env_id: str
    kwargs: dict = field(default_factory=dict)
    max_episode_steps: int | None = None

    def __post_init__(self) -> None:
        # rl-zoo configs pass the TimeLimit among the env kwargs: keep it in one place.
        self.kwargs = dict(self.kwargs)
        if "max_episode_steps" in self.kwargs:
            steps = self.kwargs.pop("max_episode_steps")
            self.max_episode_steps = self.max_episode_steps if steps is None else steps
        if self.max_episode_steps is not None:  # gymnasium's TimeLimit would take 0 or -1 as "never"
            self.max_episode_steps = check_int("max_episode_steps", self.max_episode_steps, 1)

    @property
    def task(self) -> str:
        """``static`` or ``dynamic``."""
        return task_of(self.env_id)

    @property
    def sound_fold(self) -> int | str:
        """The sound-class fold of the env's sounds (0-4, or ``"classic"``): its kwarg
        ``sound_fold``, checked, or the fold of a SoundBank given as ``sounds``."""
        bank = self.kwargs.get("sounds")
        if bank is not None and hasattr(bank, "fold") and self.kwargs.get("sound_fold") is None:
            return bank.fold
        return check_fold(self.kwargs.get("sound_fold"))

    def sound_classes(self) -> dict:
        """What a run's files record of its sounds: ``{"fold": ..., "classes": {split: [class,
        ...]}}``, the classes of the heard, val and unheard splits (for a folder of own
        sounds, read from it)."""
        from sb3_davnav.world.sounds import SoundBank

        bank = self.kwargs.get("sounds")
        rule = self.kwargs.get("sound_split_rule", "classes")
        if isinstance(bank, SoundBank):
            found = bank
        elif bank is None or bank in SOUND_SPLITS:  # with sound_classes, the diverse bank of that many
            found = SoundBank.default(rule, self.sound_fold, self.kwargs.get("sound_classes"),
                                      self.kwargs.get("sound_family_seed", 0))
        else:
            found = SoundBank.from_path(bank, self.kwargs.get("sound_split_file"), rule, self.sound_fold)
        return {"fold": self.sound_fold, "classes": {split: found.classes(split) for split in SOUND_SPLITS}}

    @property
    def scenes(self) -> str:
        """The name of the env's scene source (a family name, or the source's ``name``)."""
        scenes = self.kwargs.get("scenes", "replica_like")
        return scenes if isinstance(scenes, str) else getattr(scenes, "name", type(scenes).__name__)

    def make(self, **overrides: Any) -> gym.Env:
        """A new env of this config, with ``overrides`` added to the kwargs."""
        register_envs()  # also in worker processes, which import this module first
        return gym.make(self.env_id, max_episode_steps=self.max_episode_steps, **{**self.kwargs, **overrides})

    def make_vec(
        self,
        n_envs: int = 1,
        seed: int = 0,
        subprocess: bool = False,
        wrapper_class: Any = None,
        wrapper_kwargs: dict | None = None,
    ) -> Any:
        """A VecEnv of ``n_envs`` envs of this config (each with SB3's Monitor), seeded
        ``seed``, ``seed + 1``...; with ``subprocess``, a SubprocVecEnv whose workers
        register the env ids themselves and run torch on one thread."""
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

        if subprocess:
            preload_worker_modules()
        return make_vec_env(
            functools.partial(_make_env, self.env_id, self.max_episode_steps),
            n_envs=n_envs,
            seed=seed,
            env_kwargs=self.kwargs,
            vec_env_cls=SubprocVecEnv if subprocess else DummyVecEnv,
            wrapper_class=wrapper_class,
            wrapper_kwargs=wrapper_kwargs,
        )

    def with_task(self, task: str) -> EnvConfig:
        """The same env on another task (``static``/``dynamic``)."""
        return replace(self, env_id=env_id_for_task(self.env_id, task))

    def for_condition(self, condition: Condition) -> EnvConfig:
        """This env's agent-side kwargs (action space, maps, scenes...) with the episodes,
        sounds and audio of ``condition``."""
        kwargs = {k: v for k, v in self.kwargs.items() if k not in _CONDITION_KEYS and k not in TRAINING_ONLY_KEYS}
        kwargs["split"] = condition.scene_split
        sound_split = condition.sound_split
        bank = self.kwargs.get("sounds")
        if bank is not None and bank not in SOUND_SPLITS:  # own sounds: a folder or a SoundBank
            kwargs["sounds"], kwargs["sound_split"] = bank, sound_split
        else:
            kwargs["sounds"] = sound_split
        kwargs["complex_scenarios"] = condition.scenario == "complex"
        return EnvConfig(self.env_id, kwargs, self.max_episode_steps)

    def to_json(self) -> dict:
        """A JSON-ready dict; kwargs that JSON cannot hold (a SoundBank) are left out."""
        kwargs = {}
        for key, value in self.kwargs.items():
            if isinstance(value, os.PathLike):  # a folder of own sounds: kept as its path
                value = os.fspath(value)
            try:
                json.dumps(value)
            except TypeError:
                continue
            kwargs[key] = value
        return {"env_id": self.env_id, "env_kwargs": kwargs, "max_episode_steps": self.max_episode_steps}

    @classmethod
    def from_json(cls, data: dict, trust: bool = False) -> EnvConfig:
        """The config of :meth:`to_json`'s dict (also a model file's metadata). Its env id
        must be a registered one (``trust``: also ``module:Env``, which imports ``module``)."""
        if not isinstance(data, dict) or "env_id" not in data:
            raise InputError(f"an env config needs 'env_id' (and 'env_kwargs'), got {str(data)[:200]}")
        env_id = data["env_id"]
        register_envs()
        # Only a registered id: gymnasium.make imports the module of a "module:Env" id.
        if not isinstance(env_id, str) or not (env_id in gym.registry or (trust and ":" in env_id)):
            hint = "; pass --trust-model-file only if you trust it (it imports that module)"
            raise InputError(
                f"env_id must be a registered Gymnasium id (e.g. {TASKS['dynamic']}), got {env_id!r}"
                + (hint if ":" in str(env_id) else "")
            )
        kwargs = data.get("env_kwargs") or {}
        if not isinstance(kwargs, dict):
            raise InputError(f"env_kwargs must be a mapping, got {type(kwargs).__name__}")
        return cls(env_id, dict(kwargs), data.get("max_episode_steps"))

    @classmethod
    def from_spec(cls, spec: Any) -> EnvConfig:
        """The config of an env made by ``gymnasium.make`` (its ``env.spec``)."""
        if spec is None:
            raise InputError("the env has no spec (it was not made by gymnasium.make): pass env_id and env_kwargs")
        kwargs = {k: v for k, v in dict(spec.kwargs).items() if k != "render_mode"}
        return cls(spec.id, kwargs, spec.max_episode_steps)


# What every env worker imports before its first step: SB3's worker loop and Monitor (and
# with them torch), the envs, the HRIR model (and with it scipy.signal, which imports
# scipy.stats). Seconds of CPU per worker on a 2-core machine.
WORKER_MODULES = (
    "stable_baselines3.common.vec_env.subproc_vec_env",
    "stable_baselines3.common.monitor",
    "sb3_davnav.envs.kinds",
    "sb3_davnav.world.hrir",
)


def preload_worker_modules() -> None:
    """Let the forkserver that SubprocVecEnv's workers are forked from import
    :data:`WORKER_MODULES` once, so that each worker starts with them instead of importing
    them again (it takes effect when this process starts its forkserver, on the first
    SubprocVecEnv). The workers compute what they did: only the imports move."""
    import multiprocessing

    multiprocessing.set_forkserver_preload(list(WORKER_MODULES))


def _make_env(env_id: str, max_episode_steps: int | None, **kwargs: Any) -> gym.Env:
    """One env of a VecEnv; in a worker process torch gets one thread."""
    register_envs()  # in spawned workers too
    one_thread_in_workers()
    return gym.make(env_id, max_episode_steps=max_episode_steps, **kwargs)


def env_config_for(
    model: str,
    task: str = "dynamic",
    scenes: str = "replica_like",
    complex_scenarios: bool = False,
    map_size: int = 200,
    max_episode_steps: int | None = None,
    **extra: Any,
) -> EnvConfig:
    """The training env of a thesis agent (``avnav``, ``avwan``, ``davnav``) on ``task``.

    ``map_size`` is the geometric-map crop in 0.1 m cells (ignored by AV-Nav, which has no
    map); ``extra`` are further env kwargs.
    """
    check_choice("model", model, MODEL_KINDS)
    kwargs: dict[str, Any] = {"scenes": scenes, **MODEL_KINDS[model].env_kwargs}
    if "geometric" in kwargs.get("maps", ()):
        kwargs["map_size"] = int(map_size)
    if complex_scenarios:
        kwargs["complex_scenarios"] = True
    kwargs.update(extra)
    return EnvConfig(task_env_id(task), kwargs, max_episode_steps)


# ---------------------------------------------------------------------------- conditions
@dataclass(frozen=True)
class Condition:
    """Which episodes an agent is evaluated on: scene split, sounds and audio scenarios."""

    sounds: str = field(default="heard", metadata={"help": "heard (the training sounds) or unheard"})
    scenario: str = field(default="clean", metadata={"help": "clean or complex audio"})
    scene_split: str = field(
        default="test",
        metadata={"help": "val or test scenes (or a SoundSpaces split of either role: test_telephone...)"},
    )

    def __post_init__(self) -> None:
        check_choice("sounds", self.sounds, SOUNDS)
        check_choice("scenario", self.scenario, SCENARIOS)
        if split_role(self.scene_split) not in SCENE_SPLITS:  # by the name's first word, as the env's sets
            check_choice("scene_split", self.scene_split, SCENE_SPLITS)

    @property
    def sound_split(self) -> str:
        """The sound bank's split: the training sounds when heard; when unheard, the test
        sounds on the test scenes and the validation sounds on the val scenes (so that
        validation during training never touches the test sounds)."""
        if self.sounds == "heard":
            return "heard"
        return "unheard" if split_role(self.scene_split) == "test" else "val"
