"""How many torch threads and processes this package's jobs use.

On few cores, more torch threads than free cores make small torch ops slower, not faster
(40-60 ms floors measured on 2 cores): env worker processes run torch on one thread, and
the learner takes the cores the workers leave (:func:`set_threads`).
"""

from __future__ import annotations

import multiprocessing
import os

from sb3_davnav.common.validation import check_int

__all__ = ["set_threads", "one_thread_in_workers", "worker_count"]


def set_threads(threads: int | None, other_processes: int = 0) -> int:
    """Set torch's threads in this process: ``threads``, or by default the cores left by
    ``other_processes`` busy workers (at least one, at most torch's default). Returns it."""
    import torch

    if threads is None:
        threads = max(1, (os.cpu_count() or 1) - other_processes)
        threads = min(threads, torch.get_num_threads())
    else:
        threads = check_int("threads", threads, 1)
    torch.set_num_threads(threads)
    return threads


def one_thread_in_workers() -> None:
    """In a worker process (one with a parent), run torch on one thread: several threads
    per worker only contend for the cores. Does nothing in the main process."""
    if multiprocessing.parent_process() is not None:
        import torch

        torch.set_num_threads(1)


def worker_count(requested: int) -> int:
    """``requested`` processes, or one per core for 0."""
    return requested if requested > 0 else max(1, os.cpu_count() or 1)
