"""Everything about rl-zoo's YAML: hyperparameter files (``zoo_configs/*.yml``) and the run
folders ``rl_zoo3.train`` writes.

* :func:`read_zoo_entry` reads one env id's entry of a hyperparameter file into a
  :class:`ZooEntry` (policy, its kwargs, env kwargs, algorithm arguments, callbacks...);
  :func:`sb3_davnav.run_config.train_config_from_zoo` turns it into a training run.
* rl-zoo's conventions: ``policy_kwargs`` is a string evaluated with the names rl-zoo gives
  it (:func:`eval_policy_kwargs`), ``lin_<x>`` a linear schedule (:func:`schedule`),
  ``callback`` and ``env_wrapper`` dotted paths or ``{path: {kwargs}}``
  (:func:`make_callbacks`, :func:`wrapper_from_spec`).
* :func:`read_run_config` reads the env of a model saved by rl-zoo from its run folder, with
  a safe YAML loader that reads the OrderedDicts rl-zoo writes and runs no code.

User errors (a missing or malformed file, an unknown env id or hyperparameter) raise
:class:`~sb3_davnav.common.errors.InputError` naming the file.
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sb3_davnav.common.errors import InputError, ModelFileError
from sb3_davnav.model_kinds import TASKS, known_env_ids, task_env_id, task_of

__all__ = [
    "ZooEntry",
    "load_zoo_config",
    "read_zoo_entry",
    "eval_policy_kwargs",
    "import_dotted",
    "check_hyperparams",
    "schedule",
    "SCHEDULED_KEYS",
    "make_callbacks",
    "wrapper_from_spec",
    "read_run_config",
    "run_vecnormalize",
    "normalize_kwargs",
    "MASK_KEYS",
    "UNNORMALIZED_KEYS",
]

# Keys of an rl-zoo hyperparameter entry that are not algorithm arguments.
_ZOO_KEYS = (
    "policy", "policy_kwargs", "env_kwargs", "n_envs", "n_timesteps", "callback", "env_wrapper", "normalize",
)
# Observation keys VecNormalize must leave alone: the waypoint action mask is 0/1 by contract.
MASK_KEYS = ("action_mask",)
# Keys normalize leaves out unless norm_obs_keys names them: the mask, and the spectrogram,
# which the extractors normalise themselves (audio_normalization="log" takes the log of it,
# undefined for the negative values VecNormalize gives).
UNNORMALIZED_KEYS = (*MASK_KEYS, "spectrogram")
_ZOO_UNSUPPORTED = (
    "frame_stack", "vec_env_wrapper", "monitor_kwargs", "replay_buffer_class", "replay_buffer_kwargs",
)
# Algorithm arguments that rl-zoo's lin_<x> may give as a schedule.
SCHEDULED_KEYS = ("learning_rate", "clip_range", "clip_range_vf", "cloning_coef")


# ---------------------------------------------------------------------------- hyperparameter files
def load_zoo_config(path: str | os.PathLike, task: str | None = None) -> tuple[str, dict]:
    """(env id, hyperparameters) of an rl-zoo YAML file: the entry of ``task`` (an env id,
    ``static`` or ``dynamic``); without ``task`` the file's only entry, or its dynamic one."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise InputError(f"config file {str(path)!r} does not exist")
    try:
        content = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        raise InputError(f"config {path} is not valid YAML ({problem}{where})") from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"config {path} cannot be read ({error})") from None
    if not isinstance(content, dict) or not content:
        raise InputError(f"config {path} must map env ids to hyperparameters, got {type(content).__name__}")
    if task is not None:
        env_id = _entry_of_task(content, task, path)
    elif len(content) == 1:
        env_id = str(next(iter(content)))
    else:
        dynamic = [str(key) for key in content if _is_known(str(key)) and task_of(str(key)) == "dynamic"]
        if len(dynamic) != 1:
            raise InputError(
                f"config {path} has several entries ({', '.join(map(str, content))}): pick one with --task"
            )
        env_id = dynamic[0]
    if not _is_known(env_id):
        raise InputError(f"unknown env id {env_id!r} in config {path}; registered: {', '.join(known_env_ids())}")
    hyperparams = content[env_id]
    if not isinstance(hyperparams, dict):
        raise InputError(f"config {path}: the entry {env_id} must be a mapping of hyperparameters")
    return env_id, dict(hyperparams)


