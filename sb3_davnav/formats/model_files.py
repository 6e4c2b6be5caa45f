"""Model files: saving a model with the env it acts in, and reading one back safely.

A model file is Stable-Baselines3's ``.zip`` (``model.save``) with one more entry,
``sb3_davnav.json``: the env (:class:`~sb3_davnav.envs.kinds.EnvConfig` as JSON) and the
model kind, label and profile (:func:`save_model`; written to a temporary file and renamed).
:func:`read_env_config` rebuilds the env of any model file: from that entry; for files
without it (rl-zoo runs, a plain ``model.save``) from the rl-zoo run folder
(:func:`sb3_davnav.formats.zoo.read_run_config`) or (trusted files only) from the model's own spaces.
:func:`load_obs_normalizer` reads the run's VecNormalize statistics (``vecnormalize.pkl``),
when it has them, for the observations of an evaluation.

:func:`load_model` unpickles nothing. SB3 keeps some entries of a model's ``data`` as
cloudpickle, and unpickling one can run any code; every such entry is given to SB3's
``load(custom_objects=...)`` instead (which then skips it), rebuilt from what the file and
the run hold as plain data: the policy class from an allowlist of this package's and
sb3-contrib's recurrent policies (its name read from the pickle's opcodes, nothing imported:
:mod:`sb3_davnav.safety.model_zip`, which also bounds every entry before it is read), the
observation and action spaces from an env built from the stored env config, the schedules
from the run's hyperparameters (constants for evaluation), the rollout state left for
``learn`` to reset; the saved counts (``n_steps``, ``n_envs``...) are bounded as the
command line's are (:func:`check_saved_counts`). The tensors are read by torch with
``weights_only=True``. A file that would need unpickling anything else (no env config, a
policy or policy kwargs outside the allowlist, an unknown pickled entry) is refused unless
the caller passes ``trust=True`` (``--trust-model-file`` on the command line): then SB3
loads it as it is.
Problems raise :class:`~sb3_davnav.common.errors.ModelFileError` (an InputError).
"""

from __future__ import annotations

import inspect
import io
import json
import math
import os
import pickle
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym

from sb3_davnav.common.errors import ModelFileError, UntrustedModelFileError
from sb3_davnav.common.files import atomic_path
from sb3_davnav.envs.kinds import KIND_OF_POLICY, MODEL_KINDS, TASKS, EnvConfig, known_env_ids, task_of
from sb3_davnav.formats.zoo import read_run_config, run_vecnormalize
from sb3_davnav.safety.classes import VECNORMALIZE_GLOBALS
from sb3_davnav.safety.model_zip import (
    MAX_JSON_ENTRY_BYTES,
    MAX_MODEL_ENTRY_BYTES,
    MAX_MODEL_FILE_BYTES,
    MAX_MODEL_TOTAL_BYTES,
    METADATA_ENTRY,
    TRUST_HINT,
    is_pickled,
    open_model_zip,
    policy_class_of,
    read_file,
    read_metadata,
)

if TYPE_CHECKING:
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.vec_env import VecNormalize

__all__ = [
    "MAX_JSON_ENTRY_BYTES",
    "MAX_MODEL_ENTRY_BYTES",
    "MAX_MODEL_FILE_BYTES",
    "MAX_MODEL_TOTAL_BYTES",
    "METADATA_ENTRY",
    "MODEL_CHOICES",
    "TRUST_HINT",
    "check_model_fits_env",
    "check_saved_counts",
    "load_model",
    "load_obs_normalizer",
    "load_policy_parameters",
    "read_env_config",
    "read_metadata",
    "resolve_model_path",
    "save_model",
    "vecnormalize_path",
]

METADATA_FORMAT = 1
# Pickled entries of SB3's data that learn() resets (a resumed run starts new episodes).
_ROLLOUT_STATE = ("_last_obs", "_last_original_obs", "_last_episode_starts", "ep_info_buffer", "ep_success_buffer")
# Pickled entries that are schedules (or a constant SB3 wraps into one).
_SCHEDULES = ("learning_rate", "lr_schedule", "clip_range", "clip_range_vf", "cloning_coef")
VECNORMALIZE_FILE = "vecnormalize.pkl"


