"""Progress output: tqdm's bar on a terminal, plain periodic lines in a log file."""

from __future__ import annotations

import io

from sb3_davnav.common import progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_log_file_gets_whole_lines_and_a_terminal_the_bar(monkeypatch):
    monkeypatch.setattr(progress, "LOG_INTERVAL", 0.0)  # a line per update
    log = io.StringIO()
    for _ in progress.progress_bar(range(3), desc="train", file=log):
        pass
    text = log.getvalue()
    assert "\r" not in text and text.endswith("\n")
    lines = [line for line in text.splitlines() if line]  # tqdm ends with a newline of its own
    assert len(lines) >= 2 and all(line.startswith("train:") for line in lines) and "3/3" in lines[-1]

    terminal = _Terminal()
    for _ in progress.progress_bar(range(3), desc="train", file=terminal):
        pass
    assert "\r" in terminal.getvalue()  # tqdm's own redrawn bar
