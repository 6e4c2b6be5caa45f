"""Everything about rl-zoo's YAML: hyperparameter files (``zoo_configs/*.yml``) and the run
folders ``rl_zoo3.train`` writes.

* :func:`read_zoo_entry` reads one env id's entry of a hyperparameter file into a
  :class:`ZooEntry` (policy, its kwargs, env kwargs, algorithm arguments, callbacks...);
  :func:`sb3_davnav.training.config.train_config_from_zoo` turns it into a training run.
* rl-zoo's conventions: ``policy_kwargs`` is a string rl-zoo evaluates; here it is parsed
  without eval (:func:`parse_zoo_value`: literals, ``dict(...)``, allow-listed class names),
  ``lin_<x>`` a linear schedule (:func:`schedule`), ``callback`` and ``env_wrapper`` dotted
  paths or ``{path: {kwargs}}`` (:func:`callback_specs`, :func:`wrapper_spec`; the classes
  resolved by :meth:`sb3_davnav.training.config.TrainConfig.resolve`, the wrapper's with
  :func:`wrapper_from_spec`). Every class a config names is
  resolved by :func:`resolve_class` from an allow-list (this package's, SB3's,
  sb3-contrib's, torch.nn's, Gymnasium's wrappers) unless the config is trusted. The parser
  and the allow-list belong to the trust boundary (:mod:`sb3_davnav.safety.literals`,
  :mod:`sb3_davnav.safety.classes`); their names are importable from here as well.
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
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sb3_davnav.common.errors import InputError, ModelFileError, first_line
from sb3_davnav.envs.kinds import TASKS, known_env_ids, task_env_id, task_of
from sb3_davnav.safety.classes import (
    TRUST_CONFIG_HINT,
    class_name,
    import_dotted,
    resolve_class,
    resolve_policy_kwargs,
)
from sb3_davnav.safety.literals import NotPlain, parse_literal, plain_data, plain_policy_kwargs

__all__ = [
    "MASK_KEYS",
    "SCHEDULED_KEYS",
    "TRUST_CONFIG_HINT",
    "UNNORMALIZED_KEYS",
    "ZooEntry",
    "callback_specs",
    "check_hyperparams",
    "class_name",
    "eval_policy_kwargs",
    "import_dotted",
    "load_zoo_config",
    "normalize_kwargs",
    "normalize_spec",
    "parse_zoo_value",
    "plain_policy_kwargs",
    "read_run_config",
    "read_zoo_entry",
    "resolve_class",
    "resolve_policy_kwargs",
    "run_vecnormalize",
    "schedule",
    "scheduled",
    "wrapper_from_spec",
    "wrapper_spec",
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
    """One env id's entry of an rl-zoo hyperparameter file, checked and parsed into plain
    data once (:func:`read_zoo_entry`).

    ``policy_kwargs`` is a dict of literals, classes as dotted names (rl-zoo's string parsed
    by :func:`parse_zoo_value`, no eval); ``hyperparams`` are the algorithm arguments (with
    ``lin_<x>`` strings kept); ``timesteps``, ``n_envs``, ``eval_freq`` and
    ``eval_episodes`` are None where the file does not set them; ``callbacks`` are the
    file's callbacks other than the navigation metrics and evaluation ones and the learning
    from the oracle, whose settings are ``cloning`` (empty: none), each ``{name: {kwargs}}``;
    ``env_wrapper`` is ``{name: {kwargs}}`` or None, ``normalize`` VecNormalize's kwargs
    (a dict; None: no VecNormalize).
    """

    path: Path
    env_id: str
    policy: str
    policy_kwargs: dict
    env_kwargs: dict
    max_episode_steps: int | None
    hyperparams: dict
    timesteps: int | None = None
    n_envs: int | None = None
    eval_freq: int | None = None
    eval_episodes: int | None = None
    callbacks: list = field(default_factory=list)
    env_wrapper: dict | None = None
    cloning: dict = field(default_factory=dict)
    normalize: dict | None = None

    @property
    def where(self) -> str:
        """How error messages name this entry."""
        return f"config {self.path} ({self.env_id})"


def normalize_spec(value: Any, where: str, trust: bool = False) -> dict | None:
    """rl-zoo's ``normalize:`` entry (true/false, a mapping or a dict(...) string) as
    VecNormalize's kwargs, checked (:func:`normalize_kwargs`); None for none."""
    if value is None or value is False or (isinstance(value, str) and not value.strip()):
        return None
    return normalize_kwargs(value, None, where, trust=trust)


