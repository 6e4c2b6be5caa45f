"""Soak test: many env steps in one process, with its resident memory and open files
(``sb3-davnav soak``).

The envs cycle through configurations (both tasks, both scene families, every split and
sound split, clean and complex audio, raw, waypoint and continuous actions, with and
without maps): each configuration gets a new env for ``block`` steps of a random agent
(valid actions only, STOP rarely, so episodes run long as a learner's do), then the env is
closed. Every ``report_every`` steps a line gives the steps, the rate, the resident memory
(RSS), what of it the bounded in-memory caches hold (the arrays of every live cache,
:func:`sb3_davnav.common.caching.cached_bytes`), the rest (RSS minus the caches) and the open file
descriptors. The summary compares the first quarter of the steps with the end, for RSS and
for the rest: caches grow until they reach their bounds, which takes many scenes; the rest
that keeps growing, or descriptors that pile up, is a leak. Ctrl-C ends a soak early with
the summary of the steps done.
"""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Generator
from typing import Any

import numpy as np

from sb3_davnav.common.caching import cached_bytes
from sb3_davnav.common.validation import check_int

__all__ = ["CONFIGS", "main", "open_files", "resident_mib", "run", "run_workers"]

# name -> (env id, kwargs); cycled through, one block of steps each.
CONFIGS: dict[str, tuple[str, dict[str, Any]]] = {
    "raw static replica train": ("AudioGoal-v0", {"scenes": "replica_like"}),
    "raw dynamic mp3d train complex": (
        "DynamicAudioGoal-v0", {"scenes": "mp3d_like", "complex_scenarios": True, "dynamic_fraction": 1.0},
    ),
    "waypoints 3x3 + geometric, dynamic replica val unheard": (
        "DynamicAudioGoal-v0",
        {"scenes": "replica_like", "split": "val", "sounds": "val", "action_space": "waypoints", "maps": ["geometric"],
         "map_size": 64},
    ),
    "waypoints 9x9 + both maps, static mp3d test": (
        "AudioGoal-v0",
        {"scenes": "mp3d_like", "split": "test", "action_space": "waypoints", "waypoint_grid": 9,
         "maps": ["geometric", "acoustic"], "map_size": 64},
    ),
    "continuous, dynamic replica test unheard complex": (
        "DynamicAudioGoal-v0",
        {"scenes": "replica_like", "split": "test", "sounds": "unheard", "action_space": "continuous",
         "complex_scenarios": True},
    ),
    "raw static mp3d val, oracle actions": ("AudioGoal-v0", {"scenes": "mp3d_like", "split": "val",
                                                               "oracle_actions": True}),
}


def resident_mib() -> float:
    """This process's resident memory (VmRSS) in MiB; the peak where /proc is missing."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def open_files() -> int:
    """This process's open file descriptors (-1 where the system does not tell)."""
    for folder in ("/proc/self/fd", "/dev/fd"):
        try:
            return len(os.listdir(folder)) - 1  # listdir's own descriptor
        except OSError:
            continue
    return -1


def _random_action(env: Any, obs: dict, rng: np.random.Generator) -> Any:
    """A valid random action that rarely stops (one step in fifty)."""
    space = env.action_space
    if not hasattr(space, "n"):
        return rng.uniform(space.low, space.high).astype(space.dtype)
    stop = space.n // 2 if "action_mask" in obs else 0
    if rng.random() < 0.02:
        return stop
    if "action_mask" in obs:
        allowed = np.flatnonzero(obs["action_mask"] > 0.5)
        allowed = allowed[allowed != stop]
        return int(rng.choice(allowed)) if len(allowed) else stop
    return int(rng.integers(1, space.n))


def _steps(
    configs: dict[str, tuple[str, dict[str, Any]]], block: int, seed: int
) -> Generator[tuple[str, int], None, None]:
    """Run the configurations in turn, ``block`` steps each; yields (config, episodes
    ended) after every step."""
    import gymnasium as gym

    from sb3_davnav.envs import register_envs

    register_envs()

    rng = np.random.default_rng(seed)
    for name, (env_id, kwargs) in itertools.cycle(configs.items()):
        env = gym.make(env_id, max_episode_steps=200, **kwargs)
        try:
            obs, _ = env.reset(seed=int(rng.integers(1 << 30)))
            for _ in range(block):
                obs, _, terminated, truncated, _ = env.step(_random_action(env, obs, rng))
                ended = int(terminated or truncated)
                if ended:
                    obs, _ = env.reset()
                yield name, ended
        finally:
            env.close()