def _is_known(env_id: str) -> bool:
    return env_id in known_env_ids()


def _entry_of_task(content: dict, task: str, path: Path) -> str:
    """The key of ``content`` for ``task``: an env id itself, or ``static``/``dynamic`` (the
    file's one entry of that task)."""
    if task not in TASKS:
        env_id = task_env_id(task)
        if env_id not in content:
            raise InputError(f"config {path} has no entry for {env_id} (it has: {', '.join(map(str, content))})")
        return env_id
    matching = [str(key) for key in content if _is_known(str(key)) and task_of(str(key)) == task]
    if len(matching) != 1:
        raise InputError(
            f"config {path} has {len(matching)} entries for the {task} task (it has: {', '.join(map(str, content))})"
        )
    return matching[0]


@dataclass
class ZooEntry:
    """One env id's entry of an rl-zoo hyperparameter file, checked.

    ``policy_kwargs`` is as the file gives it (rl-zoo's string, or a mapping) and
    ``evaluated_policy_kwargs`` its value; ``hyperparams`` are the algorithm arguments (with
    ``lin_<x>`` strings kept); ``timesteps``, ``n_envs``, ``eval_freq`` and
    ``eval_episodes`` are None where the file does not set them; ``callbacks`` are the
    file's callbacks other than the navigation metrics and evaluation ones and the learning
    from the oracle, whose settings are ``cloning`` (empty: none).
    """

    path: Path
    env_id: str
    policy: str
    policy_kwargs: dict | str
    evaluated_policy_kwargs: dict
    env_kwargs: dict
    max_episode_steps: int | None
    hyperparams: dict
    timesteps: int | None = None
    n_envs: int | None = None
    eval_freq: int | None = None
    eval_episodes: int | None = None
    callbacks: list = field(default_factory=list)
    env_wrapper: Any = None
    cloning: dict = field(default_factory=dict)
    normalize: Any = None

    @property
    def where(self) -> str:
        """How error messages name this entry."""
        return f"config {self.path} ({self.env_id})"


def read_zoo_entry(path: str | os.PathLike, task: str | None = None) -> ZooEntry:
    """The entry of ``task`` in an rl-zoo hyperparameter file (see :func:`load_zoo_config`),
    checked: a supported key set, an importable policy, evaluable policy_kwargs, known
    algorithm arguments."""
    env_id, hp = load_zoo_config(path, task)
    where = f"config {path} ({env_id})"
    for key in _ZOO_UNSUPPORTED:
        if key in hp:
            raise InputError(f"{where}: {key!r} is not supported by sb3-davnav train (use python -m rl_zoo3.train)")
    if "policy" not in hp or not isinstance(hp["policy"], str):
        raise InputError(f"{where}: needs a 'policy' (e.g. sb3_davnav.policies.DAVNavPolicy)")
    policy = hp["policy"]
    if "." in policy:
        import_dotted(policy, "policy", where)
    policy_kwargs = hp.get("policy_kwargs", {})
    if isinstance(policy_kwargs, str):
        evaluated = eval_policy_kwargs(policy_kwargs, where)
    else:
        evaluated = dict(policy_kwargs or {})
    env_kwargs = hp.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise InputError(f"{where}: env_kwargs must be a mapping, got {type(env_kwargs).__name__}")
    env_kwargs = dict(env_kwargs)
    max_steps = env_kwargs.pop("max_episode_steps", None)
    hyperparams = {k: v for k, v in hp.items() if k not in _ZOO_KEYS}
    check_hyperparams(hyperparams, where)
    entry = ZooEntry(
        path=Path(path),
        env_id=env_id,
        policy=policy,
        policy_kwargs=policy_kwargs if isinstance(policy_kwargs, str) else evaluated,
        evaluated_policy_kwargs=evaluated,
        env_kwargs=env_kwargs,
        max_episode_steps=max_steps,
        hyperparams=hyperparams,
        timesteps=int(float(hp["n_timesteps"])) if "n_timesteps" in hp else None,
        n_envs=int(hp["n_envs"]) if "n_envs" in hp else None,
        env_wrapper=hp.get("env_wrapper"),
        normalize=hp.get("normalize") or None,
    )
    if entry.normalize is not None:
        normalize_kwargs(entry.normalize, None, where)  # checked now, completed when the env exists
    listed = hp.get("callback") or []
    for spec in listed if isinstance(listed, list) else [listed]:
        callback_name, kwargs = next(iter(spec.items())) if isinstance(spec, dict) else (spec, {})
        # sb3-davnav train adds its own metrics and evaluation callbacks; the file's
        # evaluation settings become the defaults of --eval-freq and --eval-episodes.
        if str(callback_name).endswith(".NavigationEvalCallback"):
            entry.eval_freq = int((kwargs or {}).get("eval_freq", 50_000))
            entry.eval_episodes = int((kwargs or {}).get("n_eval_episodes", 20))
        elif str(callback_name).endswith(".CloneOracleCallback"):
            # sb3-davnav train clones the oracle itself (cloned.zip, resumable).
            settings = dict(kwargs or {})
            settings.pop("verbose", None)
            if "eval_episodes" in settings:
                entry.eval_episodes = int(settings.pop("eval_episodes"))
            entry.cloning = settings
        elif not str(callback_name).endswith(".NavigationMetricsCallback"):
            entry.callbacks.append(spec)
    return entry


