"""Hyperparameter sweeps on Optuna: ``sb3-davnav tune``.

Each trial fine-tunes with PPO one cloned policy (the model kind's, with its profile and
its recipe's policy options: only PPO's arguments are searched, :func:`sample_hyperparams`)
for ``timesteps`` PPO steps and evaluates it ``evaluations`` times on the validation
episodes (heard and unheard sounds, the fixed sets); each evaluation's primary metric (SPL
on the static task, DSPL on the dynamic one) is reported to Optuna, whose pruner stops
trials that fall behind, and the last one is the trial's value (its success rate is kept
as a user attribute). The cloned policy every trial starts from is ``--init-policy`` (a
model file or run folder, e.g. ``runs/x/cloned.zip``), or else cloned once per study
(``--clone-decisions``, into ``STUDY.cloned.zip`` beside the sqlite storage, or in
``--log-dir`` for an RDB server: the first process clones it while the others wait, and
every later process reuses it) and evaluated once, so that each trial is
judged against its start (``start_score`` in ``trials.json``). Trials from scratch
(``--clone-decisions 0``) score 0 on a CPU budget: PPO alone does not learn the task there.

The sampler (TPE) is seeded with ``--seed``, and each trial's draws with the seed and the
trial's number: a study run again with the same seed and the same results draws the same
trials, in one process or several. Each trial records the PPO arguments it trained with
(``hyperparams`` in ``trials.json``, ``batch_size`` included), to paste into a zoo file;
``trials.json`` is rewritten after every trial with all the study's trials, every
process's.

The study lives in an Optuna RDB storage (``--storage``, any SQLAlchemy URL; a sqlite file by
default): every process started with the same ``--storage`` and ``--study-name`` works on
one study, on one machine (sqlite) or many (PostgreSQL or MySQL, e.g.
``postgresql://user:password@db-host/optuna``, with ``psycopg2`` installed). ``--trials`` is
the number of trials *this* process runs.

Why not ``rl_zoo3.train -optimize``: its generic ``ppo_lstm`` space draws rollouts these
envs cannot finish on a CPU (n_steps 4096, batch 4, 20 epochs), it replaces
``policy_kwargs`` (the profile is lost) and it scores the episode reward on the training
scenes. What it needs with these envs: the zoo files' model ids (its trial evaluation env
is made without the file's env kwargs) and the ``zoo`` extra (pandas, for its report).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import socket
import time
import warnings
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from sb3_davnav.common.errors import DAVNavError, InputError, first_line
from sb3_davnav.common.validation import MAX_SEED, check_choice, check_int
from sb3_davnav.envs.kinds import MODEL_KINDS, task_env_id

__all__ = [
    "PRUNERS",
    "ROLLOUT_STEPS",
    "TuneConfig",
    "add_arguments",
    "run_from_args",
    "run_study",
    "sample_hyperparams",
    "trial_seeded_sampler",
]

PRUNERS = ("median", "none")
ROLLOUT_STEPS = (32, 64, 128, 256)  # n_steps choices (per env)


def _help(text: str) -> dict:
    return {"help": text}


@dataclass
class TuneConfig:
    """A sweep: which model, how long each trial trains, how it is evaluated, where the
    study is kept."""

    model: str = field(default="davnav", metadata=_help("model kind: avnav, avwan or davnav"))
    task: str = field(default="dynamic", metadata=_help("static or dynamic"))
    profile: str = field(default="small", metadata=_help("model profile (kept in every trial): small or full"))
    recipe: str = field(default="cpu", metadata=_help("the recipe whose env and policy options every trial keeps"))
    study_name: str | None = field(default=None, metadata=_help("Optuna study name; default MODEL-TASK-PROFILE"))
    storage: str | None = field(
        default=None,
        metadata=_help("Optuna RDB storage URL, shared by every process of the study; default sqlite:///LOG_DIR/optuna.db"),
    )
    trials: int = field(default=10, metadata=_help("trials this process runs"))
    timesteps: int = field(default=50_000, metadata=_help("PPO steps per trial"))
    max_n_steps: int = field(default=256, metadata=_help("the longest rollout (steps per env) trials draw, >= 32"))
    evaluations: int = field(default=4, metadata=_help("evaluations per trial (Optuna's pruning points)"))
    eval_episodes: int = field(default=10, metadata=_help("validation episodes per sound split in each evaluation"))
    n_envs: int = field(default=4, metadata=_help("parallel envs per trial"))
    vec_env: str = field(default="subproc", metadata=_help("subproc or dummy"))
    pruner: str = field(default="median", metadata=_help("median (Optuna's MedianPruner) or none"))
    map_size: int | None = field(default=None, metadata=_help("geometric-map crop; default the profile's"))
    max_episode_steps: int | None = field(default=None, metadata=_help("decisions per training episode"))
    seed: int = field(default=0, metadata=_help("seed of the sampler and of trial N's envs and model (seed + N)"))
    device: str = field(default="auto", metadata=_help("torch device: auto, cpu, cuda"))
    init_policy: str | None = field(
        default=None,
        metadata=_help("the cloned model every trial starts from (a model file or run folder); default: cloned "
                       "once per study into STUDY.cloned.zip beside the sqlite storage"),
    )
    clone_decisions: int | None = field(
        default=None,
        metadata=_help("decisions of the study's cloning without --init-policy (default the recipe's); 0: trials "
                       "from scratch"),
    )

    def __post_init__(self) -> None:
        check_choice("model", self.model, MODEL_KINDS)
        task_env_id(self.task)
        check_choice("pruner", self.pruner, PRUNERS)
        for name in ("trials", "timesteps", "evaluations", "eval_episodes", "n_envs"):
            check_int(name, getattr(self, name), 1)
        check_int("max_n_steps", self.max_n_steps, ROLLOUT_STEPS[0])
        check_int("seed", self.seed, 0, MAX_SEED)
        if self.clone_decisions is not None:
            check_int("clone_decisions", self.clone_decisions, 0)
            if self.init_policy is not None:
                raise InputError("clone_decisions and init_policy exclude each other: a trial starts from one policy")
        if self.storage is not None and "://" not in self.storage:
            raise InputError(
                f"storage must be an Optuna RDB URL (sqlite:///FILE.db, postgresql://USER:PASSWORD@HOST/DB...), "
                f"got {self.storage!r}"
            )
        # The trials' run settings (profile, recipe, map size, envs, device...), checked as a
        # training run checks them, before the sweep makes its folder.
        _run_config(self, self.seed, self.timesteps, None)

    @property
    def name(self) -> str:
        """The study's name."""
        return self.study_name or f"{self.model}-{self.task}-{self.profile}"


