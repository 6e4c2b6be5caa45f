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

Why not a library's: ``functools.lru_cache`` bounds entries only and wraps a function (these
caches are filled by several code paths, keyed by content); ``cachetools.LRUCache`` bounds
one size (entries *or* a ``getsizeof`` sum), not both at once, and counts no hits, and it
would be one more dependency for some 60 lines.
"""

from __future__ import annotations

import weakref
from collections import OrderedDict
from collections.abc import Hashable
from typing import Any

import numpy as np

from sb3_davnav.common.validation import check_int

__all__ = ["LRUCache", "cached_bytes", "live_caches"]

_LIVE: weakref.WeakSet = weakref.WeakSet()  # every LRUCache of the process


class LRUCache:
    """A bounded mapping that forgets the least recently used entry first.

    :param max_entries: entries kept, >= 1.
    :param max_bytes: bytes kept (the sum of the ``nbytes`` of :meth:`put`); None for no
        byte bound.
    """

    def __init__(self, max_entries: int, max_bytes: int | None = None) -> None:
        self.max_entries = check_int("LRUCache max_entries", max_entries, 1)
        self.max_bytes = None if max_bytes is None else check_int("LRUCache max_bytes", max_bytes, 0)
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
            _, (_, size) = self._data.popitem(last=False)
            self.nbytes -= size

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


def cached_bytes() -> int:
    """Bytes of the numpy arrays the live caches of this process hold, each array once (the
    Python objects around them are not counted: a lower bound of the caches' memory)."""
    seen: set[int] = set()
    return sum(_array_bytes(value, seen) for cache in live_caches() for value in cache.values())
