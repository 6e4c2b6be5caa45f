"""Training runs: what decides one (:class:`TrainConfig`), the thesis's recipes for it, and
running, interrupting and resuming it.

A training run lives in one folder (``log_dir``)::

    run.json              the run's settings (a resumed run reads them back)
    tb/DAVNavPPO_1/       TensorBoard logs: nav/, eval/, rollout/, train/ (+ eval images)
    checkpoints/          step_<timesteps>.zip after PPO updates (the newest three)
    best/best_model.zip   the best evaluated model
    pretrained.zip        the policy behaviour cloning gave, before PPO (recipes that clone)
    final.zip             the trained model
    evaluation/           results.md (thesis layout), results.csv, episodes.json

Recipes: :func:`train_config` (a thesis agent with the thesis's PPO settings, chosen by a
:class:`TrainChoice`), :func:`train_config_from_zoo` (an rl-zoo hyperparameter file) and
:class:`QuickstartConfig` (the README's short demonstration run). A :class:`TrainConfig`
checks its fields when it is made and :func:`run_training` checks it again (and builds one
env) before it starts, so a run from Python gets the checks of the command line, whose
defaults and help are these classes' fields.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from sb3_davnav.datasets.episodes import EVAL_EPISODES
from sb3_davnav.errors import InputError
from sb3_davnav.evaluation import BASELINES, AgentSpec, evaluate, markdown_tables, write_results
from sb3_davnav.files import write_text_atomic
from sb3_davnav.model_files import read_metadata, save_model, vecnormalize_path
from sb3_davnav.model_kinds import (
    MODEL_KINDS,
    PROFILE_MAP_SIZE,
    SCENE_FAMILIES,
    SOUNDS,
    Condition,
    EnvConfig,
    env_config_for,
)
from sb3_davnav.recipes import ORACLE_DEFAULTS, oracle_settings
from sb3_davnav.recipes import recipe as get_recipe
from sb3_davnav.threads import worker_count
from sb3_davnav.validation import check_choice, check_int
from sb3_davnav.zoo import (
    SCHEDULED_KEYS,
    check_hyperparams,
    eval_policy_kwargs,
    import_dotted,
    make_callbacks,
    normalize_kwargs,
    read_zoo_entry,
    schedule,
    wrapper_from_spec,
)

__all__ = [
    "THESIS_TIMESTEPS",
    "QUICKSTART_TIMESTEPS",
    "VEC_ENVS",
    "TrainConfig",
    "TrainChoice",
    "QuickstartConfig",
    "TrainResult",
    "train_config",
    "train_config_from_zoo",
    "make_training_env",
    "build_model",
    "run_training",
    "resumed_config",
    "RESUME_OVERRIDES",
    "default_log_dir",
    "fresh_log_dir",
    "env_processes",
]

THESIS_TIMESTEPS = 7_500_000  # 10k updates x 150 steps x 5 processes
# Learning from the oracle before PPO (TrainConfig.pretrain): the keys and defaults of
# sb3_davnav.callbacks.learn_from_oracle.
PRETRAIN_DEFAULTS = ORACLE_DEFAULTS
# PPO steps of the quickstart after it learned from the oracle: none by default (in the
# minutes a CPU affords PPO lowered the cloned policy's success, docs/learning.md); the
# whole quickstart, evaluation included, takes about 10 minutes on a 2-core CPU.
QUICKSTART_TIMESTEPS = 0
VEC_ENVS = ("subproc", "dummy")
PRETRAINED = "pretrained.zip"  # the policy behaviour cloning gave, in the run's folder


def _help(text: str) -> dict:
    return {"help": text}


# ---------------------------------------------------------------------------- the config
@dataclass
class TrainConfig:
    """Everything that decides a training run; saved as ``run.json`` in its folder.

    ``policy`` is a name of :mod:`sb3_davnav.policies` or a dotted path; ``policy_kwargs``
    a dict, or (from an rl-zoo file) the string rl-zoo evaluates; ``hyperparams`` are
    DAVNavPPO arguments over the thesis defaults, with rl-zoo's ``lin_<x>`` schedules. The
    fields are checked when the config is made (:meth:`check`).
    """

    model: str
    label: str
    env: EnvConfig
    policy: str
    policy_kwargs: dict | str = field(default_factory=dict)
    hyperparams: dict = field(default_factory=dict)
    profile: str = "small"
    timesteps: int = field(default=THESIS_TIMESTEPS, metadata=_help("environment steps in all"))
    n_envs: int = field(default=5, metadata=_help("parallel envs"))
    vec_env: str = field(default="subproc", metadata=_help("subproc or dummy"))
    device: str = field(default="auto", metadata=_help("torch device: auto, cpu, cuda"))
    seed: int = field(default=0, metadata=_help("seed of the run's envs and model"))
    eval_freq: int = field(default=50_000, metadata=_help("evaluate every N steps during training; 0: never"))
    eval_episodes: int = field(default=20, metadata=_help("episodes per sound split in those evaluations"))
    save_freq: int = field(default=25_000, metadata=_help("checkpoint every N steps"))
    final_episodes: int = field(default=100, metadata=_help("test episodes per split in the final table; 0: none"))
    workers: int = field(default=0, metadata=_help("processes of the final evaluation; 0: one per core"))
    callbacks: list = field(default_factory=list)
    env_wrapper: Any = None
    # rl-zoo's normalize entry (true, a mapping or a dict(...) string): the envs are wrapped
    # in VecNormalize, the action mask left out (sb3_davnav.zoo.normalize_kwargs).
    normalize: Any = None
    source: str = "command line"
    # Behaviour cloning of the oracle before PPO (a warm start; empty: none): keys of
    # PRETRAIN_DEFAULTS. Needs envs made with expert_actions=True.
    pretrain: dict = field(default_factory=dict)
    recipe: str = "custom"

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        """Check the run's numbers and choices (a config is mutable: :func:`run_training`
        checks it again); raise :class:`~sb3_davnav.errors.InputError` naming the field."""
        # With learning from the oracle first, PPO may be left out (timesteps 0).
        check_int("timesteps", self.timesteps, 0 if self.pretrain else 1)
        for name in ("n_envs", "save_freq"):
            check_int(name, getattr(self, name), 1)
        for name in ("eval_freq", "workers"):
            check_int(name, getattr(self, name), 0)
        check_int("eval_episodes", self.eval_episodes, 0, EVAL_EPISODES["val"])
        check_int("final_episodes", self.final_episodes, 0, EVAL_EPISODES["test"])
        check_choice("vec_env", self.vec_env, VEC_ENVS)
        self.pretrain_settings()

    def pretrain_settings(self) -> dict:
        """``pretrain`` over :data:`PRETRAIN_DEFAULTS`, checked (empty when there is none)."""
        if not self.pretrain:
            return {}
        try:
            settings = oracle_settings(self.pretrain)
        except ValueError as error:
            raise InputError(f"pretrain: {error}") from None
        if not self.env.kwargs.get("expert_actions"):
            raise InputError("pretrain needs the env kwarg expert_actions=True (the oracle's action in info)")
        return settings

    def check_env(self) -> None:
        """Build one env of the run now, so that a bad env kwarg is reported (naming the
        config's source) before any worker process starts."""
        try:
            self.env.make().close()
        except ValueError as error:
            raise InputError(f"{self.source}: {error}") from None

    def to_json(self) -> dict:
        """The config as ``run.json`` holds it."""
        data = asdict(self)
        data["env"] = self.env.to_json()
        return data

    @classmethod
    def from_json(cls, data: dict) -> TrainConfig:
        """The config of a ``run.json``; keys that are no field are ignored."""
        data = dict(data)
        data["env"] = EnvConfig.from_json(data["env"])
        names = {f.name for f in fields(cls)}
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


# ---------------------------------------------------------------------------- recipes
@dataclass(frozen=True)
class TrainChoice:
    """Which thesis agent :func:`train_config` trains, on which task, scenes and audio, at
    which size."""

    model: str = field(
        default="davnav",
        metadata=_help("davnav (3x3 waypoints + geometric map), avwan (9x9 + both maps), avnav (raw actions)"),
    )
    task: str = field(default="dynamic", metadata=_help("static or dynamic (or an env id)"))
    scenes: str = field(default="replica_like", metadata=_help("replica_like or mp3d_like"))
    complex_scenarios: bool = field(default=False, metadata=_help("train with the complex audio scenarios"))
    profile: str = field(default="small", metadata=_help("small (CPU) or full (the thesis model, for GPUs)"))
    map_size: int | None = field(
        default=None, metadata=_help("geometric-map crop in 0.1 m cells (default 64 small, 200 full)")
    )
    max_episode_steps: int | None = field(
        default=None,
        metadata=_help("decisions per episode before truncation (default: none; the env stops at 500 primitive steps)"),
    )
    recipe: str = field(
        default="cpu",
        metadata=_help("how to train: cpu (learns in minutes on a CPU) or thesis (the thesis's settings exactly)"),
    )


def _label(model: str, profile: str, complex_scenarios: bool) -> str:
    name = MODEL_KINDS[model].label if model in MODEL_KINDS else model
    return f"{name} ({profile})" + (" + complex" if complex_scenarios else "")


def train_config(
    model: str = TrainChoice.model,
    task: str = TrainChoice.task,
    scenes: str = TrainChoice.scenes,
    complex_scenarios: bool = TrainChoice.complex_scenarios,
    profile: str = TrainChoice.profile,
    map_size: int | None = TrainChoice.map_size,
    max_episode_steps: int | None = TrainChoice.max_episode_steps,
    recipe: str = TrainChoice.recipe,
    **settings: Any,
) -> TrainConfig:
    """The run of a thesis agent (``davnav``, ``avwan``, ``avnav``) trained by ``recipe``
    (:mod:`sb3_davnav.recipes`: ``cpu`` by default, ``thesis`` for the thesis's settings);
    ``map_size`` defaults to the profile's (200 full, 64 small); ``settings`` are further
    :class:`TrainConfig` fields (timesteps, n_envs, seed, ``pretrain``...), over the
    recipe's (``pretrain={}``: no learning from the oracle)."""
    from sb3_davnav.policies.extractors import PROFILES

    check_choice("model", model, MODEL_KINDS)
    check_choice("scenes", scenes, SCENE_FAMILIES)
    check_choice("profile", profile, PROFILES)
    how = get_recipe(recipe)
    env = env_config_for(
        model,
        task=task,
        scenes=scenes,
        complex_scenarios=complex_scenarios,
        map_size=PROFILE_MAP_SIZE[profile] if map_size is None else map_size,
        max_episode_steps=max_episode_steps,
        **how.env_kwargs,
    )
    kind = MODEL_KINDS[model]
    hyperparams = dict(how.hyperparams)
    if how.thesis_entropy:
        hyperparams["ent_coef"] = kind.ent_coef
    policy_kwargs: dict[str, Any] = {"profile": profile, **how.policy_kwargs}
    if how.extractor_kwargs:
        policy_kwargs["features_extractor_kwargs"] = dict(how.extractor_kwargs)
    settings.setdefault("n_envs", how.n_envs)
    settings.setdefault("timesteps", how.timesteps)
    settings.setdefault("pretrain", dict(how.pretrain))
    return TrainConfig(
        model=model,
        label=_label(model, profile, complex_scenarios),
        env=env,
        policy=kind.policy,
        policy_kwargs=policy_kwargs,
        hyperparams=hyperparams,
        profile=profile,
        recipe=how.name,
        **settings,
    )


def _policy_name(policy: Any) -> str:
    return policy.rpartition(".")[2] if isinstance(policy, str) else getattr(policy, "__name__", str(policy))


def train_config_from_zoo(path: str | os.PathLike, task: str | None = None, **settings: Any) -> TrainConfig:
    """The run an rl-zoo hyperparameter file describes (``settings`` override its
    ``n_timesteps`` as ``timesteps`` and ``n_envs``, and set the other run fields)."""
    entry = read_zoo_entry(path, task)
    profile = entry.evaluated_policy_kwargs.get("profile", "full")
    name = _policy_name(entry.policy)
    model = next((k.name for k in MODEL_KINDS.values() if k.policy == name), name)
    for key, value in (
        ("timesteps", entry.timesteps),
        ("n_envs", entry.n_envs),
        ("eval_freq", entry.eval_freq),
        ("eval_episodes", entry.eval_episodes),
    ):
        if value is not None:
            settings.setdefault(key, value)
    return TrainConfig(
        model=model,
        label=_label(model, profile, bool(entry.env_kwargs.get("complex_scenarios"))),
        env=EnvConfig(entry.env_id, entry.env_kwargs, entry.max_episode_steps),
        policy=entry.policy,
        policy_kwargs=entry.policy_kwargs,
        hyperparams=entry.hyperparams,
        profile=str(profile),
        callbacks=entry.callbacks,
        env_wrapper=entry.env_wrapper,
        normalize=entry.normalize,
        pretrain=entry.pretrain,
        source=f"rl-zoo config {Path(path).resolve()}",
        **settings,
    )


@dataclass(frozen=True)
class QuickstartConfig:
    """The README's main job: the small DAV-Nav learns the dynamic task from the oracle (the
    cpu recipe's behaviour cloning: 20,000 decisions, 12 epochs, validation episodes every 4
    epochs for the learning curve), optionally PPO after it, then its table on the test
    episodes beside the random and oracle agents."""

    decisions: int = field(
        default=ORACLE_DEFAULTS["decisions"], metadata=_help("decisions recorded for learning from the oracle")
    )
    epochs: int = field(default=ORACLE_DEFAULTS["epochs"], metadata=_help("epochs of cloning the oracle"))
    timesteps: int = field(
        default=QUICKSTART_TIMESTEPS,
        metadata=_help("PPO steps after learning from the oracle; 0: none"),
    )
    n_envs: int = field(default=4, metadata=_help("parallel envs"))
    final_episodes: int = field(default=50, metadata=_help("test episodes per split in the final table"))
    eval_episodes: int = field(
        default=10, metadata=_help("validation episodes per split in each evaluation of the learning curve")
    )
    workers: int = field(default=0, metadata=_help("processes of the final evaluation; 0: one per core"))
    device: str = field(default="auto", metadata=_help("torch device: auto, cpu, cuda"))
    seed: int = field(default=0, metadata=_help("seed of the run's envs and model"))

    def train_config(self) -> TrainConfig:
        """The :class:`TrainConfig` of this quickstart."""
        timesteps = check_int("timesteps", self.timesteps, 0)
        how = get_recipe("cpu")
        pretrain = {**how.pretrain, "decisions": self.decisions, "epochs": self.epochs}
        return train_config(
            "davnav",
            "dynamic",
            "replica_like",
            profile="small",
            recipe=how.name,
            pretrain=pretrain,
            timesteps=timesteps,
            n_envs=self.n_envs,
            eval_freq=max(1, timesteps // 4) if timesteps else 0,
            eval_episodes=self.eval_episodes,
            save_freq=max(1, timesteps // 6) if timesteps else 25_000,
            final_episodes=self.final_episodes,
            device=self.device,
            seed=self.seed,
            workers=self.workers,
        )


# ---------------------------------------------------------------------------- building a run
def make_training_env(cfg: TrainConfig, seed: int, resume_from: Path | None = None) -> Any:
    """The VecEnv of a run (``cfg.n_envs`` envs, SubprocVecEnv or DummyVecEnv), behind
    VecNormalize when ``cfg.normalize`` asks for it (with the statistics saved beside the
    model ``resume_from``, when it has them)."""
    wrapper_class, wrapper_kwargs = wrapper_from_spec(cfg.env_wrapper, cfg.source)
    subprocess = cfg.vec_env == "subproc" and cfg.n_envs > 1
    env = cfg.env.make_vec(cfg.n_envs, seed, subprocess, wrapper_class, wrapper_kwargs)
    if not cfg.normalize:
        return env
    from stable_baselines3.common.vec_env import VecNormalize

    stats = vecnormalize_path(resume_from) if resume_from is not None else None
    if stats is not None and stats.is_file():
        return VecNormalize.load(str(stats), env)
    gamma = cfg.hyperparams.get("gamma")
    return VecNormalize(env, **normalize_kwargs(cfg.normalize, env.observation_space, cfg.source, gamma))


def build_model(cfg: TrainConfig, env: Any, tb_dir: Path) -> Any:
    """A new DAVNavPPO for ``cfg`` (thesis PPO defaults, then ``cfg.hyperparams``)."""
    from sb3_davnav.algorithms import DAVNavPPO

    policy: Any = cfg.policy
    if "." in policy:
        policy = import_dotted(policy, "policy", cfg.source)
    if isinstance(cfg.policy_kwargs, str):
        policy_kwargs = eval_policy_kwargs(cfg.policy_kwargs, cfg.source)
    else:
        policy_kwargs = dict(cfg.policy_kwargs)
    check_hyperparams(cfg.hyperparams, cfg.source)
    hyperparams = {k: (schedule(v, k) if k in SCHEDULED_KEYS else v) for k, v in cfg.hyperparams.items()}
    return DAVNavPPO(
        policy,
        env,
        policy_kwargs=policy_kwargs,
        tensorboard_log=str(tb_dir),
        seed=cfg.seed,
        device=cfg.device,
        verbose=0,
        **hyperparams,
    )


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


def _saved_steps(path: Path) -> int:
    return int((read_metadata(path) or {}).get("num_timesteps", 0))


def _resume_point(log_dir: Path) -> Path | None:
    """The newest saved state of a run: its latest checkpoint, or ``final.zip`` when the
    run finished after it (then a larger ``timesteps`` extends the run), or the behaviour
    cloning's ``pretrained.zip`` when no PPO update was saved yet."""
    from sb3_davnav.callbacks import latest_checkpoint

    candidates = (latest_checkpoint(log_dir / "checkpoints"), log_dir / "final.zip", log_dir / PRETRAINED)
    found = [p for p in candidates if p is not None and p.is_file()]
    return max(found, key=_saved_steps) if found else None


def run_training(
    cfg: TrainConfig, log_dir: str | os.PathLike, resume: bool = False, progress: bool = True, baselines: bool = True
) -> TrainResult:
    """Train (or, with ``resume``, continue from the newest checkpoint in ``log_dir``), save
    ``final.zip`` and evaluate it with the baselines on the test scenes (``final_episodes``
    per split; 0 skips the evaluation). ``cfg`` is checked first, an env of it built, before
    anything is written."""
    from sb3_davnav.algorithms import DAVNavPPO
    from sb3_davnav.callbacks import (
        NavigationEvalCallback,
        NavigationMetricsCallback,
        NavigationProgressCallback,
        UpdateCheckpointCallback,
    )

    started = time.perf_counter()
    cfg.check()
    cfg.check_env()
    log_dir = Path(log_dir)
    tb_dir, ckpt_dir, best_dir = log_dir / "tb", log_dir / "checkpoints", log_dir / "best"
    log_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(log_dir / "run.json", json.dumps(cfg.to_json(), indent=1, default=str))
    metadata = cfg.metadata()

    checkpoint = _resume_point(log_dir) if resume else None
    if resume and checkpoint is None:
        print(f"{log_dir} has no checkpoint yet: starting the run over")
    try:
        if checkpoint is not None:
            steps = _saved_steps(checkpoint)
            # New episodes after the resume, still decided by the seed and the step count.
            env = make_training_env(cfg, seed=cfg.seed + int(steps), resume_from=checkpoint)
            model = DAVNavPPO.load(checkpoint, env=env, device=cfg.device, tensorboard_log=str(tb_dir))
            print(f"resuming {log_dir} from {checkpoint.name} ({model.num_timesteps} of {cfg.timesteps} steps)")
        else:
            env = make_training_env(cfg, seed=cfg.seed)
            model = build_model(cfg, env, tb_dir)
    except ValueError as error:  # an env or policy argument the user gave
        raise InputError(f"{cfg.source}: {error}") from None
    if checkpoint is None and cfg.pretrain:
        _pretrain(cfg, model, env, log_dir, metadata, progress)

    callbacks: list = make_callbacks(cfg.callbacks, cfg.source)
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
            # A run resumed from its step-0 checkpoint (behaviour cloning done, no PPO update
            # yet) starts its PPO logs afresh.
            fresh = checkpoint is None or model.num_timesteps == 0
            model.learn(remaining, callback=callbacks, reset_num_timesteps=fresh, tb_log_name="DAVNavPPO")
    except KeyboardInterrupt:
        saved = checkpoints.save_now()
        hint = f"continue with: sb3-davnav train --resume --log-dir {log_dir}"
        print(f"\ninterrupted: saved {saved}; {hint}", file=sys.stderr)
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
        results = evaluate(agents, conditions, cfg.final_episodes, workers=worker_count(cfg.workers), progress=progress)
        paths = write_results(results, log_dir / "evaluation")
        tables = markdown_tables(results)
        print("\n" + tables)
        print(f"results: {paths['markdown']}, {paths['csv']}, {paths['episodes']}")
    tb_runs = sorted(tb_dir.glob("DAVNavPPO_*"))
    seconds = time.perf_counter() - started
    return TrainResult(log_dir, model_path, tb_runs[-1] if tb_runs else tb_dir, results, tables, seconds)


def _pretrain(cfg: TrainConfig, model: Any, env: Any, log_dir: Path, metadata: dict, progress: bool) -> Path:
    """Learning from the oracle before PPO (:func:`sb3_davnav.callbacks.learn_from_oracle`,
    in ``cfg.pretrain``'s rounds; each round evaluated on ``eval_episodes`` validation
    episodes per sound split, TensorBoard in ``tb/pretrain``). The result is saved as
    ``pretrained.zip`` (a resumed run starts from it instead of learning again; it stays, for
    comparing the phases) and its figures in ``pretrain.json``."""
    from stable_baselines3.common.logger import configure

    from sb3_davnav.callbacks import learn_from_oracle

    logger = configure(str(log_dir / "tb" / "pretrain"), ["tensorboard"])
    try:
        summary = learn_from_oracle(
            model, env, cfg.pretrain_settings(), eval_env=cfg.env, eval_episodes=cfg.eval_episodes,
            seed=cfg.seed, logger=logger, progress=progress,
        )
    finally:
        logger.close()
    write_text_atomic(log_dir / "pretrain.json", json.dumps(summary, indent=1))
    return save_model(model, log_dir / PRETRAINED, {**metadata, "num_timesteps": 0, "pretrain": summary})


# ---------------------------------------------------------------------------- resuming and folders
# What a resumed run may change: how far it goes, where it runs, how it is evaluated and
# checkpointed; everything else is the run's own (run.json).
RESUME_OVERRIDES = ("timesteps", "device", "eval_freq", "eval_episodes", "save_freq", "final_episodes", "workers")


def resumed_config(log_dir: str | os.PathLike, **overrides: Any) -> TrainConfig:
    """The settings of the run in ``log_dir`` (its ``run.json``), with ``overrides`` of the
    fields in :data:`RESUME_OVERRIDES` (None values are left out)."""
    run_file = Path(log_dir) / "run.json"
    if not run_file.is_file():
        raise InputError(f"resume: {log_dir} holds no run (no run.json)")
    fixed = sorted(k for k, v in overrides.items() if v is not None and k not in RESUME_OVERRIDES)
    if fixed:
        raise InputError(f"resume: {', '.join(fixed)} cannot change a run (allowed: {', '.join(RESUME_OVERRIDES)})")
    try:
        cfg = TrainConfig.from_json(json.loads(run_file.read_text()))
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as error:
        raise InputError(f"{run_file} is not a valid run file ({error})") from None
    for key, value in overrides.items():
        if value is not None:
            setattr(cfg, key, value)
    cfg.check()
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
