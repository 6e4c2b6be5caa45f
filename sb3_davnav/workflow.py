"""The researcher's workflow on the command line: ``train``, ``evaluate``, ``record`` and
``quickstart`` (added to ``sb3-davnav`` by :func:`add_subcommands`).

A training run lives in one folder (``--log-dir``)::

    run.json              the run's settings (``--resume`` reads them back)
    tb/DAVNavPPO_1/       TensorBoard logs: nav/, eval/, rollout/, train/ (+ eval images)
    checkpoints/          step_<timesteps>.zip after PPO updates (the newest three)
    best/best_model.zip   the best evaluated model
    final.zip             the trained model
    evaluation/           results.md (thesis layout), results.csv, episodes.json

Model files carry their env (``sb3_davnav.json`` inside the zip), so ``evaluate`` and
``record`` rebuild it. User errors (a missing or malformed config, an unknown model or env
id, a model file of the wrong kind) raise :class:`InputError`, a ValueError that the command
line reports in one line with exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sb3_davnav.cli import UsageError
from sb3_davnav.datasets.episodes import EVAL_EPISODES
from sb3_davnav.evaluation import (
    BASELINES,
    MODEL_KINDS,
    PROFILE_MAP_SIZE,
    SCENARIOS,
    SCENE_SPLITS,
    SOUNDS,
    TASKS,
    AgentSpec,
    Condition,
    EnvConfig,
    ModelFileError,
    check_model_fits_env,
    env_config_for,
    evaluate,
    load_model,
    make_agent,
    markdown_tables,
    read_env_config,
    read_metadata,
    save_model,
    task_env_id,
    write_results,
)

__all__ = [
    "add_subcommands",
    "InputError",
    "TrainConfig",
    "train_config",
    "train_config_from_zoo",
    "load_zoo_config",
    "run_training",
    "TrainResult",
    "record_episodes",
    "QUICKSTART_TIMESTEPS",
]

SCENE_FAMILIES = ("replica_like", "mp3d_like")
PROFILES = ("small", "full")
THESIS_TIMESTEPS = 7_500_000  # 10k updates x 150 steps x 5 processes
# Training steps of the quickstart: about 10 minutes in all on a 2-core CPU, evaluation included.
QUICKSTART_TIMESTEPS = 50_000
# Keys of an rl-zoo hyperparameter entry that are not algorithm arguments.
_ZOO_KEYS = ("policy", "policy_kwargs", "env_kwargs", "n_envs", "n_timesteps", "callback", "env_wrapper")
_ZOO_UNSUPPORTED = ("normalize", "frame_stack", "vec_env_wrapper", "monitor_kwargs", "replay_buffer_class", "replay_buffer_kwargs")


class InputError(UsageError, ValueError):
    """Bad input to the workflow (a config, a flag, a model file): a ValueError for library
    callers, and a one-line error with exit code 2 on the command line."""


def _check_choice(field_name: str, value: Any, allowed: Sequence[str]) -> Any:
    if value not in allowed:
        raise InputError(f"unknown {field_name} {value!r}; allowed: {', '.join(allowed)}")
    return value


def _task(value: str) -> str:
    try:
        return task_env_id(value)
    except ValueError as error:
        raise InputError(str(error)) from None


# ---------------------------------------------------------------------------- train config
@dataclass
class TrainConfig:
    """Everything that decides a training run; saved as ``run.json`` in its folder.

    ``policy`` is a name of :mod:`sb3_davnav.policies` or a dotted path; ``policy_kwargs``
    a dict, or (from an rl-zoo file) the string rl-zoo evaluates; ``hyperparams`` are
    DAVNavPPO arguments over the thesis defaults, with rl-zoo's ``lin_<x>`` schedules.
    """

    model: str
    label: str
    env: EnvConfig
    policy: str
    policy_kwargs: dict | str = field(default_factory=dict)
    hyperparams: dict = field(default_factory=dict)
    profile: str = "small"
    timesteps: int = THESIS_TIMESTEPS
    n_envs: int = 5
    vec_env: str = "subproc"
    device: str = "auto"
    seed: int = 0
    eval_freq: int = 50_000
    eval_episodes: int = 20
    save_freq: int = 25_000
    final_episodes: int = 100
    workers: int = 0  # 0: one per core
    callbacks: list = field(default_factory=list)
    env_wrapper: Any = None
    source: str = "command line"

    def to_json(self) -> dict:
        data = asdict(self)
        data["env"] = self.env.to_json()
        return data

    @classmethod
    def from_json(cls, data: dict) -> TrainConfig:
        data = dict(data)
        data["env"] = EnvConfig.from_json(data["env"])
        names = {f for f in cls.__dataclass_fields__}
        return cls(**{k: v for k, v in data.items() if k in names})

    @property
    def primary(self) -> str:
        """The table's main metric: DSPL on the dynamic task, SPL on the static one."""
        return "dspl" if self.env.task == "dynamic" else "spl"

    def metadata(self) -> dict:
        """What a saved model carries: its env, kind, label and profile."""
        from sb3_davnav import __version__

        return {
            **self.env.to_json(),
            "model": self.model,
            "label": self.label,
            "profile": self.profile,
            "algo": "DAVNavPPO",
            "sb3_davnav_version": __version__,
        }


