"""The learning benchmark: how well, and how fast, the three models learn the task on a CPU.

    sb3-davnav bench learning                        # every run of the plan, then the report
    sb3-davnav bench learning --runs davnav-dynamic  # one run (resumes it if it was cut off)
    sb3-davnav bench learning --report-only          # the report from the kept summaries

The plan (budgets, seeds, models, tasks, scene families; ``sb3_davnav/benchmarks/learning.yml``
by default, ``--config`` for another) lists runs; each (run, seed) trains one model with its
recipe in its own folder under ``--log-root`` (``runs/learning/<run>-seed<k>``) and evaluates
it on the fixed test episodes (``split: val`` in the plan: the validation episodes, for
choosing a recipe; see docs/learning.md) with heard and unheard sounds. A run that was cut
off resumes from its newest checkpoint when the command is given again; a finished one is
not run twice. The random and oracle baselines are evaluated once per table, in the DAV-Nav
env.

At its end each (run, seed) copies its small summary (``bench.json``, ``cloning.json``, the
per-episode results, the PPO curve; no model) to ``--summaries``
(``docs/results/runs/<run>/seed<k>/`` by default), which is kept in the repository: the report
is written from there alone, so ``--report-only`` regenerates it on a fresh clone.

The report (``--output``, ``docs/results.md`` by default) holds the tables in the layout of
the thesis's (SPL, SR, SNA on the static task; DSPL, SR, DSNA on the dynamic one; heard and
unheard), one row per model (the mean over its seeds, with the 95 % interval over seeds and
episodes), the audio-ablated DAV-Nav and the baselines beside them; a table of the runs (each
seed's figures, behaviour-cloning decisions, PPO steps, wall time, steps per second, the
command); the thesis's tables for each scene family; what the benchmark says (does DAV-Nav
beat AV-WaN and AV-Nav on unheard sounds, is the heard/unheard gap the thesis's), from the
intervals; the unheard sounds class by class (which classes each model misses, and each
model's static SR with the dynamic test set's class shares, the two sets drawing the classes
in different shares); what improving on the cloned agent bought (each fine-tuned or DAgger
run paired with the run it is judged against); and the learning curves as PNG beside it
(``results/``).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import shlex
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sb3_davnav.common.errors import InputError, first_line
from sb3_davnav.common.files import write_text_atomic
from sb3_davnav.common.statistics import (
    CONFIDENCE,
    difference_interval,
    format_interval,
    metric_interval,
    paired_difference_interval,
    seed_bootstrap_means,
)
from sb3_davnav.common.threads import set_threads, worker_count
from sb3_davnav.common.validation import check_choice, check_int
from sb3_davnav.envs.kinds import (
    MODEL_KINDS,
    SCENE_FAMILIES,
    SOUNDS,
    TASKS,
    TRAINING_ONLY_KEYS,
    Condition,
    EnvConfig,
    env_config_for,
    primary_metric,
)
from sb3_davnav.evaluation.evaluate import (
    CSV_COLUMNS,
    AgentSpec,
    EvaluationResult,
    evaluate,
    markdown_tables,
    write_results,
)
from sb3_davnav.training.config import TrainConfig, train_config
from sb3_davnav.training.run import CLONED, env_processes, run_training

__all__ = ["RunPlan", "LearningPlan", "load_plan", "run_plan", "write_report", "main", "DEFAULT_PLAN"]

DEFAULT_PLAN = Path(__file__).with_name("learning.yml")
DEFAULT_SUMMARIES = "docs/results/runs"
_RUN_KEYS = ("model", "task", "complex", "audio_ablation", "timesteps", "cloning", "eval_episodes", "seeds",
             "scenes", "policy_kwargs", "label", "hyperparams", "start_from", "env_kwargs", "against")
_PLAN_KEYS = ("scenes", "profile", "recipe", "seeds", "final_episodes", "eval_episodes", "baselines", "runs",
              "split")
_SPLITS = ("test", "val")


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
    label: str = ""  # the row's name in the tables; "": the model's label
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
    runs = {}
    for name, spec in data["runs"].items():
        if not isinstance(spec, dict):
            raise InputError(f"learning plan {path}: run {name!r} must be a mapping")
        bad = sorted(set(spec) - set(_RUN_KEYS))
        if bad:
            raise InputError(f"learning plan {path}: run {name!r} has unknown key(s) {', '.join(bad)}; "
                             f"allowed: {', '.join(_RUN_KEYS)}")
        runs[str(name)] = RunPlan(
            name=str(name),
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
            hyperparams=dict(spec.get("hyperparams") or {}),
            start_from=None if spec.get("start_from") is None else str(spec["start_from"]),
            env_kwargs=_training_env_kwargs(path, str(name), spec.get("env_kwargs")),
            against=None if spec.get("against") is None else str(spec["against"]),
        )
    for run in runs.values():
        if run.against is not None:
            other = runs.get(run.against)
            if other is None or run.against == run.name:
                raise InputError(f"learning plan {path}: run {run.name!r} against={run.against!r} must name another "
                                 f"run of the plan; runs: {', '.join(runs)}")
            if (other.task, other.scenes, other.complex) != (run.task, run.scenes, run.complex):
                raise InputError(f"learning plan {path}: run {run.name!r} is judged against {run.against!r}, which "
                                 "plays another task, scene family or audio: they share no episodes")
        if run.start_from is not None:
            source = runs.get(run.start_from)
            if source is None or source.start_from is not None or run.start_from == run.name:
                raise InputError(f"learning plan {path}: run {run.name!r} start_from={run.start_from!r} must name "
                                 f"another run of the plan that clones the oracle itself; runs: {', '.join(runs)}")
            if (source.model, source.task, source.scenes, source.complex) != (run.model, run.task, run.scenes,
                                                                               run.complex):
                raise InputError(f"learning plan {path}: run {run.name!r} starts from {run.start_from!r}, which "
                                 "trains another model, task, scene family or audio")
            if not run.timesteps:
                raise InputError(f"learning plan {path}: run {run.name!r} starts from {run.start_from!r} with "
                                 "timesteps 0: it would only repeat that run; give it PPO steps")
    return LearningPlan(
        runs=runs,
        scenes=str(data.get("scenes", "replica_like")),
        profile=str(data.get("profile", "small")),
        recipe=str(data.get("recipe", "cpu")),
        final_episodes=check_int("final_episodes", data.get("final_episodes", 100), 1, 500),
        eval_episodes=check_int("eval_episodes", data.get("eval_episodes", 20), 0, 500),
        baselines=tuple(data.get("baselines", ("random", "oracle"))),
        source=str(path),
        split=check_choice("split", data.get("split", "test"), _SPLITS),
    )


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
    )
    if run.cloning:
        cfg.cloning.update(run.cloning)
    if run.hyperparams:
        cfg.hyperparams.update(run.hyperparams)
    if run.env_kwargs:
        cfg.env = EnvConfig(cfg.env.env_id, {**cfg.env.kwargs, **run.env_kwargs}, cfg.env.max_episode_steps)
    if run.policy_kwargs:
        extra = dict(run.policy_kwargs)
        extractor = {**(cfg.policy_kwargs.get("features_extractor_kwargs") or {}),
                     **(extra.pop("features_extractor_kwargs", None) or {})}
        cfg.policy_kwargs.update(extra)
        if extractor:
            cfg.policy_kwargs["features_extractor_kwargs"] = extractor
    if run.audio_ablation:
        extractor = dict(cfg.policy_kwargs.get("features_extractor_kwargs") or {})
        cfg.policy_kwargs["features_extractor_kwargs"] = {**extractor, "audio_ablation": True}
        cfg.label = cfg.label.replace(")", ", no audio)", 1)
    if run.label:
        cfg.label = run.label
    cfg.source = f"learning plan {plan.source}, run {run.name}"
    cfg.check()
    return cfg


def _log_dir(log_root: Path, run: RunPlan, seed: int) -> Path:
    return log_root / f"{run.name}-seed{seed}"


def _bench_file(log_dir: Path) -> Path:
    return log_dir / "bench.json"


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def run_plan(
    plan: LearningPlan,
    names: Sequence[str] | None = None,
    log_root: str | Path = "runs/learning",
    progress: bool = True,
    summaries: str | Path | None = DEFAULT_SUMMARIES,
    seeds: Sequence[int] | None = None,
) -> None:
    """Train and evaluate the runs ``names`` (all by default) that are not finished yet,
    resuming the ones that were cut off, then evaluate the baselines of their tables; each
    finished (run, seed) and baseline is copied, small, to ``summaries`` (None: not).
    ``seeds``: only these of each run's seeds (to spread one run's seeds over processes or
    machines); a seed no run asked for has none of its seeds."""
    log_root = Path(log_root)
    names = list(names or plan.runs)
    for name in names:
        check_choice("run", name, plan.runs)
    if seeds is not None:
        wanted = {check_int("seeds", seed, 0) for seed in seeds}
        missing = sorted(wanted - {seed for name in names for seed in plan.runs[name].seeds})
        if missing:
            raise InputError(f"--seeds {' '.join(map(str, missing))}: no run of {', '.join(names)} has "
                             f"{'that seed' if len(missing) == 1 else 'those seeds'}")
    for name in names:
        run = plan.runs[name]
        for seed in run.seeds:
            if seeds is None or seed in wanted:
                _run_one(plan, run, seed, log_root, progress, summaries)
    for scenes, task, scenario in sorted({_table_key(plan.runs[n]) for n in names}):
        folder = _baselines(plan, scenes, task, scenario, log_root, progress)
        if folder is not None and summaries is not None:
            target = Path(summaries) / _baseline_name(plan, scenes, task, scenario)
            target.mkdir(parents=True, exist_ok=True)
            _copy_json(folder / "episodes.json", target / "episodes.json")


def _run_one(plan: LearningPlan, run: RunPlan, seed: int, log_root: Path, progress: bool,
             summaries: str | Path | None) -> None:
    """Train and evaluate one (run, seed) unless it is finished (resuming it if it was cut
    off); a run that starts from another's cloned policy has that one done first."""
    log_dir = _log_dir(log_root, run, seed)
    bench = _read_json(_bench_file(log_dir)) or {"segments": []}
    if bench.get("finished"):
        print(f"{log_dir}: finished already ({bench['seconds'] / 60:.1f} min)")
        if summaries is not None:
            keep_summary(log_dir, _summary_dir(Path(summaries), run, seed))
        return
    cfg = run_config(plan, run, seed)
    if run.start_from is not None:
        source = plan.runs[run.start_from]
        _run_one(plan, source, seed, log_root, progress, summaries)
        cloned = _log_dir(log_root, source, seed) / CLONED
        if not cloned.is_file():
            raise InputError(f"{run.name} (seed {seed}) starts from {cloned}, which its run did not save")
        cfg.init_policy = str(cloned)
        cfg.cloning = {}
        cfg.check()
    resume = (log_dir / "run.json").is_file()
    print(f"{'resuming' if resume else 'starting'} {run.name} (seed {seed}) in {log_dir}", flush=True)
    set_threads(None, env_processes(cfg))
    started = time.time()
    result = run_training(cfg, log_dir, resume=resume, progress=progress, baselines=False)
    if plan.split != "test":
        _evaluate_run(plan, run, cfg, result.model_path, log_dir, progress)
    # The wall time of the training and of the final evaluation (on val: the benchmark's own).
    bench["segments"].append({"started": started, "seconds": round(time.time() - started, 1)})
    bench.update(
        run=run.name,
        seed=seed,
        finished=True,
        seconds=round(sum(s["seconds"] for s in bench["segments"]), 1),
        timesteps=cfg.timesteps,
        command=_command(plan, run.name),
        # The cloning this run starts from is that run's, and so is its time.
        start_from=run.start_from,
    )
    write_text_atomic(_bench_file(log_dir), json.dumps(bench, indent=1))
    if summaries is not None:
        keep_summary(log_dir, _summary_dir(Path(summaries), run, seed))


