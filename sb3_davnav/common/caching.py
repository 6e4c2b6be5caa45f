"""The bounded in-memory cache behind every per-process cache of the package (scenes, depth
images, ego maps, image-source lists, RIR spectra, clip spectra, spectrograms).

:class:`LRUCache` forgets the least recently used entry first once it holds more than
``max_entries`` entries or, with ``max_bytes``, more bytes than that (as the ``nbytes``
given to :meth:`LRUCache.put` count them; the newest entry is always kept). ``hits`` and
``misses`` count the lookups of :meth:`LRUCache.get`: ``bench env`` reports them.

:func:`cached_bytes` sums the arrays every live cache of the process holds (walking into
the values: a cached scene's arrays, also those it computed after it was cached), so that a
memory figure can be split into what the bounded caches hold and the rest (``sb3-davnav
soak``: a leak is the rest growing).

One memory budget per process bounds them together: ``SB3_DAVNAV_CACHE_MB`` (MiB, default
:data:`DEFAULT_CACHE_MB`; :func:`set_cache_budget` from Python) is shared out among the
cache *groups* (:data:`BUDGET_SHARES`: built scenes, depth images, spectrograms, RIR
spectra, image-source paths, ego maps, clips). A cache made with ``group=`` counts toward
its group's share, whatever the number of its kind (every scene has its own RIR and
spectrogram caches: one share bounds them all); past the share, entries are forgotten from
the group's largest cache, least recently used first. Each env worker is a process with its
own caches, so ``SubprocVecEnv(n)`` holds ``n`` budgets: the default lets 16 workers fit in
16 GB (README, "Memory per worker"). A smaller budget costs steps/s (more misses), a larger
one buys them back.

Why not a library's: ``functools.lru_cache`` bounds entries only and wraps a function (these
caches are filled by several code paths, keyed by content); ``cachetools.LRUCache`` bounds
one size (entries *or* a ``getsizeof`` sum), not both at once, and counts no hits, and it
would be one more dependency for some 60 lines.
"""

from __future__ import annotations

import os
import weakref
from collections import OrderedDict
from collections.abc import Hashable
from typing import Any

import numpy as np

from sb3_davnav.common.validation import check_int

__all__ = [
    "BUDGET_SHARES",
    "CACHE_MB_ENV",
    "DEFAULT_CACHE_MB",
    "TRIM_ENV",
    "TRIM_SECONDS",
    "LRUCache",
    "array_bytes",
    "cache_budget_mb",
    "cached_bytes",
    "group_bytes",
    "live_caches",
    "release_freed_memory",
    "set_cache_budget",
]

_LIVE: weakref.WeakSet = weakref.WeakSet()  # every LRUCache of the process
CACHE_MB_ENV = "SB3_DAVNAV_CACHE_MB"
DEFAULT_CACHE_MB = 256.0
# Shares of the budget per group (they sum to 1).
BUDGET_SHARES: dict[str, float] = {
    "scenes": 0.20,  # built scenes: graphs, geodesics, plans
    "depth": 0.20,  # depth images (float16)
    "spectrograms": 0.20,  # observations' spectrograms, the scene's and every hearing's
    "rir_spectra": 0.25,  # RIR spectra, every scene's
    "image_sources": 0.05,  # image-source paths per node pair, every scene's
    "ego_maps": 0.05,  # local geometric maps per (scene, node, heading)
    "clips": 0.05,  # clip spectra and resampled sound clips
}
_GROUPS: dict[str, weakref.WeakSet] = {group: weakref.WeakSet() for group in BUDGET_SHARES}
_budget_override: float | None = None
_parsed: tuple[str | None, float] = (None, DEFAULT_CACHE_MB)


TRIM_ENV = "SB3_DAVNAV_TRIM_SECONDS"
TRIM_SECONDS = 30.0  # at most one malloc_trim per this many seconds (SB3_DAVNAV_TRIM_SECONDS; 0: never)
_trim: Any = None  # glibc's malloc_trim, False where there is none
_last_trim = 0.0


