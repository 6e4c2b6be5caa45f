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
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from sb3_davnav.datasets.episodes import EVAL_EPISODES
from sb3_davnav.errors import InputError, ModelFileError, UntrustedModelFileError
from sb3_davnav.evaluation import BASELINES, AgentSpec, evaluate, markdown_tables, write_results
from sb3_davnav.files import remove_partial_files, write_text_atomic
from sb3_davnav.model_files import load_model, read_metadata, save_model, vecnormalize_path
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
# sb3_davnav.oracle_learning.learn_from_oracle.
PRETRAIN_DEFAULTS = ORACLE_DEFAULTS
# PPO steps of the quickstart after it learned from the oracle: none by default (in the
# minutes a CPU affords PPO lowered the cloned policy's success, docs/learning.md); the
# whole quickstart, evaluation included, takes about 10 minutes on a 2-core CPU.
QUICKSTART_TIMESTEPS = 0
# The quickstart is the cpu recipe with 16,000 recorded decisions (not 20,000) and 5
# validation episodes per split every 4 epochs, so that all of it, the final evaluation
# included, stays within 15 minutes on 2 cores (docs/probes.jsonl, runs qs2 and qs3).
QUICKSTART_DECISIONS = 16_000
QUICKSTART_EVAL_EPISODES = 5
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
        self._check_device()
        self.pretrain_settings()

    def _check_device(self) -> None:
        if not isinstance(self.device, str):
            raise InputError(f"device must be a torch device name (auto, cpu, cuda, cuda:N, mps), got {self.device!r}")
        if self.device == "auto":
            return
        import torch as th

        try:
            th.device(self.device)
        except (RuntimeError, ValueError):
            raise InputError(
                f"device must be a torch device (auto, cpu, cuda, cuda:N, mps), got {self.device!r}"
            ) from None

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
        except (ValueError, TypeError) as error:
            raise InputError(f"{self.source}: env_kwargs: {_one_line(error)}") from None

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
    cpu recipe's behaviour cloning on 16,000 decisions, 12 epochs, 5 validation episodes per
    sound split every 4 epochs for the learning curve), optionally PPO after it, then its
    table on the first 50 test episodes per split beside the random and oracle agents."""

    decisions: int = field(
        default=QUICKSTART_DECISIONS, metadata=_help("decisions recorded for learning from the oracle")
    )
    epochs: int = field(default=ORACLE_DEFAULTS["epochs"], metadata=_help("epochs of cloning the oracle"))
    timesteps: int = field(
        default=QUICKSTART_TIMESTEPS,
        metadata=_help("PPO steps after learning from the oracle; 0: none"),
    )
    n_envs: int = field(default=4, metadata=_help("parallel envs"))
    final_episodes: int = field(default=50, metadata=_help("test episodes per split in the final table"))
    eval_episodes: int = field(
        default=QUICKSTART_EVAL_EPISODES,
        metadata=_help("validation episodes per split in each evaluation of the learning curve"),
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
    policy_class = DAVNavPPO.policy_aliases.get(policy, policy) if isinstance(policy, str) else policy
    if isinstance(policy_class, type):
        unknown = sorted(set(policy_kwargs) - set(_init_parameters(policy_class)))
        if unknown:
            raise InputError(
                f"{cfg.source}: unknown policy_kwargs {', '.join(map(repr, unknown))} for {policy_class.__name__}; "
                f"allowed: {', '.join(_init_parameters(policy_class))}"
            )
    try:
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
    except (ValueError, TypeError) as error:  # a policy kwarg or hyperparameter of the wrong value or type
        problem = f"{type(error).__name__}: {_one_line(error)}"
        raise InputError(f"{cfg.source}: the model cannot be built ({problem})") from None


def _init_parameters(cls: type) -> list[str]:
    """The keyword arguments ``cls(...)`` takes, through the ``**kwargs`` its ``__init__``
    passes on to its bases (the spaces and schedule SB3 passes itself left out)."""
    import inspect

    names: list[str] = []
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        passes_on = False
        for name, parameter in inspect.signature(klass.__init__).parameters.items():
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
    ``pretrained.zip`` (no PPO update saved yet). A file whose step count cannot be read
    goes by its name (``final.zip``: newest), so that a damaged newest file is tried, and
    reported, first."""
    from sb3_davnav.callbacks import checkpoints

    def steps(path: Path, default: float) -> float:
        try:
            return int((read_metadata(path) or {}).get("num_timesteps", default))
        except (ValueError, TypeError):  # ModelFileError: damaged; or a non-integer count
            return default

    found = [(steps(path, n), path) for n, path in checkpoints(log_dir / "checkpoints")]
    for path, default in ((log_dir / "final.zip", math.inf), (log_dir / PRETRAINED, 0)):
        if path.is_file():
            found.append((steps(path, default), path))
    return [path for _, path in sorted(found, key=lambda item: item[0], reverse=True)]