def _evaluate_run(plan: LearningPlan, run: RunPlan, cfg: TrainConfig, model: Path, log_dir: Path,
                  progress: bool) -> None:
    """The final table of a run on ``plan.split``'s episodes (validation: val scenes, val sounds
    for 'unheard'), written where run_training writes the test set's."""
    scenarios = ["clean", "complex"] if run.complex else ["clean"]
    conditions = [Condition(sounds, scenario, plan.split) for scenario in scenarios for sounds in SOUNDS]
    agents = [AgentSpec(str(model), cfg.env, cfg.label, device="cpu")]
    results = evaluate(agents, conditions, plan.final_episodes, workers=worker_count(cfg.workers), progress=progress)
    write_results(results, log_dir / "evaluation")
    print("\n" + markdown_tables(results))


def _command(plan: LearningPlan, name: str) -> str:
    config = "" if Path(plan.source) == DEFAULT_PLAN else f" --config {shlex.quote(plan.source)}"
    return f"sb3-davnav bench learning{config} --runs {shlex.quote(name)}"


def _table_key(run: RunPlan) -> tuple[str, str, str]:
    return run.scenes, run.task, run.scenario


def _baseline_name(plan: LearningPlan, scenes: str, task: str, scenario: str) -> str:
    # replica_like's test baselines keep the folder name they had before scene families and splits.
    name = f"baselines-{task}-{scenario}" if scenes == "replica_like" else f"baselines-{scenes}-{task}-{scenario}"
    return name if plan.split == "test" else f"{name}-{plan.split}"


