"""``sb3-davnav compare``: one evaluated agent against a kept run of the learning benchmark,
paired on the episodes both played, with the report's statistics
(:func:`sb3_davnav.benchmarks.learning.pairing.paired_difference`).

    sb3-davnav compare runs/learning/mine-seed0 --against davnav-dynamic
    sb3-davnav compare my_model.zip --against docs/results/runs/davnav-dynamic --trust-model-file
    sb3-davnav compare evaluation/episodes.json --against davnav-dynamic --json diff.json

An agent is a run folder (a ``train`` or ``bench learning`` run folder, a kept summary's
``seed<k>`` folder, or a kept run's folder with one ``seed<k>`` per seed), an
``episodes.json`` of ``sb3-davnav evaluate``, or a model zip, which is evaluated here on the
fixed episodes the kept run played. The kept run (``--against``) is a run of the plan by name
(kept under ``--summaries``) or any of those folders. Each condition both played (task, scene
family, sound fold, split, sounds, audio) gets the mean difference (the agent minus the kept
run, percentage points) of SR and the path metric with its paired 95 % interval.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path

from sb3_davnav.benchmarks.learning.pairing import METRIC_NAMES, paired_difference
from sb3_davnav.benchmarks.learning.plan import DEFAULT_SUMMARIES
from sb3_davnav.benchmarks.learning.summaries import over_seeds, results_of
from sb3_davnav.common.errors import InputError
from sb3_davnav.common.files import write_text_atomic
from sb3_davnav.common.statistics import format_interval
from sb3_davnav.envs.kinds import primary_metric
from sb3_davnav.evaluation.evaluate import AgentSpec, EvaluationResult, evaluate

__all__ = ["add_arguments", "compare", "load_results", "main"]

_BASELINES = ("random", "oracle")


def _condition_key(result: EvaluationResult) -> tuple:
    """What makes two results the same episodes: task, scenes, sound fold, split, sounds, audio."""
    return (result.env.task, result.env.scenes, str(result.env.sound_fold), result.condition.scene_split,
            result.condition.sounds, result.condition.scenario)


def _folder_results(folder: Path) -> list[EvaluationResult]:
    """A folder's results: its ``evaluation/episodes.json``, or each ``seed<k>/``'s as seeds."""
    seeds = {int(p.name[4:]): p for p in folder.glob("seed*") if p.is_dir() and p.name[4:].isdigit()}
    if seeds:
        return over_seeds({seed: found for seed, path in sorted(seeds.items()) if (found := results_of(path))})
    return results_of(folder)


def _file_results(path: Path) -> list[EvaluationResult]:
    """An ``episodes.json``'s results (one row per episode, as ``evaluate`` writes them)."""
    with tempfile.TemporaryDirectory() as folder:
        (Path(folder) / "evaluation").mkdir()
        shutil.copyfile(path, Path(folder) / "evaluation" / "episodes.json")
        return results_of(Path(folder))


def load_results(name: str, summaries: str | Path = DEFAULT_SUMMARIES) -> list[EvaluationResult]:
    """The evaluated results ``name`` stands for: a folder (see the module docstring), an
    ``episodes.json``, or a run of the plan kept under ``summaries``; an InputError when it
    holds none."""
    path = Path(name)
    if not path.exists() and (Path(summaries) / name).is_dir():
        path = Path(summaries) / name
    if path.is_dir():
        found = _folder_results(path)
    elif path.is_file() and path.suffix == ".json":
        found = _file_results(path)
    else:
        raise InputError(f"{name}: neither a run folder, an episodes.json, a model zip nor a run kept in {summaries}")
    if not found:
        raise InputError(f"{name}: holds no evaluated episodes (evaluation/episodes.json, or seed<k>/ folders)")
    return found


def _evaluate_model(path: Path, kept: Sequence[EvaluationResult], label: str | None, trust: bool,
                    workers: int) -> list[EvaluationResult]:
    """A model zip evaluated on the fixed episodes of ``kept``'s conditions (as many as it played)."""
    from sb3_davnav.formats.model_files import load_model, read_env_config

    model = load_model(path, device="cpu", trust=trust)
    env, meta = read_env_config(path, model, trust=trust)
    mine = [r for r in kept if (r.env.task, r.env.scenes, str(r.env.sound_fold)) == (env.task, env.scenes,
                                                                                      str(env.sound_fold))]
    if not mine:
        raise InputError(f"{path} plays {env.task} task on {env.scenes} (sound fold {env.sound_fold}), which the "
                         "run it is compared against never played")
    conditions = list(dict.fromkeys(r.condition for r in mine))
    episodes = max(len(recs) for r in mine for recs in (r.seed_records or {0: r.records}).values())
    agent = AgentSpec(str(path), env, label or meta.get("label") or path.stem, device="cpu", trust_model_file=trust)
    return evaluate([agent], conditions, episodes, workers=workers, progress=False)


