"""Progress bars that suit where the output goes: tqdm's bar on a terminal; elsewhere (a log
file, a pipe, CI) one plain line per update, at most every ``LOG_INTERVAL`` seconds, since
tqdm's carriage returns would make one huge line of a log file."""

from __future__ import annotations

import sys
from typing import Any

__all__ = ["LOG_INTERVAL", "progress_bar"]

LOG_INTERVAL = 30.0  # seconds between the lines written to a file


def _is_terminal(stream: Any) -> bool:
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty and isatty())
    except ValueError:  # a closed stream
        return False


def progress_bar(iterable: Any = None, **kwargs: Any) -> Any:
    """``tqdm(iterable, **kwargs)`` when its stream (``file``, stderr by default) is a
    terminal; otherwise a tqdm that writes a newline-ended status line every
    :data:`LOG_INTERVAL` seconds (and at the end) instead of redrawing one."""
    from tqdm.auto import tqdm

    stream = kwargs.get("file") or sys.stderr
    if kwargs.get("disable") or _is_terminal(stream):
        return tqdm(iterable, **kwargs)

    class LineTqdm(tqdm):
        def display(self, msg: str | None = None, pos: int | None = None) -> bool:
            self.fp.write((self.__str__() if msg is None else msg).strip("\r") + "\n")
            self.fp.flush()
            return True

    kwargs = {**kwargs, "mininterval": LOG_INTERVAL, "maxinterval": LOG_INTERVAL, "dynamic_ncols": False}
    kwargs.setdefault("ncols", 100)
    return LineTqdm(iterable, **kwargs)