def _label(model: str, profile: str, complex_scenarios: bool) -> str:
    name = MODEL_KINDS[model].label if model in MODEL_KINDS else model
    return f"{name} ({profile})" + (" + complex" if complex_scenarios else "")


def train_config(
    model: str = "davnav",
    task: str = "dynamic",
    scenes: str = "replica_like",
    complex_scenarios: bool = False,
    profile: str = "small",
    map_size: int | None = None,
    max_episode_steps: int | None = None,
    **settings: Any,
) -> TrainConfig:
    """The run of a thesis agent (``davnav``, ``avwan``, ``avnav``) with the thesis's PPO
    settings; ``map_size`` defaults to the profile's (200 full, 64 small); ``settings`` are
    further :class:`TrainConfig` fields (timesteps, n_envs, seed...)."""
    _check_choice("model", model, list(MODEL_KINDS))
    _check_choice("scene family", scenes, SCENE_FAMILIES)
    _check_choice("profile", profile, PROFILES)
    env = env_config_for(
        model,
        task=_task(task),
        scenes=scenes,
        complex_scenarios=complex_scenarios,
        map_size=PROFILE_MAP_SIZE[profile] if map_size is None else map_size,
        max_episode_steps=max_episode_steps,
    )
    kind = MODEL_KINDS[model]
    return TrainConfig(
        model=model,
        label=_label(model, profile, complex_scenarios),
        env=env,
        policy=kind.policy,
        policy_kwargs={"profile": profile},
        hyperparams={"ent_coef": kind.ent_coef},
        profile=profile,
        **settings,
    )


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
        env_id = _task(task)
        if env_id not in content:
            raise InputError(f"config {path} has no entry for {env_id} (it has: {', '.join(map(str, content))})")
    elif len(content) == 1:
        env_id = str(next(iter(content)))
    elif TASKS["dynamic"] in content:
        env_id = TASKS["dynamic"]
    else:
        raise InputError(f"config {path} has several entries ({', '.join(map(str, content))}): pick one with --task")
    if env_id not in TASKS.values():
        raise InputError(f"unknown env id {env_id!r} in config {path}; registered: {', '.join(TASKS.values())}")
    hyperparams = content[env_id]
    if not isinstance(hyperparams, dict):
        raise InputError(f"config {path}: the entry {env_id} must be a mapping of hyperparameters")
    return env_id, dict(hyperparams)


def _eval_policy_kwargs(text: str, where: str) -> dict:
    """rl-zoo's policy_kwargs string, evaluated with the names rl-zoo gives it."""
    import gymnasium as gym
    import torch as th
    from torch import nn

    scope = {"nn": nn, "th": th, "np": np, "gym": gym, "spaces": gym.spaces, "importlib": importlib, "sys": sys, "os": os}
    try:
        value = eval(text, scope)  # noqa: S307 - the user's own config, as rl-zoo does
    except Exception as error:
        raise InputError(f"{where}: policy_kwargs cannot be evaluated ({type(error).__name__}: {error})") from None
    if not isinstance(value, dict):
        raise InputError(f"{where}: policy_kwargs must give a dict, got {type(value).__name__}")
    return value


def _import_dotted(name: str, what: str, where: str) -> Any:
    module, _, attr = name.rpartition(".")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError, ValueError) as error:
        raise InputError(f"{where}: {what} {name!r} cannot be imported ({error})") from None


def _policy_name(policy: Any) -> str:
    return policy.rpartition(".")[2] if isinstance(policy, str) else getattr(policy, "__name__", str(policy))


def train_config_from_zoo(path: str | os.PathLike, task: str | None = None, **settings: Any) -> TrainConfig:
    """The run an rl-zoo hyperparameter file describes (``settings`` override its
    ``n_timesteps`` as ``timesteps`` and ``n_envs``, and set the other run fields)."""
    env_id, hp = load_zoo_config(path, task)
    where = f"config {path} ({env_id})"
    for key in _ZOO_UNSUPPORTED:
        if key in hp:
            raise InputError(f"{where}: {key!r} is not supported by sb3-davnav train (use python -m rl_zoo3.train)")
    if "policy" not in hp or not isinstance(hp["policy"], str):
        raise InputError(f"{where}: needs a 'policy' (e.g. sb3_davnav.policies.DAVNavPolicy)")
    policy = hp["policy"]
    if "." in policy:
        _import_dotted(policy, "policy", where)
    policy_kwargs = hp.get("policy_kwargs", {})
    evaluated = _eval_policy_kwargs(policy_kwargs, where) if isinstance(policy_kwargs, str) else dict(policy_kwargs or {})
    env_kwargs = hp.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise InputError(f"{where}: env_kwargs must be a mapping, got {type(env_kwargs).__name__}")
    env_kwargs = dict(env_kwargs)
    max_steps = env_kwargs.pop("max_episode_steps", None)
    profile = evaluated.get("profile", "full")
    name = _policy_name(policy)
    model = next((k.name for k in MODEL_KINDS.values() if k.policy == name), name)
    hyperparams = {k: v for k, v in hp.items() if k not in _ZOO_KEYS}
    _check_hyperparams(hyperparams, where)
    if "n_timesteps" in hp and "timesteps" not in settings:
        settings["timesteps"] = int(float(hp["n_timesteps"]))
    if "n_envs" in hp and "n_envs" not in settings:
        settings["n_envs"] = int(hp["n_envs"])
    listed = hp.get("callback") or []
    callbacks = []
    for spec in listed if isinstance(listed, list) else [listed]:
        callback_name, kwargs = next(iter(spec.items())) if isinstance(spec, dict) else (spec, {})
        # train adds its own metrics and evaluation callbacks; the file's evaluation
        # settings become the defaults of --eval-freq and --eval-episodes.
        if str(callback_name).endswith(".NavigationEvalCallback"):
            settings.setdefault("eval_freq", int((kwargs or {}).get("eval_freq", 50_000)))
            settings.setdefault("eval_episodes", int((kwargs or {}).get("n_eval_episodes", 20)))
        elif not str(callback_name).endswith(".NavigationMetricsCallback"):
            callbacks.append(spec)
    return TrainConfig(
        model=model,
        label=_label(model, profile, bool(env_kwargs.get("complex_scenarios"))),
        env=EnvConfig(env_id, env_kwargs, max_steps),
        policy=policy,
        policy_kwargs=policy_kwargs if isinstance(policy_kwargs, str) else evaluated,
        hyperparams=hyperparams,
        profile=str(profile),
        callbacks=callbacks,
        env_wrapper=hp.get("env_wrapper"),
        source=f"rl-zoo config {Path(path).resolve()}",
        **settings,
    )


