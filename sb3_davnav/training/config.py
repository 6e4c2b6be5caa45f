"""What decides a training run: :class:`TrainConfig` (saved as a run's ``run.json``), and
the ways to make one: :func:`train_config` (a thesis agent trained by a recipe of
:mod:`sb3_davnav.training.recipes`, chosen by a :class:`TrainChoice`), :func:`train_config_from_zoo`
(an rl-zoo hyperparameter file) and :class:`QuickstartConfig` (the README's short
demonstration run).

The config flows one way. A :class:`TrainConfig` is frozen: it is parsed (rl-zoo's forms
included) and checked once, when it is made, so a run from Python gets the checks of the
command line, whose defaults and help are these classes' fields; a changed run is a new config
(:func:`dataclasses.replace`, checked again as it is made). :meth:`TrainConfig.resolve` turns it,
once per run, into a :class:`ResolvedConfig` (its classes, schedules and cloning settings), which
the env factory, the model builder and the cloning of :mod:`sb3_davnav.training.run` receive;
nothing downstream parses, checks or resolves it again.
"""

from __future__ import annotations

import os
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from sb3_davnav.common.errors import InputError, first_line
from sb3_davnav.common.threads import MAX_DUMMY_ENVS, max_processes
from sb3_davnav.common.validation import MAX_SEED, check_choice, check_device, check_int
from sb3_davnav.common.versions import __version__, environment
from sb3_davnav.datasets.episodes import EVAL_EPISODES
from sb3_davnav.envs.kinds import (
    MODEL_KINDS,
    PROFILE_MAP_SIZE,
    SCENE_FAMILIES,
    EnvConfig,
    env_config_for,
    primary_metric,
)
from sb3_davnav.formats.zoo import (
    SCHEDULED_KEYS,
    callback_specs,
    check_hyperparams,
    normalize_spec,
    parse_zoo_value,
    plain_policy_kwargs,
    read_zoo_entry,
    resolve_class,
    resolve_policy_kwargs,
    schedule,
    scheduled,
    wrapper_from_spec,
    wrapper_spec,
)
from sb3_davnav.training.recipes import CLONING_DEFAULTS, cloning_settings
from sb3_davnav.training.recipes import recipe as get_recipe
from sb3_davnav.world.sounds import CLASSIC_FOLD, check_fold

__all__ = [
    "QUICKSTART_DECISIONS",
    "QUICKSTART_EVAL_EPISODES",
    "QUICKSTART_TIMESTEPS",
    "THESIS_TIMESTEPS",
    "VEC_ENVS",
    "QuickstartConfig",
    "ResolvedConfig",
    "TrainChoice",
    "TrainConfig",
    "parsed_fields",
    "train_config",
    "train_config_from_zoo",
]

THESIS_TIMESTEPS = 7_500_000  # 10k updates x 150 steps x 5 processes
# PPO steps of the quickstart after it cloned the oracle: none by default (in the time a
# CPU affords, PPO lowered the cloned policy's success: docs/learning.md).
QUICKSTART_TIMESTEPS = 0
# The quickstart is the cpu recipe with 16,000 recorded decisions (not 20,000) and 5
# validation episodes per split every 4 epochs, so that it stays short on a 2-core CPU (its
# measured wall time: README, "What the quickstart shows"; earlier runs in docs/learning.md).
QUICKSTART_DECISIONS = 16_000
QUICKSTART_EVAL_EPISODES = 5
VEC_ENVS = ("subproc", "dummy")


def _help(text: str) -> dict:
    return {"help": text}


