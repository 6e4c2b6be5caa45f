"""Training runs: running, interrupting and resuming one, in its folder (what decides a
run, :class:`~sb3_davnav.training.config.TrainConfig` and the recipes that make one, is
:mod:`sb3_davnav.training.config`'s).

A training run lives in one folder (``log_dir``)::

    run.json              the run's settings (a resumed run reads them back)
    tb/DAVNavPPO_1/       TensorBoard logs: nav/, eval/, rollout/, train/ (+ eval images)
    checkpoints/          step_<timesteps>.zip after PPO updates (the newest three)
    best/best_model.zip   the best evaluated model
    cloned.zip            the policy behaviour cloning gave, before PPO (recipes that clone)
    final.zip             the trained model
    evaluation/           results.md (thesis layout), results.csv, episodes.json
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sb3_davnav.common.errors import InputError, ModelFileError, UntrustedModelFileError, first_line
from sb3_davnav.common.files import check_writable, remove_partial_files, write_text_atomic
from sb3_davnav.common.threads import worker_count
from sb3_davnav.common.validation import check_rollout_memory
from sb3_davnav.envs.kinds import SOUNDS, Condition
from sb3_davnav.evaluation.evaluate import BASELINES, AgentSpec, evaluate, markdown_tables, write_results
from sb3_davnav.formats.model_files import (
    load_model,
    load_policy_parameters,
    read_metadata,
    save_model,
    vecnormalize_path,
)
from sb3_davnav.formats.zoo import class_name, normalize_kwargs
from sb3_davnav.training.config import ResolvedConfig, TrainConfig

if TYPE_CHECKING:
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecEnv

    from sb3_davnav.algorithms.ppo import DAVNavPPO
    from sb3_davnav.evaluation.callbacks import UpdateCheckpointCallback

__all__ = [
    "RESUME_OVERRIDES",
    "TrainResult",
    "build_model",
    "default_log_dir",
    "env_processes",
    "fresh_log_dir",
    "make_training_env",
    "resumed_config",
    "run_training",
]

CLONED = "cloned.zip"  # the policy behaviour cloning gave, in the run's folder


# ---------------------------------------------------------------------------- building a run
def make_training_env(run: ResolvedConfig, seed: int, resume_from: Path | None = None) -> VecEnv:
    """The VecEnv of a run (``n_envs`` envs, SubprocVecEnv or DummyVecEnv) with its env
    wrapper, behind VecNormalize when the config's ``normalize`` asks for it (with the
    statistics saved beside the model ``resume_from``, when it has them)."""
    cfg, resolved = run.config, run
    subprocess = cfg.vec_env == "subproc" and cfg.n_envs > 1
    env = cfg.env.make_vec(cfg.n_envs, seed, subprocess, resolved.wrapper_class, resolved.wrapper_kwargs)
    if cfg.normalize is None:
        return env
    from stable_baselines3.common.vec_env import VecNormalize

    stats = vecnormalize_path(resume_from) if resume_from is not None else None
    if stats is not None and stats.is_file():
        return VecNormalize.load(str(stats), env)
    gamma = cfg.hyperparams.get("gamma")
    return VecNormalize(env, **normalize_kwargs(cfg.normalize, env.observation_space, cfg.source, gamma))


def build_model(run: ResolvedConfig, env: VecEnv, tb_dir: Path) -> DAVNavPPO:
    """A new DAVNavPPO for the run (thesis PPO defaults, then its hyperparameters), its
    policy the one of the config's ``init_policy`` when the run starts from one."""
    from sb3_davnav.algorithms import DAVNavPPO

    cfg, policy, policy_kwargs, hyperparams = run.config, run.policy, run.policy_kwargs, run.hyperparams
    import inspect

    default_steps = inspect.signature(DAVNavPPO.__init__).parameters["n_steps"].default
    check_rollout_memory(hyperparams.get("n_steps", default_steps), env.num_envs, env.observation_space, cfg.source)
    policy_class = DAVNavPPO.policy_aliases.get(policy, policy) if isinstance(policy, str) else policy
    if isinstance(policy_class, type):
        unknown = sorted(set(policy_kwargs) - set(_init_parameters(policy_class)))
        if unknown:
            raise InputError(
                f"{cfg.source}: unknown policy_kwargs {', '.join(map(repr, unknown))} for {policy_class.__name__}; "
                f"allowed: {', '.join(_init_parameters(policy_class))}"
            )
    try:
        model = DAVNavPPO(
            policy,
            env,
            policy_kwargs=policy_kwargs,
            tensorboard_log=str(tb_dir),
            seed=cfg.seed,
            device=cfg.device,
            verbose=0,
            **hyperparams,
        )
    except (ValueError, TypeError) as error:  # a policy kwarg or hyperparameter of the wrong value or type
        problem = f"{type(error).__name__}: {first_line(error)}"
        raise InputError(f"{cfg.source}: the model cannot be built ({problem})") from None
    if cfg.init_policy:
        load_policy_parameters(model, cfg.init_policy)
    return model


