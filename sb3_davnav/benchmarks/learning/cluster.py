"""The learning benchmark on a Ray cluster (``sb3-davnav bench learning --ray [ADDRESS]``):
each (run, seed) one Ray task of ``task_cpus`` CPUs, a ``start_from`` run's task depending on
its source's (whose cloned policy travels with its result), each table's baselines one task.
A task returns its small summary to the driver, which writes it under ``summaries``: no
shared file system is needed. Where the log root is shared, a retried task resumes from the
checkpoints of the one that was lost; a task whose worker or node dies is retried (Ray's
``max_retries``). Ray is the ``cluster`` extra: ``pip install 'sb3-davnav[cluster]'``."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_davnav.benchmarks.learning.jobs import evaluate_baselines, lock_file, train_one
from sb3_davnav.benchmarks.learning.locks import RunLock
from sb3_davnav.benchmarks.learning.plan import LearningPlan, baseline_name, bench_file, run_folder, table_key
from sb3_davnav.benchmarks.learning.summaries import keep_summary, read_json, summary_dir
from sb3_davnav.common.errors import InputError
from sb3_davnav.common.files import write_bytes_atomic, write_text_atomic
from sb3_davnav.training.run import CLONED

__all__ = ["RETRIES", "run_on_ray"]

# How often a task whose worker process or node died is run again.
RETRIES = 3


def _job(plan: LearningPlan, name: str, seed: int, log_root: str, trust: bool, threads: int,
         source: dict | None, give_cloned: bool) -> dict[str, Any]:
    """A Ray task: (``name``, ``seed``) trained and evaluated on this node (resumed where a
    shared log root holds a lost attempt's checkpoints); its summary's files as text, and its
    cloned policy's bytes when ``give_cloned`` (a ``start_from`` run depends on it)."""
    run = plan.runs[name]
    root = Path(log_root)
    log_dir = run_folder(root, run, seed)
    with RunLock(lock_file(root, run, seed)) as lock:
        lock.acquire(wait=True)
        if not (read_json(bench_file(log_dir)) or {}).get("finished"):
            cloned = None
            if run.start_from is not None:
                cloned = run_folder(root, plan.runs[run.start_from], seed) / CLONED
                if not cloned.is_file() and source and source.get("cloned"):  # the source ran on another node
                    cloned.parent.mkdir(parents=True, exist_ok=True)
                    write_bytes_atomic(cloned, source["cloned"])
            train_one(plan, run, seed, log_dir, False, trust, threads, cloned, executor="ray")
    with tempfile.TemporaryDirectory() as folder:
        kept = keep_summary(log_dir, Path(folder) / "summary")
        files = {p.relative_to(kept).as_posix(): p.read_text() for p in sorted(kept.rglob("*")) if p.is_file()}
    cloned_file = log_dir / CLONED
    return {"run": name, "seed": seed, "files": files,
            "cloned": cloned_file.read_bytes() if give_cloned and cloned_file.is_file() else None}


def _baselines_job(plan: LearningPlan, key: tuple[str, str, str, int | str], log_root: str) -> str | None:
    """A Ray task: the baselines of one table, evaluated on this node; their episodes.json."""
    scenes, task, scenario, fold = key
    folder = evaluate_baselines(plan, scenes, task, scenario, fold, Path(log_root), False)
    return None if folder is None else (folder / "episodes.json").read_text()


def _with_sources(plan: LearningPlan, jobs: Sequence[tuple[str, int]]) -> list[tuple[str, int]]:
    """``jobs`` with the (source, seed) of each ``start_from`` run put before it (as the
    sequential runner trains a run's source first)."""
    out: list[tuple[str, int]] = []
    for name, seed in jobs:
        source = plan.runs[name].start_from
        if source is not None and (source, seed) not in out:
            out.append((source, seed))
        if (name, seed) not in out:
            out.append((name, seed))
    return out


def _ray_init(ray: Any, address: str) -> bool:
    """Connect to (or start) Ray unless this process already did; whether it did it here."""
    if ray.is_initialized():
        return False
    if address or os.environ.get("RAY_ADDRESS"):  # a cluster's workers keep their own environment
        ray.init(address=address or None)
        return True
    # A local Ray: the user's own classes (bench learning --trust-model-file) import in its workers as here.
    path = os.pathsep.join(p for p in [os.getcwd(), os.environ.get("PYTHONPATH", "")] if p)
    ray.init(include_dashboard=False, runtime_env={"env_vars": {"PYTHONPATH": path}})
    return True


def run_on_ray(plan: LearningPlan, jobs: Sequence[tuple[str, int]], log_root: Path, summaries: str | Path | None,
               address: str, trust: bool = False, baselines: bool = True, threads: int | None = None,
               task_cpus: int = 1, retries: int = RETRIES) -> None:
    """Run ``jobs`` as Ray tasks and write each finished one's summary under ``summaries``.

    :param address: the cluster ("": a local Ray, or the one ``RAY_ADDRESS`` names; ``auto``:
        the running one; ``host:port``); a Ray this process started is shut down at the end
    :param threads: torch threads of each task (None: ``task_cpus``)
    :param task_cpus: the CPUs each task asks for
    :param retries: how often a task whose worker or node died runs again
    """
    try:
        import ray
    except ImportError:
        raise InputError("--ray needs Ray, which is not installed: pip install 'sb3-davnav[cluster]'") from None
    started = _ray_init(ray, address)
    try:
        job = ray.remote(num_cpus=task_cpus, max_retries=retries)(_job)
        sources = {(plan.runs[n].start_from, s) for n, s in jobs if plan.runs[n].start_from}
        refs: dict[tuple[str, int], Any] = {}
        for name, seed in _with_sources(plan, jobs):
            start_from = plan.runs[name].start_from
            source = refs.get((start_from, seed)) if start_from else None
            refs[(name, seed)] = job.remote(plan, name, seed, str(log_root), trust, threads or task_cpus, source,
                                            (name, seed) in sources)
        pending: dict[Any, Any] = {ref: key for key, ref in refs.items()}
        if baselines and plan.baselines:
            table = ray.remote(num_cpus=task_cpus, max_retries=retries)(_baselines_job)
            for key in sorted({table_key(plan.runs[n]) for n, _ in jobs}, key=str):
                pending[table.remote(plan, key, str(log_root))] = key
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            key = pending.pop(done[0])
            _write(plan, key, ray.get(done[0]), summaries)
    finally:
        if started:
            ray.shutdown()


def _write(plan: LearningPlan, key: tuple, result: Any, summaries: str | Path | None) -> None:
    """A finished task's result, written by the driver: a (run, seed)'s summary or a table's baselines."""
    if isinstance(result, dict):
        bench = read_json_text(result["files"].get("bench.json", "{}"))
        print(f"{result['run']} (seed {result['seed']}): finished on {bench.get('host', '?')} "
              f"(process {bench.get('pid', '?')}, {bench.get('seconds', 0) / 60:.1f} min)", flush=True)
        if summaries is not None:
            target = summary_dir(Path(summaries), plan.runs[result["run"]], result["seed"])
            for name, text in result["files"].items():
                (target / name).parent.mkdir(parents=True, exist_ok=True)
                write_text_atomic(target / name, text)
    elif result is not None and summaries is not None:
        target = Path(summaries) / baseline_name(plan, *key)
        target.mkdir(parents=True, exist_ok=True)
        write_text_atomic(target / "episodes.json", result)


def read_json_text(text: str) -> dict:
    """``text`` as a JSON object (empty when it is none)."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError:
        return {}
    return data if isinstance(data, dict) else {}
