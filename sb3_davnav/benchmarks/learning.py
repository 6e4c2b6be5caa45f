"""The learning benchmark: how well, and how fast, the three models learn the task on a CPU.

    sb3-davnav bench learning                        # every run of the plan, then the report
    sb3-davnav bench learning --runs davnav-dynamic  # one run (resumes it if it was cut off)
    sb3-davnav bench learning --report-only          # the report from the runs done so far

The plan (budgets, seeds, models, tasks; ``sb3_davnav/benchmarks/learning.yml`` by default,
``--config`` for another) lists runs; each trains one model with its recipe in its own
folder under ``--log-root`` (``runs/learning/<run>-seed<k>``) and evaluates it on the fixed
test episodes with heard and unheard sounds. A run that was cut off resumes from its newest
checkpoint when the command is given again; a finished one is not run twice. The random and
oracle baselines are evaluated once per table, in the DAV-Nav env.

The report (``--output``, ``docs/results.md`` by default) holds the tables in the layout of
the thesis's (SPL, SR, SNA on the static task; DSPL, SR, DSNA on the dynamic one; heard and
unheard), one row per model, the audio-ablated DAV-Nav and the baselines beside them; a
table of the runs (seeds, behaviour-cloning decisions, PPO steps, wall time, steps per
second, the command); and the learning curves as PNG beside it (``results/``).
"""

from __future__ import annotations

import argparse
import json
import shlex
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from sb3_davnav.common.errors import InputError
from sb3_davnav.common.files import write_text_atomic
from sb3_davnav.common.threads import set_threads, worker_count
from sb3_davnav.common.validation import check_choice, check_int
from sb3_davnav.evaluation import AgentSpec, EvaluationResult, evaluate, markdown_tables
from sb3_davnav.model_kinds import MODEL_KINDS, SOUNDS, TASKS, Condition, EnvConfig, env_config_for
from sb3_davnav.run_config import TrainConfig, train_config
from sb3_davnav.train import env_processes, run_training

__all__ = ["RunPlan", "LearningPlan", "load_plan", "run_plan", "write_report", "main", "DEFAULT_PLAN"]

DEFAULT_PLAN = Path(__file__).with_name("learning.yml")
_RUN_KEYS = ("model", "task", "complex", "audio_ablation", "timesteps", "cloning", "eval_episodes", "seeds")
_PLAN_KEYS = ("scenes", "profile", "recipe", "seeds", "final_episodes", "eval_episodes", "baselines", "runs")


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


