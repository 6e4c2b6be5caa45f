"""The package's version, and what a run's figures depend on besides its settings.

:data:`__version__` is read by the package's face and the files a run writes;
:func:`environment` collects the versions of the packages that decide the figures, the CPU,
the instruction set torch dispatches to and the thread counts, which ``run.json``, a model's
metadata and the benchmark's kept summaries record (docs/guide/reproducibility.md says what
repeats). Importing this module loads nothing heavy: torch is imported when
:func:`environment` is called.
"""

from __future__ import annotations

import os
import platform
from importlib import metadata

__version__ = "0.1.0"

__all__ = ["PINNED_PACKAGES", "__version__", "cpu_model", "environment"]

# The distributions whose versions decide the figures (constraints.txt pins them).
PINNED_PACKAGES = ("torch", "numpy", "scipy", "gymnasium", "stable-baselines3", "sb3-contrib")


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else :func:`platform.processor`)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as file:
            for line in file:
                if line.lower().startswith(("model name", "hardware", "cpu model")):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def _version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def environment() -> dict:
    """What the figures of a run depend on besides its settings: ``python``, the versions of
    :data:`PINNED_PACKAGES` (None: not installed) and sb3-davnav's, the ``platform``, the
    ``cpu`` model, ``cpu_count``, the instruction set torch dispatches to
    (``torch.backends.cpu.get_cpu_capability()``: ``AVX2``, ``AVX512``...), torch's intra-
    and inter-op ``threads`` of this process and the thread variables of the environment."""
    import torch

    try:
        capability = str(torch.backends.cpu.get_cpu_capability())
    except (AttributeError, RuntimeError):  # an old torch
        capability = "unknown"
    return {
        "python": platform.python_version(),
        "packages": {name: _version(name) for name in PINNED_PACKAGES},
        "sb3_davnav": __version__,
        "platform": platform.platform(),
        "cpu": cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpu_capability": capability,
        "threads": {
            "torch": torch.get_num_threads(),
            "torch_interop": torch.get_num_interop_threads(),
            **{name: os.environ[name] for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS") if name in os.environ},
        },
    }
