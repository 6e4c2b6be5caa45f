"""Evaluation: agents, deterministic episodes on the fixed episode sets, results tables.

An *agent* acts in an env built from an :class:`EnvConfig`: a trained model (a ``.zip`` of
RecurrentPPO or DAVNavPPO, its recurrent state carried through the episode) or one of the
baselines ``random`` (uniform over the valid actions) and ``oracle`` (the env's shortest-path
action, a ceiling). A :class:`Condition` says which episodes it is evaluated on: the scene
split (``val``/``test``), the sounds (``heard`` = training sounds, ``unheard`` = sounds never
trained on) and the audio (``clean`` or ``complex`` scenarios). Each condition has a fixed
episode set (val 500, test 1000 episodes), so every agent meets the same episodes.

:func:`evaluate` runs agents over conditions in parallel worker processes; :func:`markdown_tables`
lays the means out as the thesis does (SPL, SR, SNA on the static task; DSPL, SR, DSNA on the
dynamic one, in percent); :func:`write_results` adds a CSV and the per-episode JSON.

Model files carry their env in an ``sb3_davnav.json`` entry inside the zip
(:func:`save_model`); files without it (rl-zoo runs, plain ``model.save``) are read from the
rl-zoo run folder or inferred from the model's spaces (:func:`read_env_config`). Loading a
model file unpickles it: load only files you trust.
"""

from __future__ import annotations

import base64
import csv
import functools
import importlib
import io
import json
import math
import os
import pickletools
import zipfile
from collections import OrderedDict
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from sb3_davnav.files import atomic_path, write_text_atomic

__all__ = [
    "MODEL_KINDS",
    "TASKS",
    "SOUNDS",
    "SCENARIOS",
    "BASELINES",
    "ModelKind",
    "EnvConfig",
    "Condition",
    "AgentSpec",
    "EvaluationResult",
    "ModelFileError",
    "env_config_for",
    "task_env_id",
    "save_model",
    "read_metadata",
    "read_env_config",
    "load_model",
    "check_model_fits_env",
    "ModelAgent",
    "RandomAgent",
    "OracleAgent",
    "make_agent",
    "fixed_episodes",
    "run_episode",
    "evaluate_in_process",
    "evaluate",
    "summarize",
    "markdown_tables",
    "write_results",
]

METADATA_ENTRY = "sb3_davnav.json"
METADATA_FORMAT = 1

TASKS: dict[str, str] = {"static": "AudioGoal-v0", "dynamic": "DynamicAudioGoal-v0"}
SOUNDS: tuple[str, ...] = ("heard", "unheard")
SCENARIOS: tuple[str, ...] = ("clean", "complex")
BASELINES: tuple[str, ...] = ("random", "oracle")
SCENE_SPLITS: tuple[str, ...] = ("val", "test")
# What each table reports per sound split, in the thesis's order (metric key, column name).
TABLE_METRICS: dict[str, tuple[tuple[str, str], ...]] = {
    "static": (("spl", "SPL"), ("success", "SR"), ("sna", "SNA")),
    "dynamic": (("dspl", "DSPL"), ("success", "SR"), ("dsna", "DSNA")),
}
# The env kwargs an evaluation condition decides; a model's own values for them are dropped.
_CONDITION_KEYS = ("split", "sounds", "sound_split", "episodes", "episode_seed", "dynamic_fraction", "complex_scenarios")
# Env kwargs of a training recipe (reward shaping, curriculum) that evaluation leaves out:
# the evaluated task is always the thesis's.
TRAINING_ONLY_KEYS = ("slack_reward", "success_reward", "wrong_stop_reward", "start_hops", "expert_actions")
_EPISODE_FIELDS = ("success", "spl", "sna", "dspl", "dsna", "num_actions", "path_length", "geodesic_start")


class ModelFileError(ValueError):
    """A model file that is missing, unreadable, or of a kind that cannot act in the env."""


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
    "avnav": ModelKind("avnav", "AV-Nav", "AVNavPolicy", {"action_space": "raw"}, 0.2),
    "avwan": ModelKind(
        "avwan",
        "AV-WaN",
        "AVWaNPolicy",
        {"action_space": "waypoints", "waypoint_grid": 9, "maps": ["geometric", "acoustic"]},
        0.02,
    ),
    "davnav": ModelKind(
        "davnav", "DAV-Nav", "DAVNavPolicy", {"action_space": "waypoints", "waypoint_grid": 3, "maps": ["geometric"]}, 0.02
    ),
}
_KIND_OF_POLICY = {kind.policy: kind.name for kind in MODEL_KINDS.values()}
# The geometric-map crop of each profile (0.1 m cells): the thesis's 200 (20 m) for the full
# model; 64 (6.4 m) for the small one, whose fusion CNN would otherwise dominate CPU time.
PROFILE_MAP_SIZE = {"full": 200, "small": 64}