# ---------------------------------------------------------------------------- rl-zoo's conventions
def eval_policy_kwargs(text: str, where: str, what: str = "policy_kwargs") -> dict:
    """rl-zoo's policy_kwargs string (or another ``what`` it evaluates, e.g. normalize),
    evaluated with the names rl-zoo gives it."""
    import gymnasium as gym
    import torch as th
    from torch import nn

    scope = {
        "nn": nn, "th": th, "np": np, "gym": gym, "spaces": gym.spaces, "importlib": importlib, "sys": sys, "os": os,
    }
    try:
        value = eval(text, scope)  # noqa: S307 - the user's own config, as rl-zoo does
    except Exception as error:
        raise InputError(f"{where}: {what} cannot be evaluated ({type(error).__name__}: {error})") from None
    if not isinstance(value, dict):
        raise InputError(f"{where}: {what} must give a dict, got {type(value).__name__}")
    return value


def import_dotted(name: str, what: str, where: str) -> Any:
    """The object a dotted path names (``package.module.Name``); ``what`` and ``where``
    name it in the error when it cannot be imported."""
    module, _, attr = name.rpartition(".")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError, ValueError) as error:
        raise InputError(f"{where}: {what} {name!r} cannot be imported ({error})") from None


def _algo_parameters() -> set[str]:
    from sb3_davnav.algorithms import DAVNavPPO

    skip = {
        "self", "policy", "env", "policy_kwargs", "tensorboard_log", "verbose", "seed", "device", "_init_setup_model",
    }
    return {p for p in inspect.signature(DAVNavPPO.__init__).parameters if p not in skip}


def check_hyperparams(hyperparams: dict, where: str) -> None:
    """Raise :class:`InputError` for keys that are not DAVNavPPO arguments."""
    allowed = _algo_parameters()
    unknown = sorted(set(hyperparams) - allowed)
    if unknown:
        raise InputError(
            f"{where}: unknown hyperparameter(s) {', '.join(unknown)}; allowed: {', '.join(sorted(allowed))}"
        )


def schedule(value: Any, key: str) -> Any:
    """rl-zoo's ``lin_<x>`` (linear decay from x to 0) or a constant."""
    from sb3_davnav.algorithms import linear_schedule

    if isinstance(value, str):
        kind, _, initial = value.partition("_")
        try:
            if kind == "lin":
                return linear_schedule(float(initial))
            return float(value)
        except ValueError:
            raise InputError(f"{key} must be a number or lin_<number>, got {value!r}") from None
    return value