def _algo_parameters() -> set[str]:
    from sb3_davnav.algorithms import DAVNavPPO

    skip = {"self", "policy", "env", "policy_kwargs", "tensorboard_log", "verbose", "seed", "device", "_init_setup_model"}
    return {p for p in inspect.signature(DAVNavPPO.__init__).parameters if p not in skip}


def _check_hyperparams(hyperparams: dict, where: str) -> None:
    unknown = sorted(set(hyperparams) - _algo_parameters())
    if unknown:
        raise InputError(f"{where}: unknown hyperparameter(s) {', '.join(unknown)}; allowed: {', '.join(sorted(_algo_parameters()))}")


def _schedule(value: Any, key: str) -> Any:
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


# ---------------------------------------------------------------------------- training
def make_training_env(cfg: TrainConfig, seed: int) -> Any:
    """The VecEnv of a run (``cfg.n_envs`` envs, SubprocVecEnv or DummyVecEnv)."""
    wrapper_class, wrapper_kwargs = None, None
    if cfg.env_wrapper:
        spec = cfg.env_wrapper
        name, wrapper_kwargs = (next(iter(spec.items())) if isinstance(spec, dict) else (spec, None))
        wrapper_class = _import_dotted(name, "env_wrapper", cfg.source)
    subprocess = cfg.vec_env == "subproc" and cfg.n_envs > 1
    return cfg.env.make_vec(cfg.n_envs, seed, subprocess, wrapper_class, wrapper_kwargs)


def build_model(cfg: TrainConfig, env: Any, tb_dir: Path) -> Any:
    """A new DAVNavPPO for ``cfg`` (thesis PPO defaults, then ``cfg.hyperparams``)."""
    from sb3_davnav.algorithms import DAVNavPPO

    policy: Any = cfg.policy
    if "." in policy:
        policy = _import_dotted(policy, "policy", cfg.source)
    policy_kwargs = _eval_policy_kwargs(cfg.policy_kwargs, cfg.source) if isinstance(cfg.policy_kwargs, str) else dict(cfg.policy_kwargs)
    _check_hyperparams(cfg.hyperparams, cfg.source)
    hyperparams = {k: (_schedule(v, k) if k in ("learning_rate", "clip_range", "clip_range_vf", "imitation_coef") else v) for k, v in cfg.hyperparams.items()}
    return DAVNavPPO(
        policy, env, policy_kwargs=policy_kwargs, tensorboard_log=str(tb_dir), seed=cfg.seed, device=cfg.device, verbose=0, **hyperparams
    )


def _instantiate_callbacks(specs: list, where: str) -> list:
    """rl-zoo's ``callback:`` entries: dotted paths, or ``{path: {kwargs}}``."""
    out = []
    for spec in specs:
        name, kwargs = (next(iter(spec.items())) if isinstance(spec, dict) else (spec, {}))
        cls = _import_dotted(str(name), "callback", where)
        try:
            out.append(cls(**(kwargs or {})))
        except (TypeError, ValueError) as error:
            raise InputError(f"{where}: callback {name} cannot be made ({error})") from None
    return out


@dataclass
class TrainResult:
    """Where a finished run put its files, and its final evaluation (if any)."""

    log_dir: Path
    model_path: Path
    tensorboard_dir: Path
    results: list
    tables: str
    seconds: float


def _workers(requested: int) -> int:
    return requested if requested > 0 else max(1, os.cpu_count() or 1)


def _saved_steps(path: Path) -> int:
    return int((read_metadata(path) or {}).get("num_timesteps", 0))


def _resume_point(log_dir: Path) -> Path | None:
    """The newest saved state of a run: its latest checkpoint, or ``final.zip`` when the
    run finished after it (then a larger ``--timesteps`` extends the run)."""
    from sb3_davnav.callbacks import latest_checkpoint

    found = [p for p in (latest_checkpoint(log_dir / "checkpoints"), log_dir / "final.zip") if p is not None and p.is_file()]
    return max(found, key=_saved_steps) if found else None