def _init_parameters(cls: type) -> list[str]:
    """The keyword arguments ``cls(...)`` takes, through the ``**kwargs`` its ``__init__``
    passes on to its bases (the spaces and schedule SB3 passes itself left out)."""
    import inspect

    names: list[str] = []
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        passes_on = False
        for name, parameter in inspect.signature(klass.__init__).parameters.items():  # type: ignore[misc]
            if parameter.kind is parameter.VAR_KEYWORD:
                passes_on = True
            elif parameter.kind is not parameter.VAR_POSITIONAL and name not in names:
                names.append(name)
        if not passes_on:
            break
    return [n for n in names if n not in ("self", "observation_space", "action_space", "lr_schedule")]


def env_processes(cfg: TrainConfig) -> int:
    """Cores a run's envs keep busy besides training: one per SubprocVecEnv worker, or one
    for DummyVecEnv (whose envs step in the training process between its torch work)."""
    return cfg.n_envs if cfg.vec_env == "subproc" and cfg.n_envs > 1 else 1


# ---------------------------------------------------------------------------- running
@dataclass
class TrainResult:
    """Where a finished run put its files, and its final evaluation (if any)."""

    log_dir: Path
    model_path: Path
    tensorboard_dir: Path
    results: list
    tables: str
    seconds: float


def _resume_points(log_dir: Path) -> list[Path]:
    """The saved states of a run, newest first: its checkpoints, ``final.zip`` (when the
    run finished; a larger ``timesteps`` extends it) and behaviour cloning's
    ``cloned.zip`` (no PPO update saved yet). A file whose step count cannot be read
    goes by its name (``final.zip``: newest), so that a damaged newest file is tried, and
    reported, first."""
    from sb3_davnav.evaluation.callbacks import checkpoints

    def steps(path: Path, default: float) -> float:
        try:
            return int((read_metadata(path) or {}).get("num_timesteps", default))
        except (ValueError, TypeError):  # ModelFileError: damaged; or a non-integer count
            return default

    found = [(steps(path, n), path) for n, path in checkpoints(log_dir / "checkpoints")]
    for path, default in ((log_dir / "final.zip", math.inf), (log_dir / CLONED, 0)):
        if path.is_file():
            found.append((steps(path, default), path))
    return [path for _, path in sorted(found, key=lambda item: item[0], reverse=True)]


def _resume(run: ResolvedConfig, log_dir: Path, tb_dir: Path) -> tuple[RecurrentPPO, VecEnv, Path] | None:
    """(model, training env, file) of the newest saved state of the run that can be loaded;
    a damaged newer file is skipped, and said so. None when the run saved nothing yet."""
    cfg, trust = run.config, run.trust
    points = _resume_points(log_dir)
    problems = []
    for path in points:
        try:
            model = load_model(
                path, cfg.device, for_training=True, trust=trust, hyperparams=cfg.hyperparams,
                tensorboard_log=str(tb_dir),
            )
        except UntrustedModelFileError:
            raise
        except ModelFileError as error:  # a damaged or truncated file: try the next older one
            problems.append(f"{path.name} ({error})")
            continue
        if int(model.n_envs) != cfg.n_envs:
            raise InputError(
                f"resume: {path} was saved with n_envs={model.n_envs}, but {log_dir / 'run.json'} has "
                f"n_envs={cfg.n_envs}; a run continues with the envs it was saved with"
            )
        if problems:  # said only now: a run with nothing readable fails in one line
            for problem in problems:
                print(f"resume: cannot read {problem}", file=sys.stderr)
            print(f"resume: continuing from {path.name}, the newest saved state that can be read", file=sys.stderr)
        # New episodes after the resume, still decided by the seed and the step count.
        env = make_training_env(run, seed=cfg.seed + int(model.num_timesteps), resume_from=path)
        model.set_env(env, force_reset=True)
        return model, env, path
    if problems:
        raise InputError(
            f"resume: no saved state in {log_dir} can be read: {'; '.join(problems)}; "
            "move those files away to start the run over"
        )
    return None


