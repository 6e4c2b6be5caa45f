"""A lock per (run, seed) folder, so that two processes (two sittings, a job array, a retried
Ray task) never train the same (run, seed) at once: ``<log root>/<run>-seed<k>.lock``, held
with ``fcntl.lockf`` (POSIX locks: not inherited by the env workers a training forks) and
naming its holder (process id and host). The kernel releases the
lock of a process that dies, so a lock left by a killed process is taken over; on a shared
file system the lock holds across machines where the file system supports POSIX locks
(NFSv4, Lustre, GPFS; see docs/guide/cluster.md)."""

from __future__ import annotations

import fcntl
import json
import os
import socket
import time
from pathlib import Path
from types import TracebackType
from typing import IO

__all__ = ["RunLock", "holder_text"]


def holder_text(holder: dict) -> str:
    """``process 123 on host node7`` (or ``another process`` when the lock file names none)."""
    if not holder.get("pid"):
        return "another process"
    return f"process {holder['pid']} on host {holder.get('host', '?')}"


class RunLock:
    """The lock of one (run, seed) folder.

    :param path: the lock file (``<log root>/<run>-seed<k>.lock``)
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._file: IO[str] | None = None
        self.taken_over: dict = {}

    def holder(self, file: IO[str] | None = None) -> dict:
        """What the lock file says about its holder (empty when it names none); read through
        ``file`` where this process holds the lock: closing another descriptor of the file
        would release it (POSIX locks)."""
        try:
            if file is None:
                text = self.path.read_text()
            else:
                file.seek(0)
                text = file.read()
            data = json.loads(text)
        except (OSError, json.JSONDecodeError):
            return {}
        return data if isinstance(data, dict) else {}

    def acquire(self, wait: bool) -> bool:
        """Take the lock: True when taken; with ``wait`` False, False at once when another
        process holds it; with ``wait``, block until it is released (saying so once)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        file = open(self.path, "a+")  # held until release()
        try:
            fcntl.lockf(file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            if not wait:
                file.close()
                return False
            print(f"{self.path}: waiting for {holder_text(self.holder())}, which holds it", flush=True)
            fcntl.lockf(file, fcntl.LOCK_EX)
        # Taken: whoever the file still names is gone (the kernel released its lock).
        self.taken_over = self.holder(file)
        if self.taken_over:
            print(f"{self.path}: taking over the lock of {holder_text(self.taken_over)}, which no longer holds it",
                  flush=True)
        file.seek(0)
        file.truncate()
        file.write(json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "since": round(time.time(), 1)}))
        file.flush()
        self._file = file
        return True

    def release(self) -> None:
        """Release the lock and empty the file (a held lock's file names its holder)."""
        if self._file is None:
            return
        self._file.seek(0)
        self._file.truncate()
        self._file.flush()
        fcntl.lockf(self._file, fcntl.LOCK_UN)
        self._file.close()
        self._file = None

    def __enter__(self) -> RunLock:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.release()
