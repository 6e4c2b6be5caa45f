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

__all__ = ["QUICKSTART_ARGS", "add_arguments", "format_table", "main", "profile", "run", "run_once"]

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


# The recording's parts in a cProfile of collect_demonstrations: (label, "file.py:function").
_RECORDING_PARTS = (
    ("env step, all of it", "dummy_vec_env.py:step_wait"),
    ("audio: RIR, convolution, spectrogram (uncached states)", "scene.py:hear"),
    ("  convolution (RIR spectrum, product, inverse FFT)", "hearing.py:hear_many"),
    ("  spectrogram (STFT, pooling)", "spectrogram.py:binaural_spectrogram"),
    ("planner: walking to the waypoint", "planner.py:walk_to"),
    ("waypoint mask (observation and oracle)", "wrappers.py:action_mask"),
    ("oracle's waypoint", "oracle.py:waypoint_oracle_action"),
    ("agent's map: ego maps, updates", "planner.py:_on_step"),
    ("depth images", "scene.py:depth"),
    ("episode resets", "audiogoal.py:reset"),
    ("the recorder itself (own time)", "cloning.py:collect_demonstrations"),
)


def _quickstart_model(n_envs: int = 2) -> Any:
    """The quickstart's training envs (in this process) and its DAVNavPPO (small DAV-Nav, the cpu recipe)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_davnav.algorithms.ppo import DAVNavPPO
    from sb3_davnav.envs.kinds import env_config_for
    from sb3_davnav.training.recipes import recipe

    how = recipe("cpu")
    config = env_config_for("davnav", "dynamic", map_size=64, **how.env_kwargs)
    venv = config.make_vec(n_envs, 0, subprocess=False)
    assert isinstance(venv, DummyVecEnv)
    policy_kwargs = {"profile": "small", **how.policy_kwargs, "features_extractor_kwargs": dict(how.extractor_kwargs)}
    return DAVNavPPO("DAVNavPolicy", venv, policy_kwargs=policy_kwargs, seed=0, device="cpu")


def profile(decisions: int = 1000, out: Path | None = None) -> str:
    """Where the quickstart's time goes, in this process on one torch thread: a cProfile of
    recording ``decisions`` decisions (2 envs in this process), a torch.profiler table of one
    cloning epoch on them, and a batch-1 ``predict`` against the policy's own forward."""
    import cProfile
    import io
    import pstats

    import numpy as np
    import torch as th
    from torch.profiler import ProfilerActivity
    from torch.profiler import profile as torch_profile

    from sb3_davnav.algorithms.cloning import behaviour_clone, collect_demonstrations

    th.set_num_threads(1)
    model = _quickstart_model()
    venv = model.get_env()
    recorder = cProfile.Profile()
    started = time.perf_counter()
    recorder.enable()
    demos = collect_demonstrations(venv, check_int("decisions", decisions, 1), 0.5, seed=0)
    recorder.disable()
    seconds = time.perf_counter() - started
    stats = pstats.Stats(recorder, stream=io.StringIO())
    totals: dict[str, tuple[float, float]] = {}
    for (file, _line, name), (_cc, _nc, own, cumulative, _callers) in stats.stats.items():  # type: ignore[attr-defined]
        key = f"{Path(file).name}:{name}"
        before = totals.get(key, (0.0, 0.0))
        totals[key] = (before[0] + own, before[1] + cumulative)
    lines = [f"recording {len(demos)} decisions: {seconds:.1f} s under cProfile "
             f"({1e3 * seconds / len(demos):.2f} ms a decision)", "", "| part | s | share |", "|:--|--:|--:|"]
    for label, key in _RECORDING_PARTS:
        own, cumulative = totals.get(key, (0.0, 0.0))
        value = own if key.startswith("cloning.py") else cumulative
        lines.append(f"| {label} | {value:.2f} | {value / seconds:.0%} |")
    behaviour_clone(model, demos, epochs=1, seed=0)  # warm-up
    with torch_profile(activities=[ProfilerActivity.CPU]) as torch_prof:
        clock = time.perf_counter()
        behaviour_clone(model, demos, epochs=1, seed=1)
        epoch = time.perf_counter() - clock
    lines += ["", f"one cloning epoch on them: {epoch:.1f} s under torch.profiler", "",
              torch_prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=12)]
    obs = {k: v[:1] for k, v in _as_dict(venv.reset()).items()}
    policy = model.policy
    tensors = {k: th.as_tensor(v) for k, v in obs.items()}

    def timed(call: Any, n: int = 200) -> float:
        times = []
        for _ in range(5):
            clock = time.perf_counter()
            for _ in range(n):
                call()
            times.append((time.perf_counter() - clock) / n)
        return float(np.median(times)) * 1e3

    def features() -> None:
        with th.no_grad():
            policy.extract_features(tensors)

    predict_ms = timed(lambda: model.predict(obs, state=None, episode_start=np.ones(1, dtype=bool), deterministic=True))
    lines += ["", f"batch-1 inference: model.predict {predict_ms:.2f} ms, of it the extractor's forward "
              f"{timed(features):.2f} ms (median of 5 x 200 calls)"]
    venv.close()
    text = "\n".join(lines)
    if out is not None:
        recorder.dump_stats(str(out.with_suffix(".prof")))
        write_text_atomic(out, text + "\n")
    return text


def _as_dict(obs: Any) -> dict:
    """A Dict observation as the dict it is."""
    assert isinstance(obs, dict)
    return obs


def add_arguments(parser: Any) -> None:
    """The options of ``bench speed``."""
    parser.add_argument("--old", metavar="PATH",
                        help="bench speed: a source tree to compare with (e.g. git worktree add /tmp/old 9028001)")
    parser.add_argument("--repeats", type=int, default=3, help="bench speed: quickstarts per tree (default 3)")
    parser.add_argument("--cpus", default="1",
                        help="bench speed: the cores to pin the runs to (taskset -c; default 1; '' for no pinning)")
    parser.add_argument("--speed-json", metavar="FILE", help="bench speed: also write every run's figures here")
    parser.add_argument("--profile", metavar="FILE",
                        help="bench speed: instead, profile the quickstart's recording, cloning and inference in "
                        "this process (one torch thread) and write the tables to FILE (its cProfile to FILE.prof)")


def main(args: argparse.Namespace | None = None, quick: bool = False) -> dict[str, list[dict]]:
    """``sb3-davnav bench speed``: print the table (and write ``--speed-json``)."""
    if args is None:
        parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
        add_arguments(parser)
        args = parser.parse_args([])
    if getattr(args, "profile", None):
        print(profile(1000 if not quick else 200, Path(args.profile)))
        return {}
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