def _baseline_env(scenes: str, task: str, scenario: str) -> EnvConfig:
    return env_config_for("davnav", task=task, scenes=scenes, complex_scenarios=scenario == "complex", map_size=64)


def _baselines(plan: LearningPlan, scenes: str, task: str, scenario: str, log_root: Path,
               progress: bool) -> Path | None:
    """Evaluate the baselines of a table once; their folder (None: the plan has none)."""
    if not plan.baselines:
        return None
    folder = log_root / _baseline_name(plan, scenes, task, scenario)
    if (folder / "episodes.json").is_file():
        return folder
    env = _baseline_env(scenes, task, scenario)
    agents = [AgentSpec(name, env, f"{name.capitalize()} (3x3 waypoints)") for name in plan.baselines]
    conditions = [Condition(sounds, scenario, plan.split) for sounds in SOUNDS]
    results = evaluate(agents, conditions, plan.final_episodes, workers=worker_count(0), progress=progress)
    folder.mkdir(parents=True, exist_ok=True)
    write_text_atomic(folder / "episodes.json", json.dumps(_records(results), indent=1))
    return folder


# ---------------------------------------------------------------------------- summaries
def _summary_dir(summaries: Path, run: RunPlan, seed: int) -> Path:
    return summaries / run.name / f"seed{seed}"


def _copy_json(source: Path, target: Path) -> None:
    """``source`` rewritten compactly at ``target`` (if it is there)."""
    data = _read_json(source)
    if data is not None:
        write_text_atomic(target, json.dumps(data, separators=(",", ":")))


# The PPO phase's curves a summary keeps: training success and path metrics, and what tells
# whether the fine-tuning is sound (the value function's explained variance, the KL and
# clipping of each update, the agreement with the oracle, the actor's warm-up factor).
CURVE_TAGS = ("nav/success", "nav/spl", "nav/dspl", "train/explained_variance", "train/approx_kl",
              "train/clip_fraction", "train/oracle_agreement", "train/value_loss", "train/actor_lr_factor")


def keep_summary(log_dir: Path, target: Path) -> Path:
    """Copy a finished run's small summary (no model, no checkpoint, no TensorBoard events)
    to ``target``: ``bench.json``, ``cloning.json``, ``evaluation/episodes.json`` and
    ``results.csv``/``results.md``, and ``curves.json`` (the PPO phase's curves of
    :data:`CURVE_TAGS`); everything the report reads."""
    target.mkdir(parents=True, exist_ok=True)
    for name in ("bench.json", "cloning.json"):
        _copy_json(log_dir / name, target / name)
    (target / "evaluation").mkdir(exist_ok=True)
    _copy_json(log_dir / "evaluation" / "episodes.json", target / "evaluation" / "episodes.json")
    for name in ("results.csv", "results.md"):
        if (log_dir / "evaluation" / name).is_file():
            shutil.copyfile(log_dir / "evaluation" / name, target / "evaluation" / name)
    bench = _read_json(log_dir / "bench.json") or {}
    curves = _curves(log_dir, CURVE_TAGS) if bench.get("timesteps") else {tag: [] for tag in CURVE_TAGS}
    write_text_atomic(target / "curves.json", json.dumps(curves, separators=(",", ":")))
    return target


def _records(results: Sequence[EvaluationResult]) -> list[dict]:
    return [
        {"label": r.label, "agent": r.agent, "env_id": r.env.env_id, "scenes": r.env.scenes,
         "sounds": r.condition.sounds, "scenario": r.condition.scenario, "scene_split": r.condition.scene_split,
         "records": r.records}
        for r in results
    ]


# ---------------------------------------------------------------------------- the report
# The thesis's figures (full models, 7.5M PPO steps, clean audio in training and evaluation):
# its tables "static" and "dynamic" without complex scenarios, the rows of the models trained
# on clean audio, Replica's columns and MP3D's. Heard SPL/DSPL, SR, SNA/DSNA, then unheard.
THESIS_REPLICA: dict[str, dict[str, tuple[float, ...]]] = {
    "static": {
        "AV-Nav": (54.1, 73.9, 30.3, 34.1, 51.1, 16.7),
        "AV-WaN": (64.5, 91.2, 49.1, 27.3, 42.5, 20.4),
        "DAV-Nav": (71.9, 85.9, 53.7, 48.6, 63.6, 35.4),
    },
    "dynamic": {
        "AV-Nav": (44.0, 69.5, 14.6, 22.3, 35.0, 7.5),
        "AV-WaN": (56.6, 88.8, 33.3, 23.9, 38.7, 13.9),
        "DAV-Nav": (62.4, 93.1, 33.6, 23.1, 36.0, 12.4),
    },
}
THESIS_MP3D: dict[str, dict[str, tuple[float, ...]]] = {
    "static": {
        "AV-Nav": (53.7, 69.8, 30.2, 28.3, 38.2, 14.8),
        "AV-WaN": (55.4, 81.4, 44.0, 39.6, 56.6, 31.1),
        "DAV-Nav": (66.2, 86.7, 48.5, 46.3, 60.6, 33.8),
    },
    "dynamic": {
        "AV-Nav": (39.9, 70.1, 16.4, 21.8, 38.7, 8.8),
        "AV-WaN": (57.9, 85.8, 34.9, 26.2, 38.4, 16.0),
        "DAV-Nav": (63.9, 95.0, 36.7, 29.9, 46.3, 17.6),
    },
}
# Each embedded scene family stands in for one of the thesis's datasets.
THESIS: dict[str, tuple[str, dict[str, dict[str, tuple[float, ...]]]]] = {
    "replica_like": ("Replica", THESIS_REPLICA),
    "mp3d_like": ("Matterport3D", THESIS_MP3D),
}
_THESIS_MODELS = ("DAV-Nav", "AV-WaN", "AV-Nav")
_METRIC_NAMES = {"success": "SR", "spl": "SPL", "sna": "SNA", "dspl": "DSPL", "dsna": "DSNA"}


def _thesis_model(label: str) -> str | None:
    """The thesis's model a row is (``DAV-Nav (small)``: DAV-Nav); None for the controls,
    the complex-trained models, the baselines and renamed rows."""
    if "no audio" in label:
        return None
    return next((m for m in _THESIS_MODELS if label == m or (label.startswith(m + " (") and label.endswith(")"))),
                None)