def sample_hyperparams(trial: Any, n_envs: int, max_n_steps: int = ROLLOUT_STEPS[-1]) -> dict[str, Any]:
    """PPO's arguments for one trial: rollouts a CPU finishes (32-256 steps per env, at most
    ``max_n_steps``), 1, 2 or 4 minibatches per epoch, 2-8 epochs; learning rate, clip range,
    entropy, gamma and GAE lambda around the thesis's and the cpu recipe's values. The
    policy is not searched."""
    n_steps = trial.suggest_categorical("n_steps", [n for n in ROLLOUT_STEPS if n <= max_n_steps])
    minibatches = trial.suggest_categorical("minibatches", [1, 2, 4])
    return {
        "n_steps": n_steps,
        "batch_size": max(1, n_steps * n_envs // minibatches),
        "n_epochs": trial.suggest_int("n_epochs", 2, 8),
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1e-3, log=True),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        "ent_coef": trial.suggest_float("ent_coef", 1e-4, 0.05, log=True),
        "gamma": trial.suggest_categorical("gamma", [0.98, 0.99, 0.995]),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98]),
    }


def _storage(cfg: TuneConfig, log_dir: Path) -> Any:
    import optuna

    url = cfg.storage or f"sqlite:///{(log_dir / 'optuna.db').resolve()}"
    # sqlite locks the whole file per write: processes sharing it wait for it a while.
    engine_kwargs = {"connect_args": {"timeout": 60}} if url.startswith("sqlite") else {}
    from sqlalchemy.exc import ArgumentError, IntegrityError, OperationalError

    for attempt in range(5):
        try:
            return optuna.storages.RDBStorage(url, engine_kwargs=engine_kwargs)
        except (OperationalError, IntegrityError) as error:
            # Processes that open a new storage at once race to create its tables and its
            # schema version ("already exists", "UNIQUE constraint failed"): the loser finds
            # them made when it tries again. A sqlite file that cannot be made fails at once.
            if attempt == 4 or not _storage_may_race(url):
                raise InputError(f"storage {url!r} cannot be opened ({first_line(error)})") from None
            time.sleep(0.5 + attempt)
        except (ImportError, ValueError, ArgumentError) as error:  # an unknown dialect, a driver not installed
            problem = f"{type(error).__name__}: {first_line(error)}"
            raise InputError(f"storage {url!r} cannot be opened ({problem})") from None
    raise AssertionError("unreachable")