def run_training(cfg: TrainConfig, log_dir: str | os.PathLike, resume: bool = False, progress: bool = True, baselines: bool = True) -> TrainResult:
    """Train (or, with ``resume``, continue from the newest checkpoint in ``log_dir``), save
    ``final.zip`` and evaluate it with the baselines on the test scenes (``final_episodes``
    per split; 0 skips the evaluation)."""
    from sb3_davnav.algorithms import DAVNavPPO
    from sb3_davnav.callbacks import (
        NavigationEvalCallback,
        NavigationMetricsCallback,
        NavigationProgressCallback,
        UpdateCheckpointCallback,
    )

    started = time.perf_counter()
    log_dir = Path(log_dir)
    tb_dir, ckpt_dir, best_dir = log_dir / "tb", log_dir / "checkpoints", log_dir / "best"
    log_dir.mkdir(parents=True, exist_ok=True)
    (log_dir / "run.json").write_text(json.dumps(cfg.to_json(), indent=1, default=str))
    metadata = cfg.metadata()

    checkpoint = _resume_point(log_dir) if resume else None
    if resume and checkpoint is None:
        print(f"{log_dir} has no checkpoint yet: starting the run over")
    try:
        if checkpoint is not None:
            steps = _saved_steps(checkpoint)
            # New episodes after the resume, still decided by the seed and the step count.
            env = make_training_env(cfg, seed=cfg.seed + int(steps))
            model = DAVNavPPO.load(checkpoint, env=env, device=cfg.device, tensorboard_log=str(tb_dir))
            print(f"resuming {log_dir} from {checkpoint.name} ({model.num_timesteps} of {cfg.timesteps} steps)")
        else:
            env = make_training_env(cfg, seed=cfg.seed)
            model = build_model(cfg, env, tb_dir)
    except ValueError as error:  # an env or policy argument the user gave
        raise InputError(f"{cfg.source}: {error}") from None

    callbacks: list = _instantiate_callbacks(cfg.callbacks, cfg.source)
    metrics = next((c for c in callbacks if isinstance(c, NavigationMetricsCallback)), None)
    if metrics is None:
        metrics = NavigationMetricsCallback()
        callbacks.append(metrics)
    evaluator = next((c for c in callbacks if isinstance(c, NavigationEvalCallback)), None)
    if evaluator is None and cfg.eval_freq > 0:
        evaluator = NavigationEvalCallback(cfg.eval_freq, cfg.eval_episodes, verbose=1)
        callbacks.append(evaluator)
    if evaluator is not None:
        evaluator.best_model_save_path = evaluator.best_model_save_path or str(best_dir)
        evaluator.env_config = evaluator.env_config or cfg.env
        evaluator.metadata = evaluator.metadata or metadata
    checkpoints = UpdateCheckpointCallback(cfg.save_freq, ckpt_dir, metadata)
    callbacks.append(checkpoints)
    if progress:
        callbacks.append(NavigationProgressCallback(metrics, cfg.primary))

    remaining = cfg.timesteps - model.num_timesteps
    try:
        if remaining > 0:
            model.learn(remaining, callback=callbacks, reset_num_timesteps=checkpoint is None, tb_log_name="DAVNavPPO")
    except KeyboardInterrupt:
        saved = checkpoints.save_now()
        print(f"\ninterrupted: saved {saved}; continue with: sb3-davnav train --resume --log-dir {log_dir}", file=sys.stderr)
        raise
    finally:
        try:
            env.close()
        except (EOFError, BrokenPipeError, ConnectionResetError):
            pass  # Ctrl-C reached the env workers too: they are gone already
    model_path = save_model(model, log_dir / "final.zip", {**metadata, "num_timesteps": int(model.num_timesteps)})
    print(f"saved {model_path} after {model.num_timesteps} steps")

    results, tables = [], ""
    if cfg.final_episodes > 0:
        agents = [AgentSpec(str(model_path), cfg.env, cfg.label, device="cpu")]
        if baselines:
            agents += [AgentSpec(name, cfg.env) for name in BASELINES]
        scenarios = ["clean", "complex"] if cfg.env.kwargs.get("complex_scenarios") else ["clean"]
        conditions = [Condition(s, sc, "test") for sc in scenarios for s in SOUNDS]
        results = evaluate(agents, conditions, cfg.final_episodes, workers=_workers(cfg.workers), progress=progress)
        paths = write_results(results, log_dir / "evaluation")
        tables = markdown_tables(results)
        print("\n" + tables)
        print(f"results: {paths['markdown']}, {paths['csv']}, {paths['episodes']}")
    tb_runs = sorted(tb_dir.glob("DAVNavPPO_*"))
    return TrainResult(log_dir, model_path, tb_runs[-1] if tb_runs else tb_dir, results, tables, time.perf_counter() - started)


# ---------------------------------------------------------------------------- command line
_RUN_FLAGS = ("model", "scenes", "complex", "profile", "map_size", "max_episode_steps")


def _train_config_from_args(args: argparse.Namespace) -> TrainConfig:
    settings = {
        key: getattr(args, key)
        for key in ("timesteps", "n_envs", "vec_env", "device", "seed", "eval_freq", "eval_episodes", "save_freq", "final_episodes", "workers")
        if getattr(args, key) is not None
    }
    if args.config is not None:
        given = [f"--{k.replace('_', '-')}" for k in _RUN_FLAGS if getattr(args, k) not in (None, False)]
        if given:
            raise InputError(f"{', '.join(given)} cannot be combined with --config (the config file sets them)")
        return train_config_from_zoo(args.config, args.task, **settings)
    return train_config(
        model=args.model or "davnav",
        task=args.task or "dynamic",
        scenes=args.scenes or "replica_like",
        complex_scenarios=bool(args.complex),
        profile=args.profile or "small",
        map_size=args.map_size,
        max_episode_steps=args.max_episode_steps,
        **settings,
    )


