"""The learning benchmark's summaries: what a finished (run, seed) keeps (``bench.json``,
``cloning.json``, the per-episode results, the PPO curves; no model), and reading them back
as evaluation results."""

from __future__ import annotations

import csv
import io
import json
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_davnav.benchmarks.learning.plan import RunPlan
from sb3_davnav.common.files import write_text_atomic
from sb3_davnav.envs.kinds import Condition, EnvConfig
from sb3_davnav.evaluation.evaluate import EvaluationResult
from sb3_davnav.world.sounds import CLASSIC_FOLD

__all__ = ["CURVE_TAGS", "baseline_results", "keep_summary", "over_seeds", "read_json", "results_of"]


def read_json(path: Path) -> Any:
    """The JSON of ``path``; None where it is missing or unreadable."""
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def summary_dir(summaries: Path, run: RunPlan, seed: int) -> Path:
    """Where the summary of (``run``, ``seed``) is kept under ``summaries``."""
    return summaries / run.name / f"seed{seed}"


def copy_json(source: Path, target: Path) -> None:
    """``source`` rewritten compactly at ``target`` (if it is there)."""
    data = read_json(source)
    if data is not None:
        write_text_atomic(target, json.dumps(data, separators=(",", ":")))


# The PPO phase's curves a summary keeps: training success and path metrics, and what tells
# whether the fine-tuning is sound (the value function's explained variance, the KL and
# clipping of each update, the agreement with the oracle, the actor's warm-up factor).
CURVE_TAGS = ("nav/success", "nav/spl", "nav/dspl", "train/explained_variance", "train/approx_kl",
              "train/clip_fraction", "train/oracle_agreement", "train/value_loss", "train/actor_lr_factor")


def keep_summary(log_dir: Path, target: Path) -> Path:
    """Copy a finished run's small summary (no model, no checkpoint, no TensorBoard events)
    to ``target``: ``bench.json``, ``cloning.json``, ``evaluation/episodes.json`` and
    ``results.csv``/``results.md``, and ``curves.json`` (the PPO phase's curves of
    :data:`CURVE_TAGS`); everything the report reads."""
    target.mkdir(parents=True, exist_ok=True)
    for name in ("bench.json", "cloning.json"):
        copy_json(log_dir / name, target / name)
    (target / "evaluation").mkdir(exist_ok=True)
    copy_json(log_dir / "evaluation" / "episodes.json", target / "evaluation" / "episodes.json")
    for name in ("results.csv", "results.md"):
        if (log_dir / "evaluation" / name).is_file():
            shutil.copyfile(log_dir / "evaluation" / name, target / "evaluation" / name)
    name_agents_by_run(target)
    bench = read_json(log_dir / "bench.json") or {}
    curves = tensorboard_curves(log_dir, CURVE_TAGS) if bench.get("timesteps") else {tag: [] for tag in CURVE_TAGS}
    write_text_atomic(target / "curves.json", json.dumps(curves, separators=(",", ":")))
    return target


def run_relative(agent: str) -> str:
    """A model file of a run named relative to the run's log root (``<run>-seed<k>/final.zip``),
    so that a kept summary names no machine's folders; names that are no path stay."""
    path = Path(agent)
    return f"{path.parent.name}/{path.name}" if path.is_absolute() else agent


def name_agents_by_run(kept: Path) -> None:
    """Rewrite the ``agent`` of a kept summary's ``evaluation/episodes.json`` and
    ``results.csv`` with :func:`run_relative` (atomically; the figures are untouched)."""
    episodes = kept / "evaluation" / "episodes.json"
    rows = read_json(episodes)
    if isinstance(rows, list):
        for row in rows:
            if isinstance(row, dict) and isinstance(row.get("agent"), str):
                row["agent"] = run_relative(row["agent"])
        write_text_atomic(episodes, json.dumps(rows, separators=(",", ":")))
    table = kept / "evaluation" / "results.csv"
    if table.is_file():
        lines = list(csv.DictReader(io.StringIO(table.read_text())))
        if lines and "agent" in lines[0]:
            out = io.StringIO()
            writer = csv.DictWriter(out, fieldnames=list(lines[0]), lineterminator="\n")
            writer.writeheader()
            writer.writerows({**line, "agent": run_relative(line["agent"])} for line in lines)
            write_text_atomic(table, out.getvalue())


