"""The learning benchmark's plan: reading and checking a plan file (``learning.yml`` beside
this module by default) into its runs, and the training config of each (run, seed)."""

from __future__ import annotations

import dataclasses
import shlex
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from sb3_davnav.common.errors import InputError, first_line
from sb3_davnav.common.validation import check_choice, check_int
from sb3_davnav.envs.kinds import (
    MODEL_KINDS,
    SCENE_FAMILIES,
    SCENE_SPLITS,
    TASKS,
    TRAINING_ONLY_KEYS,
    EnvConfig,
    env_config_for,
)
from sb3_davnav.training.config import TrainConfig, train_config
from sb3_davnav.world.sounds import CLASSIC_FOLD, SOUND_FOLDS, check_fold, fold_name

__all__ = ["DEFAULT_PLAN", "DEFAULT_SUMMARIES", "LearningPlan", "RunPlan", "default_paths", "load_plan", "run_config"]

DEFAULT_PLAN = Path(__file__).with_name("learning.yml")
DEFAULT_SUMMARIES = "docs/results/runs"
_RUN_KEYS = ("model", "task", "complex", "audio_ablation", "timesteps", "cloning", "eval_episodes", "seeds",
             "scenes", "policy_kwargs", "label", "hyperparams", "start_from", "env_kwargs", "against", "fold",
             "folds", "exploratory", "policy")
_PLAN_KEYS = ("scenes", "profile", "recipe", "seeds", "final_episodes", "eval_episodes", "baselines", "runs",
              "split")


@dataclass(frozen=True)
class RunPlan:
    """One run of the benchmark: a model on a task, its PPO steps and its cloning budget."""

    name: str
    model: str
    task: str
    complex: bool = False
    audio_ablation: bool = False
    timesteps: int = 0
    cloning: dict = field(default_factory=dict)
    seeds: tuple[int, ...] = (0,)
    eval_episodes: int | None = None  # validation episodes of the learning curve; None: the plan's
    scenes: str = "replica_like"
    policy_kwargs: dict = field(default_factory=dict)  # over the recipe's (features_extractor_kwargs merged)
    label: str = ""  # the row's name in the tables; "": the model's label (own classes: the class's name)
    # A policy class by dotted path (one's own: bench learning --trust-model-file); "": the model's.
    policy: str = ""
    hyperparams: dict = field(default_factory=dict)  # DAVNavPPO arguments over the recipe's
    # A run of the plan whose cloned policy (its cloned.zip, same seed) this run starts from,
    # instead of cloning again: PPO fine-tuning of that very policy, beside it in the tables.
    start_from: str | None = None
    # Training-only env kwargs (the reward's terms...: TRAINING_ONLY_KEYS), over the recipe's;
    # the evaluation never sees them.
    env_kwargs: dict = field(default_factory=dict)
    # A run of the plan this one is judged against, paired on the same seeds and episodes
    # (DAgger against plain cloning...); a run with start_from is judged against its start.
    against: str | None = None
    # The sound-class fold it trains and is tested on (sb3_davnav.world.sounds; "classic": the
    # split of seed 0); a plan entry with ``folds: [...]`` is one run per fold, each named
    # ``<entry>-fold<k>`` with the entry's name as its ``group``.
    fold: int | str = CLASSIC_FOLD
    group: str = ""
    # Chosen after its test figures were seen: its rows say so ("[exploratory]").
    exploratory: bool = False

    @property
    def baseline_run(self) -> str | None:
        """The run it is paired with in the report: ``against``, else ``start_from``."""
        return self.against or self.start_from

    @property
    def scenario(self) -> str:
        return "complex" if self.complex else "clean"