def task_env_id(task: str) -> str:
    """The env id of ``task`` (``static``, ``dynamic`` or an env id itself)."""
    if task in TASKS:
        return TASKS[task]
    if task in TASKS.values():
        return task
    allowed = list(TASKS) + list(TASKS.values())
    raise ValueError(f"unknown task or env id {task!r}; allowed: {', '.join(allowed)}")


def _task_of(env_id: str) -> str:
    for task, known in TASKS.items():
        if env_id == known:
            return task
    raise ValueError(f"unknown env id {env_id!r}; allowed: {', '.join(TASKS.values())}")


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
            self.max_episode_steps = self.max_episode_steps if steps is None else int(steps)

    @property
    def task(self) -> str:
        """``static`` or ``dynamic``."""
        return _task_of(self.env_id)

    @property
    def scenes(self) -> str:
        scenes = self.kwargs.get("scenes", "replica_like")
        return scenes if isinstance(scenes, str) else getattr(scenes, "name", type(scenes).__name__)

    def make(self, **overrides: Any) -> gym.Env:
        """A new env of this config, with ``overrides`` added to the kwargs."""
        import sb3_davnav  # noqa: F401  (registers the env ids, also in worker processes)

        return gym.make(self.env_id, max_episode_steps=self.max_episode_steps, **{**self.kwargs, **overrides})

    def make_vec(self, n_envs: int = 1, seed: int = 0, subprocess: bool = False, wrapper_class: Any = None, wrapper_kwargs: dict | None = None) -> Any:
        """A VecEnv of ``n_envs`` envs of this config (each with SB3's Monitor), seeded
        ``seed``, ``seed + 1``...; with ``subprocess``, a SubprocVecEnv whose workers
        register the env ids themselves and run torch on one thread."""
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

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
        return replace(self, env_id=task_env_id(task))

    def for_condition(self, condition: Condition) -> EnvConfig:
        """This env's agent-side kwargs (action space, maps, scenes...) with the episodes,
        sounds and audio of ``condition``."""
        kwargs = {k: v for k, v in self.kwargs.items() if k not in _CONDITION_KEYS and k not in TRAINING_ONLY_KEYS}
        kwargs["split"] = condition.scene_split
        sound_split = condition.sound_split
        bank = self.kwargs.get("sounds")
        if bank is not None and not isinstance(bank, str):  # a SoundBank of the user's own sounds
            kwargs["sounds"], kwargs["sound_split"] = bank, sound_split
        else:
            kwargs["sounds"] = sound_split
        kwargs["complex_scenarios"] = condition.scenario == "complex"
        return EnvConfig(self.env_id, kwargs, self.max_episode_steps)

    def to_json(self) -> dict:
        """A JSON-ready dict; kwargs that JSON cannot hold (a SoundBank) are left out."""
        kwargs = {}
        for key, value in self.kwargs.items():
            try:
                json.dumps(value)
            except TypeError:
                continue
            kwargs[key] = value
        return {"env_id": self.env_id, "env_kwargs": kwargs, "max_episode_steps": self.max_episode_steps}

    @classmethod
    def from_json(cls, data: dict) -> EnvConfig:
        if not isinstance(data, dict) or "env_id" not in data:
            raise ValueError(f"an env config needs 'env_id' (and 'env_kwargs'), got {data!r}")
        return cls(str(data["env_id"]), dict(data.get("env_kwargs") or {}), data.get("max_episode_steps"))

    @classmethod
    def from_spec(cls, spec: Any) -> EnvConfig:
        """The config of an env made by ``gymnasium.make`` (its ``env.spec``)."""
        if spec is None:
            raise ValueError("the env has no spec (it was not made by gymnasium.make): pass env_id and env_kwargs")
        kwargs = {k: v for k, v in dict(spec.kwargs).items() if k != "render_mode"}
        return cls(spec.id, kwargs, spec.max_episode_steps)


