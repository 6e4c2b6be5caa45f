"""Model files: saving a model with the env it acts in, and reading one back safely.

A model file is Stable-Baselines3's ``.zip`` (``model.save``) with one more entry,
``sb3_davnav.json``: the env (:class:`~sb3_davnav.model_kinds.EnvConfig` as JSON) and the
model kind, label and profile (:func:`save_model`; written to a temporary file and renamed).
:func:`read_env_config` rebuilds the env of any model file: from that entry; for files
without it (rl-zoo runs, a plain ``model.save``) from the rl-zoo run folder
(:func:`sb3_davnav.zoo.read_run_config`) or from the model's own spaces.
:func:`load_obs_normalizer` reads the run's VecNormalize statistics (``vecnormalize.pkl``),
when it has them, for the observations of an evaluation.

:func:`load_model` checks the file before it unpickles anything it does not have to: that
it is an SB3 zip and that its policy class (read from the pickle without running it) is a
recurrent actor-critic. Loading a model file still unpickles it: load only files you trust.
Problems raise :class:`~sb3_davnav.errors.ModelFileError` (an InputError).
"""

from __future__ import annotations

import base64
import importlib
import json
import math
import os
import pickletools
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym

from sb3_davnav.errors import ModelFileError
from sb3_davnav.files import atomic_path
from sb3_davnav.model_kinds import KIND_OF_POLICY, MODEL_KINDS, TASKS, EnvConfig
from sb3_davnav.zoo import read_run_config, run_vecnormalize

__all__ = [
    "METADATA_ENTRY",
    "save_model",
    "read_metadata",
    "load_model",
    "read_env_config",
    "check_model_fits_env",
    "load_obs_normalizer",
    "vecnormalize_path",
]

METADATA_ENTRY = "sb3_davnav.json"
METADATA_FORMAT = 1
VECNORMALIZE_FILE = "vecnormalize.pkl"


def save_model(model: Any, path: str | os.PathLike, metadata: dict | None = None) -> Path:
    """``model.save`` to ``path`` (a ``.zip``) with ``metadata`` stored in the zip as
    ``sb3_davnav.json``; written to a temporary file and renamed, so an interruption never
    leaves a partial model file. A model trained behind VecNormalize gets its statistics
    beside it (``final.zip``: ``final.vecnormalize.pkl``), as they are now."""
    path = Path(path)
    if path.suffix != ".zip":
        path = path.with_name(path.name + ".zip")
    with atomic_path(path, suffix=".zip") as tmp:  # SB3 appends .zip to other names
        model.save(tmp)
        if metadata is not None:
            with zipfile.ZipFile(tmp, "a") as archive:
                archive.writestr(METADATA_ENTRY, json.dumps({"format": METADATA_FORMAT, **metadata}, indent=1))
    normalizer = model.get_vec_normalize_env() if hasattr(model, "get_vec_normalize_env") else None
    if normalizer is not None:
        with atomic_path(vecnormalize_path(path), suffix=".pkl") as tmp:
            normalizer.save(tmp)
    return path


def vecnormalize_path(model_path: str | os.PathLike) -> Path:
    """Where :func:`save_model` keeps a model's VecNormalize statistics."""
    path = Path(model_path)
    return path.with_name(f"{path.stem}.{VECNORMALIZE_FILE}")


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
        problem = f"{type(error).__name__}: {error}"
        raise ModelFileError(f"{path} cannot be loaded as a {algo.__name__} model ({problem})") from None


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
    kind = KIND_OF_POLICY.get(policy_name)
    if model is None:
        model = load_model(path)
    label = MODEL_KINDS[kind].label if kind else policy_name
    profile = getattr(model.policy, "profile", None)
    metadata = {"model": kind or policy_name, "label": f"{label} ({profile})" if profile else label}
    inferred = _infer_env_kwargs(model.observation_space, model.action_space)
    zoo = read_run_config(path)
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


# The globals a VecNormalize pickle names (SB3 2.x, numpy 2): its class, its running
# statistics, the spaces it keeps and the random generator of its spaces.
_VECNORMALIZE_GLOBALS = frozenset(
    {
        ("stable_baselines3.common.vec_env.vec_normalize", "VecNormalize"),
        ("stable_baselines3.common.running_mean_std", "RunningMeanStd"),
        ("collections", "OrderedDict"),
        ("gymnasium.spaces.box", "Box"),
        ("gymnasium.spaces.dict", "Dict"),
        ("gymnasium.spaces.discrete", "Discrete"),
        ("numpy.random._pcg64", "PCG64"),
        ("numpy.random._pickle", "__bit_generator_ctor"),
        ("numpy.random._pickle", "__generator_ctor"),
        ("numpy.random.bit_generator", "SeedSequence"),
        ("numpy.random.bit_generator", "__pyx_unpickle_SeedSequence"),
    }
)


def load_obs_normalizer(model_path: str | os.PathLike) -> Any:
    """The VecNormalize statistics of a model: :func:`save_model`'s beside it, or its rl-zoo
    run's (:func:`sb3_davnav.zoo.run_vecnormalize`), frozen
    (``training=False``, no reward normalisation), whose ``normalize_obs`` gives the
    observations the model was trained on; None when the run has no statistics. The pickle
    is read with a restricted unpickler that admits only what VecNormalize holds."""
    from sb3_davnav.datasets.safe_pickle import load_pickle_restricted

    path = vecnormalize_path(model_path)
    if not path.is_file():
        path = run_vecnormalize(model_path)
    if path is None:
        return None
    try:
        normalizer = load_pickle_restricted(path, allow=_VECNORMALIZE_GLOBALS)
    except ValueError as error:
        raise ModelFileError(str(error)) from None
    from stable_baselines3.common.vec_env import VecNormalize

    if not isinstance(normalizer, VecNormalize):
        raise ModelFileError(f"{path} holds a {type(normalizer).__name__}, not VecNormalize statistics")
    normalizer.training, normalizer.norm_reward = False, False
    return normalizer