def _continued_logger(tb_dir: Path, tb_log_name: str, steps: int) -> Any:
    """The logger of a resumed run: SB3's (TensorBoard only, in the run's latest
    ``tb/<name>_N``) with a writer that purges what a killed run logged after the ``steps``
    of its checkpoint (``SummaryWriter(purge_step=...)``: TensorBoard hides the events of
    earlier writers from that step on), so that no step appears twice."""
    from stable_baselines3.common.logger import Logger, TensorBoardOutputFormat
    from stable_baselines3.common.utils import get_latest_run_id
    from torch.utils.tensorboard import SummaryWriter

    class PurgingTensorBoard(TensorBoardOutputFormat):
        def __init__(self, folder: str, purge_step: int) -> None:
            self.writer = SummaryWriter(log_dir=folder, purge_step=purge_step)
            self._is_closed = False

    folder = tb_dir / f"{tb_log_name}_{max(1, get_latest_run_id(str(tb_dir), tb_log_name))}"
    # The checkpoint's own step was logged before it was saved: keep it.
    return Logger(str(folder), [PurgingTensorBoard(str(folder), purge_step=int(steps) + 1)])


def run_training(
    cfg: TrainConfig,
    log_dir: str | os.PathLike,
    resume: bool = False,
    progress: bool = True,
    baselines: bool = True,
    trust_model_file: bool = False,
) -> TrainResult:
    """Train (or, with ``resume``, continue from the newest checkpoint in ``log_dir``), save
    ``final.zip`` and evaluate it with the baselines on the test scenes (``final_episodes``
    per split; 0 skips the evaluation). ``cfg`` is checked first, an env of it built, before
    anything is written. A resumed checkpoint is loaded without unpickling
    (:func:`~sb3_davnav.formats.model_files.load_model`) unless ``trust_model_file``.

    A new run that fails (an error, not an interrupt) before its first PPO checkpoint
    removes what it wrote (``run.json``, ``cloned.zip``, its logs), so that its corrected
    rerun is not refused as a run to resume; an interrupted one stays, to ``--resume``."""
    folder = Path(log_dir)
    before = set(folder.iterdir()) if folder.is_dir() else set()
    made = not folder.exists()
    try:
        return _train(cfg, log_dir, resume, progress, baselines, trust_model_file)
    except Exception:
        if not resume:
            _discard_failed_start(folder, before, made)
        raise


def _discard_failed_start(folder: Path, before: set[Path], made: bool) -> None:
    """Remove what a new run wrote into ``folder`` (all but the entries of ``before``; the
    folder too when the run ``made`` it), unless it saved a PPO checkpoint or its final model."""
    import shutil

    if not folder.is_dir() or (folder / "final.zip").exists() or any((folder / "checkpoints").glob("*.zip")):
        return
    for entry in set(folder.iterdir()) - before:
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            entry.unlink(missing_ok=True)
    if made and not any(folder.iterdir()):
        folder.rmdir()