def _gap_text(agreements: Sequence[float]) -> str:
    """Why the figures differ from the thesis's; ``agreements``: the runs' final agreement
    with the oracle on their recorded decisions."""
    found = sorted(a for a in agreements if a == a)  # NaN: a run without cloning
    if not found:
        how = "clones the oracle"
    elif round(100 * found[0]) == round(100 * found[-1]):
        how = f"clones the oracle at {100 * found[0]:.0f} % agreement"
    else:
        how = f"clones the oracle at {100 * found[0]:.0f}-{100 * found[-1]:.0f} % agreement (by run)"
    return (
        "The thesis trains the full models with PPO for 7.5M steps on the real Replica and Matterport3D "
        "scenes and SoundSpaces sounds; these runs clone the shortest-path oracle into the small models for "
        "minutes on the embedded `replica_like` and `mp3d_like` stand-ins. Where SR comes close to the "
        "thesis's or above it on unheard sounds, the stand-ins are the reason: procedural homes are smaller "
        "and simpler, and procedural unheard sounds differ less from the heard ones than real ones do. "
        f"Where SPL/DSPL stays below, the cloned policy is the reason: it {how} "
        "and pays for each disagreement with detours. See docs/learning.md."
    )


def _audio_control(results: Sequence[EvaluationResult]) -> list[str]:
    """A line per (task, scenario, sounds) where a model and its audio-ablated control both
    ran: how many times the control's SR the model's is."""
    found: dict[tuple, dict[bool, EvaluationResult]] = {}
    for result in results:
        if result.agent in ("random", "oracle"):
            continue
        ablated = "no audio" in result.label
        base = result.label.replace(", no audio", "")
        key = (base, result.env.scenes, result.env.task, result.condition.scenario, result.condition.sounds)
        found.setdefault(key, {})[ablated] = result
    lines = []
    for (label, scenes, task, scenario, sounds), pair in sorted(found.items()):
        if True in pair and False in pair:
            rates = {k: r.summary["success"] for k, r in pair.items()}
            ratio = f"{rates[False] / rates[True]:.1f}x" if rates[True] > 0 else "the control never succeeded"
            lines.append(
                f"- {label}, {scenes}, {task} {scenario}, {sounds}: SR "
                f"{format_interval(rates[False], pair[False].intervals['success'])} with audio, "
                f"{format_interval(rates[True], pair[True].intervals['success'])} with the spectrogram zeroed ({ratio})"
            )
    return lines


def _thesis_tables(families: Sequence[str], tasks: Sequence[str]) -> list[str]:
    lines = []
    for scenes in families:
        if scenes not in THESIS:
            continue
        dataset, figures = THESIS[scenes]
        for task in tasks:
            path = "DSPL" if task == "dynamic" else "SPL"
            nav = "DSNA" if task == "dynamic" else "SNA"
            lines += [
                f"**The thesis, {task} AudioGoal, clean audio** - {dataset} (beside `{scenes}`), full models, "
                "7.5M PPO steps",
                "",
                f"| Model | Heard {path} | Heard SR | Heard {nav} | Unheard {path} | Unheard SR | Unheard {nav} |",
                "|:--|--:|--:|--:|--:|--:|--:|",
                *(f"| {model} | " + " | ".join(f"{v:.1f}" for v in values) + " |"
                  for model, values in figures[task].items()),
                "",
            ]
    return lines


def _gaps(results: Sequence[EvaluationResult]) -> list[str]:
    """One line per model result on clean audio: its SR and SPL/DSPL (with their intervals)
    against the thesis's on the dataset its scene family stands in for."""
    lines = []
    for result in results:
        if result.agent in ("random", "oracle") or result.condition.scenario != "clean":
            continue
        scenes, task = result.env.scenes, result.env.task
        if scenes not in THESIS:
            continue
        dataset, figures = THESIS[scenes]
        model = next((m for m in figures[task] if result.label.startswith(m + " ")), None)
        if model is None or "no audio" in result.label:
            continue
        thesis = figures[task][model]
        offset = 0 if result.condition.sounds == "heard" else 3
        summary, bounds = result.summary, result.intervals
        primary = primary_metric(task)
        lines.append(
            f"- {result.label}, {scenes}, {task}, {result.condition.sounds}: SR "
            f"{format_interval(summary['success'], bounds['success'])} "
            f"({dataset} {thesis[offset + 1]:.1f}, {100 * summary['success'] - thesis[offset + 1]:+.1f}), "
            f"{primary.upper()} {format_interval(summary[primary], bounds[primary])} ({dataset} {thesis[offset]:.1f}, "
            f"{100 * summary[primary] - thesis[offset]:+.1f})"
        )
    return lines


def _class_groups(result: EvaluationResult, sound_class_of: Callable[[str], str]) -> dict[str, list[list[dict]]]:
    """A result's episodes by the class of their sound: class -> per-seed lists of records."""
    seeds = result.seed_records or {0: result.records}
    classes = sorted({sound_class_of(r["sound"]) for r in result.records})
    return {c: [[r for r in recs if sound_class_of(r["sound"]) == c] for _, recs in sorted(seeds.items())]
            for c in classes}


def _by_class(results: Sequence[EvaluationResult]) -> list[str]:
    """The unheard sounds class by class (clean audio): each model's SR and SPL/DSPL per class
    with their intervals and episode counts; and, for a model on both tasks of a scene family,
    its static SR with the static episodes' classes weighted as the dynamic set's (the two
    fixed sets draw the unheard classes in different shares), against its dynamic SR."""
    from sb3_davnav.world.sound_synthesis import sound_class

    chosen = [r for r in results if r.condition.sounds == "unheard" and r.condition.scenario == "clean"
              and r.agent not in ("random", "oracle") and r.records and all("sound" in x for x in r.records)]
    lines: list[str] = []
    for scenes in sorted({r.env.scenes for r in chosen}, key=lambda f: f != "replica_like"):
        by_task: dict[str, dict[str, EvaluationResult]] = {}
        class_groups: dict[str, dict[str, dict[str, list[list[dict]]]]] = {}
        for task in ("dynamic", "static"):
            rows = [r for r in chosen if (r.env.scenes, r.env.task) == (scenes, task)]
            if not rows:
                continue
            primary = primary_metric(task)
            by_task[task] = {r.label: r for r in rows}
            groups = class_groups[task] = {r.label: _class_groups(r, sound_class) for r in rows}
            classes = sorted({c for g in groups.values() for c in g})
            counts = {c: len(next(g[c] for g in groups.values() if c in g)[0]) for c in classes}
            head = " | ".join(f"{c} SR | {c} {primary.upper()}" for c in classes)
            lines += [f"**{scenes}, {task} task, unheard sounds, clean audio, by class** (episodes per seed: "
                      + ", ".join(f"{c} {counts[c]}" for c in classes) + ")", "",
                      f"| Model | {head} |", "|:--|" + "--:|" * (2 * len(classes))]
            for r in rows:
                cells = []
                for c in classes:
                    per_seed = groups[r.label].get(c)
                    if not per_seed:
                        cells += ["-", "-"]
                        continue
                    for key in ("success", primary):
                        values = [[float(x[key]) for x in recs] for recs in per_seed]
                        mean = float(np.mean([np.mean(v) for v in values if v]))
                        cells.append(format_interval(mean, metric_interval(key, values)))
                lines.append(f"| {r.label} | " + " | ".join(cells) + " |")
            lines.append("")
        static, dynamic = by_task.get("static", {}), by_task.get("dynamic", {})
        matched = []
        for label in [name for name in dynamic if name in static]:
            dyn, sta = class_groups["dynamic"][label], class_groups["static"][label]
            if set(dyn) != set(sta):
                continue
            total = sum(len(recs) for per_seed in dyn.values() for recs in per_seed)
            weights = {c: sum(len(recs) for recs in dyn[c]) / total for c in dyn}
            draws = sum(weights[c] * seed_bootstrap_means([[float(x["success"]) for x in recs] for recs in sta[c]],
                                                          seed=k) for k, c in enumerate(sorted(sta)))
            weighted = sum(weights[c] * float(np.mean([np.mean([x["success"] for x in recs]) for recs in sta[c]]))
                           for c in sta)
            dyn_draws = seed_bootstrap_means(dynamic[label].per_seed("success"), seed=99)
            gap = dynamic[label].summary["success"] - weighted
            tails = [100 * (1 - CONFIDENCE) / 2, 100 * (1 + CONFIDENCE) / 2]
            gap_bounds = np.percentile(dyn_draws - draws, tails)
            matched.append(
                f"- {label}: static SR {format_interval(static[label].summary['success'])} as tested, "
                f"{format_interval(weighted, tuple(np.percentile(draws, tails)))} with the dynamic set's "
                f"class shares ({', '.join(f'{c} {100 * w:.0f} %' for c, w in sorted(weights.items()))}); dynamic "
                f"SR {format_interval(dynamic[label].summary['success'], dynamic[label].intervals['success'])}; the "
                f"gap {100 * gap:+.1f} [{100 * gap_bounds[0]:+.1f}, {100 * gap_bounds[1]:+.1f}] points")
        if matched:
            lines += [f"**{scenes}: the static task's unheard SR with the dynamic set's class shares** "
                      "(each class's SR over the seeds, the static set's episodes of a class weighted by that "
                      "class's share of the dynamic set; intervals: seeds and episodes resampled within each "
                      "class)", "", *matched, ""]
    return lines