def save_model(model: BaseAlgorithm, path: str | os.PathLike, metadata: dict | None = None) -> Path:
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
            normalizer.save(tmp)  # type: ignore[arg-type]  # a path
    return path


def vecnormalize_path(model_path: str | os.PathLike) -> Path:
    """Where :func:`save_model` keeps a model's VecNormalize statistics."""
    path = Path(model_path)
    return path.with_name(f"{path.stem}.{VECNORMALIZE_FILE}")


# Which model of a run folder: rl-zoo enjoy's default (the final model), --load-best, and
# --load-last-checkpoint.
MODEL_CHOICES = ("final", "best", "last-checkpoint")


def _latest_zoo_run(path: Path) -> Path | None:
    """``logs/ppo_lstm/<EnvId>`` (no such folder) -> its latest run ``<EnvId>_<N>``, as
    rl-zoo's ``--exp-id 0``; None when there is none."""
    if not path.parent.is_dir():
        return None
    runs = [(int(p.name.rsplit("_", 1)[1]), p) for p in path.parent.glob(f"{path.name}_*")
            if p.is_dir() and p.name.rsplit("_", 1)[1].isdigit()]
    return max(runs)[1] if runs else None


def _run_models(folder: Path) -> dict[str, Path]:
    """The models of a run folder, by :data:`MODEL_CHOICES`: rl-zoo's ``<EnvId>.zip``,
    ``best_model.zip`` and ``rl_model_<N>_steps.zip``; sb3-davnav train's ``final.zip``,
    ``best/best_model.zip`` and ``checkpoints/step_<N>.zip``."""
    found: dict[str, Path] = {}
    base = folder.name.rsplit("_", 1)[0] if folder.name.rsplit("_", 1)[-1].isdigit() else folder.name
    for name in [f"{base}.zip", *(f"{env_id}.zip" for env_id in known_env_ids()), "final.zip"]:
        if (folder / name).is_file():
            found["final"] = folder / name
            break
    for best in (folder / "best_model.zip", folder / "best" / "best_model.zip"):
        if best.is_file():
            found["best"] = best
            break

    def steps(p: Path) -> int:
        digits = [part for part in p.stem.split("_") if part.isdigit()]
        return int(digits[-1]) if digits else -1

    checkpoints = [*folder.glob("rl_model_*_steps.zip"), *(folder / "checkpoints").glob("step_*.zip")]
    checkpoints = [p for p in checkpoints if p.is_file() and steps(p) >= 0]
    if checkpoints:
        found["last-checkpoint"] = max(checkpoints, key=steps)
    return found


def resolve_model_path(path: str | os.PathLike, choice: str | None = None) -> tuple[Path, str | None]:
    """The model file ``path`` names, and a line saying which model was picked when ``path``
    is a run folder (None for a file).

    A run folder is rl-zoo's (``logs/ppo_lstm/<EnvId>_<N>``; ``logs/ppo_lstm/<EnvId>`` means
    its latest run, as ``--exp-id 0``) or ``sb3-davnav train``'s. ``choice`` (one of
    :data:`MODEL_CHOICES`) picks as rl-zoo's enjoy does: ``final`` (its default),
    ``best`` (``--load-best``) or ``last-checkpoint`` (``--load-last-checkpoint``); None:
    the final model, else the best, else the last checkpoint (a run cut short). Raises
    :class:`ModelFileError` for a folder without the model asked for.
    """
    if choice is not None and choice not in MODEL_CHOICES:
        raise ModelFileError(f"the model to pick must be one of {list(MODEL_CHOICES)}, got {choice!r}")
    path = Path(path)
    if path.is_file():
        return path, None
    folder, latest = path, False
    if not path.is_dir():
        run = _latest_zoo_run(path)
        if run is None:
            return path, None  # reading it says that the file does not exist
        folder, latest = run, True
    models = _run_models(folder)
    where = f"{folder} (the latest run of {path})" if latest else str(folder)
    if not models:
        raise ModelFileError(
            f"{where} is a folder without a model: expected an rl-zoo run (<EnvId>.zip, best_model.zip or "
            "rl_model_<N>_steps.zip) or an sb3-davnav run (final.zip, best/best_model.zip, checkpoints/)"
        )
    if choice is not None and choice not in models:
        raise ModelFileError(f"{where} has no {choice} model; it has: " + ", ".join(
            f"{k} ({v.relative_to(folder)})" for k, v in models.items()))
    picked = choice or next(k for k in MODEL_CHOICES if k in models)
    others = ", ".join(f"{v.relative_to(folder)} ({k})" for k, v in models.items() if k != picked)
    why = {"final": "the final model, as rl-zoo's enjoy loads by default",
           "best": "the best evaluated model", "last-checkpoint": "the newest checkpoint"}[picked]
    if choice is None and picked != "final":
        why += " (the run has no final model)"
    note = f"{where}: using {models[picked].relative_to(folder)}, {why}"
    if others:
        note += f"; also there: {others} (--load-best, --load-last-checkpoint)"
    return models[picked], note