@dataclass(frozen=True)
class LearningPlan:
    """The whole benchmark: shared settings and the runs, in the file's order."""

    runs: dict[str, RunPlan]
    scenes: str = "replica_like"
    profile: str = "small"
    recipe: str = "cpu"
    final_episodes: int = 100
    eval_episodes: int = 20
    baselines: tuple[str, ...] = ("random", "oracle")
    source: str = str(DEFAULT_PLAN)
    split: str = "test"  # the scenes and sounds of the final evaluation: test, or val (choosing a recipe)

    def expand(self, names: Sequence[str] | None) -> list[str]:
        """The runs ``names`` stand for (all by default): a run's own name, or a fold entry's
        (``<model>-<task>-folds``), which stands for its runs of every fold; an unknown name is
        an InputError naming the runs and entries."""
        if not names:
            return list(self.runs)
        groups: dict[str, list[str]] = {}
        for run in self.runs.values():
            if run.group:
                groups.setdefault(run.group, []).append(run.name)
        out: list[str] = []
        for name in names:
            if name in self.runs:
                out.append(name)
            elif name in groups:
                out += groups[name]
            else:
                check_choice("run", name, [*self.runs, *groups])
        return list(dict.fromkeys(out))


def load_plan(path: str | Path = DEFAULT_PLAN) -> LearningPlan:
    """The plan of a YAML file (see ``learning.yml``); raises InputError naming the key."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
        raise InputError(f"learning plan {path} cannot be read ({first_line(error)})") from None
    if not isinstance(data, dict) or not isinstance(data.get("runs"), dict) or not data["runs"]:
        raise InputError(f"learning plan {path} needs a mapping 'runs' of run names to runs")
    unknown = sorted(set(data) - set(_PLAN_KEYS))
    if unknown:
        raise InputError(f"learning plan {path}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(_PLAN_KEYS)}")
    seeds = tuple(check_int("seeds", s, 0) for s in data.get("seeds", [0]))
    runs: dict[str, RunPlan] = {}
    for name, spec in data["runs"].items():
        for run in _runs_of(path, str(name), spec, data, seeds):
            runs[run.name] = run
    for run in runs.values():
        _check_links(path, run, runs)
    return LearningPlan(
        runs=runs,
        scenes=str(data.get("scenes", "replica_like")),
        profile=str(data.get("profile", "small")),
        recipe=str(data.get("recipe", "cpu")),
        final_episodes=check_int("final_episodes", data.get("final_episodes", 100), 1, 500),
        eval_episodes=check_int("eval_episodes", data.get("eval_episodes", 20), 0, 500),
        baselines=tuple(data.get("baselines", ("random", "oracle"))),
        source=str(path),
        split=check_choice("split", data.get("split", "test"), SCENE_SPLITS),
    )


def _runs_of(path: Path, name: str, spec: object, data: dict, seeds: tuple[int, ...]) -> list[RunPlan]:
    """The runs of the plan entry ``name``: itself, or with ``folds`` one run per fold
    (``<name>-fold<k>``; its ``against`` and ``start_from`` name the same fold's run of a
    fold entry)."""
    run = _run_of(path, name, spec, data, seeds)
    assert isinstance(spec, dict)  # _run_of checked it
    folds = spec.get("folds")
    if folds is None:
        return [run]
    if "fold" in spec:
        raise InputError(f"learning plan {path}: run {name!r} has both fold and folds; give one")
    if not isinstance(folds, list) or not folds:
        raise InputError(f"learning plan {path}: run {name!r} folds must be a list of sound folds "
                         f"(0-{SOUND_FOLDS - 1}), got {folds!r}")
    checked = [check_fold(f, f"run {name} folds") for f in folds]
    if CLASSIC_FOLD in checked or len(set(checked)) != len(checked):
        raise InputError(f"learning plan {path}: run {name!r} folds must be distinct folds "
                         f"0-{SOUND_FOLDS - 1}, got {folds!r}")
    entries = data["runs"]

    def linked(other: str | None, fold: int | str) -> str | None:  # a run over folds links fold by fold
        over_folds = other is not None and isinstance(entries.get(other), dict) and "folds" in entries[other]
        return f"{other}-{fold_name(fold)}" if over_folds else other

    return [
        replace(run, name=f"{name}-{fold_name(fold)}", fold=fold, group=name,
                against=linked(run.against, fold), start_from=linked(run.start_from, fold))
        for fold in checked
    ]


def _run_of(path: Path, name: str, spec: object, data: dict, seeds: tuple[int, ...]) -> RunPlan:
    """The run ``name`` of the plan file ``path`` (``data``: the whole file, for its defaults)."""
    if not isinstance(spec, dict):
        raise InputError(f"learning plan {path}: run {name!r} must be a mapping")
    bad = sorted(set(spec) - set(_RUN_KEYS))
    if bad:
        raise InputError(f"learning plan {path}: run {name!r} has unknown key(s) {', '.join(bad)}; "
                         f"allowed: {', '.join(_RUN_KEYS)}")
    return RunPlan(
        name=name,
        model=check_choice(f"run {name} model", spec.get("model", "davnav"), MODEL_KINDS),
        task=check_choice(f"run {name} task", spec.get("task", "dynamic"), TASKS),
        complex=bool(spec.get("complex", False)),
        audio_ablation=bool(spec.get("audio_ablation", False)),
        timesteps=check_int(f"run {name} timesteps", spec.get("timesteps", 0), 0),
        cloning=dict(spec.get("cloning") or {}),
        seeds=tuple(check_int("seeds", s, 0) for s in spec.get("seeds", seeds)),
        eval_episodes=(None if spec.get("eval_episodes") is None
                       else check_int(f"run {name} eval_episodes", spec["eval_episodes"], 0, 500)),
        scenes=str(check_choice(f"run {name} scenes", spec.get("scenes", data.get("scenes", "replica_like")),
                                SCENE_FAMILIES)),
        policy_kwargs=dict(spec.get("policy_kwargs") or {}),
        label=str(spec.get("label") or ""),
        policy=str(spec.get("policy") or ""),
        hyperparams=dict(spec.get("hyperparams") or {}),
        start_from=None if spec.get("start_from") is None else str(spec["start_from"]),
        env_kwargs=_training_env_kwargs(path, name, spec.get("env_kwargs")),
        against=None if spec.get("against") is None else str(spec["against"]),
        fold=check_fold(spec.get("fold"), f"run {name} fold"),
        exploratory=bool(spec.get("exploratory", False)),
    )


def _check_links(path: Path, run: RunPlan, runs: dict[str, RunPlan]) -> None:
    """``against`` and ``start_from`` name another run of the plan that shares the episodes."""
    if run.against is not None:
        other = runs.get(run.against)
        if other is None or run.against == run.name:
            raise InputError(f"learning plan {path}: run {run.name!r} against={run.against!r} must name another "
                             f"run of the plan; runs: {', '.join(runs)}")
        if (other.task, other.scenes, other.complex, other.fold) != (run.task, run.scenes, run.complex, run.fold):
            raise InputError(f"learning plan {path}: run {run.name!r} is judged against {run.against!r}, which "
                             "plays another task, scene family, audio or sound fold: they share no episodes")
    if run.start_from is not None:
        source = runs.get(run.start_from)
        if source is None or source.start_from is not None or run.start_from == run.name:
            raise InputError(f"learning plan {path}: run {run.name!r} start_from={run.start_from!r} must name "
                             f"another run of the plan that clones the oracle itself; runs: {', '.join(runs)}")
        if (source.model, source.task, source.scenes, source.complex, source.fold) != (
                run.model, run.task, run.scenes, run.complex, run.fold):
            raise InputError(f"learning plan {path}: run {run.name!r} starts from {run.start_from!r}, which "
                             "trains another model, task, scene family, audio or sound fold")
        if not run.timesteps:
            raise InputError(f"learning plan {path}: run {run.name!r} starts from {run.start_from!r} with "
                             "timesteps 0: it would only repeat that run; give it PPO steps")


def _training_env_kwargs(path: Path, name: str, value: object) -> dict:
    """A run's ``env_kwargs``: training-only ones only, so that no run changes the task it is
    evaluated on."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise InputError(f"learning plan {path}: run {name!r} env_kwargs must be a mapping, got {value!r}")
    other = sorted(set(value) - set(TRAINING_ONLY_KEYS))
    if other:
        raise InputError(f"learning plan {path}: run {name!r} env_kwargs {', '.join(other)} would change the task; "
                         f"allowed (training only): {', '.join(TRAINING_ONLY_KEYS)}")
    return dict(value)


