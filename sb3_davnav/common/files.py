"""Atomic file writes: every file this package writes appears whole or not at all; and
bounded reads of the files it is given (:func:`zip_size_problem`, :func:`read_gzip_bounded`):
a declared or decompressed size is checked against a cap before the bytes are read.

A writer works on a temporary file beside the target; on success it is renamed over the
target (``os.replace`` is atomic on POSIX and Windows), on any error it is removed. An
interrupted run therefore never leaves a partial cache, model, episode set or image. A
killed process (SIGKILL, a power cut) leaves its temporary file, ``.NAME.partial-XXXXXXXX``
beside the target: :func:`remove_partial_files` cleans them where no other writer can be
at work (a run's folder when it resumes).
"""

from __future__ import annotations

import gzip
import os
import tempfile
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

from sb3_davnav.common.errors import DataError, InputError

__all__ = [
    "MAX_GZIP_BYTES",
    "atomic_open",
    "atomic_path",
    "check_writable",
    "partial_files",
    "read_gzip_bounded",
    "remove_partial_files",
    "write_bytes_atomic",
    "write_text_atomic",
    "zip_size_problem",
]

# The most a gzipped data file (an episode set) may decompress to.
MAX_GZIP_BYTES = 512 * 1024**2
# A zip entry that inflates more than this many times over (and past 1 MiB) is a zip bomb:
# SB3 stores its entries uncompressed, numpy's savez_compressed deflates arrays 2-20x.
MAX_ZIP_RATIO = 200

_PARTIAL = ".partial-"  # in the name of every temporary file of this module


def _umask() -> int:
    """The process's umask (read without changing it where the system tells it)."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)  # elsewhere: set and restore (not thread-safe, hence the above first)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path beside ``path`` (created, empty) that replaces ``path`` when the
    block ends without error; ``suffix`` keeps writers that look at the extension happy."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}{_PARTIAL}", suffix=suffix)
    os.close(fd)
    # mkstemp makes 0600 files; the target gets the mode open() would give it (0644 under
    # the usual umask 022), so that other users can read a shared cache.
    os.chmod(tmp, 0o666 & ~_umask())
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


def partial_files(folder: str | os.PathLike) -> list[Path]:
    """The temporary files of writes into ``folder`` that never finished (none when
    ``folder`` does not exist)."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if p.name.startswith(".") and _PARTIAL in p.name and p.is_file())


def remove_partial_files(*folders: str | os.PathLike) -> list[Path]:
    """Remove the :func:`partial_files` of ``folders``; returns what was removed. Only for
    folders no other process writes to at the time."""
    removed = []
    for folder in folders:
        for path in partial_files(folder):
            try:
                path.unlink()
            except FileNotFoundError:
                continue
            removed.append(path)
    return removed


def check_writable(path: str | os.PathLike, what: str = "output", folder: bool = False) -> Path:
    """``path`` as a Path, after checking that a file (with ``folder``: a folder of files)
    can be written there: by making and removing a temporary file in the nearest folder that
    exists. Before long work, so that it does not end in a failed write; raises
    :class:`~sb3_davnav.common.errors.InputError` naming ``what`` and the path."""
    path = Path(path)
    name_max = 255
    try:
        name_max = os.pathconf("/", "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):
        pass
    for part in Path(os.path.abspath(path)).parts:
        if len(os.fsencode(part)) > name_max:  # before any stat, which would fail on it
            raise InputError(
                f"{what} {str(path)!r} cannot be written: the name {part[:40]!r}... is {len(os.fsencode(part))} "
                f"bytes, more than the {name_max} the file system allows"
            )
    if not folder and path.is_dir():
        raise InputError(f"{what} {str(path)!r} is a folder; give a file name")
    if folder and path.exists() and not path.is_dir():
        raise InputError(f"{what} {str(path)!r} is a file; give a folder")
    nearest = path if folder else path.parent
    nearest = Path(os.path.abspath(nearest))
    while not nearest.exists():
        nearest = nearest.parent
    if not nearest.is_dir():
        raise InputError(f"{what} {str(path)!r} cannot be written: {str(nearest)!r} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(dir=nearest, prefix=f".write-check{_PARTIAL}")
    except OSError as error:
        problem = f"{error.strerror or error} in {str(nearest)!r}"
        raise InputError(f"{what} {str(path)!r} cannot be written: {problem}") from None
    os.close(fd)
    os.unlink(probe)
    return path


def zip_size_problem(
    archive: zipfile.ZipFile, max_entry: int, max_total: int, limits: dict | None = None
) -> str | None:
    """What is wrong with the sizes a zip's entries declare (None: nothing): an entry over
    ``max_entry`` bytes (over ``limits[name]`` for the entries it names), all of them over
    ``max_total``, or an entry that inflates more than :data:`MAX_ZIP_RATIO` times. zipfile
    stops reading an entry at its declared size, so these bound what reading it allocates."""
    total = 0
    for info in archive.infolist():
        cap = (limits or {}).get(info.filename, max_entry)
        if info.file_size > cap:
            return f"its {info.filename!r} entry declares {info.file_size:,} bytes (at most {cap:,})"
        if info.file_size > 1024**2 and info.file_size > MAX_ZIP_RATIO * max(info.compress_size, 1):
            return (f"its {info.filename!r} entry inflates {info.compress_size:,} bytes to {info.file_size:,} "
                    f"(at most {MAX_ZIP_RATIO} times: a zip bomb)")
        total += info.file_size
    if total > max_total:
        return f"its entries declare {total:,} bytes in all (at most {max_total:,})"
    return None


def read_gzip_bounded(path: str | os.PathLike, limit: int | None = None) -> bytes:
    """The decompressed bytes of a gzip file, read in chunks and refused with an
    :class:`~sb3_davnav.common.errors.DataError` naming the file and the limit as soon as they pass ``limit``
    (default :data:`MAX_GZIP_BYTES`), never decompressed whole first. OSError and EOFError
    (a missing, truncated or non-gzip file) pass to the caller."""
    limit = MAX_GZIP_BYTES if limit is None else limit
    chunks, size = [], 0
    with gzip.open(path, "rb") as f:
        while True:
            chunk = f.read(min(16 * 1024**2, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
            if size > limit:
                raise DataError(f"{path} decompresses to more than {limit:,} bytes (the limit of a gzipped data file)")
    return b"".join(chunks)
