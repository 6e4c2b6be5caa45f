"""The soak command: reports at intervals, memory and open files measured, envs closed."""

from __future__ import annotations

from sb3_davnav.benchmarks import soak
from sb3_davnav.cli import main


def test_soak_reports_memory_and_open_files_and_closes_its_envs():
    lines: list[str] = []
    configs = {
        "raw": ("AudioGoal-v0", {"scenes": "replica_like", "split": "val"}),
        "waypoints": ("DynamicAudioGoal-v0", {"scenes": "replica_like", "split": "val", "action_space": "waypoints",
                                              "maps": ["geometric"], "map_size": 32}),
    }
    before = soak.open_files()
    reports = soak.run(steps=50, report_every=20, block=15, configs=configs, print_fn=lines.append)
    assert [r["steps"] for r in reports] == [20, 40, 50]
    assert all(r["rss_mib"] > 50 and r["steps_per_second"] > 0 and r["open_files"] >= 0 for r in reports)
    # The envs cached depth images and spectrograms: the caches' share is counted, and is part of RSS.
    assert all(0 < r["cache_mib"] < r["rss_mib"] and r["rest_mib"] == r["rss_mib"] - r["cache_mib"] for r in reports)
    assert "caches" in lines[1] and "without the caches" in lines[-1]
    assert "[waypoints]" in lines[1] and lines[-1].startswith("soak done: RSS")
    assert soak.open_files() == before  # every env it made is closed


def test_soak_refuses_bad_counts(capsys):
    assert main(["soak", "--steps", "0"]) == 2
    assert "steps must be an integer >= 1, got 0" in capsys.readouterr().err


def test_cached_bytes_counts_each_array_of_the_live_caches_once():
    import numpy as np

    from sb3_davnav.common.caching import LRUCache, cached_bytes

    before = cached_bytes()
    cache = LRUCache(4)
    shared = np.zeros(1000)  # 8,000 bytes
    cache.put("a", shared)
    cache.put("b", (shared, shared[:10], {"x": np.zeros(10, np.float32)}))  # a view of it, and 40 bytes
    assert cached_bytes() - before == 8040
    cache.clear()
    assert cached_bytes() == before


def test_ctrl_c_ends_the_soak_with_the_summary_of_the_steps_done():
    lines: list[str] = []

    def print_then_interrupt(line: str) -> None:
        lines.append(line)
        if len(lines) == 3:  # the second report line: Ctrl-C
            raise KeyboardInterrupt

    configs = {"raw": ("AudioGoal-v0", {"scenes": "replica_like", "split": "val"})}
    before = soak.open_files()
    reports = soak.run(steps=1000, report_every=10, block=15, configs=configs, print_fn=print_then_interrupt)
    assert [r["steps"] for r in reports] == [10, 20]
    assert lines[3] == "soak interrupted after 20 of 1,000 steps" and lines[-1].startswith("soak done: RSS")
    assert "at 10 steps (a quarter in)" in lines[-1]
    assert soak.open_files() == before


def test_the_summary_gives_the_ranges_from_a_quarter_in():
    def row(steps, rss, cache):
        return {"steps": steps, "rss_mib": rss, "cache_mib": cache, "rest_mib": rss - cache, "open_files": 5}

    # The first report (the caches filling) is left out of the ranges; the rest swings against the caches.
    reports = [row(10, 1000, 200), row(25, 2000, 1200), row(50, 2100, 1000), row(75, 2050, 1250), row(100, 2040, 1100)]
    line = soak.summary(reports, 100, 5, 5)
    assert line.startswith("soak done: RSS 2000 MiB at 25 steps (a quarter in), 2040 MiB at the end (+40 MiB, +2.0%)")
    assert "2000-2100 MiB from a quarter in; without the caches 800-1100 MiB" in line
    assert "from a quarter in (800 then, 940 at the end)" in line
    assert line.endswith("open files 5 before, 5 at the end, 5 with the last env closed")


def test_one_cache_budget_per_process_bounds_every_cache_of_a_group(monkeypatch):
    import numpy as np
    import pytest

    from sb3_davnav.common import caching
    from sb3_davnav.common.caching import BUDGET_SHARES, LRUCache, cache_budget_mb, group_bytes, set_cache_budget

    assert abs(sum(BUDGET_SHARES.values()) - 1.0) < 1e-9
    monkeypatch.delenv(caching.CACHE_MB_ENV, raising=False)
    assert cache_budget_mb() == caching.DEFAULT_CACHE_MB
    monkeypatch.setenv(caching.CACHE_MB_ENV, "2")
    assert cache_budget_mb() == 2.0
    limit = int(2 * 2**20 * BUDGET_SHARES["rir_spectra"])  # about 0.5 MiB
    scenes = [LRUCache(1 << 30, 1 << 30, group="rir_spectra") for _ in range(3)]  # e.g. three scenes' caches
    before = group_bytes()["rir_spectra"]
    block = np.zeros(2**14, np.float32)  # 64 KiB
    for i in range(30):
        scenes[i % 3].put(i, block, block.nbytes)
        assert group_bytes()["rir_spectra"] - before <= max(limit, 0) + block.nbytes
    assert all(len(c) >= 1 for c in scenes) and sum(len(c) for c in scenes) < 30
    set_cache_budget(64)  # from Python, over the variable
    assert cache_budget_mb() == 64
    set_cache_budget(None)
    monkeypatch.setenv(caching.CACHE_MB_ENV, "lots")
    with pytest.raises(ValueError, match="SB3_DAVNAV_CACHE_MB must be a positive number of MiB, got 'lots'"):
        cache_budget_mb()
    with pytest.raises(ValueError, match="group must be one of"):
        LRUCache(4, group="everything")


def test_soak_in_worker_processes_reports_rss_per_worker():
    lines: list[str] = []
    configs = {"raw": ("AudioGoal-v0", {"scenes": "replica_like", "split": "val"})}
    results = soak.run_workers(2, steps=20, report_every=10, block=15, configs=configs, cache_mb=64,
                               print_fn=lines.append)
    assert len(results) == 2 and all([r["steps"] for r in rows] == [10, 20] for rows in results)
    assert "cache budget 64 MiB per process" in lines[0] and "RSS per worker" in lines[-1]


def test_freed_cache_memory_goes_back_to_the_system_at_most_every_few_seconds(monkeypatch):
    import ctypes.util

    from sb3_davnav.common.caching import TRIM_ENV, release_freed_memory

    monkeypatch.setenv(TRIM_ENV, "off")
    assert release_freed_memory() is False
    monkeypatch.delenv(TRIM_ENV)

    if ctypes.util.find_library("c") is None or not hasattr(ctypes.CDLL(None), "malloc_trim"):
        assert release_freed_memory(force=True) is False
        return
    assert release_freed_memory(force=True) is True
    assert release_freed_memory() is False  # rate-limited: envs call it at every reset