def _resume(cfg: TrainConfig, log_dir: Path, tb_dir: Path, trust: bool) -> tuple[Any, Any, Path] | None:
    """(model, training env, file) of the newest saved state of the run that can be loaded;
    a damaged newer file is skipped, and said so. None when the run saved nothing yet."""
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
            print(f"resume: cannot read {path}: {error}", file=sys.stderr)
            continue
        if problems:
            print(f"resume: continuing from {path.name}, the newest saved state that can be read", file=sys.stderr)
        # New episodes after the resume, still decided by the seed and the step count.
        env = make_training_env(cfg, seed=cfg.seed + int(model.num_timesteps), resume_from=path)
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


def _one_line(error: BaseException) -> str:
    return str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__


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
    (:func:`~sb3_davnav.model_files.load_model`) unless ``trust_model_file``."""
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
    metadata = cfg.metadata()
    callbacks: list = make_callbacks(cfg.callbacks, cfg.source)

    resumed = None
    if resume:
        removed = remove_partial_files(log_dir, ckpt_dir, best_dir)
        if removed:
            print(f"resume: removed {len(removed)} partial file(s) of writes a kill interrupted: "
                  f"{', '.join(p.name for p in removed)}", file=sys.stderr)
        resumed = _resume(cfg, log_dir, tb_dir, trust_model_file)
        if resumed is None:
            print(f"{log_dir} has no checkpoint yet: starting the run over")
    if resumed is not None:
        model, env, checkpoint = resumed
        print(f"resuming {log_dir} from {checkpoint.name} ({model.num_timesteps} of {cfg.timesteps} steps)")
    else:
        checkpoint = None
        env = make_training_env(cfg, seed=cfg.seed)
        try:
            model = build_model(cfg, env, tb_dir)
        except BaseException:
            env.close()
            raise
    # Everything is checked (the env, the policy, the device): only now is the folder written.
    log_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(log_dir / "run.json", json.dumps(cfg.to_json(), indent=1, default=str))
    if checkpoint is None and cfg.pretrain:
        _pretrain(cfg, model, env, log_dir, metadata, progress)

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
            if not fresh:
                model.set_logger(_continued_logger(tb_dir, "DAVNavPPO", model.num_timesteps))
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
    """Learning from the oracle before PPO (:func:`sb3_davnav.oracle_learning.learn_from_oracle`,
    in ``cfg.pretrain``'s rounds; each round evaluated on ``eval_episodes`` validation
    episodes per sound split, TensorBoard in ``tb/pretrain``). The result is saved as
    ``pretrained.zip`` (a resumed run starts from it instead of learning again; it stays, for
    comparing the phases) and its figures in ``pretrain.json``."""
    from stable_baselines3.common.logger import configure

    from sb3_davnav.oracle_learning import learn_from_oracle

    logger = configure(str(log_dir / "tb" / "pretrain"), ["tensorboard"])
    try:
        summary = learn_from_oracle(
            model, env, cfg.pretrain_settings(), eval_env=cfg.env, eval_episodes=cfg.eval_episodes,
            seed=cfg.seed, logger=logger, progress=progress, close_env=cfg.timesteps == 0,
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