def _versus(a: EvaluationResult, b: EvaluationResult, key: str, a_name: str, b_name: str) -> tuple[int, str]:
    """+1 when ``a``'s interval of ``key`` lies above ``b``'s, -1 below, 0 when they overlap;
    and a sentence that says which, with the figures."""
    ia, ib = a.intervals[key], b.intervals[key]
    first, second = format_interval(a.summary[key], ia), format_interval(b.summary[key], ib)
    name = _METRIC_NAMES[key]
    if ia[0] > ib[1]:
        return 1, f"{a_name} beats {b_name} ({name} {first} against {second}; the intervals do not overlap)"
    if ia[1] < ib[0]:
        return -1, f"{b_name} beats {a_name} ({name} {second} against {first}; the intervals do not overlap)"
    return 0, (f"the intervals overlap: the benchmark cannot tell {a_name} and {b_name} apart "
               f"({name} {first} against {second})")


def _claim(results: Sequence[EvaluationResult]) -> list[str]:
    """What the benchmark says about the thesis's central claim, per scene family and task,
    from the intervals: does DAV-Nav beat AV-WaN and AV-Nav on unheard sounds? And is each
    model's heard/unheard gap the thesis's?"""
    rows: dict[tuple, dict[str, dict[str, EvaluationResult]]] = {}
    for result in results:
        model = _thesis_model(result.label)
        if model is None or result.agent in ("random", "oracle") or result.condition.scenario != "clean":
            continue
        key = (result.env.scenes, result.env.task)
        rows.setdefault(key, {}).setdefault(model, {})[result.condition.sounds] = result
    lines: list[str] = []
    order = sorted(rows.items(), key=lambda item: (item[0][0] != "replica_like", item[0][0], item[0][1] != "static"))
    for (scenes, task), models in order:
        primary = primary_metric(task)
        dataset, figures = THESIS.get(scenes, ("", {}))
        ours = models.get("DAV-Nav", {}).get("unheard")
        lines.append(f"**{scenes}, {task} task, unheard sounds, clean audio.**")
        lines.append("")
        if ours is None:
            lines += ["DAV-Nav has no result here yet: no answer.", ""]
        else:
            verdicts, said = [], []
            for other in ("AV-WaN", "AV-Nav"):
                theirs = models.get(other, {}).get("unheard")
                if theirs is None:
                    said.append(f"- {other}: no result yet.")
                    continue
                for metric in ("success", primary):
                    verdict, text = _versus(ours, theirs, metric, "DAV-Nav", other)
                    verdicts.append(verdict)
                    said.append(f"- {text[0].upper()}{text[1:]}.")
            if not verdicts:
                answer = "No answer yet: neither AV-WaN nor AV-Nav has a result here."
            elif all(v == 1 for v in verdicts) and len(verdicts) == 4:
                answer = f"Yes: DAV-Nav beats AV-WaN and AV-Nav on SR and {primary.upper()}."
            elif all(v == 0 for v in verdicts):
                answer = "Not shown: every interval overlaps its rival's, so the benchmark cannot tell them apart."
            elif any(v == -1 for v in verdicts) and not any(v == 1 for v in verdicts):
                answer = "No: a baseline model beats DAV-Nav where the intervals separate, and it wins nowhere."
            else:
                answer = "In part: DAV-Nav wins some comparisons; where the intervals overlap it is not shown."
            if figures:
                thesis = ", ".join(f"{m} {figures[task][m][4]:.1f}" for m in _THESIS_MODELS)
                answer += f" (The thesis on {dataset}, unheard SR: {thesis}.)"
            lines += [answer, "", *said, ""]
        gaps = []
        for model in _THESIS_MODELS:
            pair = models.get(model, {})
            if "heard" not in pair or "unheard" not in pair:
                continue
            heard, unheard = pair["heard"], pair["unheard"]
            gap = heard.summary["success"] - unheard.summary["success"]
            low, high = difference_interval(heard.per_seed("success"), unheard.per_seed("success"))
            text = (f"- {model}: heard SR {format_interval(heard.summary['success'], heard.intervals['success'])}, "
                    f"unheard {format_interval(unheard.summary['success'], unheard.intervals['success'])}: "
                    f"gap {100 * gap:+.1f} [{100 * low:+.1f}, {100 * high:+.1f}]")
            if figures:
                thesis_gap = (figures[task][model][1] - figures[task][model][4]) / 100
                if low <= thesis_gap <= high:
                    how = "like the thesis's: its gap lies inside this interval"
                elif high < thesis_gap:
                    how = "smaller than the thesis's: its gap lies above this interval"
                else:
                    how = "larger than the thesis's: its gap lies below this interval"
                text += f"; {dataset} {100 * thesis_gap:+.1f}, {how}"
            gaps.append(text + ".")
        if gaps:
            lines += ["The heard/unheard gap in SR (heard minus unheard, with its 95 % interval):", "", *gaps, ""]
    return lines