# ---------------------------------------------------------------------------- the config
@dataclass(frozen=True)
class TrainConfig:
    """Everything that decides a training run; saved as ``run.json`` in its folder.

    Every field is plain data, parsed once when the config is made (rl-zoo's text included):
    ``policy`` is a name of :mod:`sb3_davnav.policies` or a dotted path; ``policy_kwargs``
    a dict of literals, each class (at a ``*_class`` / ``*_fn`` key) as its dotted name (an
    rl-zoo string is parsed without eval, :func:`sb3_davnav.formats.zoo.parse_zoo_value`);
    ``hyperparams`` are DAVNavPPO arguments over the thesis defaults, with rl-zoo's
    ``lin_<x>`` schedules; ``callbacks`` ``[{dotted name: {kwargs}}]``, ``env_wrapper``
    ``{dotted name: {kwargs}}`` or None, ``normalize`` VecNormalize's kwargs or None. The
    fields are checked once, when the config is made; :meth:`resolve` turns the names into
    classes, from an allow-list unless trusted. The config is frozen: make a changed one with
    :func:`dataclasses.replace` (mutable field values are copied when they are parsed).
    """

    model: str
    label: str
    env: EnvConfig
    policy: str
    policy_kwargs: dict = field(default_factory=dict)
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
    env_wrapper: dict | None = None
    # VecNormalize's kwargs (rl-zoo's normalize entry: true, a mapping or a dict(...) string,
    # parsed): the envs are wrapped in VecNormalize, the action mask left out
    # (sb3_davnav.formats.zoo.normalize_kwargs); None: no VecNormalize.
    normalize: dict | None = None
    source: str = "command line"
    # Behaviour cloning of the oracle before PPO (a warm start; empty: none): keys of
    # CLONING_DEFAULTS. Needs envs made with oracle_actions=True.
    cloning: dict = field(default_factory=dict)
    recipe: str = "custom"
    # A model file whose policy the run starts from (e.g. another run's cloned.zip: PPO
    # fine-tuning of a cloned policy without cloning again); its cloning is then skipped.
    init_policy: str | None = None

    def __post_init__(self) -> None:
        for name, value in parsed_fields(self, self.source).items():
            object.__setattr__(self, name, value)  # the one write of a frozen config's fields
        self._check()

    def _check(self) -> None:
        """Check the run's numbers and choices; raise
        :class:`~sb3_davnav.common.errors.InputError` naming the field."""
        # With cloning the oracle first, PPO may be left out (timesteps 0).
        check_int("timesteps", self.timesteps, 0 if self.cloning else 1)
        check_int("seed", self.seed, 0, MAX_SEED)
        check_int("save_freq", self.save_freq, 1)
        check_int("eval_freq", self.eval_freq, 0)
        check_int("workers", self.workers, 0, max_processes())
        check_choice("vec_env", self.vec_env, VEC_ENVS)
        # One process per env with subproc: as many as the machine's cores and open files allow.
        check_int("n_envs", self.n_envs, 1, max_processes() if self.vec_env == "subproc" else MAX_DUMMY_ENVS)
        check_int("eval_episodes", self.eval_episodes, 0, EVAL_EPISODES["val"])
        if self.eval_freq and not self.eval_episodes:
            raise InputError(f"eval_episodes=0 with eval_freq={self.eval_freq}: the evaluations during training need "
                             "eval_episodes >= 1 (eval_freq 0 turns them off)")
        check_int("final_episodes", self.final_episodes, 0, EVAL_EPISODES["test"])
        check_device("device", self.device)
        self.cloning_settings()
        if self.init_policy is not None and (not isinstance(self.init_policy, str) or not self.init_policy):
            raise InputError(f"init_policy must be the path of a model file, got {self.init_policy!r}")
        if self.init_policy and not self.timesteps:
            raise InputError(f"timesteps=0 with init_policy={self.init_policy!r}: a run that starts from a policy "
                             "trains it with PPO, give it timesteps >= 1")
        if not isinstance(self.policy, str) or not self.policy:
            raise InputError(f"policy must be a policy name or a dotted class name, got {self.policy!r}")
        if not isinstance(self.hyperparams, dict):
            raise InputError(f"hyperparams must be a mapping, got {type(self.hyperparams).__name__}")
        check_hyperparams(self.hyperparams, self.source)
        for key in SCHEDULED_KEYS:
            if key in self.hyperparams:
                schedule(self.hyperparams[key], key)

    def resolve(self, trust: bool = False, where: str | None = None) -> ResolvedConfig:
        """The run as its code needs it, resolved once: the classes the config names (policy,
        policy_kwargs classes, callbacks, env wrapper) from the allow-list of
        :func:`sb3_davnav.formats.zoo.resolve_class` (anything else refused naming
        --trust-model-file) unless ``trust``, the hyperparameters with their schedules made,
        and the cloning's settings. Nothing is called."""
        where = where or self.source
        policy: Any = self.policy
        if "." in policy:
            policy = resolve_class(policy, "policy", where, trust)
        else:
            from sb3_davnav.algorithms import DAVNavPPO

            check_choice("policy", policy, DAVNavPPO.policy_aliases)
        callbacks = []
        for spec in self.callbacks:
            ((name, kwargs),) = spec.items()
            callbacks.append((resolve_class(name, "callback", where, trust), dict(kwargs)))
        wrapper, wrapper_kwargs = wrapper_from_spec(self.env_wrapper, where, trust)
        return ResolvedConfig(
            self, trust, policy, resolve_policy_kwargs(self.policy_kwargs, where, trust), callbacks, wrapper,
            wrapper_kwargs, scheduled(self.hyperparams), self.cloning_settings(),
        )

    def cloning_settings(self) -> dict:
        """``cloning`` over :data:`CLONING_DEFAULTS`, checked (empty when there is none)."""
        if not self.cloning:
            return {}
        try:
            settings = cloning_settings(self.cloning)
        except ValueError as error:
            raise InputError(f"cloning: {error}") from None
        if not self.env.kwargs.get("oracle_actions"):
            raise InputError("cloning needs the env kwarg oracle_actions=True (the oracle's action in info)")
        return settings

    def check_env(self) -> None:
        """Build one env of the run now, so that a bad env kwarg is reported (naming the
        config's source) before any worker process starts."""
        try:
            self.env.make().close()
        except (ValueError, TypeError) as error:
            raise InputError(f"{self.source}: env_kwargs: {first_line(error)}") from None

    def to_json(self) -> dict:
        """The config as ``run.json`` holds it, with what it does not decide but the figures
        depend on: the sounds' fold and classes and the :func:`~sb3_davnav.common.versions.environment`
        (read back, both are left out: they are no field)."""
        data = asdict(self)
        data["env"] = self.env.to_json()
        data["sounds"] = self.env.sound_classes()
        data["environment"] = environment()
        return data

    @classmethod
    def from_json(cls, data: dict, trust: bool = False, where: str | None = None) -> TrainConfig:
        """The config of a ``run.json`` (``where`` names it in errors); keys that are no
        field are ignored. Its env id must be a registered one; with ``trust`` an rl-zoo
        policy_kwargs string the restricted parser refuses is evaluated."""
        if not isinstance(data, dict):
            raise InputError(f"{where or 'run.json'} must hold a JSON object, got {type(data).__name__}")
        given = {f.name: data[f.name] for f in fields(cls) if f.name in data}
        missing = [f.name for f in fields(cls) if f.name not in given and f.default is MISSING
                   and f.default_factory is MISSING]
        if missing:
            raise InputError(f"{where or 'run.json'} has no {missing[0]!r}")
        given["env"] = EnvConfig.from_json(given["env"], trust)
        # Trust reaches the parsing here only (a policy_kwargs or normalize string the
        # restricted parser refuses); the config then parses the plain data it is given.
        where = where or given.get("source", cls.source)
        if isinstance(given.get("policy_kwargs"), str):
            given["policy_kwargs"] = parse_zoo_value(given["policy_kwargs"], where, "policy_kwargs", trust)
        given["normalize"] = normalize_spec(given.get("normalize"), where, trust)
        return cls(**given)

    @property
    def primary(self) -> str:
        """The table's main metric: DSPL on the dynamic task, SPL on the static one."""
        return primary_metric(self.env.task)

    def metadata(self) -> dict:
        """What a saved model carries: its env, kind, label and profile."""
        return {
            **self.env.to_json(),
            "model": self.model,
            "label": self.label,
            "profile": self.profile,
            "algo": "DAVNavPPO",
            "sb3_davnav_version": __version__,
            "sounds": self.env.sound_classes(),
            "environment": environment(),
        }