def load_plan(path: str | Path = DEFAULT_PLAN) -> LearningPlan:
    """The plan of a YAML file (see ``learning.yml``); raises InputError naming the key."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise InputError(f"learning plan {path} cannot be read ({error})") from None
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
        )
    return LearningPlan(
        runs=runs,
        scenes=str(data.get("scenes", "replica_like")),
        profile=str(data.get("profile", "small")),
        recipe=str(data.get("recipe", "cpu")),
        final_episodes=check_int("final_episodes", data.get("final_episodes", 100), 1, 1000),
        eval_episodes=check_int("eval_episodes", data.get("eval_episodes", 20), 0, 500),
        baselines=tuple(data.get("baselines", ("random", "oracle"))),
        source=str(path),
    )


def run_config(plan: LearningPlan, run: RunPlan, seed: int) -> TrainConfig:
    """The training run of ``run`` with ``seed``."""
    cfg = train_config(
        run.model,
        run.task,
        plan.scenes,
        complex_scenarios=run.complex,
        profile=plan.profile,
        recipe=plan.recipe,
        timesteps=run.timesteps,
        seed=seed,
        eval_freq=0,  # no evaluations during PPO: the final evaluation is the benchmark's
        # Validation episodes of the learning curve while cloning the oracle.
        eval_episodes=plan.eval_episodes if run.eval_episodes is None else run.eval_episodes,
        save_freq=max(1, run.timesteps // 10) if run.timesteps else 25_000,
        final_episodes=plan.final_episodes,
    )
    if run.cloning:
        cfg.cloning.update(run.cloning)
    if run.audio_ablation:
        extractor = dict(cfg.policy_kwargs.get("features_extractor_kwargs") or {})
        cfg.policy_kwargs["features_extractor_kwargs"] = {**extractor, "audio_ablation": True}
        cfg.label = cfg.label.replace(")", ", no audio)", 1)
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
) -> None:
    """Train and evaluate the runs ``names`` (all by default) that are not finished yet,
    resuming the ones that were cut off, then evaluate the baselines of their tables."""
    log_root = Path(log_root)
    names = list(names or plan.runs)
    for name in names:
        check_choice("run", name, plan.runs)
    for name in names:
        run = plan.runs[name]
        for seed in run.seeds:
            log_dir = _log_dir(log_root, run, seed)
            bench = _read_json(_bench_file(log_dir)) or {"segments": []}
            if bench.get("finished"):
                print(f"{log_dir}: finished already ({bench['seconds'] / 60:.1f} min)")
                continue
            cfg = run_config(plan, run, seed)
            resume = (log_dir / "run.json").is_file()
            print(f"{'resuming' if resume else 'starting'} {run.name} (seed {seed}) in {log_dir}", flush=True)
            set_threads(None, env_processes(cfg))
            started = time.time()
            result = run_training(cfg, log_dir, resume=resume, progress=progress, baselines=False)
            bench["segments"].append({"started": started, "seconds": round(result.seconds, 1)})
            bench.update(
                run=run.name,
                seed=seed,
                finished=True,
                seconds=round(sum(s["seconds"] for s in bench["segments"]), 1),
                timesteps=cfg.timesteps,
                command=_command(run.name),
            )
            write_text_atomic(_bench_file(log_dir), json.dumps(bench, indent=1))
    for task, scenario in sorted({(plan.runs[n].task, plan.runs[n].scenario) for n in names}):
        _baselines(plan, task, scenario, log_root, progress)


def _command(name: str) -> str:
    return f"sb3-davnav bench learning --runs {shlex.quote(name)}"


def _baseline_env(plan: LearningPlan, task: str, scenario: str) -> EnvConfig:
    return env_config_for("davnav", task=task, scenes=plan.scenes, complex_scenarios=scenario == "complex", map_size=64)


def _baselines(plan: LearningPlan, task: str, scenario: str, log_root: Path, progress: bool) -> None:
    folder = log_root / f"baselines-{task}-{scenario}"
    if (folder / "episodes.json").is_file() or not plan.baselines:
        return
    env = _baseline_env(plan, task, scenario)
    agents = [AgentSpec(name, env, f"{name.capitalize()} (3x3 waypoints)") for name in plan.baselines]
    conditions = [Condition(sounds, scenario, "test") for sounds in SOUNDS]
    results = evaluate(agents, conditions, plan.final_episodes, workers=worker_count(0), progress=progress)
    folder.mkdir(parents=True, exist_ok=True)
    write_text_atomic(folder / "episodes.json", json.dumps(_records(results), indent=1))


def _records(results: Sequence[EvaluationResult]) -> list[dict]:
    return [
        {"label": r.label, "agent": r.agent, "env_id": r.env.env_id, "scenes": r.env.scenes,
         "sounds": r.condition.sounds, "scenario": r.condition.scenario, "scene_split": r.condition.scene_split,
         "records": r.records}
        for r in results
    ]


# ---------------------------------------------------------------------------- the report
# The thesis's figures on Replica (full models, 7.5M PPO steps, clean audio in training and
# evaluation): its tables "static" and "dynamic" without complex scenarios, the rows of the
# models trained on clean audio. Heard SPL/DSPL, SR, SNA/DSNA, then unheard.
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
        "The thesis trains the full models with PPO for 7.5M steps on the real Replica scenes and "
        "SoundSpaces sounds; these runs clone the shortest-path oracle into the small models for "
        "minutes on the embedded `replica_like` stand-ins. Where SR comes close to the thesis's or "
        "above it on unheard sounds, the stand-ins are the reason: procedural homes are smaller and "
        "simpler, and procedural unheard sounds differ less from the heard ones than real ones do. "
        f"Where SPL/DSPL stays below, the cloned policy is the reason: it {how} "
        "and pays for each disagreement with detours. See docs/learning.md."
    )


def _audio_control(results: Sequence[EvaluationResult]) -> list[str]:
    """A line per (task, scenario, sounds) where a model and its audio-ablated control both
    ran: how many times the control's SR the model's is."""
    found: dict[tuple, dict[bool, float]] = {}
    for result in results:
        if result.agent in ("random", "oracle"):
            continue
        ablated = "no audio" in result.label
        base = result.label.replace(", no audio", "")
        key = (base, result.env.task, result.condition.scenario, result.condition.sounds)
        found.setdefault(key, {})[ablated] = result.summary["success"]
    lines = []
    for (label, task, scenario, sounds), rates in sorted(found.items()):
        if True in rates and False in rates:
            ratio = f"{rates[False] / rates[True]:.1f}x" if rates[True] > 0 else "the control never succeeded"
            lines.append(f"- {label}, {task} {scenario}, {sounds}: SR {100 * rates[False]:.1f} with audio, "
                         f"{100 * rates[True]:.1f} with the spectrogram zeroed ({ratio})")
    return lines


def _thesis_tables(tasks: Sequence[str]) -> list[str]:
    lines = []
    for task in tasks:
        path = "DSPL" if task == "dynamic" else "SPL"
        nav = "DSNA" if task == "dynamic" else "SNA"
        lines += [
            f"**The thesis, {task} AudioGoal, clean audio** - Replica, full models, 7.5M PPO steps",
            "",
            f"| Model | Heard {path} | Heard SR | Heard {nav} | Unheard {path} | Unheard SR | Unheard {nav} |",
            "|:--|--:|--:|--:|--:|--:|--:|",
            *(f"| {model} | " + " | ".join(f"{v:.1f}" for v in values) + " |"
              for model, values in THESIS_REPLICA[task].items()),
            "",
        ]
    return lines


def _gaps(results: Sequence[EvaluationResult]) -> list[str]:
    """One line per model result on clean audio: its SR and SPL/DSPL against the thesis's."""
    lines = []
    for result in results:
        if result.agent in ("random", "oracle") or result.condition.scenario != "clean":
            continue
        task = result.env.task
        model = next((m for m in THESIS_REPLICA[task] if result.label.startswith(m + " ")), None)
        if model is None or "no audio" in result.label:
            continue
        thesis = THESIS_REPLICA[task][model]
        offset = 0 if result.condition.sounds == "heard" else 3
        summary = result.summary
        primary = "dspl" if task == "dynamic" else "spl"
        lines.append(
            f"- {result.label}, {task}, {result.condition.sounds}: SR {100 * summary['success']:.1f} "
            f"(thesis {thesis[offset + 1]:.1f}, {100 * summary['success'] - thesis[offset + 1]:+.1f}), "
            f"{primary.upper()} {100 * summary[primary]:.1f} (thesis {thesis[offset]:.1f}, "
            f"{100 * summary[primary] - thesis[offset]:+.1f})"
        )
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


