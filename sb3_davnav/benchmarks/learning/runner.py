"""The learning benchmark's runner: each (run, seed) of a plan trained and evaluated in its
own folder (resumed where it was cut off, never run twice), its summary kept, and the
baselines of each table evaluated once."""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path

from sb3_davnav.benchmarks.learning.plan import (
    DEFAULT_SUMMARIES,
    LearningPlan,
    RunPlan,
    baseline_env,
    baseline_name,
    bench_file,
    command_of,
    run_config,
    run_folder,
    table_key,
)
from sb3_davnav.benchmarks.learning.summaries import (
    baseline_records,
    copy_json,
    keep_summary,
    read_json,
    summary_dir,
)
from sb3_davnav.common.errors import InputError
from sb3_davnav.common.files import write_text_atomic
from sb3_davnav.common.threads import set_threads, worker_count
from sb3_davnav.common.validation import check_int
from sb3_davnav.common.versions import environment
from sb3_davnav.envs.kinds import SOUNDS, Condition
from sb3_davnav.evaluation.evaluate import AgentSpec, evaluate, markdown_tables, write_results
from sb3_davnav.training.config import TrainConfig
from sb3_davnav.training.run import CLONED, env_processes, run_training

__all__ = ["run_plan"]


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
    names = plan.expand(names)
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
    for scenes, task, scenario, fold in sorted({table_key(plan.runs[n]) for n in names}, key=str):
        folder = _baselines(plan, scenes, task, scenario, fold, log_root, progress)
        if folder is not None and summaries is not None:
            target = Path(summaries) / baseline_name(plan, scenes, task, scenario, fold)
            target.mkdir(parents=True, exist_ok=True)
            copy_json(folder / "episodes.json", target / "episodes.json")


def _run_one(plan: LearningPlan, run: RunPlan, seed: int, log_root: Path, progress: bool,
             summaries: str | Path | None) -> None:
    """Train and evaluate one (run, seed) unless it is finished (resuming it if it was cut
    off); a run that starts from another's cloned policy has that one done first."""
    log_dir = run_folder(log_root, run, seed)
    bench = read_json(bench_file(log_dir)) or {"segments": []}
    if bench.get("finished"):
        print(f"{log_dir}: finished already ({bench['seconds'] / 60:.1f} min)")
        if summaries is not None:
            keep_summary(log_dir, summary_dir(Path(summaries), run, seed))
        return
    cfg = run_config(plan, run, seed)
    if run.start_from is not None:
        source = plan.runs[run.start_from]
        _run_one(plan, source, seed, log_root, progress, summaries)
        cloned = run_folder(log_root, source, seed) / CLONED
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
        command=command_of(plan, run.name),
        # The cloning this run starts from is that run's, and so is its time.
        start_from=run.start_from,
        # What the figures depend on besides the plan: the sounds' fold and classes, the machine.
        sounds=cfg.env.sound_classes(),
        environment=environment(),
    )
    write_text_atomic(bench_file(log_dir), json.dumps(bench, indent=1))
    if summaries is not None:
        keep_summary(log_dir, summary_dir(Path(summaries), run, seed))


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


def _baselines(plan: LearningPlan, scenes: str, task: str, scenario: str, fold: int | str, log_root: Path,
               progress: bool) -> Path | None:
    """Evaluate the baselines of a table (and sound fold) once; their folder (None: the plan
    has none)."""
    if not plan.baselines:
        return None
    folder = log_root / baseline_name(plan, scenes, task, scenario, fold)
    if (folder / "episodes.json").is_file():
        return folder
    env = baseline_env(scenes, task, scenario, fold)
    agents = [AgentSpec(name, env, f"{name.capitalize()} (3x3 waypoints)") for name in plan.baselines]
    conditions = [Condition(sounds, scenario, plan.split) for sounds in SOUNDS]
    results = evaluate(agents, conditions, plan.final_episodes, workers=worker_count(0), progress=progress)
    folder.mkdir(parents=True, exist_ok=True)
    write_text_atomic(folder / "episodes.json", json.dumps(baseline_records(results), indent=1))
    return folder