def _paired(a: EvaluationResult, b: EvaluationResult, key: str) -> tuple[float, tuple[float, float], int] | None:
    """mean(a) - mean(b) of ``key`` on the (seed, episode) pairs both played, its paired
    interval and the number of pairs; None when they share none."""
    def by_pair(result: EvaluationResult) -> dict[int, dict[int, float]]:
        groups = result.seed_records or {0: result.records}
        return {seed: {int(r["episode_id"]): float(r[key]) for r in recs} for seed, recs in groups.items()}

    first, second = by_pair(a), by_pair(b)
    seeds = sorted(set(first) & set(second))
    xs, ys = [], []
    for seed in seeds:
        episodes = sorted(set(first[seed]) & set(second[seed]))
        if episodes:
            xs.append([first[seed][e] for e in episodes])
            ys.append([second[seed][e] for e in episodes])
    if not xs:
        return None
    mean = float(np.mean([np.mean(x) - np.mean(y) for x, y in zip(xs, ys)]))
    return mean, paired_difference_interval(xs, ys), sum(len(x) for x in xs)


def _fine_tuning(plan: LearningPlan, run_results: dict[str, list[EvaluationResult]]) -> list[str]:
    """For each run that starts from another's cloned policy (or names a run it is judged
    ``against``): what it changed against that run, per sound split, with paired intervals,
    and whether it clears the bar."""
    lines: list[str] = []
    for run in plan.runs.values():
        base = run.baseline_run
        if not base or run.name not in run_results or base not in run_results:
            continue
        primary = primary_metric(run.task)
        mine = {(r.condition.scenario, r.condition.sounds): r for r in run_results[run.name]}
        theirs = {(r.condition.scenario, r.condition.sounds): r for r in run_results[base]}
        said, clears = [], []
        for key in sorted(set(mine) & set(theirs), key=lambda k: (k[0], k[1] != "heard")):
            parts = []
            for metric in ("success", primary):
                found = _paired(mine[key], theirs[key], metric)
                if found is None:
                    continue
                mean, (low, high), pairs = found
                parts.append(f"{_METRIC_NAMES[metric]} {100 * mean:+.1f} [{100 * low:+.1f}, {100 * high:+.1f}]")
                if key[0] == "clean":
                    clears.append(mean >= 0.05 if metric == primary else mean >= -0.02)
            if parts:
                said.append(f"- {key[1]} sounds, {key[0]} audio ({pairs} episodes): {', '.join(parts)}.")
        if said:
            first = run_results[run.name][0].label
            verdict = "clears the bar" if clears and all(clears) else "does not clear the bar"
            lines += [f"**{first} ({run.name}) against {run_results[base][0].label} "
                      f"({base}), {run.scenes}, {run.task} task: it {verdict}.**", "", *said, ""]
    return lines


def _choices(results: Sequence[EvaluationResult], paired: Sequence[str] = ()) -> list[str]:
    """For a plan on validation episodes: each pair of rows of a table compared on SR and
    the path metric, from the intervals (which choice wins, or that they cannot be told
    apart); the rows ``paired`` (fine-tuned runs, judged against their start in a section of
    their own) are left out."""
    tables: dict[tuple, dict[str, dict[str, EvaluationResult]]] = {}
    for result in results:
        if result.agent in ("random", "oracle") or result.label in paired:
            continue
        key = (result.env.scenes, result.env.task, result.condition.scenario)
        tables.setdefault(key, {}).setdefault(result.label, {})[result.condition.sounds] = result
    lines: list[str] = []
    for (scenes, task, scenario), rows in sorted(tables.items()):
        labels = list(rows)
        for sounds in SOUNDS:
            said = []
            for i, first in enumerate(labels):
                for second in labels[i + 1 :]:
                    if sounds in rows[first] and sounds in rows[second]:
                        for metric in ("success", primary_metric(task)):
                            _verdict, text = _versus(rows[first][sounds], rows[second][sounds], metric, first,
                                                     second)
                            said.append(f"- {text[0].upper()}{text[1:]}.")
            if said:
                lines += [f"**{scenes}, {task} task, {sounds} sounds, {scenario} audio.**", "", *said, ""]
    return lines


def _results_of(log_dir: Path) -> list[EvaluationResult]:
    """The final evaluation of a run (its ``evaluation/episodes.json``)."""
    data = _read_json(log_dir / "evaluation" / "episodes.json")
    if not data:
        return []
    groups: dict[tuple, list[dict]] = {}
    for row in data:
        key = (row["model"], row["agent"], row["env_id"], row["scenes"], row["sounds"], row["scenario"],
               row["scene_split"])
        groups.setdefault(key, []).append(row)
    return [
        EvaluationResult(label, agent, EnvConfig(env_id, {"scenes": scenes}), Condition(sounds, scenario, split), rows)
        for (label, agent, env_id, scenes, sounds, scenario, split), rows in groups.items()
    ]


def _over_seeds(by_seed: dict[int, list[EvaluationResult]]) -> list[EvaluationResult]:
    """One result per (row, condition) of a run's seeds: all their episodes (each record
    with its ``seed``), and each seed's in ``seed_records``."""
    merged: dict[tuple, EvaluationResult] = {}
    for seed, results in sorted(by_seed.items()):
        for r in results:
            key = (r.label, r.condition)
            if key not in merged:
                merged[key] = EvaluationResult(r.label, r.agent, r.env, r.condition, [], {})
            merged[key].seed_records[seed] = r.records
            merged[key].records += [{**record, "seed": seed} for record in r.records]
    return list(merged.values())


def _baseline_results(folder: Path) -> list[EvaluationResult]:
    data = _read_json(folder / "episodes.json") or []
    return [
        EvaluationResult(row["label"], row["agent"], EnvConfig(row["env_id"], {"scenes": row["scenes"]}),
                         Condition(row["sounds"], row["scenario"], row["scene_split"]), row["records"])
        for row in data
    ]


def _curves(log_dir: Path, tags: Sequence[str]) -> dict[str, list[tuple[int, float]]]:
    """The TensorBoard scalars ``tags`` of a run's PPO phase, each as (step, value) points."""
    try:
        from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    except ImportError:
        return {tag: [] for tag in tags}
    points: dict[str, list[tuple[int, float]]] = {tag: [] for tag in tags}
    for folder in sorted((log_dir / "tb").glob("DAVNavPPO_*")):
        accumulator = EventAccumulator(str(folder))
        accumulator.Reload()
        found = accumulator.Tags().get("scalars", [])
        for tag in tags:
            if tag in found:
                points[tag] += [(e.step, e.value) for e in accumulator.Scalars(tag)]
    return {tag: sorted(dict(values).items()) for tag, values in points.items()}


