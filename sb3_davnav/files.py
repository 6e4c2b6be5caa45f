"""Atomic file writes: every file this package writes appears whole or not at all.

A writer works on a temporary file beside the target; on success it is renamed over the
target (``os.replace`` is atomic on POSIX and Windows), on any error it is removed. An
interrupted run therefore never leaves a partial cache, model, episode set or image.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

__all__ = ["atomic_path", "atomic_open", "write_bytes_atomic", "write_text_atomic"]


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path beside ``path`` (created, empty) that replaces ``path`` when the
    block ends without error; ``suffix`` keeps writers that look at the extension happy."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


@contextmanager
def atomic_open(path: str | os.PathLike, sync: bool = False) -> Iterator[BinaryIO]:
    """A binary file to write that replaces ``path`` when the block ends without error;
    ``sync`` flushes it to disk first (for caches that must survive a power cut)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        yield f
        if sync:
            f.flush()
            os.fsync(f.fileno())


def write_bytes_atomic(path: str | os.PathLike, data: bytes, sync: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_open`); returns the path."""
    with atomic_open(path, sync=sync) as f:
        f.write(data)
    return Path(path)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    return write_bytes_atomic(path, text.encode())