def parsed_fields(cfg: TrainConfig, where: str) -> dict[str, Any]:
    """rl-zoo's forms of a config's fields (a policy_kwargs or normalize string, a callback
    or wrapper given as a bare name, classes as objects) as the plain data the config keeps,
    copied so that the caller's dicts and the config's are not one."""
    if isinstance(cfg.policy_kwargs, str):
        policy_kwargs = parse_zoo_value(cfg.policy_kwargs, where, "policy_kwargs")
    else:
        policy_kwargs = plain_policy_kwargs(cfg.policy_kwargs, where)
    return {
        "policy_kwargs": policy_kwargs,
        "callbacks": callback_specs(cfg.callbacks, where),
        "env_wrapper": wrapper_spec(cfg.env_wrapper, where),
        "normalize": normalize_spec(cfg.normalize, where),
        "hyperparams": dict(cfg.hyperparams) if isinstance(cfg.hyperparams, dict) else cfg.hyperparams,
        "cloning": dict(cfg.cloning) if isinstance(cfg.cloning, dict) else cfg.cloning,
    }


@dataclass(frozen=True)
class ResolvedConfig:
    """A run resolved once (:meth:`TrainConfig.resolve`), what the env factory, the model
    builder and the cloning receive: the config itself and ``trust`` (whether classes outside
    the allow-list were admitted); the policy (a class, or a name of DAVNavPPO's policy aliases), the policy
    kwargs with their classes, the callbacks as (class, kwargs), the env wrapper and its
    kwargs (None: none); the hyperparameters with rl-zoo's ``lin_<x>`` made schedules; the
    cloning's settings over :data:`CLONING_DEFAULTS` (empty: no cloning)."""

    config: TrainConfig
    trust: bool
    policy: Any
    policy_kwargs: dict
    callbacks: list
    wrapper_class: Any
    wrapper_kwargs: dict | None
    hyperparams: dict
    cloning: dict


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
        metadata=_help("decisions per training episode before truncation (default: none; the env stops at 500 "
                       "primitive steps); the test evaluation is always the full task"),
    )
    recipe: str = field(
        default="cpu",
        metadata=_help("how to train: cpu (learns in minutes on a CPU) or thesis (the thesis's settings exactly)"),
    )
    sounds: str | None = field(
        default=None,
        metadata=_help("a folder of your own wav files: train on its heard split (evaluation takes its unheard "
                       "one); default: the procedural bank"),
    )
    sound_fold: str | None = field(
        default=None,
        metadata=_help("the sound-class fold of the heard / val / unheard splits: 0-4 (each class unheard in one "
                       "fold; docs/guide/folds.md) or classic (the default: the split of seed 0)"),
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
    sounds: str | None = TrainChoice.sounds,
    sound_fold: int | str | None = TrainChoice.sound_fold,
    **settings: Any,
) -> TrainConfig:
    """The run of a thesis agent (``davnav``, ``avwan``, ``avnav``) trained by ``recipe``
    (:mod:`sb3_davnav.training.recipes`: ``cpu`` by default, ``thesis`` for the thesis's settings);
    ``map_size`` defaults to the profile's (200 full, 64 small); ``settings`` are further
    :class:`TrainConfig` fields (timesteps, n_envs, seed, ``cloning``...), over the
    recipe's (``cloning={}``: no cloning the oracle); ``sounds``: a folder of wav
    files to use instead of the procedural bank; ``sound_fold``: the sound-class fold (0-4,
    ``"classic"`` or None: the split of seed 0), kept in the env kwargs where it is a fold."""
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
        **({"sounds": str(sounds)} if sounds else {}),
        **({"sound_fold": fold} if (fold := check_fold(sound_fold)) != CLASSIC_FOLD else {}),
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
    settings.setdefault("cloning", dict(how.cloning))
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