def _validation_curve(cloning: dict, sounds: str) -> list[tuple[int, float]]:
    """Validation success against the cloning epoch (``cloning.json``'s curve)."""
    key = f"eval/{sounds}/success"
    return [(point["epoch"], point[key]) for point in cloning.get("validation_curve", []) if key in point]


def _plot(curves: dict[str, list[tuple[int, float]]], path: Path, title: str, xlabel: str, ylabel: str) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed (pip install 'sb3-davnav[bench]'): no learning-curve PNG")
        return False
    figure, axis = plt.subplots(figsize=(7, 4), dpi=100)
    for label, points in curves.items():
        if points:
            steps, values = zip(*points)
            axis.plot(steps, [100 * v for v in values], marker="o", label=label,
                      linestyle="--" if "unheard" in label else "-")
    axis.set_xlabel(xlabel)
    axis.set_ylabel(ylabel)
    axis.set_ylim(0, 100)
    axis.set_title(title)
    axis.grid(alpha=0.3)
    if any(curves.values()):  # a table of runs without curves (the control) has nothing to label
        axis.legend(fontsize=8)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    figure.savefig(tmp)
    plt.close(figure)
    tmp.replace(path)
    return True


def _seed_figures(results: Sequence[EvaluationResult], task: str) -> tuple[str, str]:
    """A seed's SR and path metric, heard / unheard, on clean audio (for the Runs table)."""
    found = {r.condition.sounds: r.summary for r in results if r.condition.scenario == "clean"}
    primary = primary_metric(task)
    return tuple(  # type: ignore[return-value]
        " / ".join(f"{100 * found[s][key]:.1f}" if s in found else "-" for s in SOUNDS)
        for key in ("success", primary)
    )


def _results_csv(results: Sequence[EvaluationResult]) -> str:
    """The report's figures as CSV: per row of a table and sound split, one line per seed
    (its mean and its interval over its episodes) and one ``mean`` line (the mean over seeds
    and the interval over seeds and episodes); metrics as fractions."""
    columns = ["seed", *CSV_COLUMNS]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, extrasaction="ignore")
    writer.writeheader()
    for r in results:
        parts = [(str(seed), EvaluationResult(r.label, r.agent, r.env, r.condition, recs))
                 for seed, recs in sorted(r.seed_records.items())] if len(r.seed_records) > 1 else []
        for seed, part in [*parts, ("mean" if parts else "", r)]:
            writer.writerow({"seed": seed, **part.csv_row()})
    return buffer.getvalue()