def _default_log_dir(cfg: TrainConfig) -> Path:
    parts = [cfg.model, cfg.env.task, cfg.env.scenes, cfg.profile] + (["complex"] if cfg.env.kwargs.get("complex_scenarios") else [])
    return Path("runs") / "-".join(parts)


_RESUME_FIXED = (*_RUN_FLAGS, "config", "task", "n_envs", "seed", "vec_env")
_RESUME_OVERRIDES = ("timesteps", "device", "eval_freq", "eval_episodes", "save_freq", "final_episodes", "workers")


def _resumed_config(log_dir: Path, args: argparse.Namespace | None = None) -> TrainConfig:
    """The settings of the run in ``log_dir``; of ``args`` only the flags that do not change
    what is trained (timesteps to go to, device, evaluation and checkpoint settings) apply."""
    run_file = log_dir / "run.json"
    if not run_file.is_file():
        raise InputError(f"--resume: {log_dir} holds no run (no run.json)")
    if args is not None:
        given = [f"--{k.replace('_', '-')}" for k in _RESUME_FIXED if getattr(args, k, None) not in (None, False)]
        if given:
            raise InputError(f"--resume continues {log_dir} with its own settings (run.json); {', '.join(given)} cannot change them")
    try:
        cfg = TrainConfig.from_json(json.loads(run_file.read_text()))
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as error:
        raise InputError(f"{run_file} is not a valid run file ({error})") from None
    for key in _RESUME_OVERRIDES:
        if args is not None and getattr(args, key, None) is not None:
            setattr(cfg, key, getattr(args, key))
    return cfg


def _cmd_train(args: argparse.Namespace) -> int:
    if args.resume:
        if args.log_dir is None:
            raise InputError("--resume needs the --log-dir of the run to continue")
        log_dir = Path(args.log_dir)
        cfg = _resumed_config(log_dir, args)
    else:
        cfg = _train_config_from_args(args)
        log_dir = Path(args.log_dir) if args.log_dir else _default_log_dir(cfg)
        if (log_dir / "run.json").exists():
            raise InputError(f"{log_dir} already holds a run: continue it with --resume, or pass another --log-dir")
    _validate_run(cfg)
    _set_threads(args.threads, _env_processes(cfg))
    result = run_training(cfg, log_dir, resume=args.resume)
    print(f"TensorBoard: tensorboard --logdir {log_dir / 'tb'}")
    print(f"trained in {result.seconds / 60:.1f} min")
    return 0


def _env_processes(cfg: TrainConfig) -> int:
    """Cores a run's envs keep busy besides training: one per SubprocVecEnv worker, or one
    for DummyVecEnv (whose envs step in the training process between its torch work)."""
    return cfg.n_envs if cfg.vec_env == "subproc" and cfg.n_envs > 1 else 1


def _validate_run(cfg: TrainConfig) -> None:
    for key in ("timesteps", "n_envs", "save_freq"):
        if int(getattr(cfg, key)) < 1:
            raise InputError(f"--{key.replace('_', '-')} must be >= 1, got {getattr(cfg, key)}")
    for key in ("eval_freq", "eval_episodes", "final_episodes", "workers"):
        if int(getattr(cfg, key)) < 0:
            raise InputError(f"--{key.replace('_', '-')} must be >= 0, got {getattr(cfg, key)}")
    for key, split in (("eval_episodes", "val"), ("final_episodes", "test")):
        if int(getattr(cfg, key)) > EVAL_EPISODES[split]:
            raise InputError(f"--{key.replace('_', '-')} must be at most {EVAL_EPISODES[split]} (the fixed {split} set), got {getattr(cfg, key)}")
    _check_choice("vec env", cfg.vec_env, ("subproc", "dummy"))
    try:  # build one env now: a bad env kwarg is reported before any worker starts
        cfg.env.make().close()
    except ValueError as error:
        raise InputError(f"{cfg.source}: {error}") from None


def _set_threads(threads: int | None, other_processes: int = 0) -> int:
    """Set torch's threads in this process: ``threads``, or by default the cores left by
    ``other_processes`` busy workers (at least one). More threads than free cores make
    small torch ops slower, not faster (40-60 ms floors measured on 2 cores)."""
    import torch

    if threads is None:
        threads = max(1, (os.cpu_count() or 1) - other_processes)
        threads = min(threads, torch.get_num_threads())
    elif threads < 1:
        raise InputError(f"--threads must be >= 1, got {threads}")
    torch.set_num_threads(threads)
    return threads