def train_config_from_zoo(
    path: str | os.PathLike, task: str | None = None, trust: bool = False, **settings: Any
) -> TrainConfig:
    """The run an rl-zoo hyperparameter file describes (``settings`` override its
    ``n_timesteps`` as ``timesteps`` and ``n_envs``, and set the other run fields), parsed
    into plain data once; ``trust`` admits classes outside the allow-list
    (:func:`sb3_davnav.formats.zoo.read_zoo_entry`)."""
    entry = read_zoo_entry(path, task, trust)
    profile = entry.policy_kwargs.get("profile", "full")
    name = _policy_name(entry.policy)
    model = next((k.name for k in MODEL_KINDS.values() if k.policy == name), name)
    # A row is labelled by what it is: an extractor of one's own by its class name.
    extractor = entry.policy_kwargs.get("features_extractor_class")
    own = isinstance(extractor, str) and not extractor.startswith("sb3_davnav.")
    labelled = str(extractor).rpartition(".")[2] if own else model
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
        label=_label(labelled, profile, bool(entry.env_kwargs.get("complex_scenarios"))),
        env=EnvConfig(entry.env_id, entry.env_kwargs, entry.max_episode_steps),
        policy=entry.policy,
        policy_kwargs=entry.policy_kwargs,
        hyperparams=entry.hyperparams,
        profile=str(profile),
        callbacks=entry.callbacks,
        env_wrapper=entry.env_wrapper,
        normalize=entry.normalize,
        cloning=entry.cloning,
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
        default=QUICKSTART_DECISIONS, metadata=_help("decisions recorded for cloning the oracle")
    )
    epochs: int = field(default=CLONING_DEFAULTS["epochs"], metadata=_help("epochs of cloning the oracle"))
    timesteps: int = field(
        default=QUICKSTART_TIMESTEPS,
        metadata=_help("PPO steps after cloning the oracle; 0: none"),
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
        cloning = {**how.cloning, "decisions": self.decisions, "epochs": self.epochs}
        return train_config(
            "davnav",
            "dynamic",
            "replica_like",
            profile="small",
            recipe=how.name,
            cloning=cloning,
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