def write_report(
    plan: LearningPlan, summaries: str | Path = DEFAULT_SUMMARIES, output: str | Path = "docs/results.md"
) -> Path:
    """Write the report from the runs' kept summaries in ``summaries`` (see the module
    docstring); the report never reads a run folder, so it regenerates on a fresh clone."""
    summaries, output = Path(summaries), Path(output)
    figures = output.with_suffix("")  # docs/results.md: docs/results/; another plan's report: beside it, its name
    results: list[EvaluationResult] = []
    rows = []
    cloning_curves: dict[str, dict[str, list]] = {"static": {}, "dynamic": {}}
    ppo: dict[str, dict[str, list]] = {"static": {}, "dynamic": {}}
    missing = []
    agreements: list[float] = []
    run_results: dict[str, list[EvaluationResult]] = {}
    for run in plan.runs.values():
        by_seed: dict[int, list[EvaluationResult]] = {}
        for seed in run.seeds:
            folder = _summary_dir(summaries, run, seed)
            bench = _read_json(_bench_file(folder))
            found = _results_of(folder) if bench and bench.get("finished") else []
            if not found:
                missing.append(f"{run.name} (seed {seed})")
                continue
            by_seed[seed] = found
            cloning = _read_json(folder / "cloning.json") or {}
            if run.start_from and not cloning:  # it starts from that run's cloned policy: its cloning
                cloning = {**(_read_json(_summary_dir(summaries, plan.runs[run.start_from], seed)
                                         / "cloning.json") or {}), "seconds": 0.0, "record_seconds": 0.0}
            agreements.append(float(cloning.get("agreement", float("nan"))))
            label = (found[0].label + (f" seed {seed}" if len(run.seeds) > 1 else "")
                     + f" [{run.scenes}, {run.scenario}]")
            validation = {sounds: _validation_curve(cloning, sounds) for sounds in SOUNDS}
            for sounds, points in validation.items():
                cloning_curves[run.task][f"{label}, {sounds}"] = points
            success = (_read_json(folder / "curves.json") or {}).get("nav/success", []) if bench["timesteps"] else []
            if success:
                ppo[run.task][label] = [tuple(point) for point in success]
            last = " / ".join(f"{100 * points[-1][1]:.0f}" if points else "-" for points in validation.values())
            ppo_seconds = bench["seconds"] - cloning.get("seconds", 0.0)
            speed = f"{bench['timesteps'] / max(ppo_seconds, 1e-9):.0f}" if bench["timesteps"] else "-"
            record = cloning.get("record_seconds", 0.0)
            # A run that starts from another's cloned policy spent no time cloning: its start's run did.
            cloned_minutes = (f"{cloning.get('seconds', 0) / 60:.1f}" if not run.start_from
                              else f"0 ({run.start_from}'s)")
            recorded = f"{cloning.get('decisions', 0) / record:.0f}" if record > 0 else "-"
            sr, path = _seed_figures(found, run.task)
            rows.append(
                f"| {run.name} | {run.scenes} | {seed} | {sr} | {path} | {cloning.get('decisions', 0):,} "
                f"| {cloning.get('epochs', 0)} | {cloning.get('agreement', float('nan')):.2f} | {last} "
                f"| {bench['timesteps']:,} | {bench['seconds'] / 60:.1f} | {cloned_minutes} "
                f"| {recorded} | {speed} | `{bench['command']}` |"
            )
        run_results[run.name] = _over_seeds(by_seed)
        results += run_results[run.name]
    for scenes, task, scenario in sorted({_table_key(r) for r in plan.runs.values()}):
        results += _baseline_results(summaries / _baseline_name(plan, scenes, task, scenario))
    families = sorted({r.scenes for r in plan.runs.values()}, key=lambda f: f != "replica_like")
    seeds = sorted({len(r.seeds) for r in plan.runs.values()})
    episodes = "test" if plan.split == "test" else "validation (val scenes; unheard: the val sounds)"
    lines = [
        "# Learning benchmark" + (" on validation episodes" if plan.split != "test" else ""),
        "",
        f"Made by `sb3-davnav bench learning --report-only` from the plan `{Path(plan.source).name}` "
        f"(recipe `{plan.recipe}`, {plan.profile} profile, {', '.join(families)}) and the run summaries kept in "
        f"`{summaries.as_posix()}`; never edited by hand. {plan.final_episodes} {episodes} episodes per sound "
        f"split, deterministic actions; {'/'.join(map(str, seeds))} training seed{'' if seeds == [1] else 's'} per "
        "run, each model's row "
        "the mean over its seeds with its 95 % interval in brackets (seeds and episodes resampled; with one "
        "seed: Wilson for SR, the bootstrap over episodes for the rest). Heard: the training sounds in unseen "
        "scenes; unheard: sounds never trained on.",
        "",
    ]
    lines += [markdown_tables(results) if results else "_No run has finished yet._", ""]
    lines += [f"The figures as CSV, each seed's and the mean over seeds with the bounds of the intervals: "
              f"[{output.with_suffix('.csv').name}]({output.with_suffix('.csv').name}); every episode in the "
              "summaries' `evaluation/episodes.json`.", ""]
    split_name = "test" if plan.split == "test" else "val"
    lines += [
        "## Runs",
        "",
        f"| run | scenes | seed | {split_name} SR heard / unheard (%) | {split_name} SPL or DSPL heard / unheard "
        "| cloned decisions | epochs | agreement with the oracle | validation SR heard / unheard (%) "
        "| PPO steps | wall time (min) | of it cloning the oracle (min) | recorded decisions/s "
        "| PPO steps/s | command |",
        "|:--|:--|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|:--|",
        *rows,
        "",
        "Each seed's own figures (clean audio; SPL on the static task, DSPL on the dynamic one). Wall time "
        "includes the final evaluation of the model (the baselines are evaluated once per table, apart). "
        "Validation SR: the last evaluation during the cloning, on validation episodes.",
        "",
    ]
    if missing:
        lines += [f"Not run yet: {', '.join(missing)}.", ""]
    tasks = sorted({r.task for r in plan.runs.values()}, reverse=True)
    if plan.split == "test":
        claim = _claim(results)
        if claim:
            lines += ["## What the benchmark says", "",
                      "Generated from the intervals above: a model beats another only where their 95 % intervals "
                      "do not overlap.", "", *claim]
        lines += ["## Against the thesis", "", *_thesis_tables(families, tasks)]
        gaps = _gaps(results) + _audio_control(results)
        if gaps:
            lines += ["How far each model is from the thesis's figure for the same model on the dataset its scene "
                      "family stands in for (percentage points), and what the audio bought:", "", *gaps, ""]
        lines += [_gap_text(agreements), ""]
        by_class = _by_class(results)
        if by_class:
            lines += ["## Unheard sounds, class by class", "",
                      "Which unheard classes the models miss: the test set's unheard episodes split by the class "
                      "of their sound (clean audio; the mean over seeds, [95 % interval]).", "", *by_class]
    else:
        tuned_labels = [r.label for run in plan.runs.values() if run.start_from for r in run_results.get(run.name, [])]
        choices = _choices(results, tuned_labels)
        if choices:
            lines += ["## Which choice wins", "",
                      "Generated from the intervals above: one choice beats another only where their 95 % "
                      "intervals do not overlap. Validation episodes only: the test episodes are kept for the "
                      "final tables.", "", *choices]
    tuned = _fine_tuning(plan, run_results)
    if tuned:
        lines += ["## What improving on the cloned agent bought", "",
                  "Each fine-tuned run against the run whose cloned policy it starts from (`start_from`), and each "
                  "other recipe against the run it names (`against`: DAgger against plain cloning), on the same "
                  f"seeds and {'test' if plan.split == 'test' else 'validation'} episodes: the mean difference "
                  "(the run minus the one it is judged against, percentage points) with its paired 95 % interval "
                  "(seeds and episodes resampled together). The bar: at least +5 DSPL (SPL on the static task) on "
                  "heard and on unheard sounds, at most 2 points of SR lost.", "", *tuned]
    for task in ("dynamic", "static"):
        if cloning_curves[task] and _plot(cloning_curves[task], figures / f"curves-{task}.png",
                                   f"{task.capitalize()} task: cloning the oracle",
                                   "cloning epoch", "validation success (%)"):
            lines += [f"![{task} learning curves]({figures.name}/curves-{task}.png)", ""]
        if ppo[task] and _plot(ppo[task], figures / f"ppo-{task}.png", f"{task.capitalize()} task: PPO after cloning",
                               "PPO environment steps", "training success, last 100 episodes (%)"):
            lines += [f"![{task} PPO curves]({figures.name}/ppo-{task}.png)", ""]
    output.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(output, "\n".join(lines))
    write_text_atomic(output.with_suffix(".csv"), _results_csv(results))
    return output


# ---------------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``sb3-davnav bench learning``."""
    parser.add_argument("--config", default=str(DEFAULT_PLAN), help="the plan (default: the packaged learning.yml)")
    parser.add_argument("--runs", nargs="+", metavar="RUN", help="runs of the plan to do (default: all)")
    parser.add_argument("--seeds", nargs="+", type=int, metavar="SEED",
                        help="only these seeds of each run (default: the plan's), e.g. one seed per core")
    parser.add_argument("--log-root", default="runs/learning", help="where the runs live (default runs/learning)")
    parser.add_argument("--output", help="the report (default docs/results.md; for a plan with split: val, "
                                         "PLAN.md beside the plan)")
    parser.add_argument("--summaries", "--keep-summaries", metavar="DIR",
                        help="where each finished run's small summary is copied and the report reads them "
                             f"(default {DEFAULT_SUMMARIES}, kept in the repository; for a plan with split: val, "
                             "PLAN-runs/ beside the plan)")
    parser.add_argument("--report-only", action="store_true",
                        help="write the report from the kept summaries (no run, no run folder needed)")


def default_paths(plan: LearningPlan) -> tuple[Path, Path]:
    """Where a plan's summaries and report go by default: docs/results/runs and docs/results.md
    for the benchmark (test episodes); beside the plan file for one on validation episodes, so
    that choosing a recipe never overwrites the benchmark's report."""
    if plan.split == "test":
        return Path(DEFAULT_SUMMARIES), Path("docs/results.md")
    source = Path(plan.source)
    return source.with_name(f"{source.stem}-runs"), source.with_suffix(".md")


def main(args: argparse.Namespace | None = None, quick: bool = False) -> None:
    """Run the plan (or the runs asked for), then write the report."""
    if args is None:
        parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
        add_arguments(parser)
        args = parser.parse_args([])
    plan = load_plan(args.config)
    summaries, output = default_paths(plan)
    summaries = args.summaries or summaries
    output = args.output or output
    if not args.report_only:
        run_plan(plan, args.runs, args.log_root, summaries=summaries, seeds=args.seeds)
    path = write_report(plan, summaries, output)
    print(f"report: {path}")