_SPACES: dict[str, tuple[gym.spaces.Space, gym.spaces.Space]] = {}


def _spaces_of(config: EnvConfig, path: Path) -> tuple[gym.spaces.Space, gym.spaces.Space]:
    """The observation and action spaces of ``config``'s env (built once per process)."""
    key = json.dumps(config.to_json(), sort_keys=True, default=str)
    if key not in _SPACES:
        try:
            task_of(config.env_id)  # gym.make would import the module of a "module:Env" id
            env = config.make()
        except (ValueError, TypeError, gym.error.Error) as error:
            raise ModelFileError(f"{path}: the env stored with the model cannot be built ({error})") from None
        try:
            _SPACES[key] = (env.observation_space, env.action_space)
        finally:
            env.close()
    return _SPACES[key]


def _stored_env_config(path: Path, metadata: dict | None) -> EnvConfig | None:
    """The env of a model file as plain data: its metadata, else its rl-zoo run folder."""
    if metadata is not None and "env_id" in metadata:
        try:
            return EnvConfig.from_json(metadata)
        except (ValueError, TypeError) as error:
            raise ModelFileError(f"{path}: its {METADATA_ENTRY} holds no valid env config ({error})") from None
    zoo = read_run_config(path)
    return None if zoo is None else EnvConfig(*zoo)


def _algorithm_defaults(algo: type) -> dict[str, Any]:
    return {
        name: p.default for name, p in inspect.signature(algo.__init__).parameters.items()  # type: ignore[misc]
        if p.default is not inspect.Parameter.empty
    }


def _custom_objects(
    path: Path, content: bytes, data: dict, policy: type, algo: type, for_training: bool, hyperparams: dict | None
) -> dict[str, Any]:
    """A value for every pickled entry of ``data``, from plain data only (see the module's
    docstring); raises :class:`ModelFileError` for an entry it cannot rebuild."""
    from sb3_davnav.formats.zoo import schedule

    custom: dict[str, Any] = {"policy_class": policy}
    pickled = [key for key, value in data.items() if is_pickled(value) and key != "policy_class"]
    if "observation_space" in pickled or "action_space" in pickled:
        config = _stored_env_config(path, read_metadata(path, content))
        if config is None:
            raise UntrustedModelFileError(
                f"{path} has no {METADATA_ENTRY} (it was not saved by sb3-davnav) and no rl-zoo run folder, so "
                f"its observation and action spaces can only be read by unpickling them; {TRUST_HINT}"
            )
        custom["observation_space"], custom["action_space"] = _spaces_of(config, path)
    if for_training:
        if hyperparams is None:
            raise UntrustedModelFileError(
                f"{path}: loading it for training needs the run's hyperparameters (its schedules are pickled); "
                f"{TRUST_HINT}"
            )
        settings = {**_algorithm_defaults(algo), **hyperparams}
    for key in pickled:
        if key in ("observation_space", "action_space"):
            continue
        if key in _ROLLOUT_STATE:
            custom[key] = None
        elif key in _SCHEDULES:
            if not for_training:  # evaluation never reads them
                custom[key] = 0.0 if key in ("learning_rate", "cloning_coef") else (lambda _: 0.0)
            elif key == "lr_schedule":  # SB3 makes it again from learning_rate
                custom[key] = lambda _: 0.0
            else:
                custom[key] = schedule(settings.get(key), key)
        else:  # policy_kwargs with classes in them, or an entry no sb3-davnav model has
            raise UntrustedModelFileError(f"{path}: its {key!r} entry can only be read by unpickling it; {TRUST_HINT}")
    return custom


