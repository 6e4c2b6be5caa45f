"""The learning benchmark's runner: each (run, seed) of a plan trained and evaluated in its
own folder (resumed where it was cut off, never run twice), its summary kept, and the
baselines of each table evaluated once."""

from __future__ import annotations

import shlex
from collections.abc import Sequence
from pathlib import Path

from sb3_davnav.benchmarks.learning.jobs import evaluate_baselines, lock_file, train_one
from sb3_davnav.benchmarks.learning.locks import RunLock, holder_text
from sb3_davnav.benchmarks.learning.plan import (
    DEFAULT_PLAN,
    DEFAULT_SUMMARIES,
    LearningPlan,
    RunPlan,
    baseline_name,
    bench_file,
    run_config,
    run_folder,
    table_key,
)
from sb3_davnav.benchmarks.learning.summaries import copy_json, keep_summary, read_json, summary_dir
from sb3_davnav.common.errors import InputError
from sb3_davnav.common.validation import check_int
from sb3_davnav.training.run import CLONED

__all__ = ["check_trust", "job_line", "plan_jobs", "run_plan"]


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
        folder = evaluate_baselines(plan, scenes, task, scenario, fold, log_root, progress)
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