def _on_episodes(result: EvaluationResult, episodes: set[int]) -> EvaluationResult:
    """``result`` on ``episodes`` only (its means on the episodes the agent played)."""
    def keep(records: list[dict]) -> list[dict]:
        return [r for r in records if int(r["episode_id"]) in episodes]

    return EvaluationResult(result.label, result.agent, result.env, result.condition, keep(result.records),
                            {seed: keep(recs) for seed, recs in result.seed_records.items()})


def _points(value: float) -> str:
    """A fraction as signed percentage points (``+0.0``, never ``-0.0``)."""
    return f"{round(100 * value, 1) + 0.0:+.1f}"


def compare(agent: Sequence[EvaluationResult], kept: Sequence[EvaluationResult]) -> list[dict]:
    """Each condition both played: per metric (SR and the task's path metric) the agent's and
    the kept run's means on the episodes both played, and the agent minus the kept run with its
    paired interval (fractions)."""
    theirs = {_condition_key(r): r for r in kept if r.agent not in _BASELINES}
    # A run folder's evaluation holds the baselines beside the model: the model is the agent.
    agent = [r for r in agent if r.agent not in _BASELINES] or list(agent)
    rows = []
    for mine in agent:
        key = _condition_key(mine)
        other = theirs.get(key)
        if other is None:
            continue
        other = _on_episodes(other, {int(r["episode_id"]) for r in mine.records})
        row: dict = {"task": key[0], "scenes": key[1], "fold": key[2], "split": key[3], "sounds": key[4],
                     "scenario": key[5], "agent": mine.label, "against": other.label, "metrics": {}}
        for metric in ("success", primary_metric(key[0])):
            found = paired_difference(mine, other, metric)
            if found is None:
                continue
            row["pairs"] = found.pairs
            row["metrics"][metric] = {"agent": mine.summary[metric], "against": other.summary[metric],
                                      "difference": found.mean, "interval": list(found.interval)}
        if row["metrics"]:
            rows.append(row)
    return rows


def _lines(rows: Sequence[dict], agent_name: str, kept_name: str) -> list[str]:
    """The differences as the report writes them (percentage points, [95 % interval])."""
    if not rows:
        return [f"{agent_name} and {kept_name} share no episodes: nothing to compare"]
    lines = []
    for row in rows:
        parts, means = [], []
        for metric, figures in row["metrics"].items():
            low, high = figures["interval"]
            name = METRIC_NAMES[metric]
            parts.append(f"{name} {_points(figures['difference'])} [{_points(low)}, {_points(high)}]")
            means.append(f"{name} {format_interval(figures['agent'])} against {format_interval(figures['against'])}")
        who = f"{row['agent']}: " if len({r["agent"] for r in rows}) > 1 else ""
        episodes = f"{row['pairs']} paired episode{'s' if row['pairs'] != 1 else ''}"
        lines.append(f"- {who}{row['scenes']}, {row['task']} task, {row['split']} scenes, {row['sounds']} sounds, "
                     f"{row['scenario']} audio ({episodes}): {', '.join(parts)} ({'; '.join(means)})")
    head = (f"{rows[0]['agent']} ({agent_name}) minus {rows[0]['against']} ({kept_name}), percentage points, with the "
            "paired 95 % interval (the report's statistics):")
    return [head, *lines]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``sb3-davnav compare``."""
    parser.add_argument("agent", help="a run folder, an episodes.json or a model zip (evaluated on the kept run's "
                                      "episodes)")
    parser.add_argument("--against", required=True, metavar="RUN",
                        help="the kept run: a run of the plan by name (e.g. davnav-dynamic) or a folder of it")
    parser.add_argument("--summaries", default=DEFAULT_SUMMARIES, metavar="DIR",
                        help=f"where the plan's runs are kept (default {DEFAULT_SUMMARIES})")
    parser.add_argument("--label", help="the agent's name (a model zip: default its own label)")
    parser.add_argument("--json", metavar="FILE", help="also write the differences as JSON")
    parser.add_argument("--workers", type=int, default=0, help="evaluation processes for a model zip (0: one per core)")
    parser.add_argument("--trust-model-file", action="store_true",
                        help="load a model zip whose classes need unpickling (only files you trust)")


def main(args: argparse.Namespace) -> list[dict]:
    """Compare as the command line asks; print the differences and return them."""
    from sb3_davnav.common.threads import worker_count

    kept = load_results(args.against, args.summaries)
    if Path(args.agent).suffix == ".zip":
        if not Path(args.agent).is_file():
            raise InputError(f"{args.agent}: no such model file")
        agent = _evaluate_model(Path(args.agent), kept, args.label, args.trust_model_file, worker_count(args.workers))
    else:
        agent = load_results(args.agent, args.summaries)
        if args.label:
            agent = [EvaluationResult(args.label, r.agent, r.env, r.condition, r.records, r.seed_records)
                     for r in agent]
    rows = compare(agent, kept)
    print("\n".join(_lines(rows, args.agent, args.against)))
    if args.json:
        write_text_atomic(args.json, json.dumps(rows, indent=1))
    return rows