def _check_network_size(path: Path, content: bytes, policy: type, custom: dict, policy_kwargs: Any) -> None:
    """Refuse a file whose policy_kwargs (plain JSON, e.g. a hidden_size of millions) would
    build a network larger than the parameters its ``policy.pth`` holds: the policy is built
    on torch's meta device first, which allocates nothing."""
    import torch as th

    with open_model_zip(path, content) as archive:
        stored = next((i.file_size for i in archive.infolist() if i.filename == "policy.pth"), None)
    if stored is None or not isinstance(policy_kwargs, dict):
        return  # SB3's load reports it
    try:
        with th.device("meta"):
            network = policy(custom["observation_space"], custom["action_space"], lambda _: 0.0, **policy_kwargs)
    except Exception as error:  # any failure to build: the kwargs do not fit the policy
        problem = f"{type(error).__name__}: {error}".splitlines()[0]
        raise ModelFileError(f"{path}: its policy_kwargs do not build a {policy.__name__} ({problem})") from None
    tensors = {id(t): t for t in network.state_dict(keep_vars=True).values()}  # shared ones once, as torch saves
    needed = sum(t.numel() * t.element_size() for t in tensors.values())
    if needed > stored + 1024**2:
        raise ModelFileError(
            f"{path}: its policy_kwargs build a network of {needed:,} bytes, but its policy.pth holds {stored:,}: "
            "refused before allocating it"
        )


def check_saved_counts(path: Path, data: dict, observation_space: Any) -> None:
    """Bound the counts a model file's ``data`` entry saves as the command line bounds its
    own: ``n_envs`` within what a run may have, and ``n_steps`` x ``n_envs`` a rollout
    buffer this machine can hold (SB3's load allocates it, also for an evaluation); raise
    :class:`ModelFileError` naming the file, before anything is allocated."""
    from sb3_davnav.common.threads import MAX_DUMMY_ENVS
    from sb3_davnav.common.validation import check_int, check_rollout_memory

    try:
        for key, high in (("n_envs", MAX_DUMMY_ENVS), ("n_steps", None)):
            if data.get(key) is not None:
                check_int(key, data[key], 1, high)
        check_rollout_memory(data.get("n_steps"), data.get("n_envs"), observation_space, str(path))
    except (ValueError, TypeError) as error:
        message = str(error)
        if not message.startswith(str(path)):
            message = f"{path}: its data entry's {message}"
        raise ModelFileError(message) from None