def _make_env(env_id: str, max_episode_steps: int | None, **kwargs: Any) -> gym.Env:
    """One env of a VecEnv. In a worker process torch gets one thread: several threads
    per worker only contend for the cores."""
    import multiprocessing

    import sb3_davnav  # noqa: F401  (registers the ids in spawned workers)

    if multiprocessing.parent_process() is not None:
        import torch

        torch.set_num_threads(1)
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
    if model not in MODEL_KINDS:
        raise ValueError(f"unknown model {model!r}; allowed: {', '.join(MODEL_KINDS)}")
    kwargs: dict[str, Any] = {"scenes": scenes, **MODEL_KINDS[model].env_kwargs}
    if "geometric" in kwargs.get("maps", ()):
        kwargs["map_size"] = int(map_size)
    if complex_scenarios:
        kwargs["complex_scenarios"] = True
    kwargs.update(extra)
    return EnvConfig(task_env_id(task), kwargs, max_episode_steps)


@dataclass(frozen=True)
class Condition:
    """Which episodes an agent is evaluated on: scene split, sounds and audio scenarios."""

    sounds: str = "heard"
    scenario: str = "clean"
    scene_split: str = "test"

    def __post_init__(self) -> None:
        if self.sounds not in SOUNDS:
            raise ValueError(f"sounds must be one of {list(SOUNDS)}, got {self.sounds!r}")
        if self.scenario not in SCENARIOS:
            raise ValueError(f"scenario must be one of {list(SCENARIOS)}, got {self.scenario!r}")
        if self.scene_split not in SCENE_SPLITS:
            raise ValueError(f"scene_split must be one of {list(SCENE_SPLITS)}, got {self.scene_split!r}")

    @property
    def sound_split(self) -> str:
        """The sound bank's split: the training sounds when heard; when unheard, the test
        sounds on the test scenes and the validation sounds on the val scenes (so that
        validation during training never touches the test sounds)."""
        if self.sounds == "heard":
            return "heard"
        return "unheard" if self.scene_split == "test" else "val"


# ---------------------------------------------------------------------------- model files
def save_model(model: Any, path: str | os.PathLike, metadata: dict | None = None) -> Path:
    """``model.save`` to ``path`` (a ``.zip``) with ``metadata`` stored in the zip as
    ``sb3_davnav.json``; written to a temporary file and renamed, so an interruption never
    leaves a partial model file."""
    path = Path(path)
    if path.suffix != ".zip":
        path = path.with_name(path.name + ".zip")
    with atomic_path(path, suffix=".zip") as tmp:  # SB3 appends .zip to other names
        model.save(tmp)
        if metadata is not None:
            with zipfile.ZipFile(tmp, "a") as archive:
                archive.writestr(METADATA_ENTRY, json.dumps({"format": METADATA_FORMAT, **metadata}, indent=1))
    return path


def _open_model_zip(path: Path) -> zipfile.ZipFile:
    if not path.is_file():
        raise ModelFileError(f"model file {str(path)!r} does not exist")
    if not zipfile.is_zipfile(path):
        raise ModelFileError(f"{path} is not a Stable-Baselines3 model file (not a zip archive)")
    archive = zipfile.ZipFile(path)
    if "data" not in archive.namelist():
        archive.close()
        raise ModelFileError(f"{path} is not a Stable-Baselines3 model file (it has no 'data' entry)")
    return archive


def read_metadata(path: str | os.PathLike) -> dict | None:
    """The ``sb3_davnav.json`` entry of a model file, or None when it has none."""
    with _open_model_zip(Path(path)) as archive:
        if METADATA_ENTRY not in archive.namelist():
            return None
        try:
            return json.loads(archive.read(METADATA_ENTRY))
        except json.JSONDecodeError as error:
            raise ModelFileError(f"{path}: its {METADATA_ENTRY} is not valid JSON ({error})") from None


def _pickled_class(b64: str) -> tuple[str, str] | None:
    """(module, name) of a class pickled by reference, read without unpickling."""
    try:
        data = base64.b64decode(b64)
        strings: list[str] = []
        for op, arg, _ in pickletools.genops(data):
            if op.name == "GLOBAL":
                module, name = str(arg).split(" ", 1)
                return module, name
            if op.name in ("SHORT_BINUNICODE", "BINUNICODE", "UNICODE", "BINUNICODE8"):
                strings.append(str(arg))
            elif op.name == "STACK_GLOBAL" and len(strings) >= 2:
                return strings[-2], strings[-1]
    except Exception:  # a corrupt or unusual pickle: the caller reports it
        return None
    return None


