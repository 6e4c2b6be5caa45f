"""Learning speed: the small quickstart, this code against another checkout, in one sitting
(``sb3-davnav bench speed``).

Each repeat runs ``sb3-davnav quickstart`` with :data:`QUICKSTART_ARGS` (4,000 decisions, 3
cloning epochs, 2 validation episodes per split, 5 final test episodes per split, one torch
thread, 2 envs, one evaluation worker) as a child process, pinned to the cores ``--cpus``
names (``taskset``), for this tree and, with ``--old PATH``, for the source tree at PATH (a
``git worktree`` of an older commit, run with ``PYTHONPATH=PATH``). The two alternate
(old, new, new, old, ...), so that a machine that gets busier or quieter meanwhile weighs on
both alike. Per run: wall seconds, CPU seconds (user + system, of every process of the
run: this process adopts the orphaned forkserver, with the env workers it reaped; where
Linux's subreaper is not available, of the main process and those it waits for), the phases
the cloning reports (recording, cloning, validation) and its final agreement with the
oracle and validation success; the table gives the medians and the
ratio new / old of the medians. See ``docs/speed.md``.

    sb3-davnav bench speed --old /tmp/old --repeats 3 --cpus 1
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from statistics import median
from typing import Any

from sb3_davnav.common.errors import InputError
from sb3_davnav.common.files import write_text_atomic
from sb3_davnav.common.validation import check_int

__all__ = ["QUICKSTART_ARGS", "add_arguments", "format_table", "main", "run", "run_once"]

# The small quickstart of issue 35 (73-76 s on one core of an idle 2-core AMD EPYC, 9028001).
QUICKSTART_ARGS: tuple[str, ...] = (
    "quickstart", "--decisions", "4000", "--epochs", "3", "--episodes", "5", "--eval-episodes", "2",
    "--threads", "1", "--n-envs", "2", "--workers", "1",
)


def _cpu_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _adopt_orphans() -> bool:
    """Make this process the reaper of its orphaned descendants (Linux ``PR_SET_CHILD_SUBREAPER``):
    a quickstart's forkserver outlives it by a moment and comes here, with the CPU time of
    the env workers it reaped, instead of going to init. False where that is not possible."""
    try:
        import ctypes

        return ctypes.CDLL(None, use_errno=True).prctl(36, 1, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _reap_orphans(seconds: float = 5.0) -> None:
    """Wait for the descendants that were reparented here (at most ``seconds``)."""
    deadline = time.perf_counter() + seconds
    while time.perf_counter() < deadline:
        try:
            pid, _status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            time.sleep(0.05)


def run_once(tree: Path | None, log_dir: Path, cpus: str | None = None, args: Sequence[str] = QUICKSTART_ARGS) -> dict:
    """One quickstart in a child process: this package, or the one in source tree ``tree``.
    Returns its wall and CPU seconds and the figures of its ``cloning.json``."""
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(tree), env.get("PYTHONPATH", "")]))
    command = [sys.executable, "-m", "sb3_davnav", *args, "--log-dir", str(log_dir)]
    if cpus:
        if shutil.which("taskset") is None:
            raise InputError(f"--cpus {cpus}: taskset is not installed; leave --cpus out")
        command = ["taskset", "-c", cpus, *command]
    log = log_dir.with_suffix(".log")
    whole_tree = _adopt_orphans()
    cpu, started = _cpu_seconds(), time.perf_counter()
    with log.open("w") as out:
        done = subprocess.run(command, env=env, stdout=out, stderr=subprocess.STDOUT, check=False)
    wall = time.perf_counter() - started
    if whole_tree:
        _reap_orphans()
    cpu = _cpu_seconds() - cpu
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed with exit status {done.returncode}; see {log}")
    cloning = json.loads((log_dir / "cloning.json").read_text())
    last = cloning["rounds_done"][-1]
    return {
        "wall_s": round(wall, 2),
        "cpu_s": round(cpu, 2),
        "cpu_of": "every process" if whole_tree else "the main process",
        "record_s": last["record_seconds"],
        "clone_s": last["clone_seconds"],
        "validation_s": last["eval_seconds"],
        "agreement": cloning["agreement"],
        "loss": cloning["loss"],
        "validation_heard_success": last.get("eval/heard/success"),
        "validation_unheard_success": last.get("eval/unheard/success"),
        "episodes": cloning["episodes"],
    }


def run(old: Path | None, repeats: int = 3, cpus: str | None = "1", work_dir: Path | None = None,
        progress: bool = True) -> dict[str, list[dict]]:
    """``repeats`` quickstarts of this tree and (with ``old``) of the tree at ``old``, in
    alternating order. Returns the runs of each (``{"new": [...], "old": [...]}``)."""
    repeats = check_int("repeats", repeats, 1)
    if old is not None and not (Path(old) / "sb3_davnav" / "__init__.py").is_file():
        raise InputError(f"--old {old}: not a source tree of sb3_davnav (no sb3_davnav/__init__.py in it)")
    trees: dict[str, Path | None] = {"new": None} if old is None else {"old": Path(old), "new": None}
    runs: dict[str, list[dict]] = {name: [] for name in trees}
    with tempfile.TemporaryDirectory(prefix="bench-speed-", dir=work_dir) as tmp:
        for r in range(repeats):
            order = list(trees) if r % 2 == 0 else list(reversed(trees))
            for name in order:
                record = run_once(trees[name], Path(tmp) / f"{name}-{r}", cpus)
                runs[name].append(record)
                if progress:
                    print(f"bench speed {r + 1}/{repeats} {name}: {record['wall_s']:.1f} s wall, "
                          f"{record['cpu_s']:.1f} s CPU, agreement {record['agreement']:.3f}", flush=True)
    return runs


_COLUMNS = (("wall_s", "wall s"), ("cpu_s", "CPU s"), ("record_s", "recording s"), ("clone_s", "cloning s"),
            ("validation_s", "validation s"), ("agreement", "agreement"),
            ("validation_heard_success", "val. heard SR"))


def format_table(runs: dict[str, list[dict]]) -> str:
    """Medians per tree (Markdown), and new / old where both ran."""
    def med(name: str, key: str) -> float:
        values = [r[key] for r in runs[name] if r.get(key) is not None]
        return float(median(values)) if values else float("nan")

    lines = ["| code | runs | " + " | ".join(label for _, label in _COLUMNS) + " |",
             "|:--|--:|" + "--:|" * len(_COLUMNS)]
    for name in runs:
        cells = [f"{med(name, key):.3f}" if key in ("agreement", "validation_heard_success")
                 else f"{med(name, key):.1f}" for key, _ in _COLUMNS]
        lines.append(f"| {name} | {len(runs[name])} | " + " | ".join(cells) + " |")
    if "old" in runs and "new" in runs:
        cells = []
        for key, _ in _COLUMNS:
            if key in ("agreement", "validation_heard_success"):
                cells.append(f"{med('new', key) - med('old', key):+.3f}")
            else:
                cells.append(f"{med('new', key) / med('old', key):.2f}x")
        lines.append("| new / old (figures: new - old) | | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def add_arguments(parser: Any) -> None:
    """The options of ``bench speed``."""
    parser.add_argument("--old", metavar="PATH",
                        help="bench speed: a source tree to compare with (e.g. git worktree add /tmp/old 9028001)")
    parser.add_argument("--repeats", type=int, default=3, help="bench speed: quickstarts per tree (default 3)")
    parser.add_argument("--cpus", default="1",
                        help="bench speed: the cores to pin the runs to (taskset -c; default 1; '' for no pinning)")
    parser.add_argument("--speed-json", metavar="FILE", help="bench speed: also write every run's figures here")


def main(args: argparse.Namespace | None = None, quick: bool = False) -> dict[str, list[dict]]:
    """``sb3-davnav bench speed``: print the table (and write ``--speed-json``)."""
    if args is None:
        parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
        add_arguments(parser)
        args = parser.parse_args([])
    repeats = 1 if quick else args.repeats
    runs = run(Path(args.old) if args.old else None, repeats, args.cpus or None)
    print(f"small quickstart ({' '.join(QUICKSTART_ARGS[1:])}), cores {args.cpus or 'any'}, "
          f"median of {repeats} run(s) each, interleaved")
    print(format_table(runs))
    if args.speed_json:
        write_text_atomic(Path(args.speed_json), json.dumps(runs, indent=1))
    return runs


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    main(parser.parse_args(sys.argv[1:]))