def load_model(
    path: str | os.PathLike,
    device: str = "cpu",
    for_training: bool = False,
    *,
    trust: bool = False,
    env: Any = None,
    hyperparams: dict | None = None,
    **kwargs: Any,
) -> RecurrentPPO:
    """Load a RecurrentPPO or DAVNavPPO model file without unpickling anything.

    Without ``for_training`` the learning-rate and clip schedules are constants, so that
    files saved by other versions still load for evaluation; with it they are rebuilt from
    ``hyperparams`` (the run's, over DAVNavPPO's defaults). ``env`` and ``kwargs`` go to
    SB3's ``load``. ``trust=True`` lets SB3 unpickle what this function cannot rebuild
    (only for files you trust: unpickling can run any code). Raises
    :class:`ModelFileError` for a missing or damaged file, a file that is not an SB3 model,
    a model whose policy is not recurrent, and :class:`UntrustedModelFileError` for one
    that needs unpickling without ``trust``.
    """
    path = Path(path)
    content = read_file(path)  # read once: what is checked is what SB3 loads
    _module, _name, data, policy = policy_class_of(path, content, trust)
    from sb3_contrib import RecurrentPPO

    from sb3_davnav.algorithms import DAVNavPPO

    # DAVNavPPO saves its own parameters; rl-zoo's ppo_lstm models are plain RecurrentPPO.
    algo = DAVNavPPO if "padding_aware" in data else RecurrentPPO
    if trust:  # SB3 unpickles the file as it is (the schedules too, when training)
        constants = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}
        custom = {} if for_training else constants
    else:
        custom = _custom_objects(path, content, data, policy, algo, for_training, hyperparams)
        if "observation_space" in custom and not is_pickled(data.get("policy_kwargs")):
            _check_network_size(path, content, policy, custom, data.get("policy_kwargs") or {})
        if "observation_space" in custom:  # SB3's load makes the rollout buffer, also for an evaluation
            check_saved_counts(path, data, custom["observation_space"])
    try:
        return algo.load(io.BytesIO(content), env=env, device=device, custom_objects=custom or None, **kwargs)
    except pickle.UnpicklingError as error:  # torch's weights_only refused an object in a .pth entry, or damage
        problem = f"{error}".strip().splitlines()[0] if str(error).strip() else "UnpicklingError"
        if "Unsupported global" not in str(error):  # no object refused: bytes that are no torch file
            raise ModelFileError(f"{path}: a tensor entry is not a torch file ({problem[:200]}); the file is damaged"
                                 ) from None
        raise UntrustedModelFileError(
            f"{path}: its tensors hold objects torch's weights_only loader refuses ({problem[:200]}); {TRUST_HINT}"
        ) from None
    except (KeyError, RuntimeError, ValueError, TypeError, AttributeError, EOFError, zipfile.BadZipFile) as error:
        problem = f"{type(error).__name__}: {error}".splitlines()[0]
        raise ModelFileError(f"{path} cannot be loaded as a {algo.__name__} model ({problem})") from None


def load_policy_parameters(model: BaseAlgorithm, path: str | os.PathLike) -> Path:
    """Put the policy (and its optimizer's state) of the model file ``path`` into ``model``,
    for a run that starts from another run's policy, e.g. the ``cloned.zip`` of a run that
    cloned the oracle: only its tensors are read (``weights_only``), nothing is unpickled,
    and the file must be an sb3-davnav model of ``model``'s policy class and network (same
    model kind, profile and env spaces). Returns the path; raises :class:`ModelFileError`
    naming the file otherwise."""
    path = Path(path)
    content = read_file(path)
    _module, name, _saved, _policy = policy_class_of(path, content)
    mine = type(model.policy).__name__
    if name != mine:
        raise ModelFileError(
            f"{path} holds a {name}, not the {mine} this run trains; start from a model of the same kind"
        )
    from stable_baselines3.common.save_util import load_from_zip_file

    try:
        _data, params, _variables = load_from_zip_file(io.BytesIO(content), device=model.device, load_data=False)
        model.set_parameters(params, exact_match=True, device=model.device)
    except (KeyError, RuntimeError, ValueError) as error:
        problem = f"{type(error).__name__}: {error}".splitlines()[0][:300]
        raise ModelFileError(
            f"{path}: its parameters do not fit this run's {mine} (another profile, map size or action space?): "
            f"{problem}"
        ) from None
    return path


def _infer_env_kwargs(observation_space: gym.spaces.Dict, action_space: gym.spaces.Space) -> dict:
    """The env kwargs that give these spaces: action space, waypoint grid, maps and sizes,
    and the scene family (from the spectrogram's width)."""
    from sb3_davnav.datasets.embedded import FAMILIES
    from sb3_davnav.world.spectrogram import spectrogram_shape

    spaces_: dict[str, Any] = dict(observation_space.spaces) if isinstance(observation_space, gym.spaces.Dict) else {}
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