def _policy_class_of(path: Path) -> tuple[str, str, dict]:
    """(module, class name, data dict) of the policy in a model file; checks that it is a
    recurrent actor-critic policy."""
    with _open_model_zip(path) as archive:
        try:
            data = json.loads(archive.read("data"))
        except json.JSONDecodeError as error:
            raise ModelFileError(f"{path}: its 'data' entry is not valid JSON ({error})") from None
    entry = data.get("policy_class")
    found = _pickled_class(entry.get(":serialized:", "")) if isinstance(entry, dict) else None
    if found is None:
        raise ModelFileError(f"{path}: cannot tell which policy class it holds (no importable policy_class)")
    module, name = found
    try:
        cls = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as error:
        raise ModelFileError(f"{path} holds a policy {module}.{name} that cannot be imported ({error})") from None
    from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy

    if not (isinstance(cls, type) and issubclass(cls, RecurrentActorCriticPolicy)):
        raise ModelFileError(
            f"{path} holds a {name} model, not a recurrent navigation policy: sb3-davnav needs a "
            "RecurrentPPO / DAVNavPPO model with a recurrent policy (e.g. DAVNavPolicy)"
        )
    return module, name, data


def load_model(path: str | os.PathLike, device: str = "cpu", for_training: bool = False) -> Any:
    """Load a RecurrentPPO or DAVNavPPO model file.

    Without ``for_training`` the learning-rate and clip schedules are replaced by constants,
    so that files saved by other versions still load for evaluation. Raises
    :class:`ModelFileError` for a missing file, a file that is not an SB3 model, or a model
    whose policy is not recurrent.
    """
    path = Path(path)
    _module, _name, data = _policy_class_of(path)
    from sb3_contrib import RecurrentPPO

    from sb3_davnav.algorithms import DAVNavPPO

    # DAVNavPPO saves its own parameters; rl-zoo's ppo_lstm models are plain RecurrentPPO.
    algo = DAVNavPPO if "padding_aware" in data else RecurrentPPO
    custom = None if for_training else {
        "learning_rate": 0.0,
        "lr_schedule": lambda _: 0.0,
        "clip_range": lambda _: 0.0,
    }
    try:
        return algo.load(path, device=device, custom_objects=custom)
    except (KeyError, RuntimeError, ValueError, TypeError, AttributeError) as error:
        raise ModelFileError(f"{path} cannot be loaded as a {algo.__name__} model ({type(error).__name__}: {error})") from None


def _infer_env_kwargs(observation_space: gym.spaces.Dict, action_space: gym.spaces.Space) -> dict:
    """The env kwargs that give these spaces: action space, waypoint grid, maps and sizes,
    and the scene family (from the spectrogram's width)."""
    from sb3_davnav.datasets.embedded import FAMILIES
    from sb3_davnav.world.spectrogram import spectrogram_shape

    spaces_ = observation_space.spaces if isinstance(observation_space, gym.spaces.Dict) else {}
    kwargs: dict[str, Any] = {}
    if "spectrogram" in spaces_:
        for name, family in FAMILIES.items():
            if tuple(spectrogram_shape(family.sample_rate)) == tuple(spaces_["spectrogram"].shape):
                kwargs["scenes"] = name
                break
    maps = [kind for kind in ("geometric", "acoustic") if f"{kind}_map" in spaces_]
    if maps:
        kwargs["maps"] = maps
    if "geometric_map" in spaces_:
        kwargs["map_size"] = int(spaces_["geometric_map"].shape[0])
    if "acoustic_map" in spaces_:
        kwargs["acoustic_map_size"] = int(spaces_["acoustic_map"].shape[0])
    if isinstance(action_space, gym.spaces.Box):
        kwargs["action_space"] = "continuous"
    elif "action_mask" in spaces_ and isinstance(action_space, gym.spaces.Discrete):
        kwargs["action_space"] = "waypoints"
        kwargs["waypoint_grid"] = int(math.isqrt(int(action_space.n)))
    else:
        kwargs["action_space"] = "raw"
    return kwargs