def _agent_specs(names: Sequence[str], args: argparse.Namespace) -> list[AgentSpec]:
    """The agents named on the command line, each with the env it acts in."""
    specs: list[AgentSpec] = []
    model_envs: list[EnvConfig] = []
    for name in names:
        if name in BASELINES:
            continue
        try:
            model = load_model(name, device=args.device)
            env_cfg, meta = read_env_config(name, model)
        except ModelFileError as error:
            raise InputError(str(error)) from None
        if args.task:
            env_cfg = env_cfg.with_task(_task(args.task))
        if args.scenes:
            env_cfg.kwargs["scenes"] = _check_choice("scene family", args.scenes, SCENE_FAMILIES)
        try:
            env = env_cfg.make()
        except ValueError as error:
            raise InputError(f"{name}: its env cannot be built ({error})") from None
        try:
            check_model_fits_env(model, env, name)
        except ModelFileError as error:
            raise InputError(str(error)) from None
        finally:
            env.close()
        model_envs.append(env_cfg)
        specs.append(AgentSpec(name, env_cfg, meta.get("label") or Path(name).stem, device=args.device))
    if args.like is not None or not model_envs:
        like = _check_choice("model", args.like or "avnav", list(MODEL_KINDS))
        baseline_env = env_config_for(like, task=_task(args.task or "dynamic"), scenes=args.scenes or "replica_like")
    else:
        baseline_env = model_envs[0]
    labels = [s.label for s in specs]
    for spec in specs:  # two models of one kind: tell them apart by file
        if labels.count(spec.label) > 1:
            spec.label = f"{spec.label} [{Path(spec.name).stem}]"
    out = []
    for name in names:
        if name in BASELINES:
            out.append(AgentSpec(name, baseline_env, seed=args.seed))
        else:
            out.append(specs.pop(0))
    return out


def _cmd_evaluate(args: argparse.Namespace) -> int:
    _set_threads(args.threads, 1)
    for s in args.splits:
        _check_choice("sound split", s, SOUNDS)
    for sc in args.scenarios:
        _check_choice("scenario", sc, SCENARIOS)
    _check_choice("scene split", args.scene_split, SCENE_SPLITS)
    limit = EVAL_EPISODES[args.scene_split]
    if args.episodes is not None and not 1 <= args.episodes <= limit:
        raise InputError(f"--episodes must be in [1, {limit}] (the fixed {args.scene_split} set), got {args.episodes}")
    agents = _agent_specs(args.agents, args)
    conditions = [Condition(s, sc, args.scene_split) for sc in args.scenarios for s in args.splits]
    results = evaluate(agents, conditions, args.episodes, workers=_workers(args.workers or 0))
    first_model = next((a.name for a in agents if a.name not in BASELINES), None)
    output = Path(args.output) if args.output else (Path(first_model).parent / "evaluation" if first_model else Path("evaluation"))
    paths = write_results(results, output)
    print("\n" + markdown_tables(results))
    print(f"results: {paths['markdown']}, {paths['csv']}, {paths['episodes']}")
    return 0