def baseline_records(results: Sequence[EvaluationResult]) -> list[dict]:
    """The baselines' results as kept (``episodes.json`` of a baselines folder)."""
    return [
        {"label": r.label, "agent": r.agent, "env_id": r.env.env_id, "scenes": r.env.scenes,
         **({} if r.env.sound_fold == CLASSIC_FOLD else {"fold": r.env.sound_fold}),
         "sounds": r.condition.sounds, "scenario": r.condition.scenario, "scene_split": r.condition.scene_split,
         "records": r.records}
        for r in results
    ]



def results_of(log_dir: Path) -> list[EvaluationResult]:
    """The final evaluation of a run (its ``evaluation/episodes.json``)."""
    data = read_json(log_dir / "evaluation" / "episodes.json")
    if not data:
        return []
    groups: dict[tuple, list[dict]] = {}
    for row in data:
        key = (row["model"], row["agent"], row["env_id"], row["scenes"], row.get("fold", CLASSIC_FOLD),
               row["sounds"], row["scenario"], row["scene_split"])
        groups.setdefault(key, []).append(row)
    return [
        EvaluationResult(label, agent, _kept_env(env_id, scenes, fold), Condition(sounds, scenario, split), rows)
        for (label, agent, env_id, scenes, fold, sounds, scenario, split), rows in groups.items()
    ]


def _kept_env(env_id: str, scenes: str, fold: int | str) -> EnvConfig:
    """The env a kept result names: its id, scene family and sound fold."""
    return EnvConfig(env_id, {"scenes": scenes, **({} if fold == CLASSIC_FOLD else {"sound_fold": fold})})


def over_seeds(by_seed: dict[int, list[EvaluationResult]]) -> list[EvaluationResult]:
    """One result per (row, condition) of a run's seeds: all their episodes (each record
    with its ``seed``), and each seed's in ``seed_records``."""
    merged: dict[tuple, EvaluationResult] = {}
    for seed, results in sorted(by_seed.items()):
        for r in results:
            key = (r.label, r.condition)
            if key not in merged:
                merged[key] = EvaluationResult(r.label, r.agent, r.env, r.condition, [], {})
            merged[key].seed_records[seed] = r.records
            merged[key].records += [{**record, "seed": seed} for record in r.records]
    return list(merged.values())


def baseline_results(folder: Path) -> list[EvaluationResult]:
    """The baselines' results kept in ``folder`` (see :func:`baseline_records`)."""
    data = read_json(folder / "episodes.json") or []
    return [
        EvaluationResult(row["label"], row["agent"],
                         _kept_env(row["env_id"], row["scenes"], row.get("fold", CLASSIC_FOLD)),
                         Condition(row["sounds"], row["scenario"], row["scene_split"]), row["records"])
        for row in data
    ]


def tensorboard_curves(log_dir: Path, tags: Sequence[str]) -> dict[str, list[tuple[int, float]]]:
    """The TensorBoard scalars ``tags`` of a run's PPO phase, each as (step, value) points."""
    try:
        from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    except ImportError:
        return {tag: [] for tag in tags}
    points: dict[str, list[tuple[int, float]]] = {tag: [] for tag in tags}
    for folder in sorted((log_dir / "tb").glob("DAVNavPPO_*")):
        accumulator = EventAccumulator(str(folder))
        accumulator.Reload()
        found = accumulator.Tags().get("scalars", [])
        for tag in tags:
            if tag in found:
                points[tag] += [(e.step, e.value) for e in accumulator.Scalars(tag)]
    return {tag: sorted(dict(values).items()) for tag, values in points.items()}


def validation_curve(cloning: dict, sounds: str) -> list[tuple[int, float]]:
    """Validation success against the cloning epoch (``cloning.json``'s curve)."""
    key = f"eval/{sounds}/success"
    return [(point["epoch"], point[key]) for point in cloning.get("validation_curve", []) if key in point]