def _zoo_yaml_loader() -> type:
    """A safe YAML loader that also reads the OrderedDicts rl-zoo writes (and nothing else
    that would run code, unlike the unsafe loader rl-zoo itself uses)."""
    import yaml

    class ZooConfigLoader(yaml.SafeLoader):
        pass

    def ordered_dict(loader: Any, node: Any) -> OrderedDict:
        # !!python/object/apply:collections.OrderedDict [[[key, value], ...]]
        args = loader.construct_sequence(node, deep=True)
        return OrderedDict((key, value) for key, value in (args[0] if args else []))

    ZooConfigLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered_dict)
    return ZooConfigLoader


def _zoo_run_config(path: Path) -> tuple[str, dict] | None:
    """(env id, env kwargs) of a model saved by rl-zoo (``<run>/<EnvId>.zip`` with
    ``<run>/<EnvId>/config.yml``, also best models and checkpoints of that run)."""
    import yaml

    loader = _zoo_yaml_loader()
    for env_id in TASKS.values():
        config_path = path.parent / env_id / "config.yml"
        if not config_path.is_file():
            continue
        try:
            config = yaml.load(config_path.read_text(), Loader=loader) or {}
        except yaml.YAMLError as error:
            raise ModelFileError(f"{config_path}: cannot read rl-zoo's config ({error})") from None
        env_kwargs = dict(config.get("env_kwargs") or {})
        args: dict = {}
        args_path = config_path.parent / "args.yml"
        if args_path.is_file():
            try:
                args = yaml.load(args_path.read_text(), Loader=loader) or {}
            except yaml.YAMLError:  # objects only the unsafe loader builds: keep the file's kwargs
                args = {}
        if args.get("env_kwargs"):  # the command line replaced the file's env_kwargs
            env_kwargs = dict(args["env_kwargs"])
        return env_id, env_kwargs
    return None


def read_env_config(path: str | os.PathLike, model: Any = None) -> tuple[EnvConfig, dict]:
    """The env a model file acts in, and its metadata (``label``, ``model``...).

    From the file's ``sb3_davnav.json``; else from its rl-zoo run folder; else inferred from
    the model's spaces (then the task is taken as dynamic: pass ``--task`` to change it).
    """
    path = Path(path)
    metadata = read_metadata(path)
    if metadata is not None and "env_id" in metadata:
        return EnvConfig.from_json(metadata), metadata
    _module, policy_name, _data = _policy_class_of(path)
    kind = _KIND_OF_POLICY.get(policy_name)
    if model is None:
        model = load_model(path)
    label = MODEL_KINDS[kind].label if kind else policy_name
    profile = getattr(model.policy, "profile", None)
    metadata = {"model": kind or policy_name, "label": f"{label} ({profile})" if profile else label}
    inferred = _infer_env_kwargs(model.observation_space, model.action_space)
    zoo = _zoo_run_config(path)
    if zoo is not None:
        env_id, env_kwargs = zoo
        metadata["source"] = "rl-zoo"
        return EnvConfig(env_id, {**inferred, **env_kwargs}), metadata
    metadata["source"] = "inferred from the model's spaces"
    return EnvConfig(TASKS["dynamic"], inferred), metadata


def _describe_space(space: gym.spaces.Space) -> str:
    if isinstance(space, gym.spaces.Dict):
        return "{" + ", ".join(f"{k}: {tuple(v.shape)}" for k, v in space.spaces.items()) + "}"
    return str(space)


def check_model_fits_env(model: Any, env: gym.Env, name: str = "the model") -> None:
    """Raise :class:`ModelFileError` when ``model`` cannot act in ``env`` (other observation
    keys or shapes, or another action space)."""
    obs_model, obs_env = model.observation_space, env.observation_space
    same_obs = isinstance(obs_model, gym.spaces.Dict) and isinstance(obs_env, gym.spaces.Dict) and {
        k: tuple(v.shape) for k, v in obs_model.spaces.items()
    } == {k: tuple(v.shape) for k, v in obs_env.spaces.items()}
    if not same_obs:
        raise ModelFileError(
            f"{name} expects observations {_describe_space(obs_model)} but the env gives {_describe_space(obs_env)}"
        )
    if model.action_space != env.action_space:
        raise ModelFileError(f"{name} acts in {model.action_space} but the env's actions are {env.action_space}")


# ---------------------------------------------------------------------------- agents
class Agent(Protocol):
    """Chooses actions in an env, one episode at a time."""

    def reset(self, episode_seed: int) -> None: ...

    def act(self, observation: dict, env: gym.Env) -> Any: ...