def run_config(plan: LearningPlan, run: RunPlan, seed: int) -> TrainConfig:
    """The training run of ``run`` with ``seed``."""
    cfg = train_config(
        run.model,
        run.task,
        run.scenes,
        complex_scenarios=run.complex,
        profile=plan.profile,
        recipe=plan.recipe,
        timesteps=run.timesteps,
        seed=seed,
        eval_freq=0,  # no evaluations during PPO: the final evaluation is the benchmark's
        # Validation episodes of the learning curve while cloning the oracle.
        eval_episodes=plan.eval_episodes if run.eval_episodes is None else run.eval_episodes,
        save_freq=max(1, run.timesteps // 10) if run.timesteps else 25_000,
        # On validation the benchmark evaluates the model itself (run_training's table is the test set's).
        final_episodes=plan.final_episodes if plan.split == "test" else 0,
        sound_fold=run.fold,
    )
    # The plan's changes make a new config, checked as it is made.
    env = EnvConfig(cfg.env.env_id, {**cfg.env.kwargs, **run.env_kwargs}, cfg.env.max_episode_steps)
    policy_kwargs = dict(cfg.policy_kwargs)
    extra = dict(run.policy_kwargs)
    own = str(extra.get("features_extractor_class") or run.policy)  # a class of the user's own
    # The recipe's extractor options are its extractors'; a run's own extractor gets only its own.
    recipe_extractor = {} if extra.get("features_extractor_class") else policy_kwargs.get("features_extractor_kwargs")
    extractor = {**(recipe_extractor or {}), **(extra.pop("features_extractor_kwargs", None) or {})}
    policy_kwargs.pop("features_extractor_kwargs", None)
    policy_kwargs.update(extra)
    label = run.label or (own.rpartition(".")[2] if own else cfg.label)
    if run.audio_ablation:
        extractor["audio_ablation"] = True
        label = run.label or label.replace(")", ", no audio)", 1)
    if extractor:
        policy_kwargs["features_extractor_kwargs"] = extractor
    return dataclasses.replace(
        cfg, env=env, policy_kwargs=policy_kwargs, label=label, policy=run.policy or cfg.policy,
        cloning={**cfg.cloning, **run.cloning}, hyperparams={**cfg.hyperparams, **run.hyperparams},
        source=f"learning plan {plan.source}, run {run.name}",
    )


def run_folder(log_root: Path, run: RunPlan, seed: int) -> Path:
    return log_root / f"{run.name}-seed{seed}"


def bench_file(log_dir: Path) -> Path:
    return log_dir / "bench.json"


def command_of(plan: LearningPlan, name: str) -> str:
    config = "" if Path(plan.source) == DEFAULT_PLAN else f" --config {shlex.quote(plan.source)}"
    return f"sb3-davnav bench learning{config} --runs {shlex.quote(name)}"


def table_key(run: RunPlan) -> tuple[str, str, str, int | str]:
    """The episodes a run plays: its scene family, task, audio and sound fold (one table of
    baselines each)."""
    return run.scenes, run.task, run.scenario, run.fold


def baseline_name(plan: LearningPlan, scenes: str, task: str, scenario: str, fold: int | str = CLASSIC_FOLD) -> str:
    # replica_like's test baselines keep the folder name they had before scene families and splits.
    name = f"baselines-{task}-{scenario}" if scenes == "replica_like" else f"baselines-{scenes}-{task}-{scenario}"
    name = name if fold == CLASSIC_FOLD else f"{name}-{fold_name(fold)}"
    return name if plan.split == "test" else f"{name}-{plan.split}"


def baseline_env(scenes: str, task: str, scenario: str, fold: int | str = CLASSIC_FOLD) -> EnvConfig:
    config = env_config_for("davnav", task=task, scenes=scenes, complex_scenarios=scenario == "complex", map_size=64)
    if fold != CLASSIC_FOLD:
        config.kwargs["sound_fold"] = fold
    return config


def default_paths(plan: LearningPlan) -> tuple[Path, Path]:
    """Where a plan's summaries and report go by default: docs/results/runs and docs/results.md
    for the benchmark (test episodes); beside the plan file for one on validation episodes, so
    that choosing a recipe never overwrites the benchmark's report."""
    if plan.split == "test":
        return Path(DEFAULT_SUMMARIES), Path("docs/results.md")
    source = Path(plan.source)
    return source.with_name(f"{source.stem}-runs"), source.with_suffix(".md")