def _storage_may_race(url: str) -> bool:
    """Whether a failure to open ``url`` may be another process creating it (not a sqlite
    file whose folder is missing or cannot be written)."""
    if not url.startswith("sqlite:///"):
        return True
    folder = Path(url[len("sqlite:///"):]).parent
    return folder.is_dir() and os.access(folder, os.W_OK)


def _run_config(cfg: TuneConfig, seed: int, timesteps: int, init_policy: str | None, cloning: dict | None = None):
    """The training run of a trial (or, with ``cloning``, of the study's cloning)."""
    from sb3_davnav.training.config import train_config

    return train_config(
        cfg.model, cfg.task, profile=cfg.profile, recipe=cfg.recipe, map_size=cfg.map_size,
        max_episode_steps=cfg.max_episode_steps, cloning=cloning or {}, timesteps=timesteps, n_envs=cfg.n_envs,
        vec_env=cfg.vec_env, eval_freq=0, final_episodes=0, seed=seed, device=cfg.device, init_policy=init_policy,
    )


def _objective(cfg: TuneConfig, log_dir: Path, start: Path | None, trial: Any) -> float:
    import optuna

    from sb3_davnav.evaluation.callbacks import NavigationMetricsCallback
    from sb3_davnav.training.run import build_model, make_training_env

    run = _run_config(cfg, cfg.seed + trial.number, cfg.timesteps, None if start is None else str(start))
    hyperparams = dict(run.hyperparams)
    if start is None:  # from scratch: the recipe's value warm-up follows a cloning; its cloning term stays
        hyperparams.pop("value_warmup", None)
        hyperparams.pop("value_warmup_lr", None)
    hyperparams.update(sample_hyperparams(trial, run.n_envs, cfg.max_n_steps))
    problem = _warmup_problem(cfg, int(hyperparams.get("value_warmup", 0)), hyperparams["n_steps"], run.n_envs)
    if problem:  # it would score the start policy itself: pruned, said
        warnings.warn(f"tune: trial {trial.number}: {problem}; pruned", UserWarning, stacklevel=2)
        raise optuna.TrialPruned(f"trial {trial.number}: {problem}")
    run = dataclasses.replace(run, hyperparams=hyperparams)  # the trial's config, checked as it is made
    trial.set_user_attr("hyperparams", dict(run.hyperparams))  # what it trained with: a zoo file's entries
    trial.set_user_attr("process", f"{socket.gethostname()}:{os.getpid()}")
    evaluator = _pruning_callback(trial, max(1, cfg.timesteps // cfg.evaluations), cfg.eval_episodes, run.env)
    resolved = run.resolve()
    env = make_training_env(resolved, seed=run.seed)
    try:  # a user error (a bad setting, a start model that does not fit) ends the sweep, it is no pruning
        model = build_model(resolved, env, log_dir / "tb")  # with the start's policy (run.init_policy)
    except BaseException:
        env.close()
        raise
    try:
        callbacks = [NavigationMetricsCallback(), evaluator]
        model.learn(cfg.timesteps, callback=callbacks, tb_log_name=f"trial_{trial.number}")
    except (AssertionError, ValueError) as error:  # e.g. NaN losses of an unlucky draw, as rl-zoo prunes them
        raise optuna.TrialPruned(f"trial {trial.number}: {error}") from None
    finally:
        env.close()
    if evaluator.pruned:
        raise optuna.TrialPruned(f"pruned after {evaluator.evaluations} evaluations")
    if not evaluator.scores:  # no evaluation period was reached: evaluate once at the end
        evaluator.evaluate_and_report(int(model.num_timesteps))
    trial.set_user_attr("success", evaluator.last_success)
    trial.set_user_attr("primary", evaluator.primary)
    return evaluator.scores[-1]


def _pruning_callback(trial: Any, eval_freq: int, n_eval_episodes: int, env_config: Any) -> Any:
    """The navigation evaluation of a trial (validation episodes, heard and unheard), its
    score reported to Optuna after each one; it stops the training when Optuna prunes."""
    from sb3_davnav.evaluation.callbacks import NavigationEvalCallback

    class PruningEvalCallback(NavigationEvalCallback):
        def __init__(self) -> None:
            super().__init__(eval_freq, n_eval_episodes, image_freq=0, env_config=env_config, verbose=0)
            self.trial = trial
            self.pruned = False
            self.scores: list[float] = []
            self.last_success = 0.0

        def evaluate_and_report(self, step: int) -> None:
            results = self.run_evaluation()
            score = float(np.mean([r[self.primary] for r in results.values()]))
            self.last_success = float(np.mean([r["success"] for r in results.values()]))
            self.scores.append(score)
            self.trial.report(score, step)

        def _on_step(self) -> bool:
            if self.num_timesteps - self._last_eval_step < self.eval_freq:
                return True
            self._last_eval_step = self.num_timesteps
            self.evaluate_and_report(self.num_timesteps)
            if self.trial.should_prune():
                self.pruned = True
                return False
            return True

    return PruningEvalCallback()


def trial_seeded_sampler(seed: int, n_startup_trials: int = 5) -> Any:
    """Optuna's TPE sampler whose random draws are reseeded before each trial from ``seed``
    and the trial's number: trial N draws the same in any process, given the same finished
    trials before it, so that a study is repeatable without giving each process a seed of
    its own (seed + process id, which no rerun can repeat)."""
    import optuna

    class TrialSeededTPESampler(optuna.samplers.TPESampler):
        def before_trial(self, study: Any, trial: Any) -> None:
            trial_seed = (seed * 1_000_003 + trial.number) % 2**32
            for owner in (self, getattr(self, "_random_sampler", None)):
                state = getattr(owner, "_rng", None)
                generator: Any = getattr(state, "rng", state)  # optuna >= 3.6 keeps a LazyRandomState
                if generator is not None and hasattr(generator, "seed"):
                    generator.seed(trial_seed)
            super().before_trial(study, trial)

    return TrialSeededTPESampler(seed=seed, n_startup_trials=n_startup_trials)


def _study_folder(cfg: TuneConfig, log_dir: Path) -> Path:
    """Where a study keeps its cloned start: beside its sqlite file (so that every process
    of the study on this machine finds it, whatever its --log-dir), else in ``log_dir``
    (an RDB server: one cloning per machine, the same one, as the cloning is seeded)."""
    url = cfg.storage or ""
    if url.startswith("sqlite:///"):
        return Path(url[len("sqlite:///"):]).parent
    return log_dir


def ppo_updates(timesteps: int, n_steps: int, n_envs: int) -> int:
    """The PPO updates of ``timesteps`` steps in rollouts of ``n_steps`` x ``n_envs`` (SB3 learns
    whole rollouts until it has the steps)."""
    return -(-timesteps // (n_steps * n_envs))


def _warmup_problem(cfg: TuneConfig, value_warmup: int, n_steps: int, n_envs: int) -> str | None:
    """Why a trial of ``n_steps`` cannot change the policy it starts from: its PPO updates are
    no more than the value warm-up's (critic-only) updates; None when they are more."""
    updates = ppo_updates(cfg.timesteps, n_steps, n_envs)
    if not value_warmup or updates > value_warmup:
        return None
    return (f"{cfg.timesteps:,} PPO steps in rollouts of n_steps={n_steps} x {n_envs} envs make {updates} PPO "
            f"update(s), no more than the recipe's value_warmup={value_warmup} critic-only updates: the policy "
            "cannot change")


def _check_warmup(cfg: TuneConfig) -> None:
    """Refuse a sweep from a cloned policy in which no trial's draw of n_steps (the shortest is
    ROLLOUT_STEPS[0]) makes more PPO updates than the value warm-up (naming both numbers)."""
    run = _run_config(cfg, cfg.seed, cfg.timesteps, None)
    problem = _warmup_problem(cfg, int(run.hyperparams.get("value_warmup", 0)), ROLLOUT_STEPS[0], run.n_envs)
    if problem:
        raise InputError(f"tune: every trial starts from the cloned policy and {problem}; give --timesteps more "
                         f"than {ROLLOUT_STEPS[0] * run.n_envs * int(run.hyperparams['value_warmup']):,}")


def _study_start(cfg: TuneConfig, log_dir: Path) -> Path | None:
    """The cloned model every trial starts from: ``cfg.init_policy``, or the study's own
    ``<study>.cloned.zip`` (:func:`_study_folder`), cloned here unless another process did
    (or does: it is waited for, under a lock); None for trials from scratch."""
    from sb3_davnav.formats.model_files import resolve_model_path

    if cfg.init_policy is not None:
        _check_warmup(cfg)
        path, note = resolve_model_path(cfg.init_policy)
        if note:
            print(note)
        return path
    from sb3_davnav.training.recipes import recipe as get_recipe

    cloning = dict(get_recipe(cfg.recipe).cloning)
    if cfg.clone_decisions is not None:
        cloning["decisions"] = cfg.clone_decisions
    if not cloning or not cloning.get("decisions"):
        return None
    _check_warmup(cfg)  # before the cloning: a sweep whose trials cannot change its policy is refused
    folder = _study_folder(cfg, log_dir)
    target = folder / f"{cfg.name}.cloned.zip"
    import fcntl

    with open(folder / f"{cfg.name}.cloning.lock", "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:  # a second process waits here while the first clones
            print(f"tune: waiting for another process of the study to finish cloning the oracle into {target} "
                  f"(lock {lock.name})", flush=True)
            fcntl.flock(lock, fcntl.LOCK_EX)
        if not target.is_file():
            from sb3_davnav.training.run import run_training

            print(f"tune: cloning the oracle once for the study ({cloning['decisions']:,} decisions) into {target}")
            cloning_dir = folder / f"{cfg.name}.cloning"
            run = dataclasses.replace(_run_config(cfg, cfg.seed, 0, None, cloning), eval_episodes=cfg.eval_episodes)
            result = run_training(run, cloning_dir, resume=(cloning_dir / "run.json").is_file(), baselines=False)
            import shutil

            tmp = target.with_suffix(".zip.tmp")
            shutil.copyfile(result.model_path, tmp)
            os.replace(tmp, target)
    return target


def _start_score(cfg: TuneConfig, start: Path) -> dict[str, float]:
    """The primary metric and SR of the start policy on the trials' validation episodes."""
    from sb3_davnav.envs.kinds import SOUNDS, Condition, primary_metric
    from sb3_davnav.evaluation.evaluate import AgentSpec, evaluate

    env = _run_config(cfg, cfg.seed, 1, str(start)).env
    results = evaluate([AgentSpec(str(start), env, "start", device="cpu")],
                       [Condition(sounds, "clean", "val") for sounds in SOUNDS], cfg.eval_episodes, workers=1,
                       progress=False)
    primary = primary_metric(env.task)
    return {"start_score": float(np.mean([r.summary[primary] for r in results])),
            "start_success": float(np.mean([r.summary["success"] for r in results]))}


def _write_trials(study: Any, path: Path) -> None:
    from sb3_davnav.common.files import write_text_atomic

    trials = [
        {"number": t.number, "state": t.state.name, "value": t.value, "params": t.params, **t.user_attrs}
        for t in study.get_trials(deepcopy=False)
    ]
    data = {"study": study.study_name, **study.user_attrs, "trials": trials}
    write_text_atomic(path, json.dumps(data, indent=1, default=str))


def _check_start(cfg: TuneConfig) -> None:
    """What a sweep needs before it starts, checked in one line each: an env of its trials
    builds (map size, sounds...), and the ``init_policy`` its trials start from is a model file."""
    _run_config(cfg, cfg.seed, cfg.timesteps, None).check_env()
    if cfg.init_policy is not None:
        from sb3_davnav.formats.model_files import read_metadata, resolve_model_path

        read_metadata(resolve_model_path(cfg.init_policy)[0])  # a missing or damaged file: ModelFileError


def run_study(cfg: TuneConfig, log_dir: str | os.PathLike) -> Any:
    """Run ``cfg.trials`` trials of the study ``cfg.name`` in ``cfg.storage`` (created, or
    joined when another process made it first); returns the study. Writes ``tune.json``
    (this sweep's settings) and, after every trial, ``trials.json`` (the study's start
    policy and score, and every trial of the study so far, of every process) in
    ``log_dir``."""
    import optuna

    log_dir = Path(log_dir)
    from sb3_davnav.common.files import check_writable, write_text_atomic

    check_writable(log_dir, "--log-dir", folder=True)
    _check_start(cfg)  # before the study's folder and storage are made
    made = not log_dir.exists()
    log_dir.mkdir(parents=True, exist_ok=True)
    try:  # the storage first: a sweep that cannot start leaves no tune.json behind
        storage = _storage(cfg, log_dir)
    except BaseException:
        if made and not any(log_dir.iterdir()):
            log_dir.rmdir()
        raise
    write_text_atomic(log_dir / "tune.json", json.dumps(asdict(cfg), indent=1))
    start = _study_start(cfg, log_dir)
    # Each trial's draws are seeded by the seed and its number (its envs and model by seed + number).
    sampler = trial_seeded_sampler(cfg.seed, n_startup_trials=5)
    pruner = (
        optuna.pruners.MedianPruner(n_startup_trials=2, n_warmup_steps=0)
        if cfg.pruner == "median" else optuna.pruners.NopPruner()
    )
    study = optuna.create_study(
        study_name=cfg.name, storage=storage, sampler=sampler, pruner=pruner, direction="maximize", load_if_exists=True
    )
    if start is not None and "start_score" not in study.user_attrs:
        study.set_user_attr("start_policy", str(start))
        for key, value in _start_score(cfg, start).items():
            study.set_user_attr(key, value)
    started = time.perf_counter()
    # A trial that ends in a user error is reported in one line by the command line: optuna
    # logs it with its traceback first, which is left out.
    quiet = _DropUserErrors()
    optimize_logger = logging.getLogger("optuna.study._optimize")
    optimize_logger.addFilter(quiet)
    try:
        study.optimize(
            lambda trial: _objective(cfg, log_dir, start, trial), n_trials=cfg.trials, gc_after_trial=True,
            callbacks=[lambda done, _trial: _write_trials(done, log_dir / "trials.json")],
        )
    finally:
        optimize_logger.removeFilter(quiet)
    _write_trials(study, log_dir / "trials.json")
    trials = study.get_trials(deepcopy=False)
    done = [t for t in trials if t.state.name == "COMPLETE"]
    print(f"tune: {cfg.trials} trials in {(time.perf_counter() - started) / 60:.1f} min; "
          f"the study {cfg.name!r} holds {len(trials)} ({len(done)} complete)")
    if "start_score" in study.user_attrs:
        print(f"start: {study.user_attrs['start_policy']}, score {study.user_attrs['start_score']:.3f}")
    if done:
        best = study.best_trial
        print(f"best: trial {best.number}, {best.user_attrs.get('primary', 'score')} {best.value:.3f}, "
              f"{best.user_attrs.get('hyperparams', best.params)}")
    return study


class _DropUserErrors(logging.Filter):
    """Drops optuna's log records of a trial that failed with a :class:`DAVNavError`."""

    def __init__(self) -> None:
        super().__init__()
        self.dropped = False

    def filter(self, record: logging.LogRecord) -> bool:
        error = record.exc_info[1] if record.exc_info else None
        if isinstance(error, DAVNavError):
            self.dropped = True  # and the "failed with value None" line that follows it
            return False
        if self.dropped and "failed with value" in record.getMessage():
            self.dropped = False
            return False
        return True


_OPTIONAL_INTS = ("map_size", "max_episode_steps", "clone_decisions")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``sb3-davnav tune`` (one per :class:`TuneConfig` field, and --log-dir)."""
    for f in fields(TuneConfig):
        flag = f"--{f.name.replace('_', '-')}"
        default = f.default
        kind = int if isinstance(default, int) or f.name in _OPTIONAL_INTS else str
        suffix = f" (default {default})" if default is not None else ""
        parser.add_argument(flag, dest=f.name, type=kind, default=default, help=f.metadata["help"] + suffix)
    parser.add_argument("--log-dir", help="folder of tune.json, trials.json, TensorBoard and the default sqlite "
                        "storage (default runs/tune/STUDY_NAME)")


def run_from_args(args: argparse.Namespace) -> int:
    """``sb3-davnav tune``."""
    try:
        cfg = TuneConfig(**{f.name: getattr(args, f.name) for f in fields(TuneConfig)})
    except ValueError as error:
        raise InputError(str(error)) from None
    log_dir = Path(args.log_dir) if args.log_dir else Path("runs") / "tune" / cfg.name
    run_study(cfg, log_dir)
    return 0