class ModelAgent:
    """A trained recurrent model; its recurrent state is carried from step to step and
    reset at each episode's start (``episode_start``)."""

    def __init__(self, model: Any, deterministic: bool = True) -> None:
        self.model = model
        self.deterministic = deterministic
        self._state: Any = None
        self._start = True

    def reset(self, episode_seed: int) -> None:
        self._state, self._start = None, True

    def act(self, observation: dict, env: gym.Env) -> Any:
        action, self._state = self.model.predict(
            observation, state=self._state, episode_start=np.array([self._start]), deterministic=self.deterministic
        )
        self._start = False
        return int(action) if isinstance(self.model.action_space, gym.spaces.Discrete) else np.asarray(action)


class RandomAgent:
    """Uniform over the valid actions (the action mask when there is one). Its draws are
    seeded per episode, so results do not depend on how episodes are split over workers."""

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)
        self._rng = np.random.default_rng(seed)

    def reset(self, episode_seed: int) -> None:
        self._rng = np.random.default_rng([self.seed, int(episode_seed)])

    def act(self, observation: dict, env: gym.Env) -> Any:
        space = env.action_space
        if isinstance(space, gym.spaces.Discrete):
            if "action_mask" in observation:
                return int(self._rng.choice(np.flatnonzero(observation["action_mask"] > 0.5)))
            return int(self._rng.integers(space.n))
        return self._rng.uniform(space.low, space.high).astype(space.dtype)


class OracleAgent:
    """The env's shortest-path action toward the source's current node (raw or waypoint
    form); a ceiling for the table, not a learner."""

    def reset(self, episode_seed: int) -> None:
        pass

    def act(self, observation: dict, env: gym.Env) -> Any:
        if isinstance(env.action_space, gym.spaces.Box):
            raise ValueError("the oracle has no continuous-action form: evaluate it with raw or waypoint actions")
        return int(env.get_wrapper_attr("oracle_action")())


@dataclass
class AgentSpec:
    """An agent to evaluate: ``name`` is ``random``, ``oracle`` or a model file; ``env`` is
    the env it acts in before a condition is applied."""

    name: str
    env: EnvConfig
    label: str = ""
    device: str = "cpu"
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.label:
            self.label = self.name.capitalize() if self.name in BASELINES else Path(self.name).stem


def make_agent(spec: AgentSpec) -> Agent:
    """The agent of ``spec`` (loading the model file for a model)."""
    if spec.name == "random":
        return RandomAgent(spec.seed)
    if spec.name == "oracle":
        return OracleAgent()
    return ModelAgent(load_model(spec.name, device=spec.device))


# ---------------------------------------------------------------------------- episodes
def fixed_episodes(config: EnvConfig, num_episodes: int | None = None) -> list:
    """The first ``num_episodes`` of the fixed episode set of ``config``'s split (all of
    it when None: val 500, test 1000): the episodes ``episodes="fixed"`` replays."""
    from sb3_davnav.datasets.episodes import EVAL_EPISODES

    split = config.kwargs.get("split", "train")
    if split not in EVAL_EPISODES:
        raise ValueError(f"only the {' and '.join(EVAL_EPISODES)} splits have fixed episode sets, got split={split!r}")
    if num_episodes is not None and not 1 <= num_episodes <= EVAL_EPISODES[split]:
        raise ValueError(f"num_episodes must be in [1, {EVAL_EPISODES[split]}] (the {split} set), got {num_episodes}")
    env = config.make()
    try:
        return env.unwrapped.fixed_episode_set(num_episodes)
    finally:
        env.close()


def run_episode(agent: Agent, env: gym.Env, episode: Any = None, render: bool = False) -> tuple[dict, np.ndarray | None]:
    """Play one episode (``episode``: an :class:`~sb3_davnav.datasets.episodes.Episode`, or None
    for the env's next one). Returns its record (the env's metrics at the last step, plus
    ``decisions``, ``reward`` and ``collisions``) and, with ``render``, the final top-down
    frame (agent path blue, source path red, shortest path green)."""
    obs, info = env.reset(options={"episode": episode} if episode is not None else None)
    base = env.unwrapped
    agent.reset(int(base.episode.seed))
    reward_sum, decisions, collisions = 0.0, 0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(agent.act(obs, env))
        reward_sum += float(reward)
        decisions += 1
        collisions += int(bool(info.get("collision", False)))
        if terminated or truncated:
            break
    ep = base.episode
    record = {
        "episode_id": int(ep.episode_id),
        "scene_index": int(ep.scene_index),
        "sound": ep.sound,
        "dynamic": bool(ep.dynamic),
        **{key: float(info[key]) for key in _EPISODE_FIELDS},
        "decisions": decisions,
        "reward": reward_sum,
        "collisions": collisions,
    }
    record["num_actions"] = int(record["num_actions"])
    frame = env.render() if render else None
    return record, frame