def make_callbacks(specs: list, where: str) -> list:
    """rl-zoo's ``callback:`` entries (dotted paths, or ``{path: {kwargs}}``), made."""
    out = []
    for spec in specs:
        name, kwargs = next(iter(spec.items())) if isinstance(spec, dict) else (spec, {})
        cls = import_dotted(str(name), "callback", where)
        try:
            out.append(cls(**(kwargs or {})))
        except (TypeError, ValueError) as error:
            raise InputError(f"{where}: callback {name} cannot be made ({error})") from None
    return out


def wrapper_from_spec(spec: Any, where: str) -> tuple[Any, dict | None]:
    """(wrapper class, its kwargs) of rl-zoo's ``env_wrapper:`` entry; (None, None) for none."""
    if not spec:
        return None, None
    name, kwargs = next(iter(spec.items())) if isinstance(spec, dict) else (spec, None)
    return import_dotted(name, "env_wrapper", where), kwargs


def normalize_kwargs(value: Any, observation_space: Any, where: str, gamma: float | None = None) -> dict:
    """VecNormalize's kwargs of rl-zoo's ``normalize:`` entry (``true``, a mapping, or a
    string rl-zoo evaluates, e.g. ``"dict(norm_obs=True, norm_reward=False)"``), as rl-zoo
    reads it (``gamma`` from the hyperparameters); ``norm_obs_keys`` defaults to every key
    of ``observation_space`` but :data:`UNNORMALIZED_KEYS` (the action mask and the
    spectrogram; with None it is left unset), and a ``norm_obs_keys`` that names the mask is
    refused."""
    if value is True:
        kwargs: dict = {}
    elif isinstance(value, str):
        kwargs = eval_policy_kwargs(value, where, "normalize") if value.strip() else {}
    elif isinstance(value, dict):
        kwargs = dict(value)
    else:
        raise InputError(f"{where}: normalize must be true, a mapping or a dict(...) string, got {value!r}")
    from stable_baselines3.common.vec_env import VecNormalize

    allowed = set(inspect.signature(VecNormalize.__init__).parameters) - {"self", "venv"}
    unknown = sorted(set(kwargs) - allowed)
    if unknown:
        raise InputError(
            f"{where}: unknown normalize key(s) {', '.join(unknown)}; allowed: {', '.join(sorted(allowed))}"
        )
    keys = kwargs.get("norm_obs_keys")
    if keys is not None:
        masked = sorted(set(keys) & set(MASK_KEYS))
        if masked:
            raise InputError(
                f"{where}: normalize's norm_obs_keys must not name {', '.join(masked)} (a 0/1 action mask), "
                f"got {list(keys)}"
            )
    elif observation_space is not None and hasattr(observation_space, "spaces"):
        kwargs["norm_obs_keys"] = [key for key in observation_space.spaces if key not in UNNORMALIZED_KEYS]
    if gamma is not None and "gamma" not in kwargs:
        kwargs["gamma"] = float(gamma)
    return kwargs


# ---------------------------------------------------------------------------- run folders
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


def read_run_config(model_path: str | os.PathLike) -> tuple[str, dict] | None:
    """(env id, env kwargs) of a model saved by rl-zoo (``<run>/<EnvId>.zip`` with
    ``<run>/<EnvId>/config.yml``, also best models and checkpoints of that run); None when
    the model's folder is not an rl-zoo run."""
    import yaml

    path = Path(model_path)
    loader = _zoo_yaml_loader()
    for env_id in known_env_ids():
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


def run_vecnormalize(model_path: str | os.PathLike) -> Path | None:
    """The VecNormalize statistics of a model saved by rl-zoo: its run's
    ``<run>/<EnvId>/vecnormalize.pkl`` (also for the run's best model and checkpoints);
    None when there is none."""
    path = Path(model_path)
    for env_id in known_env_ids():
        candidate = path.parent / env_id / "vecnormalize.pkl"
        if candidate.is_file():
            return candidate
    return None
