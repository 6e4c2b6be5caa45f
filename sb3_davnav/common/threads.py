"""How many torch threads and processes this package's jobs use.

On few cores, more torch threads than free cores make small torch ops slower, not faster
(40-60 ms floors measured on 2 cores): env worker processes run torch on one thread, and
the learner takes the cores the workers leave (:func:`set_threads`).
"""

from __future__ import annotations

import multiprocessing
import os

from sb3_davnav.common.validation import check_int

__all__ = [
    "MAX_DUMMY_ENVS",
    "learner_threads",
    "max_processes",
    "max_threads",
    "one_thread_in_workers",
    "set_threads",
    "worker_count",
]

# Envs one process steps in turn (DummyVecEnv): each keeps its scene, maps and audio buffers.
MAX_DUMMY_ENVS = 256
# The threads a user asked for (--threads) in this process; None: none asked for.
_asked: int | None = None


def _cores() -> int:
    return max(1, os.cpu_count() or 1)


def max_processes() -> int:
    """The most worker processes a job may start: four per core (at least 8), and no more
    than the open-file limit leaves room for (each worker keeps pipes open in the parent)."""
    limit = max(8, 4 * _cores())
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
        if soft != resource.RLIM_INFINITY:
            limit = min(limit, max(1, (int(soft) - 64) // 4))
    except (ImportError, OSError, ValueError):
        pass
    return limit


def max_threads() -> int:
    """The most torch threads a process may ask for: four per core (at least 8)."""
    return max(8, 4 * _cores())


def set_threads(threads: int | None, other_processes: int = 0) -> int:
    """Set torch's threads in this process: ``threads``, or by default the cores left by
    ``other_processes`` busy workers (at least one, at most torch's default). Returns it."""
    import torch

    global _asked
    if threads is None:
        threads = max(1, _cores() - other_processes)
        threads = min(threads, torch.get_num_threads())
        _asked = None
    else:
        threads = _asked = check_int("threads", threads, 1, max_threads())
    torch.set_num_threads(threads)
    return threads


def learner_threads(current: int) -> int:
    """The torch threads of a phase in which the env workers wait (the cloning's epochs): the
    threads asked for with :func:`set_threads` (``--threads``) when some were, else every
    core (at least ``current``)."""
    return _asked if _asked is not None else max(current, _cores())


def one_thread_in_workers() -> None:
    """In a worker process (one with a parent), run torch on one thread: several threads
    per worker only contend for the cores. Does nothing in the main process."""
    if multiprocessing.parent_process() is not None:
        import torch

        torch.set_num_threads(1)


def worker_count(requested: int) -> int:
    """``requested`` processes, or one per core for 0; a negative count or one over
    :func:`max_processes` is an :class:`~sb3_davnav.common.errors.InputError` naming ``workers``."""
    requested = check_int("workers", requested, 0, max_processes())
    return requested if requested > 0 else _cores()