def evaluate_in_process(
    agent: Agent,
    config: EnvConfig,
    episodes: Sequence[Any],
    render_first: bool = False,
    progress: Callable[[int], None] | None = None,
) -> tuple[list[dict], np.ndarray | None]:
    """Play ``episodes`` in this process in an env of ``config``. Returns the records and,
    with ``render_first``, the final frame of the first episode."""
    env = config.make(render_mode="rgb_array") if render_first else config.make()
    records, frame = [], None
    try:
        for i, episode in enumerate(episodes):
            record, image = run_episode(agent, env, episode, render=render_first and i == 0)
            if image is not None:
                frame = image
            records.append(record)
            if progress is not None:
                progress(1)
    finally:
        env.close()
    return records, frame


# Per worker process: agents and envs built once, reused by every chunk of episodes.
_WORKER_AGENTS: dict[str, Agent] = {}
_WORKER_ENVS: dict[str, gym.Env] = {}


def _worker_init() -> None:
    import torch

    torch.set_num_threads(1)  # one core per worker; more threads only contend


def _worker_run(spec: AgentSpec, config: EnvConfig, episodes: list) -> list[dict]:
    agent_key = f"{spec.name}|{spec.device}|{spec.seed}"
    if agent_key not in _WORKER_AGENTS:
        _WORKER_AGENTS[agent_key] = make_agent(spec)
    env_key = json.dumps(config.to_json(), sort_keys=True)
    if env_key not in _WORKER_ENVS:
        _WORKER_ENVS[env_key] = config.make()
    agent, env = _WORKER_AGENTS[agent_key], _WORKER_ENVS[env_key]
    return [run_episode(agent, env, episode)[0] for episode in episodes]


@dataclass
class EvaluationResult:
    """One agent on one condition: the per-episode records and their means."""

    label: str
    agent: str
    env: EnvConfig
    condition: Condition
    records: list[dict]

    @property
    def summary(self) -> dict[str, float]:
        return summarize(self.records)


def summarize(records: Sequence[dict]) -> dict[str, float]:
    """Means over episodes: ``success`` (SR), ``spl``, ``sna``, ``dspl``, ``dsna`` (0-1),
    ``num_actions``, ``decisions``, ``path_length`` (metres), ``reward``, ``collisions``,
    and ``episodes``."""
    out: dict[str, float] = {"episodes": len(records)}
    for key in ("success", "spl", "sna", "dspl", "dsna", "num_actions", "decisions", "path_length", "reward", "collisions"):
        out[key] = float(np.mean([r[key] for r in records])) if records else float("nan")
    return out


def evaluate(
    agents: Sequence[AgentSpec],
    conditions: Sequence[Condition],
    num_episodes: int | None = None,
    workers: int = 1,
    progress: bool = True,
) -> list[EvaluationResult]:
    """Every agent on every condition's fixed episode set (its first ``num_episodes``).

    With ``workers`` > 1 the episodes are spread over that many processes (each loads the
    model once); results do not depend on ``workers``. Returns one result per (agent,
    condition), in that order.
    """
    from tqdm.auto import tqdm

    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    jobs = []  # (agent spec, env config of the condition, condition, episodes)
    for spec in agents:
        for condition in conditions:
            config = spec.env.for_condition(condition)
            jobs.append((spec, config, condition, fixed_episodes(config, num_episodes)))
    total = sum(len(job[3]) for job in jobs)
    records: list[list[dict]] = [[] for _ in jobs]
    with tqdm(total=total, desc="evaluate", unit="episode", disable=not progress, dynamic_ncols=True) as bar:
        if workers == 1:
            for i, (spec, config, _condition, episodes) in enumerate(jobs):
                bar.set_postfix_str(f"{spec.label} {_condition.sounds}/{_condition.scenario}")
                records[i], _ = evaluate_in_process(make_agent(spec), config, episodes, progress=bar.update)
        else:
            # Small chunks keep every worker busy to the end; spawn, not fork: forking a
            # process that holds torch's thread pools can deadlock.
            chunk = max(1, math.ceil(total / (workers * 4)))
            with ProcessPoolExecutor(workers, mp_context=get_context("spawn"), initializer=_worker_init) as pool:
                futures = {}
                for i, (spec, config, _condition, episodes) in enumerate(jobs):
                    for start in range(0, len(episodes), chunk):
                        part = episodes[start : start + chunk]
                        futures[pool.submit(_worker_run, spec, config, part)] = i
                for future in as_completed(futures):
                    part_records = future.result()
                    records[futures[future]].extend(part_records)
                    bar.update(len(part_records))
    results = []
    for (spec, config, condition, _episodes), recs in zip(jobs, records):
        recs.sort(key=lambda r: r["episode_id"])
        results.append(EvaluationResult(spec.label, spec.name, config, condition, recs))
    return results


