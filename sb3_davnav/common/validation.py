"""Argument checks shared by every module, with one message format.

A wrong type raises :class:`~sb3_davnav.common.errors.InputTypeError` (a ``TypeError``), a wrong
value :class:`~sb3_davnav.common.errors.InputError` (a ``ValueError``); each message names the
field, the value given and what is allowed, e.g. ``max_order must be an integer in [0, 6],
got 9``. Each check returns the value in its plain Python type (``int``, ``float``).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Collection, Iterable, Sequence
from typing import Any, TypeVar

import numpy as np

from sb3_davnav.common.errors import InputError, InputTypeError

__all__ = [
    "MAX_SEED",
    "available_memory",
    "check_action",
    "check_choice",
    "check_device",
    "check_int",
    "check_number",
    "check_point",
    "check_positive",
    "check_rollout_memory",
    "check_subset",
    "is_int",
    "is_number",
]

T = TypeVar("T")
# Seeds are numpy's and gymnasium's: non-negative and within 32 bits.
MAX_SEED = 2**32 - 1


def is_int(value: Any) -> bool:
    """Whether ``value`` is an integer (Python or numpy), not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def is_number(value: Any) -> bool:
    """Whether ``value`` is a real number (Python or numpy int or float), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _bounds(low: float | None, high: float | None, low_open: bool = False, high_open: bool = False) -> str:
    if low is not None and high is not None:
        return f"in {'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
    if low is not None:
        return f"{'>' if low_open else '>='} {low}"
    if high is not None:
        return f"{'<' if high_open else '<='} {high}"
    return ""


def check_int(name: str, value: Any, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an int; it must be an integer in ``[low, high]`` (either bound optional)."""
    what = " ".join(filter(None, ("an integer", _bounds(low, high))))
    if not is_int(value):
        raise InputTypeError(f"{name} must be {what}, got {value!r}")
    if (low is not None and value < low) or (high is not None and value > high):
        raise InputError(f"{name} must be {what}, got {value!r}")
    return int(value)


def check_number(
    name: str,
    value: Any,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """``value`` as a float; it must be a finite number between ``low`` and ``high`` (either
    optional), the bounds excluded where ``low_open`` / ``high_open``."""
    what = " ".join(filter(None, ("a finite number", _bounds(low, high, low_open, high_open))))
    if not is_number(value):
        raise InputTypeError(f"{name} must be {what}, got {value!r}")
    v = float(value)
    bad = (
        not math.isfinite(v)
        or (low is not None and (v <= low if low_open else v < low))
        or (high is not None and (v >= high if high_open else v > high))
    )
    if bad:
        raise InputError(f"{name} must be {what}, got {value!r}")
    return v


def check_positive(name: str, value: Any) -> float:
    """``value`` as a float; it must be a finite number > 0."""
    return check_number(name, value, 0.0, low_open=True)


def check_choice(name: str, value: T, allowed: Collection[Any]) -> T:
    """``value`` itself; it must be one of ``allowed``."""
    try:
        known = value in allowed
    except TypeError:  # an unhashable value tested against a dict or set
        known = False
    if not known:
        raise InputError(f"{name} must be one of {list(allowed)}, got {value!r}")
    return value


def check_subset(name: str, values: Iterable[Any], allowed: Collection[Any]) -> tuple:
    """``values`` as a tuple; each must be one of ``allowed``, none repeated."""
    values = tuple(values)
    if any(v not in allowed for v in values):
        raise InputError(f"{name} must be a subset of {list(allowed)}, got {list(values)!r}")
    if len(set(values)) != len(values):
        raise InputError(f"{name} must not repeat an entry, got {list(values)!r}")
    return values


def check_point(name: str, value: Any) -> tuple[float, float]:
    """``value`` as ``(x, y)`` floats; it must be a pair of finite numbers (metres)."""
    try:
        x, y = value
        x, y = float(x), float(y)
    except (TypeError, ValueError):
        raise InputTypeError(f"{name} must be a pair (x, y) of metres, got {value!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InputError(f"{name} must be a pair (x, y) of finite metres, got {value!r}")
    return x, y


def check_action(value: Any, n: int, names: Sequence[str] | None = None) -> int:
    """A discrete action as an int: an integer (Python or numpy, or a 0-d or one-element
    integer array, as SB3 passes them) in ``[0, n - 1]``; floats, bools and strings are
    refused, not rounded. ``names`` name the actions in the message."""
    allowed = f"an integer in [0, {n - 1}]" + (f" ({', '.join(names)})" if names else "")
    found = value
    if isinstance(value, np.ndarray) and value.size == 1 and np.issubdtype(value.dtype, np.integer):
        found = value.reshape(()).item()
    if not is_int(found):
        raise InputTypeError(f"action must be {allowed}, got {value!r} ({type(value).__name__})")
    if not 0 <= found < n:
        raise InputError(f"action must be {allowed}, got {value!r}")
    return int(found)


def available_memory() -> int:
    """Bytes of memory this machine can still give (``MemAvailable``; the physical memory
    where /proc/meminfo is missing)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    import os

    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 2**63


def check_rollout_memory(n_steps: Any, n_envs: Any, observation_space: Any, where: str) -> None:
    """Refuse (one line naming ``where``, the values and the memory) a rollout buffer of
    ``n_steps`` x ``n_envs`` observations that this machine cannot hold, before PPO
    allocates it (n_steps 1e12 would end in a MemoryError)."""
    if not (is_int(n_steps) and is_int(n_envs)) or n_steps < 1 or n_envs < 1:
        return  # the algorithm reports a wrong type or sign itself
    spaces_ = getattr(observation_space, "spaces", None) or {"obs": observation_space}
    per_step = 64  # rewards, values, log-probs, starts, actions
    for space in spaces_.values():
        shape = getattr(space, "shape", None) or ()
        per_step += 4 * math.prod(int(n) for n in shape)  # stored as float32
    needed = int(n_steps) * int(n_envs) * per_step
    free = available_memory()
    if needed > free:
        raise InputError(
            f"{where}: n_steps={int(n_steps):,} x n_envs={int(n_envs)} needs a rollout buffer of {needed:,} bytes, "
            f"more than the {free:,} bytes of memory available"
        )


def check_device(name: str, value: Any) -> str:
    """``value``, a torch device name (``auto``, ``cpu``, ``cuda``, ``cuda:N``, ``mps``) this
    machine has: ``cuda`` without CUDA (or an index past its GPUs) is refused, not run on
    the CPU without a word."""
    allowed = "auto, cpu, cuda, cuda:N, mps"
    if not isinstance(value, str):
        raise InputError(f"{name} must be a torch device name ({allowed}), got {value!r}")
    if value == "auto":
        return value
    import torch as th

    try:
        device = th.device(value)
    except (RuntimeError, ValueError):
        raise InputError(f"{name} must be a torch device ({allowed}), got {value!r}") from None
    if device.type == "cuda":
        count = th.cuda.device_count() if th.cuda.is_available() else 0
        if count == 0 or (device.index is not None and device.index >= count):
            raise InputError(f"{name} {value!r}: torch sees {count} CUDA device(s) here; use auto or cpu")
    elif device.type == "mps" and not (hasattr(th.backends, "mps") and th.backends.mps.is_available()):
        raise InputError(f"{name} {value!r}: torch has no MPS device here; use auto or cpu")
    return value