def release_freed_memory(force: bool = False) -> bool:
    """Hand the memory that evicted cache entries freed back to the system (glibc's
    ``malloc_trim``; its allocator otherwise keeps it for the process, and a worker's RSS
    creeps up as its caches turn over), at most once per ``SB3_DAVNAV_TRIM_SECONDS``
    (default :data:`TRIM_SECONDS`; 0 or ``off``: never) unless ``force``. Envs call it at
    reset. Returns whether it trimmed (False off glibc)."""
    global _trim, _last_trim
    text = os.environ.get(TRIM_ENV, "").strip().lower()
    try:
        interval = TRIM_SECONDS if not text else (0.0 if text == "off" else float(text))
    except ValueError:
        raise ValueError(f"{TRIM_ENV} must be a number of seconds or off, got {text!r}") from None
    if interval <= 0 and not force:
        return False
    if _trim is None:
        try:
            import ctypes

            _trim = ctypes.CDLL("libc.so.6").malloc_trim
        except (OSError, AttributeError):
            _trim = False
    if _trim is False:
        return False
    import time

    now = time.monotonic()
    if not force and now - _last_trim < interval:
        return False
    _last_trim = now
    _trim(0)
    return True


def set_cache_budget(mb: float | None) -> None:
    """Set this process's cache budget in MiB (None: back to ``SB3_DAVNAV_CACHE_MB`` or the
    default). Caches shrink to it on their next insertions."""
    global _budget_override
    if mb is not None and not (float(mb) > 0):
        raise ValueError(f"the cache budget must be a positive number of MiB, got {mb!r}")
    _budget_override = None if mb is None else float(mb)


def cache_budget_mb() -> float:
    """This process's cache budget, MiB: :func:`set_cache_budget`'s, else
    ``SB3_DAVNAV_CACHE_MB``'s, else :data:`DEFAULT_CACHE_MB`."""
    global _parsed
    if _budget_override is not None:
        return _budget_override
    text = os.environ.get(CACHE_MB_ENV)
    if text != _parsed[0]:
        value = DEFAULT_CACHE_MB
        if text:
            try:
                value = float(text)
            except ValueError:
                value = -1.0
            if not value > 0:
                raise ValueError(f"{CACHE_MB_ENV} must be a positive number of MiB, got {text!r}")
        _parsed = (text, value)
    return _parsed[1]


def group_bytes() -> dict[str, int]:
    """Bytes each budget group holds now (as its caches count them)."""
    return {group: sum(cache.nbytes for cache in members) for group, members in _GROUPS.items()}


def _enforce(group: str, newest: LRUCache) -> None:
    """Forget entries of ``group`` (from its largest cache, least recently used first, never
    ``newest``'s last entry) until it is within its share of the budget."""
    limit = int(cache_budget_mb() * 2**20 * BUDGET_SHARES[group])
    members = list(_GROUPS[group])
    total = sum(cache.nbytes for cache in members)
    while total > limit:
        victims = [c for c in members if len(c._data) > (1 if c is newest else 0) and c.nbytes > 0]
        if not victims:
            return
        total -= max(victims, key=lambda c: c.nbytes)._forget_oldest()


