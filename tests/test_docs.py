"""The code in the documentation works as a reader would copy it: every Python block of the
README and of the guide's pages runs as it stands, or is named here with why not (then it
still compiles and its imports resolve); every ``sb3-davnav`` command of a bash block parses
with the command line's own parser. The site itself is built with warnings as errors by
``make test`` (``sphinx -W``), which fails on a broken link or a stale API entry."""

from __future__ import annotations

import ast
import importlib
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
# The pages whose code this test owns; the other guide pages are their authors' to cover.
PAGES = [
    "README.md",
    "docs/index.md",
    "docs/guide/install.md",
    "docs/guide/envs.md",
    "docs/guide/sounds.md",
    "docs/guide/training.md",
    "docs/guide/evaluation.md",
    "docs/guide/zoo.md",
    "docs/guide/model-files.md",
    "docs/guide/speed.md",
    "docs/guide/layout.md",
    "docs/api/cli.md",
    "zoo_configs/README.md",  # shown in the guide's rl-zoo page
]
# (page, index of its Python block) -> why it does not run here.
NOT_RUN = {
    ("README.md", 1): "trains for minutes: tests/test_examples.py runs the guide's copy shrunk, and checks it is this",
    ("docs/guide/training.md", 0): "trains for minutes: tests/test_examples.py runs it shrunk",
    ("docs/guide/envs.md", 1): "needs the SoundSpaces data under /data/soundspaces",
    ("docs/guide/envs.md", 2): "a fragment: wraps the venv of a script (tests/test_vecnormalize.py covers the keys)",
}
FENCE = re.compile(r"^```(\w+)\n(.*?)^```", re.S | re.M)


def _blocks(page: str, language: str) -> list[str]:
    text = (REPO / page).read_text()
    return [body for lang, body in FENCE.findall(text) if lang == language]


PYTHON_BLOCKS = [(page, i, block) for page in PAGES for i, block in enumerate(_blocks(page, "python"))]


def test_every_block_named_not_to_run_exists():
    found = {(page, i) for page, i, _ in PYTHON_BLOCKS}
    assert set(NOT_RUN) <= found, sorted(set(NOT_RUN) - found)


def _imports_resolve(block: str) -> None:
    for node in ast.walk(ast.parse(block)):
        if isinstance(node, ast.ImportFrom) and node.module:
            module = importlib.import_module(node.module)
            for alias in node.names:
                assert hasattr(module, alias.name), f"{node.module} has no {alias.name}"
        elif isinstance(node, ast.Import):
            for alias in node.names:
                importlib.import_module(alias.name)


@pytest.mark.slow
@pytest.mark.parametrize(("page", "index", "block"), PYTHON_BLOCKS,
                         ids=[f"{page}:{i}" for page, i, _ in PYTHON_BLOCKS])
def test_python_blocks_run_as_they_stand(page, index, block, tmp_path):
    _imports_resolve(block)  # also a syntax check
    if (page, index) in NOT_RUN:
        return
    script = tmp_path / "block.py"
    script.write_text(block)
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=ENV, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]


def test_the_readme_s_headline_rows_are_the_report_s():
    """The README's results table is copied from docs/results.md, which the benchmark
    generates: each of its rows is a row of the report as it stands."""
    readme = (REPO / "README.md").read_text().split("## Results")[1].split("\n## ")[0]
    rows = [line for line in readme.splitlines() if line.startswith("| ") and "[" in line]
    report = set((REPO / "docs" / "results.md").read_text().splitlines())
    assert len(rows) >= 5 and [row for row in rows if row not in report] == []


def _commands(page: str) -> list[str]:
    """The ``sb3-davnav ...`` lines of a page's bash blocks, continuation lines joined and
    comments dropped."""
    out = []
    for block in _blocks(page, "bash") + _blocks(page, "sh"):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split(" # ")[0].split("  #")[0].strip()
            if line.startswith("sb3-davnav "):
                out.append(line)
    return out


COMMANDS = [(page, line) for page in PAGES for line in _commands(page)]


def test_the_pages_show_commands():
    assert len(COMMANDS) > 20  # the parser below has something to check


@pytest.mark.parametrize(("page", "line"), COMMANDS, ids=[f"{page}:{line[:60]}" for page, line in COMMANDS])
def test_documented_commands_parse(page, line):
    from sb3_davnav.cli import build_parser

    argv = shlex.split(line)[1:]
    if any(arg.startswith("[") for arg in argv):  # a placeholder: "bench [depth|audio|env|train]"
        choices = argv[-1].strip("[]").split("|")
        argv = [[*argv[:-1], choice] for choice in choices]
    else:
        argv = [argv]
    for args in argv:
        try:
            build_parser().parse_args(args)
        except SystemExit as exit_:
            pytest.fail(f"{page}: `sb3-davnav {' '.join(args)}` does not parse (exit {exit_.code})")