def read_env_config(path: str | os.PathLike, model: Any = None, trust: bool = False) -> tuple[EnvConfig, dict]:
    """The env a model file acts in, and its metadata (``label``, ``model``...).

    From the file's ``sb3_davnav.json``; else from its rl-zoo run folder; else (``trust``
    only: it unpickles the spaces) inferred from the model's spaces (then the task is taken
    as dynamic: pass ``--task`` to change it).
    """
    path = Path(path)
    metadata = read_metadata(path)
    if metadata is not None and "env_id" in metadata:
        return _stored_env_config(path, metadata), metadata  # type: ignore[return-value]
    _module, policy_name, _data, _cls = policy_class_of(path, trust=trust)
    kind = KIND_OF_POLICY.get(policy_name)
    if model is None:
        model = load_model(path, trust=trust)
    label = MODEL_KINDS[kind].label if kind else policy_name
    profile = getattr(model.policy, "profile", None)
    metadata = {"model": kind or policy_name, "label": f"{label} ({profile})" if profile else label}
    # Untrusted, the model's spaces came from the run folder's env: nothing more to infer.
    inferred = _infer_env_kwargs(model.observation_space, model.action_space) if trust else {}
    zoo = read_run_config(path)
    if zoo is not None:
        env_id, env_kwargs = zoo
        metadata["source"] = "rl-zoo"
        return EnvConfig(env_id, {**inferred, **env_kwargs}), metadata
    metadata["source"] = "inferred from the model's spaces"
    return EnvConfig(TASKS["dynamic"], inferred), metadata


def _describe_space(space: gym.spaces.Space) -> str:
    if isinstance(space, gym.spaces.Dict):
        return "{" + ", ".join(f"{k}: {v.shape}" for k, v in space.spaces.items()) + "}"
    return str(space)


def check_model_fits_env(model: BaseAlgorithm, env: gym.Env, name: str = "the model") -> None:
    """Raise :class:`ModelFileError` when ``model`` cannot act in ``env`` (other observation
    keys or shapes, or another action space)."""
    obs_model, obs_env = model.observation_space, env.observation_space
    same_obs = isinstance(obs_model, gym.spaces.Dict) and isinstance(obs_env, gym.spaces.Dict) and {
        k: v.shape for k, v in obs_model.spaces.items()
    } == {k: v.shape for k, v in obs_env.spaces.items()}
    if not same_obs:
        raise ModelFileError(
            f"{name} expects observations {_describe_space(obs_model)} but the env gives {_describe_space(obs_env)}"
        )
    if model.action_space != env.action_space:
        raise ModelFileError(f"{name} acts in {model.action_space} but the env's actions are {env.action_space}")


def load_obs_normalizer(model_path: str | os.PathLike) -> VecNormalize | None:
    """The VecNormalize statistics of a model: :func:`save_model`'s beside it, or its rl-zoo
    run's (:func:`sb3_davnav.formats.zoo.run_vecnormalize`), frozen
    (``training=False``, no reward normalisation), whose ``normalize_obs`` gives the
    observations the model was trained on; None when the run has no statistics. The pickle
    is read with a restricted unpickler that admits only what VecNormalize holds."""
    from sb3_davnav.safety.unpickler import load_pickle_restricted

    beside = vecnormalize_path(model_path)
    path = beside if beside.is_file() else run_vecnormalize(model_path)
    if path is None:
        return None
    try:
        normalizer = load_pickle_restricted(path, allow=VECNORMALIZE_GLOBALS)
    except ValueError as error:
        raise ModelFileError(str(error)) from None
    from stable_baselines3.common.vec_env import VecNormalize

    if not isinstance(normalizer, VecNormalize):
        raise ModelFileError(f"{path} holds a {type(normalizer).__name__}, not VecNormalize statistics")
    normalizer.training, normalizer.norm_reward = False, False
    return normalizer