def _baseline_results(folder: Path) -> list[EvaluationResult]:
    data = _read_json(folder / "episodes.json") or []
    return [
        EvaluationResult(row["label"], row["agent"], EnvConfig(row["env_id"], {"scenes": row["scenes"]}),
                         Condition(row["sounds"], row["scenario"], row["scene_split"]), row["records"])
        for row in data
    ]


def _curve(log_dir: Path, tag: str) -> list[tuple[int, float]]:
    """The TensorBoard scalar ``tag`` of a run's PPO phase, as (step, value) points."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    runs = sorted((log_dir / "tb").glob("DAVNavPPO_*"))
    points: list[tuple[int, float]] = []
    for folder in runs:
        accumulator = EventAccumulator(str(folder))
        accumulator.Reload()
        if tag in accumulator.Tags().get("scalars", []):
            points += [(e.step, e.value) for e in accumulator.Scalars(tag)]
    return sorted(dict(points).items())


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


def write_report(
    plan: LearningPlan, log_root: str | Path = "runs/learning", output: str | Path = "docs/results.md"
) -> Path:
    """Write the report of the runs done so far (see the module docstring)."""
    log_root, output = Path(log_root), Path(output)
    figures = output.parent / "results"
    results: list[EvaluationResult] = []
    rows = []
    cloning_curves: dict[str, dict[str, list]] = {"static": {}, "dynamic": {}}
    ppo: dict[str, dict[str, list]] = {"static": {}, "dynamic": {}}
    missing = []
    agreements: list[float] = []
    for run in plan.runs.values():
        for seed in run.seeds:
            log_dir = _log_dir(log_root, run, seed)
            bench = _read_json(_bench_file(log_dir))
            found = _results_of(log_dir) if bench and bench.get("finished") else []
            if not found:
                missing.append(f"{run.name} (seed {seed})")
                continue
            results += found
            cloning = _read_json(log_dir / "cloning.json") or {}
            agreements.append(float(cloning.get("agreement", float("nan"))))
            label = found[0].label + (f" seed {seed}" if len(run.seeds) > 1 else "") + f" [{run.scenario}]"
            validation = {sounds: _validation_curve(cloning, sounds) for sounds in SOUNDS}
            for sounds, points in validation.items():
                cloning_curves[run.task][f"{label}, {sounds}"] = points
            success = _curve(log_dir, "nav/success") if bench["timesteps"] else []
            if success:
                ppo[run.task][label] = success
            last = " / ".join(f"{100 * points[-1][1]:.0f}" if points else "-" for points in validation.values())
            ppo_seconds = bench["seconds"] - cloning.get("seconds", 0.0)
            speed = f"{bench['timesteps'] / max(ppo_seconds, 1e-9):.0f}" if bench["timesteps"] else "-"
            record = cloning.get("record_seconds", 0.0)
            rows.append(
                f"| {run.name} | {seed} | {cloning.get('decisions', 0):,} | {cloning.get('epochs', 0)} "
                f"| {cloning.get('agreement', float('nan')):.2f} | {last} "
                f"| {bench['timesteps']:,} | {bench['seconds'] / 60:.1f} | {cloning.get('seconds', 0) / 60:.1f} "
                f"| {cloning.get('decisions', 0) / max(record, 1e-9):.0f} | {speed} | `{bench['command']}` |"
            )
    for task, scenario in sorted({(r.task, r.scenario) for r in plan.runs.values()}):
        results += _baseline_results(log_root / f"baselines-{task}-{scenario}")
    lines = [
        "# Learning benchmark",
        "",
        f"Made by `sb3-davnav bench learning` from the plan `{Path(plan.source).name}` (recipe `{plan.recipe}`, "
        f"{plan.profile} profile, {plan.scenes}); {plan.final_episodes} test episodes per sound split, "
        "deterministic actions. Heard: the training sounds in the unseen test scenes; unheard: sounds never "
        "trained on.",
        "",
    ]
    lines += [markdown_tables(results) if results else "_No run has finished yet._", ""]
    lines += [
        "## Runs",
        "",
        "| run | seed | cloned decisions | epochs | agreement with the oracle | validation SR heard / unheard (%) "
        "| PPO steps | wall time (min) | of it cloning the oracle (min) | recorded decisions/s "
        "| PPO steps/s | command |",
        "|:--|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|:--|",
        *rows,
        "",
        "Wall time includes the final evaluation of the model (the baselines are evaluated once per table, "
        "apart). Validation SR: the last evaluation during the cloning, on validation episodes.",
        "",
    ]
    if missing:
        lines += [f"Not run yet: {', '.join(missing)}.", ""]
    tasks = sorted({r.task for r in plan.runs.values()}, reverse=True)
    lines += ["## Against the thesis", "", *_thesis_tables(tasks)]
    gaps = _gaps(results) + _audio_control(results)
    if gaps:
        lines += ["How far each run is from the thesis's figure for the same model (percentage points), "
                  "and what the audio bought:", "", *gaps, ""]
    lines += [_gap_text(agreements), ""]
    for task in ("dynamic", "static"):
        if cloning_curves[task] and _plot(cloning_curves[task], figures / f"curves-{task}.png",
                                   f"{task.capitalize()} task: cloning the oracle",
                                   "cloning epoch", "validation success (%)"):
            lines += [f"![{task} learning curves](results/curves-{task}.png)", ""]
        if ppo[task] and _plot(ppo[task], figures / f"ppo-{task}.png", f"{task.capitalize()} task: PPO after cloning",
                               "PPO environment steps", "training success, last 100 episodes (%)"):
            lines += [f"![{task} PPO curves](results/ppo-{task}.png)", ""]
    output.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(output, "\n".join(lines))
    return output


# ---------------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``sb3-davnav bench learning``."""
    parser.add_argument("--config", default=str(DEFAULT_PLAN), help="the plan (default: the packaged learning.yml)")
    parser.add_argument("--runs", nargs="+", metavar="RUN", help="runs of the plan to do (default: all)")
    parser.add_argument("--log-root", default="runs/learning", help="where the runs live (default runs/learning)")
    parser.add_argument("--output", default="docs/results.md", help="the report (default docs/results.md)")
    parser.add_argument("--report-only", action="store_true", help="write the report from the runs done so far")


def main(args: argparse.Namespace | None = None, quick: bool = False) -> None:
    """Run the plan (or the runs asked for), then write the report."""
    if args is None:
        parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
        add_arguments(parser)
        args = parser.parse_args([])
    plan = load_plan(args.config)
    if not args.report_only:
        run_plan(plan, args.runs, args.log_root)
    path = write_report(plan, args.log_root, args.output)
    print(f"report: {path}")