def run(
    steps: int = 1_000_000,
    report_every: int = 50_000,
    block: int = 2_000,
    seed: int = 0,
    configs: dict[str, tuple[str, dict[str, Any]]] | None = None,
    print_fn: Any = print,
) -> list[dict[str, float]]:
    """Run ``steps`` env steps (decisions) over :data:`CONFIGS`, ``block`` steps per env;
    returns (and prints) a report every ``report_every`` steps and at the end: ``steps``,
    ``seconds``, ``steps_per_second``, ``rss_mib``, ``cache_mib`` (the caches' arrays),
    ``rest_mib`` (RSS minus them), ``open_files``, ``episodes``."""
    import torch

    steps = check_int("steps", steps, 1)
    report_every = check_int("report_every", report_every, 1)
    block = check_int("block", block, 1)
    torch.set_num_threads(1)
    reports: list[dict[str, float]] = []
    files_before, rss_before = open_files(), resident_mib()
    print_fn(f"soak: {steps:,} steps over {len(configs or CONFIGS)} env configurations, {block:,} steps per env; "
             f"before: RSS {rss_before:.0f} MiB, {files_before} open files")
    started = last = time.perf_counter()
    episodes = done = 0
    name = ""

    def report() -> None:
        nonlocal last
        now = time.perf_counter()
        rss, cache = resident_mib(), cached_bytes() / 2**20
        row = {
            "steps": done,
            "seconds": now - started,
            "steps_per_second": (done - (reports[-1]["steps"] if reports else 0)) / max(now - last, 1e-9),
            "rss_mib": rss,
            "cache_mib": cache,
            "rest_mib": rss - cache,
            "open_files": open_files(),
            "episodes": episodes,
        }
        last = time.perf_counter()  # the cache count is not the envs' time
        reports.append(row)
        print_fn(f"{done:>10,} steps  {row['seconds']:7.0f} s  {row['steps_per_second']:6.0f} steps/s  "
                 f"RSS {rss:6.0f} MiB = caches {cache:6.0f} + rest {rss - cache:6.0f}  "
                 f"open files {row['open_files']}  episodes {episodes:,}  [{name}]")

    stepping = _steps(configs or CONFIGS, block, seed)
    try:
        for done, (name, ended) in enumerate(stepping, start=1):  # noqa: B007 (report() reads name)
            episodes += ended
            if done % report_every == 0 or done == steps:
                report()
            if done == steps:
                break
    except KeyboardInterrupt:  # Ctrl-C: the summary of the steps done so far
        print_fn(f"soak interrupted after {done:,} of {steps:,} steps")
        if done and (not reports or reports[-1]["steps"] != done):
            report()
        if not reports:
            return reports
        steps = done
    finally:
        stepping.close()  # closes the last env
    print_fn(summary(reports, steps, files_before, open_files()))
    return reports


def summary(reports: list[dict[str, float]], steps: int, files_before: int, files_after: int) -> str:
    """The last line of a soak: RSS a quarter in (the caches have filled) against the end, and
    the range of RSS and of the rest (RSS minus the caches' arrays) over the reports from a
    quarter in. The rest swings against the caches (memory they free stays with the
    allocator for their next entries), so its range says more than its two end points."""
    first = next((i for i, r in enumerate(reports) if r["steps"] >= steps / 4), 0)
    filled, late, end = reports[first], reports[first:], reports[-1]
    growth = end["rss_mib"] - filled["rss_mib"]
    rss = [r["rss_mib"] for r in late]
    rest = [r["rest_mib"] for r in late]
    return (f"soak done: RSS {filled['rss_mib']:.0f} MiB at {int(filled['steps']):,} steps (a quarter in), "
            f"{end['rss_mib']:.0f} MiB at the end ({growth:+.0f} MiB, {100 * growth / filled['rss_mib']:+.1f}%), "
            f"{min(rss):.0f}-{max(rss):.0f} MiB from a quarter in; without the caches {min(rest):.0f}-{max(rest):.0f} "
            f"MiB from a quarter in ({filled['rest_mib']:.0f} then, {end['rest_mib']:.0f} at the end); "
            f"open files {files_before} before, {end['open_files']} at the end, {files_after} with the last env closed")


def _worker(args: tuple) -> list[dict[str, float]]:
    steps, report_every, block, seed, configs, cache_mb = args
    if cache_mb is not None:
        from sb3_davnav.common.caching import set_cache_budget

        set_cache_budget(cache_mb)
    return run(steps, report_every, block, seed, configs, print_fn=lambda *_: None)


def run_workers(
    workers: int,
    steps: int = 5_000,
    report_every: int = 1_000,
    block: int = 2_000,
    seed: int = 0,
    configs: dict[str, tuple[str, dict[str, Any]]] | None = None,
    cache_mb: float | None = None,
    print_fn: Any = print,
) -> list[list[dict[str, float]]]:
    """``workers`` processes (spawned, as ``SubprocVecEnv`` workers are) each soak ``steps``
    steps (seeds ``seed``, ``seed + 1``...) with their own caches, under this process's
    cache budget (or ``cache_mb``); prints, per report, the RSS per worker (mean and
    largest), their sum, the caches' mean and the steps/s per worker and in all. Returns
    each worker's reports."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from sb3_davnav.common.caching import cache_budget_mb

    workers = check_int("workers", workers, 1)
    budget = cache_budget_mb() if cache_mb is None else float(cache_mb)
    print_fn(f"soak: {workers} worker processes, {steps:,} steps each, cache budget {budget:.0f} MiB per process")
    jobs = [(steps, report_every, block, seed + i, configs, budget) for i in range(workers)]
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
        results = list(pool.map(_worker, jobs))
    for rows in zip(*results):
        rss = [r["rss_mib"] for r in rows]
        rate = [r["steps_per_second"] for r in rows]
        print_fn(f"{int(rows[0]['steps']):>10,} steps  RSS per worker {np.mean(rss):6.0f} MiB "
                 f"(largest {max(rss):.0f}), "
                 f"{sum(rss):7.0f} MiB in all; caches {np.mean([r['cache_mib'] for r in rows]):5.0f} MiB per worker; "
                 f"{np.mean(rate):5.0f} steps/s per worker, {sum(rate):6.0f} in all")
    return results


def main(steps: int = 1_000_000, report_every: int = 50_000, block: int = 2_000, seed: int = 0,
         workers: int = 1) -> None:
    """``sb3-davnav soak``."""
    if workers > 1:
        run_workers(workers, steps, report_every, block, seed)
    else:
        run(steps, report_every, block, seed)