# ---------------------------------------------------------------------------- tables
def _percent(value: float) -> str:
    return "-" if not np.isfinite(value) else f"{100.0 * value:.1f}"


def markdown_tables(results: Sequence[EvaluationResult]) -> str:
    """Markdown tables in the thesis's layout: one per (task, scenes, scene split, audio),
    a row per agent, and per sound split the columns SPL, SR, SNA (static) or DSPL, SR,
    DSNA (dynamic), in percent."""
    groups: dict[tuple, list[EvaluationResult]] = {}
    for result in results:
        key = (result.env.task, result.env.scenes, result.condition.scene_split, result.condition.scenario)
        groups.setdefault(key, []).append(result)
    blocks = []
    for (task, scenes, scene_split, scenario), group in groups.items():
        sounds = [s for s in SOUNDS if any(r.condition.sounds == s for r in group)]
        metrics = TABLE_METRICS[task]
        counts = sorted({len(r.records) for r in group})
        title = (
            f"**{task.capitalize()} AudioGoal, {scenario} audio** - {scenes}, {scene_split} scenes, "
            f"{'/'.join(map(str, counts))} episodes per split, deterministic actions"
        )
        header = ["Model"] + [f"{s.capitalize()} {name}" for s in sounds for _key, name in metrics]
        lines = [title, "", "| " + " | ".join(header) + " |", "|:--" + "|--:" * (len(header) - 1) + "|"]
        rows: dict[str, dict[str, EvaluationResult]] = {}
        for result in group:
            rows.setdefault(result.label, {})[result.condition.sounds] = result
        for label, by_sounds in rows.items():
            cells = [label]
            for s in sounds:
                summary = by_sounds[s].summary if s in by_sounds else {}
                cells += [_percent(summary.get(key, float("nan"))) for key, _name in metrics]
            lines.append("| " + " | ".join(cells) + " |")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n"


CSV_COLUMNS = (
    "model", "agent", "task", "env_id", "scenes", "scene_split", "sounds", "scenario", "episodes",
    "success", "spl", "sna", "dspl", "dsna", "num_actions", "decisions", "path_length", "reward", "collisions",
)


def write_results(results: Sequence[EvaluationResult], output_dir: str | os.PathLike) -> dict[str, Path]:
    """Write ``results.md`` (the tables), ``results.csv`` (one row per agent and condition,
    metrics as fractions) and ``episodes.json`` (every episode's record) to ``output_dir``."""
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"markdown": out / "results.md", "csv": out / "results.csv", "episodes": out / "episodes.json"}
    write_text_atomic(paths["markdown"], markdown_tables(results))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_COLUMNS)
    writer.writeheader()
    episodes = []
    for r in results:
        labels = {
            "model": r.label,
            "agent": r.agent,
            "task": r.env.task,
            "env_id": r.env.env_id,
            "scenes": r.env.scenes,
            "scene_split": r.condition.scene_split,
            "sounds": r.condition.sounds,
            "scenario": r.condition.scenario,
        }
        writer.writerow({**labels, **{k: v for k, v in r.summary.items() if k in CSV_COLUMNS}})
        episodes += [{**labels, **record} for record in r.records]
    write_text_atomic(paths["csv"], buffer.getvalue())
    write_text_atomic(paths["episodes"], json.dumps(episodes, indent=1))
    return paths