# ---------------------------------------------------------------------------- recording
def _caption(frame: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    bar = Image.new("RGB", (image.width, 18), (255, 255, 255))
    ImageDraw.Draw(bar).text((4, 3), text, fill=(0, 0, 0))
    out = Image.new("RGB", (image.width, image.height + 18), (255, 255, 255))
    out.paste(bar, (0, 0))
    out.paste(image, (0, 18))
    return np.asarray(out)


def _pad_frames(frames: list[np.ndarray], multiple: int) -> list[np.ndarray]:
    """Frames of one size (scenes differ in size), padded with white to a multiple of
    ``multiple`` pixels (video codecs want multiples of 16)."""
    h = max(f.shape[0] for f in frames)
    w = max(f.shape[1] for f in frames)
    h, w = math.ceil(h / multiple) * multiple, math.ceil(w / multiple) * multiple
    out = []
    for f in frames:
        canvas = np.full((h, w, 3), 255, dtype=np.uint8)
        canvas[: f.shape[0], : f.shape[1]] = f
        out.append(canvas)
    return out


def _ffmpeg_available() -> bool:
    try:
        import imageio  # noqa: F401
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True


def record_episodes(
    spec: AgentSpec,
    condition: Condition,
    num_episodes: int,
    output: str | os.PathLike,
    fps: float = 4.0,
    deterministic: bool = True,
    progress: bool = True,
) -> tuple[Path, list[dict]]:
    """Play the first ``num_episodes`` of ``condition``'s fixed set and write a video of
    the top-down view, one frame per decision: ``.mp4`` (needs imageio-ffmpeg) or
    ``.gif``. Returns the file and the episodes' records."""
    from tqdm.auto import tqdm

    from sb3_davnav.evaluation import ModelAgent, fixed_episodes

    output = Path(output)
    if output.suffix not in (".mp4", ".gif"):
        raise ValueError(f"output must end in .mp4 or .gif, got {str(output)!r}")
    if output.suffix == ".mp4" and not _ffmpeg_available():
        raise ValueError("an .mp4 needs imageio and imageio-ffmpeg (pip install 'sb3-davnav[video]'); or write a .gif")
    config = spec.env.for_condition(condition)
    agent = make_agent(spec)
    if isinstance(agent, ModelAgent):
        agent.deterministic = deterministic
    env = config.make(render_mode="rgb_array")
    frames: list[np.ndarray] = []
    records = []
    try:
        for episode in tqdm(fixed_episodes(config, num_episodes), desc="record", unit="episode", disable=not progress):
            obs, _ = env.reset(options={"episode": episode})
            agent.reset(int(episode.seed))
            title = f"{spec.label} | {condition.sounds} {condition.scenario} | episode {episode.episode_id}"
            frames.append(_caption(env.render(), f"{title} | start"))
            step, info, reward_sum = 0, {}, 0.0
            while True:
                obs, reward, terminated, truncated, info = env.step(agent.act(obs, env))
                step += 1
                reward_sum += float(reward)
                done = terminated or truncated
                status = ("success" if info["success"] else "failed") if done else f"step {step}"
                frames.append(_caption(env.render(), f"{title} | {status}"))
                if done:
                    break
            frames += [frames[-1]] * max(1, int(fps))  # hold the last frame for a second
            records.append({"episode_id": int(episode.episode_id), "success": float(info["success"]), "decisions": step})
    finally:
        env.close()
    output.parent.mkdir(parents=True, exist_ok=True)
    if output.suffix == ".mp4":
        import imageio

        with imageio.get_writer(output, fps=fps, codec="libx264", macro_block_size=1) as writer:
            for frame in _pad_frames(frames, 16):
                writer.append_data(frame)
    else:
        from PIL import Image

        images = [Image.fromarray(f) for f in _pad_frames(frames, 1)]
        images[0].save(output, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return output, records


def _cmd_record(args: argparse.Namespace) -> int:
    _set_threads(args.threads, 1)
    _check_choice("sound split", args.sounds, SOUNDS)
    _check_choice("scenario", args.scenario, SCENARIOS)
    _check_choice("scene split", args.scene_split, SCENE_SPLITS)
    if not 1 <= args.episodes <= EVAL_EPISODES[args.scene_split]:
        raise InputError(f"--episodes must be in [1, {EVAL_EPISODES[args.scene_split]}], got {args.episodes}")
    if args.fps <= 0:
        raise InputError(f"--fps must be > 0, got {args.fps}")
    (spec,) = _agent_specs([args.agent], args)
    if args.output:
        output = Path(args.output)
    else:
        suffix = ".mp4" if _ffmpeg_available() else ".gif"
        output = Path(args.agent).with_suffix(suffix) if args.agent not in BASELINES else Path(args.agent + suffix)
    try:
        path, records = record_episodes(
            spec, Condition(args.sounds, args.scenario, args.scene_split), args.episodes, output, args.fps, not args.stochastic
        )
    except ValueError as error:
        raise InputError(str(error)) from None
    wins = sum(r["success"] for r in records)
    print(f"wrote {path}: {len(records)} episodes, {int(wins)} successful")
    return 0


# ---------------------------------------------------------------------------- quickstart
def _fresh_dir(base: Path) -> Path:
    if not (base / "run.json").exists():
        return base
    i = 2
    while (base.parent / f"{base.name}-{i}" / "run.json").exists():
        i += 1
    return base.parent / f"{base.name}-{i}"


def _cmd_quickstart(args: argparse.Namespace) -> int:
    if args.resume:
        if args.log_dir is None:
            raise InputError("--resume needs the --log-dir of the quickstart run to continue")
        log_dir = Path(args.log_dir)
        cfg = _resumed_config(log_dir)
    else:
        timesteps = args.timesteps or QUICKSTART_TIMESTEPS
        if timesteps < 1:
            raise InputError(f"--timesteps must be >= 1, got {timesteps}")
        cfg = train_config(
            "davnav",
            "dynamic",
            "replica_like",
            profile="small",
            timesteps=timesteps,
            n_envs=args.n_envs,
            eval_freq=max(1, timesteps // 4),
            eval_episodes=args.eval_episodes,
            save_freq=max(1, timesteps // 6),
            final_episodes=args.episodes,
            device=args.device,
            seed=args.seed,
            workers=args.workers or 0,
        )
        log_dir = Path(args.log_dir) if args.log_dir else _fresh_dir(Path("runs") / "quickstart")
        if (log_dir / "run.json").exists():
            raise InputError(f"{log_dir} already holds a run: continue it with --resume, or pass another --log-dir")
    print(f"quickstart: {cfg.label} on the dynamic task ({cfg.env.scenes}), {cfg.timesteps} steps, "
          f"{cfg.n_envs} envs, logs in {log_dir}")
    print(f"follow it with: tensorboard --logdir {log_dir / 'tb'}")
    _validate_run(cfg)
    _set_threads(args.threads, _env_processes(cfg))
    result = run_training(cfg, log_dir, resume=args.resume)
    print(f"quickstart done in {result.seconds / 60:.1f} min")
    print(f"TensorBoard logs: {result.tensorboard_dir}  (tensorboard --logdir {log_dir / 'tb'})")
    print(f"model: {result.model_path}; evaluate it on the full test set with: sb3-davnav evaluate {result.model_path} random oracle")
    return 0


# ---------------------------------------------------------------------------- parsers
def _add_agent_env_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", help="static, dynamic (or an env id); default: the model's")
    p.add_argument("--scenes", help="replica_like or mp3d_like; default: the model's")
    p.add_argument("--like", metavar="MODEL", help="env of the baselines: avnav (raw actions), avwan or davnav; default: the first model's, else avnav")
    p.add_argument("--scene-split", default="test", help="val or test scenes (default test)")
    p.add_argument("--device", default="cpu", help="torch device of the model (default cpu)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random baseline")
    p.add_argument("--threads", type=int, help="torch threads of this process")


def add_subcommands(subparsers: Any) -> None:
    """Add ``train``, ``evaluate``, ``record`` and ``quickstart`` to ``sb3-davnav``."""
    p = subparsers.add_parser(
        "train",
        help="train AV-Nav, AV-WaN or DAV-Nav (TensorBoard logs, checkpoints, --resume, final table)",
        description="Train an agent with DAVNavPPO and the thesis's PPO settings; or an rl-zoo YAML with --config.",
    )
    p.add_argument("--model", help="davnav (3x3 waypoints + geometric map), avwan (9x9 + both maps), avnav (raw actions); default davnav")
    p.add_argument("--task", help="static or dynamic (or an env id); default dynamic")
    p.add_argument("--scenes", help="replica_like or mp3d_like; default replica_like")
    p.add_argument("--complex", action="store_true", help="train with the complex audio scenarios")
    p.add_argument("--profile", help="small (CPU) or full (the thesis model, for GPUs); default small")
    p.add_argument("--map-size", type=int, help="geometric-map crop in 0.1 m cells (default 64 small, 200 full)")
    p.add_argument("--max-episode-steps", type=int, help="decisions per episode before truncation (default: none; the env stops at 500 primitive steps)")
    p.add_argument("--config", help="an rl-zoo hyperparameter YAML (zoo_configs/*.yml) instead of --model/--profile/...")
    p.add_argument("--timesteps", type=int, help=f"environment steps in all (default {THESIS_TIMESTEPS:,}, the thesis's)")
    p.add_argument("--n-envs", type=int, help="parallel envs (default 5)")
    p.add_argument("--vec-env", help="subproc or dummy (default subproc)")
    p.add_argument("--device", help="torch device: auto, cpu, cuda (default auto)")
    p.add_argument("--seed", type=int)
    p.add_argument("--log-dir", help="the run's folder (default runs/MODEL-TASK-SCENES-PROFILE)")
    p.add_argument("--resume", action="store_true", help="continue the run in --log-dir from its newest checkpoint")
    p.add_argument("--eval-freq", type=int, help="evaluate every N steps during training (default 50000; 0: never)")
    p.add_argument("--eval-episodes", type=int, help="episodes per sound split in those evaluations (default 20)")
    p.add_argument("--save-freq", type=int, help="checkpoint every N steps (default 25000)")
    p.add_argument("--final-episodes", type=int, help="test episodes per split in the final table (default 100; 0: none)")
    p.add_argument("--workers", type=int, help="processes of the final evaluation (default: one per core)")
    p.add_argument("--threads", type=int, help="torch threads of the training process")
    p.set_defaults(func=_cmd_train)

    p = subparsers.add_parser(
        "evaluate",
        help="evaluate models and the random/oracle baselines on the fixed episode sets (Markdown, CSV, JSON)",
        description="Deterministic evaluation; a table in the thesis layout (SPL/SR/SNA static, DSPL/SR/DSNA dynamic).",
    )
    p.add_argument("agents", nargs="+", metavar="AGENT", help="MODEL.zip, random or oracle")
    _add_agent_env_options(p)
    p.add_argument("--splits", nargs="+", default=list(SOUNDS), help="sound splits: heard unheard (default both)")
    p.add_argument("--scenarios", nargs="+", default=["clean"], help="clean and/or complex audio (default clean)")
    p.add_argument("--episodes", type=int, help="the first N episodes of each fixed set (default all: val 500, test 1000)")
    p.add_argument("--workers", type=int, help="parallel processes (default: one per core)")
    p.add_argument("--output", "-o", help="folder of results.md/csv and episodes.json (default: MODEL_DIR/evaluation)")
    p.set_defaults(func=_cmd_evaluate)

    p = subparsers.add_parser("record", help="write an mp4 (or GIF) of episodes from the top-down view")
    p.add_argument("agent", metavar="AGENT", help="MODEL.zip, random or oracle")
    _add_agent_env_options(p)
    p.add_argument("--sounds", default="heard", help="heard or unheard (default heard)")
    p.add_argument("--scenario", default="clean", help="clean or complex (default clean)")
    p.add_argument("--episodes", type=int, default=3, help="episodes to record (default 3)")
    p.add_argument("--fps", type=float, default=4.0, help="frames (decisions) per second (default 4)")
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of the most likely ones")
    p.add_argument("--output", "-o", help=".mp4 or .gif (default MODEL.mp4, or .gif without imageio-ffmpeg)")
    p.set_defaults(func=_cmd_record)

    p = subparsers.add_parser(
        "quickstart",
        help="the README's main job: a short train of the small DAV-Nav on the dynamic task, then its table",
    )
    p.add_argument("--timesteps", type=int, help=f"training steps (default {QUICKSTART_TIMESTEPS:,}: about 10 minutes in all on 2 CPU cores)")
    p.add_argument("--n-envs", type=int, default=2, help="parallel envs (default 2)")
    p.add_argument("--episodes", type=int, default=30, help="test episodes per split in the final table (default 30)")
    p.add_argument("--eval-episodes", type=int, default=10, help="episodes per split in the evaluations during training (default 10)")
    p.add_argument("--workers", type=int, help="processes of the final evaluation (default: one per core)")
    p.add_argument("--log-dir", help="the run's folder (default runs/quickstart, or the next free runs/quickstart-N)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted quickstart in --log-dir")
    p.add_argument("--device", default="auto")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, help="torch threads of the training process")
    p.set_defaults(func=_cmd_quickstart)