def _train(
    cfg: TrainConfig, log_dir: str | os.PathLike, resume: bool, progress: bool, baselines: bool, trust_model_file: bool
) -> TrainResult:
    """:func:`run_training`'s work: check, start or resume, clone, learn, save, evaluate."""
    from sb3_davnav.evaluation.callbacks import UpdateCheckpointCallback  # SB3 and torch: on use

    started = time.perf_counter()
    log_dir = check_writable(log_dir, "log_dir", folder=True)  # before the setup, not after it
    cfg.check_env()
    run = cfg.resolve(trust_model_file)  # once: the allow-list, before anything is made
    folders = _RunFolders(log_dir)
    metadata = cfg.metadata()
    callbacks = _config_callbacks(run)
    model, env, checkpoint = _start(run, folders, resume)
    # Everything is checked (the env, the policy, the device): only now is the folder written.
    log_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(log_dir / "run.json", json.dumps(cfg.to_json(), indent=1, default=str))
    if checkpoint is None and cfg.cloning and not cfg.init_policy:
        _clone(run, model, env, log_dir, metadata, progress)
    checkpoints = UpdateCheckpointCallback(cfg.save_freq, folders.checkpoints, metadata)
    callbacks = _run_callbacks(cfg, callbacks, checkpoints, folders, metadata, progress)
    _learn(model, env, callbacks, checkpoints, checkpoint is None, cfg.timesteps, folders)
    model_path = save_model(model, log_dir / "final.zip", {**metadata, "num_timesteps": int(model.num_timesteps)})
    print(f"saved {model_path} after {model.num_timesteps} steps")
    results, tables = _final_evaluation(run, model_path, log_dir, baselines, progress)
    tb_runs = sorted(folders.tb.glob("DAVNavPPO_*"))
    seconds = time.perf_counter() - started
    return TrainResult(log_dir, model_path, tb_runs[-1] if tb_runs else folders.tb, results, tables, seconds)


@dataclass(frozen=True)
class _RunFolders:
    """A run's folder and what it keeps: TensorBoard logs, checkpoints, the best model."""

    root: Path

    @property
    def tb(self) -> Path:
        return self.root / "tb"

    @property
    def checkpoints(self) -> Path:
        return self.root / "checkpoints"

    @property
    def best(self) -> Path:
        return self.root / "best"


def _config_callbacks(run: ResolvedConfig) -> list:
    """The callbacks the config names, made (a bad keyword argument refused in one line)."""
    callbacks: list = []
    for cls, kwargs in run.callbacks:
        try:
            callbacks.append(cls(**kwargs))
        except (TypeError, ValueError) as error:
            raise InputError(
                f"{run.config.source}: callback {class_name(cls)} cannot be made ({first_line(error)})"
            ) from None
    return callbacks


def _start(run: ResolvedConfig, folders: _RunFolders, resume: bool) -> tuple[RecurrentPPO, VecEnv, Path | None]:
    """(model, training env, the checkpoint resumed from or None): the newest saved state with
    ``resume``, else a new model (from the config's ``init_policy`` when it names one)."""
    cfg = run.config
    if resume:
        removed = remove_partial_files(folders.root, folders.checkpoints, folders.best)
        if removed:
            print(f"resume: removed {len(removed)} partial file(s) of writes a kill interrupted: "
                  f"{', '.join(p.name for p in removed)}", file=sys.stderr)
        resumed = _resume(run, folders.root, folders.tb)
        if resumed is not None:
            model, env, checkpoint = resumed
            print(f"resuming {folders.root} from {checkpoint.name} ({model.num_timesteps} of {cfg.timesteps} steps)")
            return model, env, checkpoint
        print(f"{folders.root} has no checkpoint yet: starting the run over")
    env = make_training_env(run, seed=cfg.seed)
    try:
        model = build_model(run, env, folders.tb)
    except BaseException:
        env.close()
        raise
    if cfg.init_policy:  # the start, not the cloning (a resumed run has its own checkpoints)
        print(f"starting from the policy of {cfg.init_policy} (no cloning)")
    return model, env, None


def _run_callbacks(
    cfg: TrainConfig, callbacks: list, checkpoints: BaseCallback, folders: _RunFolders,
    metadata: dict, progress: bool,
) -> list:
    """The config's callbacks with what every run has: navigation metrics, the evaluations
    during training (``eval_freq``), checkpoints, HParams and, with ``progress``, a bar."""
    from sb3_davnav.evaluation.callbacks import (
        HParamsCallback,
        NavigationEvalCallback,
        NavigationMetricsCallback,
        NavigationProgressCallback,
    )

    metrics = next((c for c in callbacks if isinstance(c, NavigationMetricsCallback)), None)
    if metrics is None:
        metrics = NavigationMetricsCallback()
        callbacks = [*callbacks, metrics]
    evaluator = next((c for c in callbacks if isinstance(c, NavigationEvalCallback)), None)
    if evaluator is None and cfg.eval_freq > 0:
        evaluator = NavigationEvalCallback(cfg.eval_freq, cfg.eval_episodes, verbose=1)
        callbacks = [*callbacks, evaluator]
    if evaluator is not None:
        evaluator.best_model_save_path = evaluator.best_model_save_path or str(folders.best)
        evaluator.env_config = evaluator.env_config or cfg.env
        evaluator.metadata = evaluator.metadata or metadata
    callbacks = [*callbacks, checkpoints, HParamsCallback(run_hparams(cfg))]
    return [*callbacks, NavigationProgressCallback(metrics, cfg.primary)] if progress else callbacks


