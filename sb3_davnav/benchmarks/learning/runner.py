"""The learning benchmark's runner: each (run, seed) of a plan trained and evaluated in its
own folder (resumed where it was cut off, never run twice), its summary kept, and the
baselines of each table evaluated once."""

from __future__ import annotations

import dataclasses
import json
import os
import shlex
import socket
import time
from collections.abc import Sequence
from pathlib import Path

from sb3_davnav.benchmarks.learning.locks import RunLock, holder_text
from sb3_davnav.benchmarks.learning.plan import (
    DEFAULT_PLAN,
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

__all__ = ["check_trust", "job_line", "plan_jobs", "run_plan", "train_one"]


def plan_jobs(plan: LearningPlan, names: Sequence[str] | None = None,
              seeds: Sequence[int] | None = None) -> list[tuple[str, int]]:
    """The (run, seed)s of the runs ``names`` (all by default; a fold entry stands for its
    runs), in the plan's order; ``seeds``: only these of each run's seeds (to spread one run's
    seeds over processes or machines); a seed no run asked for is an InputError."""
    names = plan.expand(names)
    if seeds is None:
        return [(name, seed) for name in names for seed in plan.runs[name].seeds]
    wanted = {check_int("seeds", seed, 0) for seed in seeds}
    missing = sorted(wanted - {seed for name in names for seed in plan.runs[name].seeds})
    if missing:
        raise InputError(f"--seeds {' '.join(map(str, missing))}: no run of {', '.join(names)} has "
                         f"{'that seed' if len(missing) == 1 else 'those seeds'}")
    return [(name, seed) for name in names for seed in plan.runs[name].seeds if seed in wanted]


def job_line(plan: LearningPlan, name: str, seed: int) -> str:
    """The options of ``sb3-davnav bench learning`` that do one (run, seed) (``--list``'s line)."""
    config = "" if Path(plan.source) == DEFAULT_PLAN else f"--config {shlex.quote(plan.source)} "
    return f"{config}--runs {shlex.quote(name)} --seeds {seed}"


def check_trust(plan: LearningPlan, jobs: Sequence[tuple[str, int]], trust: bool) -> None:
    """Every class the runs name (a dotted policy or features extractor of the user's own) is
    admitted, before anything trains: untrusted, a class outside the allow-list is refused in
    one line naming --trust-model-file; trusted, it is imported now."""
    for name in dict.fromkeys(name for name, _ in jobs):
        run = plan.runs[name]
        run_config(plan, run, run.seeds[0]).resolve(trust, f"learning plan {plan.source}, run {name}")


def run_plan(
    plan: LearningPlan,
    names: Sequence[str] | None = None,
    log_root: str | Path = "runs/learning",
    progress: bool = True,
    summaries: str | Path | None = DEFAULT_SUMMARIES,
    seeds: Sequence[int] | None = None,
    trust: bool = False,
    baselines: bool = True,
    threads: int | None = None,
    ray: str | None = None,
    task_cpus: int = 1,
) -> None:
    """Train and evaluate the runs ``names`` (all by default) that are not finished yet,
    resuming the ones that were cut off, then evaluate the baselines of their tables; each
    finished (run, seed) and baseline is copied, small, to ``summaries`` (None: not).

    :param seeds: only these of each run's seeds (:func:`plan_jobs`)
    :param trust: admit the classes of the user's own a run names (``--trust-model-file``)
    :param baselines: evaluate the baselines of the runs' tables (``--no-baselines``: another
        process or machine does)
    :param threads: torch threads of each (run, seed) (None: the cores its env workers leave)
    :param ray: run each (run, seed) as a task of the Ray cluster at this address ("": a
        local Ray, or the one ``RAY_ADDRESS`` names; ``auto``: the running one); None: one
        after another in this process (:mod:`~sb3_davnav.benchmarks.learning.cluster`)
    :param task_cpus: the CPUs a Ray task asks for (its torch threads unless ``threads``)
    """
    log_root = Path(log_root)
    jobs = plan_jobs(plan, names, seeds)
    check_trust(plan, jobs, trust)
    if ray is not None:
        from sb3_davnav.benchmarks.learning.cluster import run_on_ray

        run_on_ray(plan, jobs, log_root, summaries, ray, trust=trust, baselines=baselines,
                   threads=threads, task_cpus=task_cpus)
        return
    for name, seed in jobs:
        _run_one(plan, plan.runs[name], seed, log_root, progress, summaries, trust=trust, threads=threads)
    if not baselines:
        return
    for scenes, task, scenario, fold in sorted({table_key(plan.runs[n]) for n, _ in jobs}, key=str):
        folder = _baselines(plan, scenes, task, scenario, fold, log_root, progress)
        if folder is not None and summaries is not None:
            target = Path(summaries) / baseline_name(plan, scenes, task, scenario, fold)
            target.mkdir(parents=True, exist_ok=True)
            copy_json(folder / "episodes.json", target / "episodes.json")


def _run_one(plan: LearningPlan, run: RunPlan, seed: int, log_root: Path, progress: bool,
             summaries: str | Path | None, trust: bool = False, threads: int | None = None,
             wait: bool = False) -> None:
    """Train and evaluate one (run, seed) unless it is finished (resuming it if it was cut
    off); a run that starts from another's cloned policy has that one done first. The (run,
    seed)'s lock (:class:`~sb3_davnav.benchmarks.learning.locks.RunLock`) is held meanwhile:
    held by another process, the (run, seed) is skipped here (``wait``: waited for)."""
    log_dir = run_folder(log_root, run, seed)
    if not _finished(log_dir):
        with RunLock(lock_file(log_root, run, seed)) as lock:
            if not lock.acquire(wait):
                print(f"{log_dir}: {holder_text(lock.holder())} is running it; skipped here", flush=True)
                return
            if not _finished(log_dir):  # it may have finished while this process waited
                cloned = None
                if run.start_from is not None:
                    source = plan.runs[run.start_from]
                    _run_one(plan, source, seed, log_root, progress, summaries, trust, threads, wait=True)
                    cloned = run_folder(log_root, source, seed) / CLONED
                train_one(plan, run, seed, log_dir, progress, trust, threads, cloned)
    if summaries is not None:
        keep_summary(log_dir, summary_dir(Path(summaries), run, seed))


def _finished(log_dir: Path) -> bool:
    bench = read_json(bench_file(log_dir)) or {}
    if bench.get("finished"):
        print(f"{log_dir}: finished already ({bench['seconds'] / 60:.1f} min)")
    return bool(bench.get("finished"))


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