def read_zoo_entry(path: str | os.PathLike, task: str | None = None, trust: bool = False) -> ZooEntry:
    """The entry of ``task`` in an rl-zoo hyperparameter file (see :func:`load_zoo_config`),
    checked and parsed once into plain data: a supported key set, an allow-listed policy
    (:func:`resolve_class`), policy_kwargs read without eval (:func:`parse_zoo_value`),
    known algorithm arguments, allow-listed callbacks and wrapper. ``trust`` lifts the
    allow-list (and lets policy_kwargs be evaluated as rl-zoo does)."""
    env_id, hp = load_zoo_config(path, task)
    where = f"config {path} ({env_id})"
    for key in _ZOO_UNSUPPORTED:
        if key in hp:
            raise InputError(f"{where}: {key!r} is not supported by sb3-davnav train (use python -m rl_zoo3.train)")
    if "policy" not in hp or not isinstance(hp["policy"], str):
        raise InputError(f"{where}: needs a 'policy' (e.g. sb3_davnav.policies.DAVNavPolicy)")
    policy = hp["policy"]
    if "." in policy:
        resolve_class(policy, "policy", where, trust)
    policy_kwargs = hp.get("policy_kwargs") or {}
    if isinstance(policy_kwargs, str):
        policy_kwargs = parse_zoo_value(policy_kwargs, where, "policy_kwargs", trust)
    else:
        policy_kwargs = plain_policy_kwargs(policy_kwargs, where)
    resolve_policy_kwargs(policy_kwargs, where, trust)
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
        policy_kwargs=policy_kwargs,
        env_kwargs=env_kwargs,
        max_episode_steps=max_steps,
        hyperparams=hyperparams,
        timesteps=_count(hp, "n_timesteps", where) if "n_timesteps" in hp else None,
        n_envs=_count(hp, "n_envs", where) if "n_envs" in hp else None,
        env_wrapper=wrapper_spec(hp.get("env_wrapper"), where),
        normalize=normalize_spec(hp.get("normalize"), where, trust),
    )
    if entry.env_wrapper is not None:
        resolve_class(next(iter(entry.env_wrapper)), "env_wrapper", where, trust)
    for spec in callback_specs(hp.get("callback"), where):
        ((callback_name, kwargs),) = spec.items()
        # sb3-davnav train adds its own metrics and evaluation callbacks; the file's
        # evaluation settings become the defaults of --eval-freq and --eval-episodes.
        if callback_name.endswith(".NavigationEvalCallback"):
            entry.eval_freq = _count(kwargs, "eval_freq", where, 50_000)
            entry.eval_episodes = _count(kwargs, "n_eval_episodes", where, 20)
        elif callback_name.endswith(".CloneOracleCallback"):
            # sb3-davnav train clones the oracle itself (cloned.zip, resumable).
            settings = dict(kwargs)
            settings.pop("verbose", None)
            if "eval_episodes" in settings:
                entry.eval_episodes = _count(settings, "eval_episodes", where)
                settings.pop("eval_episodes")
            entry.cloning = settings
        elif not callback_name.endswith(".NavigationMetricsCallback"):
            resolve_class(callback_name, "callback", where, trust)
            entry.callbacks.append(spec)
    return entry


def _count(values: dict, key: str, where: str, default: int | None = None) -> int:
    """An integer setting of a zoo entry (``7.5e6`` and ``!!float 7.5e6`` included), or a
    one-line error naming it."""
    value: Any = values.get(key, default)
    try:
        number = float(value)
        if not number.is_integer():
            raise ValueError
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{where}: {key} must be a whole number, got {value!r}") from None
    return int(number)


# ---------------------------------------------------------------------------- names a config may hold
def parse_zoo_value(text: str, where: str, what: str = "policy_kwargs", trust: bool = False) -> dict:
    """rl-zoo's ``policy_kwargs`` string (or another ``what`` it evaluates, e.g. normalize) as
    plain data, without eval (:func:`sb3_davnav.safety.literals.parse_literal`: literals,
    ``dict(key=...)`` calls, allow-listed class names kept as dotted names). Anything else
    is refused naming --trust-model-file; with ``trust`` the string is evaluated as rl-zoo does."""
    if not isinstance(text, str):
        raise InputError(f"{where}: {what} must be a dict(...) string or a mapping, got {type(text).__name__}")
    try:
        value = parse_literal(text, where, what)
    except NotPlain as refusal:
        if not trust:
            raise InputError(f"{where}: {what} holds {refusal}, which is not a literal, dict(...) or an allowed class "
                             f"name; {TRUST_CONFIG_HINT}") from None
        value = eval_policy_kwargs(text, where, what)
    if not isinstance(value, dict):
        raise InputError(f"{where}: {what} must give a dict, got {type(value).__name__}")
    return plain_policy_kwargs(value, where, what)


def callback_specs(value: Any, where: str) -> list[dict]:
    """rl-zoo's ``callback:`` entry (a dotted name, ``{name: {kwargs}}``, or a list of them)
    as ``[{name: {kwargs}}, ...]`` of plain data."""
    if value is None:
        return []
    listed = value if isinstance(value, list) else [value]
    return [_name_and_kwargs(spec, "callback", where) for spec in listed]