def _learn(
    model: RecurrentPPO, env: VecEnv, callbacks: list, checkpoints: UpdateCheckpointCallback, new: bool,
    timesteps: int, folders: _RunFolders,
) -> None:
    """PPO up to ``timesteps`` in all; an interrupt saves a checkpoint first; the envs are
    closed either way."""
    remaining = timesteps - model.num_timesteps
    try:
        if remaining > 0:
            # A run resumed from its step-0 checkpoint (behaviour cloning done, no PPO update
            # yet) starts its PPO logs afresh.
            fresh = new or model.num_timesteps == 0
            if not fresh:
                model.set_logger(_continued_logger(folders.tb, "DAVNavPPO", model.num_timesteps))
            model.learn(remaining, callback=callbacks, reset_num_timesteps=fresh, tb_log_name="DAVNavPPO")
    except KeyboardInterrupt:
        saved = checkpoints.save_now()
        hint = f"continue with: sb3-davnav train --resume --log-dir {folders.root}"
        print(f"\ninterrupted: saved {saved}; {hint}", file=sys.stderr)
        raise
    finally:
        try:
            env.close()
        except (EOFError, BrokenPipeError, ConnectionResetError):
            pass  # Ctrl-C reached the env workers too: they are gone already


def _final_evaluation(
    run: ResolvedConfig, model_path: Path, log_dir: Path, baselines: bool, progress: bool
) -> tuple[list, str]:
    """(results, their tables) of the saved model, with the baselines, on ``final_episodes``
    test episodes per sound split (and scenario); nothing when ``final_episodes`` is 0."""
    cfg = run.config
    if cfg.final_episodes <= 0:
        return [], ""
    # A model whose classes need unpickling is read back as trusted as its config was.
    agents = [AgentSpec(str(model_path), cfg.env, cfg.label, device="cpu", trust_model_file=run.trust)]
    if baselines:
        agents += [AgentSpec(name, cfg.env) for name in BASELINES]
    scenarios = ["clean", "complex"] if cfg.env.kwargs.get("complex_scenarios") else ["clean"]
    conditions = [Condition(s, sc, "test") for sc in scenarios for s in SOUNDS]
    results = evaluate(agents, conditions, cfg.final_episodes, workers=worker_count(cfg.workers), progress=progress)
    paths = write_results(results, log_dir / "evaluation")
    tables = markdown_tables(results)
    print("\n" + tables)
    print(f"results: {paths['markdown']}, {paths['csv']}, {paths['episodes']}")
    return results, tables


def run_hparams(cfg: TrainConfig) -> dict[str, Any]:
    """What decides a run, for TensorBoard's HParams tab (beside the model's PPO settings):
    recipe, model, profile, task, scenes, audio, sounds, budget, seed and the cloning's
    decisions, epochs and rounds (0 when the run does not clone)."""
    kwargs = cfg.env.kwargs
    sounds = kwargs.get("sounds", "heard")
    out: dict[str, Any] = {
        "recipe": cfg.recipe, "model": cfg.model, "label": cfg.label, "profile": cfg.profile,
        "env_id": cfg.env.env_id, "scenes": str(kwargs.get("scenes", "replica_like")),
        "complex_scenarios": bool(kwargs.get("complex_scenarios", False)),
        "sounds": sounds if isinstance(sounds, str) else getattr(sounds, "description", "own"),
        "map_size": int(kwargs.get("map_size", 0)), "timesteps": int(cfg.timesteps), "n_envs": int(cfg.n_envs),
        "seed": int(cfg.seed),
    }
    cloning = cfg.cloning_settings()
    for key in ("decisions", "epochs", "rounds"):
        out[f"cloning_{key}"] = int(cloning.get(key, 0))
    return out


