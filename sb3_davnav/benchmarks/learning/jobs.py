"""One (run, seed) of the learning benchmark trained and evaluated in its folder, and one
table's baselines evaluated: the work the sequential runner
(:mod:`~sb3_davnav.benchmarks.learning.runner`) and the Ray tasks
(:mod:`~sb3_davnav.benchmarks.learning.cluster`) both do."""

from __future__ import annotations

import dataclasses
import json
import os
import socket
import time
from pathlib import Path

from sb3_davnav.benchmarks.learning.plan import (
    LearningPlan,
    RunPlan,
    baseline_env,
    baseline_name,
    bench_file,
    command_of,
    run_config,
    run_folder,
)
from sb3_davnav.benchmarks.learning.summaries import baseline_records, read_json
from sb3_davnav.common.errors import InputError
from sb3_davnav.common.files import write_text_atomic
from sb3_davnav.common.threads import set_threads, worker_count
from sb3_davnav.common.versions import environment
from sb3_davnav.envs.kinds import SOUNDS, Condition
from sb3_davnav.evaluation.evaluate import AgentSpec, evaluate, markdown_tables, write_results
from sb3_davnav.training.config import TrainConfig
from sb3_davnav.training.run import env_processes, run_training

__all__ = ["evaluate_baselines", "lock_file", "train_one"]


def lock_file(log_root: Path, run: RunPlan, seed: int) -> Path:
    """The lock of (``run``, ``seed``)'s folder, beside it."""
    folder = run_folder(log_root, run, seed)
    return folder.with_name(folder.name + ".lock")


def train_one(plan: LearningPlan, run: RunPlan, seed: int, log_dir: Path, progress: bool, trust: bool,
              threads: int | None, cloned: Path | None, executor: str = "sequential") -> None:
    """Train and evaluate (run, seed) in ``log_dir`` (resuming it), its lock held; ``cloned``:
    the cloned policy of its ``start_from`` run. ``bench.json`` records each attempt (the
    executor, host and process that made it) and, at the end, the wall time."""
    cfg = run_config(plan, run, seed)
    if run.start_from is not None:
        if cloned is None or not cloned.is_file():
            raise InputError(f"{run.name} (seed {seed}) starts from {cloned}, which its run did not save")
        cfg = dataclasses.replace(cfg, init_policy=str(cloned), cloning={})
    if executor == "ray":  # a task evaluates on the CPUs it was given, in its own process
        cfg = dataclasses.replace(cfg, workers=max(1, threads or 1))
    bench = read_json(bench_file(log_dir)) or {}
    bench.setdefault("segments", [])
    here = {"executor": executor, "host": socket.gethostname(), "pid": os.getpid()}
    bench.setdefault("attempts", []).append({**here, "started": round(time.time(), 1)})
    log_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(bench_file(log_dir), json.dumps(bench, indent=1))
    resume = (log_dir / "run.json").is_file()
    print(f"{'resuming' if resume else 'starting'} {run.name} (seed {seed}) in {log_dir}", flush=True)
    set_threads(threads, env_processes(cfg))
    started = time.time()
    result = run_training(cfg, log_dir, resume=resume, progress=progress, baselines=False, trust_model_file=trust)
    if plan.split != "test":
        _evaluate_run(plan, run, cfg, result.model_path, log_dir, progress, trust)
    # The wall time of the training and of the final evaluation (on val: the benchmark's own).
    bench["segments"].append({"started": started, "seconds": round(time.time() - started, 1), **here})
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
        **here,  # who finished it
    )
    write_text_atomic(bench_file(log_dir), json.dumps(bench, indent=1))


def _evaluate_run(plan: LearningPlan, run: RunPlan, cfg: TrainConfig, model: Path, log_dir: Path,
                  progress: bool, trust: bool = False) -> None:
    """The final table of a run on ``plan.split``'s episodes (validation: val scenes, val sounds
    for 'unheard'), written where run_training writes the test set's."""
    scenarios = ["clean", "complex"] if run.complex else ["clean"]
    conditions = [Condition(sounds, scenario, plan.split) for scenario in scenarios for sounds in SOUNDS]
    agents = [AgentSpec(str(model), cfg.env, cfg.label, device="cpu", trust_model_file=trust)]
    results = evaluate(agents, conditions, plan.final_episodes, workers=worker_count(cfg.workers), progress=progress)
    write_results(results, log_dir / "evaluation")
    print("\n" + markdown_tables(results))


def evaluate_baselines(plan: LearningPlan, scenes: str, task: str, scenario: str, fold: int | str, log_root: Path,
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