def wrapper_spec(value: Any, where: str) -> dict | None:
    """rl-zoo's ``env_wrapper:`` entry (a dotted name or ``{name: {kwargs}}``) as
    ``{name: {kwargs}}``; None for none."""
    if not value:
        return None
    return _name_and_kwargs(value, "env_wrapper", where)


def _name_and_kwargs(spec: Any, what: str, where: str) -> dict:
    if isinstance(spec, str):
        return {spec: {}}
    if isinstance(spec, dict) and len(spec) == 1:
        name, kwargs = next(iter(spec.items()))
        if isinstance(name, str) and (kwargs is None or isinstance(kwargs, dict)):
            return {name: plain_data(dict(kwargs or {}), where, f"{what} {name}")}
    raise InputError(f"{where}: a {what} entry must be a dotted name or {{name: {{kwargs}}}}, got {spec!r}")


# ---------------------------------------------------------------------------- rl-zoo's conventions
def eval_policy_kwargs(text: str, where: str, what: str = "policy_kwargs") -> dict:
    """rl-zoo's policy_kwargs string (or another ``what`` it evaluates, e.g. normalize),
    evaluated with the names rl-zoo gives it: for trusted configs only (it runs any code);
    :func:`parse_zoo_value` reads the same strings without eval."""
    import gymnasium as gym
    import torch as th
    from torch import nn

    scope = {
        "nn": nn, "th": th, "np": np, "gym": gym, "spaces": gym.spaces, "importlib": importlib, "sys": sys, "os": os,
    }
    try:
        value = eval(text, scope)  # the user's own config, as rl-zoo does
    except Exception as error:
        raise InputError(f"{where}: {what} cannot be evaluated ({type(error).__name__}: {error})") from None
    if not isinstance(value, dict):
        raise InputError(f"{where}: {what} must give a dict, got {type(value).__name__}")
    return value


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


def scheduled(hyperparams: Mapping[str, Any]) -> dict[str, Any]:
    """``hyperparams`` as DAVNavPPO's arguments: each of :data:`SCHEDULED_KEYS` given as
    rl-zoo's ``lin_<x>`` made a schedule (:func:`schedule`), the rest as they are; e.g.
    ``DAVNavPPO("DAVNavPolicy", venv, **scheduled(recipe("cpu").hyperparams))``."""
    return {k: (schedule(v, k) if k in SCHEDULED_KEYS else v) for k, v in hyperparams.items()}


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


def wrapper_from_spec(spec: Any, where: str, trust: bool = False) -> tuple[Any, dict | None]:
    """(wrapper class, its kwargs) of rl-zoo's ``env_wrapper:`` entry (:func:`wrapper_spec`,
    the class resolved by :func:`resolve_class`); (None, None) for none."""
    found = wrapper_spec(spec, where)
    if found is None:
        return None, None
    ((name, kwargs),) = found.items()
    return resolve_class(name, "env_wrapper", where, trust), kwargs or None


def normalize_kwargs(
    value: Any, observation_space: Any, where: str, gamma: float | None = None, trust: bool = False
) -> dict:
    """VecNormalize's kwargs of rl-zoo's ``normalize:`` entry (``true``, a mapping, or a
    string rl-zoo evaluates, e.g. ``"dict(norm_obs=True, norm_reward=False)"``), as rl-zoo
    reads it (``gamma`` from the hyperparameters); ``norm_obs_keys`` defaults to every key
    of ``observation_space`` but :data:`UNNORMALIZED_KEYS` (the action mask and the
    spectrogram; with None it is left unset), and a ``norm_obs_keys`` that names the mask is
    refused."""
    if value is True:
        kwargs: dict = {}
    elif isinstance(value, str):
        kwargs = parse_zoo_value(value, where, "normalize", trust) if value.strip() else {}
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
        except (yaml.YAMLError, UnicodeDecodeError, OSError) as error:
            raise ModelFileError(f"{config_path}: cannot read rl-zoo's config ({first_line(error)})") from None
        if not isinstance(config, dict) or not isinstance(config.get("env_kwargs") or {}, dict):
            raise ModelFileError(
                f"{config_path}: rl-zoo's config must be a mapping with an env_kwargs mapping, "
                f"got {type(config).__name__}"
            )
        env_kwargs = dict(config.get("env_kwargs") or {})
        args: dict = {}
        args_path = config_path.parent / "args.yml"
        if args_path.is_file():
            try:
                args = yaml.load(args_path.read_text(), Loader=loader) or {}
            except (yaml.YAMLError, UnicodeDecodeError, OSError):  # objects only the unsafe loader builds
                args = {}
            if not isinstance(args, dict) or not isinstance(args.get("env_kwargs") or {}, dict):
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