def _clone(
    run: ResolvedConfig, model: RecurrentPPO, env: VecEnv, log_dir: Path, metadata: dict, progress: bool
) -> Path:
    """Cloning the oracle before PPO (:func:`sb3_davnav.training.dagger.clone_oracle`,
    in the run's cloning rounds; each round evaluated on ``eval_episodes`` validation
    episodes per sound split, TensorBoard in ``tb/cloning``). The result is saved as
    ``cloned.zip`` (a resumed run starts from it instead of learning again; it stays, for
    comparing the phases) and its figures in ``cloning.json``."""
    from stable_baselines3.common.logger import configure

    from sb3_davnav.evaluation.callbacks import CLONING_HPARAM_METRICS, log_hparams, model_hparams
    from sb3_davnav.training.dagger import clone_oracle

    cfg = run.config
    logger = configure(str(log_dir / "tb" / "cloning"), ["tensorboard"])
    # The validation figures only where the cloning plays validation episodes: HParams name what is logged.
    metrics = CLONING_HPARAM_METRICS if cfg.eval_episodes else ("cloning/agreement",)
    log_hparams(logger, {**model_hparams(model), **run_hparams(cfg)}, metrics)
    logger.dump(0)
    try:
        summary = clone_oracle(
            model, env, run.cloning, eval_env=cfg.env, eval_episodes=cfg.eval_episodes,
            seed=cfg.seed, logger=logger, progress=progress, close_env=cfg.timesteps == 0,
        )
    finally:
        logger.close()
    write_text_atomic(log_dir / "cloning.json", json.dumps(summary, indent=1))
    return save_model(model, log_dir / CLONED, {**metadata, "num_timesteps": 0, "cloning": summary})


# ---------------------------------------------------------------------------- resuming and folders
# What a resumed run may change: how far it goes, where it runs, how it is evaluated and
# checkpointed; everything else is the run's own (run.json).
RESUME_OVERRIDES = ("timesteps", "device", "eval_freq", "eval_episodes", "save_freq", "final_episodes", "workers")


def resumed_config(log_dir: str | os.PathLike, trust: bool = False, **overrides: Any) -> TrainConfig:
    """The settings of the run in ``log_dir`` (its ``run.json``), with ``overrides`` of the
    fields in :data:`RESUME_OVERRIDES` (None values are left out). A run folder is read as
    plain data: the classes it names (policy, policy_kwargs classes, callbacks, env wrapper)
    must be allow-listed ones and its env id a registered one, or the run is refused with
    one line naming --trust-model-file (``trust``), which admits other classes."""
    run_file = Path(log_dir) / "run.json"
    if not run_file.is_file():
        raise InputError(f"resume: {log_dir} holds no run (no run.json)")
    fixed = sorted(k for k, v in overrides.items() if v is not None and k not in RESUME_OVERRIDES)
    if fixed:
        raise InputError(f"resume: {', '.join(fixed)} cannot change a run (allowed: {', '.join(RESUME_OVERRIDES)})")
    where = str(run_file)
    try:
        data = json.loads(run_file.read_text())
        if isinstance(data, dict):  # the overrides first: a run made on a GPU resumes with --device cpu
            data.update({key: value for key, value in overrides.items() if value is not None})
        cfg = TrainConfig.from_json(data, trust, where)
    except InputError as error:
        raise InputError(f"{where}: {error}" if where not in str(error) else str(error)) from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError, UnicodeDecodeError) as error:
        raise InputError(f"{run_file} is not a valid run file ({first_line(error)})") from None
    except OSError as error:
        raise InputError(f"{run_file} cannot be read ({error.strerror or error})") from None
    cfg.resolve(trust, where)  # refused now, in one line, not after the envs are built
    return cfg


def default_log_dir(cfg: TrainConfig) -> Path:
    """``runs/MODEL-TASK-SCENES-PROFILE[-complex]``."""
    complex_ = ["complex"] if cfg.env.kwargs.get("complex_scenarios") else []
    return Path("runs") / "-".join([cfg.model, cfg.env.task, cfg.env.scenes, cfg.profile, *complex_])


def fresh_log_dir(base: str | os.PathLike) -> Path:
    """``base``, or the first ``base-2``, ``base-3``... that holds no run yet."""
    base = Path(base)
    if not (base / "run.json").exists():
        return base
    i = 2
    while (base.parent / f"{base.name}-{i}" / "run.json").exists():
        i += 1
    return base.parent / f"{base.name}-{i}"