class LRUCache:
    """A bounded mapping that forgets the least recently used entry first.

    :param max_entries: entries kept, >= 1.
    :param max_bytes: bytes kept (the sum of the ``nbytes`` of :meth:`put`); None for no
        byte bound.
    :param group: a key of :data:`BUDGET_SHARES`: the cache's bytes count toward that
        group's share of the process's budget.
    """

    def __init__(self, max_entries: int, max_bytes: int | None = None, group: str | None = None) -> None:
        self.max_entries = check_int("LRUCache max_entries", max_entries, 1)
        self.max_bytes = None if max_bytes is None else check_int("LRUCache max_bytes", max_bytes, 0)
        if group is not None and group not in BUDGET_SHARES:
            raise ValueError(f"LRUCache group must be one of {sorted(BUDGET_SHARES)}, got {group!r}")
        self.group = group
        if group is not None:
            _GROUPS[group].add(self)
        self.nbytes = 0
        self.hits = 0
        self.misses = 0
        self._data: OrderedDict[Hashable, tuple[Any, int]] = OrderedDict()
        _LIVE.add(self)

    def get(self, key: Hashable) -> Any:
        """The value of ``key`` (now the most recently used), or None when it is not held."""
        item = self._data.get(key)
        if item is None:
            self.misses += 1
            return None
        self._data.move_to_end(key)
        self.hits += 1
        return item[0]

    def put(self, key: Hashable, value: Any, nbytes: int = 0) -> None:
        """Hold ``value`` under ``key`` (``nbytes`` its size for the byte bound), then forget
        the least recently used entries beyond the bounds."""
        old = self._data.pop(key, None)
        if old is not None:
            self.nbytes -= old[1]
        self._data[key] = (value, nbytes)
        self.nbytes += nbytes
        while len(self._data) > self.max_entries or (
            self.max_bytes is not None and self.nbytes > self.max_bytes and len(self._data) > 1
        ):
            self._forget_oldest()
        if self.group is not None:
            _enforce(self.group, self)

    def _forget_oldest(self) -> int:
        """Forget the least recently used entry; returns its bytes."""
        _, (_, size) = self._data.popitem(last=False)
        self.nbytes -= size
        return size

    def clear(self) -> None:
        """Forget every entry (the hit and miss counts stay)."""
        self._data.clear()
        self.nbytes = 0

    def __len__(self) -> int:
        return len(self._data)

    def __repr__(self) -> str:
        bound = f", {self.nbytes}/{self.max_bytes} bytes" if self.max_bytes is not None else ""
        return f"LRUCache({len(self)}/{self.max_entries} entries{bound}, {self.hits} hits, {self.misses} misses)"

    def values(self) -> list[Any]:
        """The values held, least recently used first (no lookup is counted)."""
        return [value for value, _ in self._data.values()]


def live_caches() -> list[LRUCache]:
    """Every :class:`LRUCache` of this process that is still referenced."""
    return list(_LIVE)


def _array_bytes(value: Any, seen: set[int], depth: int = 0) -> int:
    """Bytes of the numpy arrays in ``value``, walking tuples, lists, dicts and the
    attributes of objects (four levels deep; arrays counted once; caches inside a value are
    left to :func:`cached_bytes`, views count their base once)."""
    if isinstance(value, np.ndarray):
        base = value if value.base is None or not isinstance(value.base, np.ndarray) else value.base
        if id(base) in seen:
            return 0
        seen.add(id(base))
        return int(base.nbytes)
    if depth >= 4 or isinstance(value, (str, bytes, int, float, bool, type(None), LRUCache)):
        return 0
    if id(value) in seen:
        return 0
    seen.add(id(value))
    if isinstance(value, dict):
        items: Any = value.values()
    elif isinstance(value, (tuple, list, set, frozenset)):
        items = value
    elif hasattr(value, "__dict__"):
        items = vars(value).values()
    elif hasattr(value, "__slots__"):
        items = [getattr(value, name, None) for name in value.__slots__]
    else:
        return 0
    return sum(_array_bytes(item, seen, depth + 1) for item in items)


def array_bytes(value: Any) -> int:
    """Bytes of the numpy arrays in ``value`` (as :func:`cached_bytes` counts them), e.g.
    the ``nbytes`` of a scene put in a cache."""
    return _array_bytes(value, set())


def cached_bytes() -> int:
    """Bytes of the numpy arrays the live caches of this process hold, each array once (the
    Python objects around them are not counted: a lower bound of the caches' memory)."""
    seen: set[int] = set()
    return sum(_array_bytes(value, seen) for cache in live_caches() for value in cache.values())
