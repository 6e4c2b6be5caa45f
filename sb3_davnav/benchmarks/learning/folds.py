"""The report's sections on the sound-class folds and on validation against test.

* :func:`fold_sections`: for each table (scene family, task, audio) of the plan's fold runs
  (``folds: [...]`` in the plan), each model's SR and SPL/DSPL over the folds, the paired
  differences between the models with their verdicts, and the unheard sounds class by class
  (each class from the fold in which it is unheard); every interval from
  :func:`sb3_davnav.benchmarks.learning.pairing.over_folds` (folds, then scenes, then
  episodes within a scene, then seeds), every table with its folds, seeds, scenes and episodes.
* :func:`validation_sections`: the correlation between the validation figures (the cloning's
  last evaluation: val scenes, the val sounds) and the test figures on unheard sounds, across
  the classic runs' (run, seed)s and across the fold runs' (run, fold)s.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sb3_davnav.benchmarks.learning.pairing import METRIC_NAMES, PairedDifference, over_folds
from sb3_davnav.benchmarks.learning.plan import LearningPlan, RunPlan
from sb3_davnav.benchmarks.learning.summaries import read_json, summary_dir
from sb3_davnav.common.statistics import correlation, format_interval
from sb3_davnav.envs.kinds import SOUNDS, primary_metric
from sb3_davnav.evaluation.evaluate import EvaluationResult
from sb3_davnav.world.sound_synthesis import sound_class
from sb3_davnav.world.sounds import CLASSIC_FOLD

__all__ = ["EXPLORATORY", "exploratory_label", "fold_sections", "validation_sections"]

EXPLORATORY = " [exploratory]"  # the mark of a row chosen after its test figures were seen
_MODELS_ORDER = ("DAV-Nav", "AV-WaN", "AV-Nav")

# fold -> sounds -> result, per model label, per table (scene family, task, audio).
_Table = dict[str, dict[int | str, dict[str, EvaluationResult]]]


def _units(found: PairedDifference) -> str:
    return (f"{found.folds} fold{'s' * (found.folds != 1)}, {found.seeds} (fold, seed)s, {found.scenes} "
            f"(fold, scene)s, {found.episodes} episodes")


def _cell(found: PairedDifference | None) -> str:
    return "-" if found is None else format_interval(found.mean, found.interval)


def _signed(found: PairedDifference) -> str:
    low, high = found.interval
    return f"{100 * found.mean:+.1f} [{100 * low:+.1f}, {100 * high:+.1f}]"


def _tables(plan: LearningPlan, run_results: dict[str, list[EvaluationResult]],
            baselines: Sequence[EvaluationResult]) -> dict[tuple[str, str, str], _Table]:
    """The fold runs' results (and the baselines of each fold) by table, model and fold."""
    tables: dict[tuple[str, str, str], _Table] = {}
    for run in plan.runs.values():
        if run.fold == CLASSIC_FOLD:
            continue
        for result in run_results.get(run.name, []):
            key = (run.scenes, run.task, result.condition.scenario)
            tables.setdefault(key, {}).setdefault(result.label, {}).setdefault(run.fold, {})[
                result.condition.sounds] = result
    for result in baselines:
        key = (result.env.scenes, result.env.task, result.condition.scenario)
        if key in tables and result.env.sound_fold != CLASSIC_FOLD:
            tables[key].setdefault(result.label, {}).setdefault(result.env.sound_fold, {})[
                result.condition.sounds] = result
    return tables


def _order(labels: Sequence[str]) -> list[str]:
    """The rows: the thesis's models first (DAV-Nav, AV-WaN, AV-Nav), then the others as given."""
    def rank(label: str) -> int:
        return next((i for i, m in enumerate(_MODELS_ORDER) if label.startswith(m + " (")), len(_MODELS_ORDER))
    return sorted(labels, key=rank)


def _figures_table(task: str, models: _Table) -> list[str]:
    """Each model's SR and path metric per sound split over its folds."""
    primary = primary_metric(task)
    head = " | ".join(f"{s.capitalize()} {METRIC_NAMES[k]}" for s in SOUNDS for k in ("success", primary))
    lines = [f"| Model | folds | {head} |", "|:--|:--|" + "--:|" * (2 * len(SOUNDS))]
    counted: PairedDifference | None = None
    for label in _order(list(models)):
        folds = models[label]
        cells = []
        for sounds in SOUNDS:
            for key in ("success", primary):
                found = over_folds({f: (by[sounds], None) for f, by in folds.items() if sounds in by}, key)
                counted = counted or found
                cells.append(_cell(found))
        lines.append(f"| {label} | {', '.join(map(str, sorted(folds, key=str)))} | " + " | ".join(cells) + " |")
    if counted is not None:
        lines += ["", f"Per sound split, a model with every fold: {_units(counted)}."]
    return [*lines, ""]


def _verdicts(task: str, models: _Table) -> list[str]:
    """The paired differences between the thesis's models, on the folds both have."""
    primary = primary_metric(task)
    labels = [label for label in _order(list(models)) if label.startswith(tuple(m + " (" for m in _MODELS_ORDER))
              and EXPLORATORY not in label]
    lines: list[str] = []
    for i, first in enumerate(labels):
        for second in labels[i + 1:]:
            for sounds in reversed(SOUNDS):
                for key in ("success", primary):
                    shared = sorted(set(models[first]) & set(models[second]), key=str)
                    pairs = {f: (models[first][f][sounds], models[second][f][sounds]) for f in shared
                             if sounds in models[first][f] and sounds in models[second][f]}
                    found = over_folds(pairs, key)
                    if found is None:
                        continue
                    if found.sign == 0:
                        verdict = f"cannot tell {first} and {second} apart (the interval holds 0)"
                    else:
                        verdict = f"{first if found.sign > 0 else second} is ahead"
                    lines.append(f"- {sounds} {METRIC_NAMES[key]}, {first} minus {second}: {_signed(found)} "
                                 f"({_units(found)}): {verdict}.")
    return lines


def _class_rows(task: str, models: _Table) -> list[str]:
    """The unheard sounds class by class: each class from the fold in which it is unheard."""
    primary = primary_metric(task)
    labels = _order([label for label in models if not label.startswith(("Random", "Oracle"))])
    found: dict[str, dict[str, tuple[int | str, dict[str, PairedDifference | None], int]]] = {}
    for label in labels:
        for fold, by in models[label].items():
            result = by.get("unheard")
            if result is None:
                continue
            for cls in sorted({sound_class(r["sound"]) for r in result.records if "sound" in r}):
                part = _of_class(result, cls)
                cells = {key: over_folds({fold: (part, None)}, key) for key in ("success", primary)}
                found.setdefault(cls, {})[label] = (fold, cells, len(next(iter(part.seed_records.values()),
                                                                             part.records)))
    if not found:
        return []
    head = " | ".join(f"{label} {METRIC_NAMES[k]}" for label in labels for k in ("success", primary))
    lines = [f"| class | fold | episodes | {head} |", "|:--|:--|--:|" + "--:|" * (2 * len(labels))]
    for cls in sorted(found):
        fold, _cells, count = next(iter(found[cls].values()))
        row = [_cell(found[cls][label][1][k]) if label in found[cls] else "-"
               for label in labels for k in ("success", primary)]
        lines.append(f"| {cls} | {fold} | {count} | " + " | ".join(row) + " |")
    return [*lines, "", "Episodes: per seed, the fold's unheard test episodes of that class; intervals: the "
            "fold's scenes, episodes within a scene and seeds resampled.", ""]


def _of_class(result: EvaluationResult, cls: str) -> EvaluationResult:
    """``result`` with the episodes of the sound class ``cls`` only."""
    def keep(records: list[dict]) -> list[dict]:
        return [r for r in records if sound_class(r["sound"]) == cls]

    return EvaluationResult(result.label, result.agent, result.env, result.condition, keep(result.records),
                            {seed: keep(recs) for seed, recs in result.seed_records.items()})


def fold_sections(plan: LearningPlan, run_results: dict[str, list[EvaluationResult]],
                  baselines: Sequence[EvaluationResult], missing: Sequence[str]) -> list[str]:
    """The report's section on the fold runs (empty when the plan has none)."""
    fold_runs = [run for run in plan.runs.values() if run.fold != CLASSIC_FOLD]
    if not fold_runs:
        return []
    units = sum(len(run.seeds) for run in fold_runs)
    lines = ["## Over the sound folds", "",
             "Each fold holds other classes out as unheard (and two more as val), and every class is unheard "
             "in exactly one fold (docs/guide/folds.md). Every figure here comes from the paired bootstrap "
             "over folds, then scenes, then episodes within a scene, then seeds; a difference whose 95 % "
             "interval holds 0 is \"cannot tell apart\".", "",
             f"Finished: {units - len(missing)} of the plan's {units} (run, fold, seed)s."
             + (f" Not run yet: {', '.join(missing)}." if missing else ""), ""]
    for (scenes, task, scenario), models in sorted(_tables(plan, run_results, baselines).items(),
                                                  key=lambda item: (item[0][0] != "replica_like", item[0])):
        lines += [f"**{scenes}, {task} task, {scenario} audio, over the sound folds**", "", *_figures_table(task,
                                                                                                            models)]
        verdicts = _verdicts(task, models)
        if verdicts:
            lines += [f"Paired differences ({scenes}, {task} task, percentage points):", "", *verdicts, ""]
        classes = _class_rows(task, models)
        if classes:
            lines += [f"Unheard sounds class by class ({scenes}, {task} task, {scenario} audio):", "", *classes]
    return lines


# ---------------------------------------------------------------------------- validation against test
def _pairs(plan: LearningPlan, summaries: Path, run_results: dict[str, list[EvaluationResult]],
           folds: bool) -> dict[str, tuple[list[float], list[float]]]:
    """(validation, test) figures on unheard sounds, clean audio, per metric (``success`` and
    ``path``: SPL or DSPL): one pair per (run, seed) of the classic runs, or per (run, fold,
    seed) of the fold runs. Runs that start from another's policy are left out (their
    validation is their start's, before PPO)."""
    pairs: dict[str, tuple[list[float], list[float]]] = {"success": ([], []), "path": ([], [])}
    for run in plan.runs.values():
        if run.start_from or (run.fold != CLASSIC_FOLD) != folds:
            continue
        result = next((r for r in run_results.get(run.name, [])
                       if (r.condition.sounds, r.condition.scenario) == ("unheard", "clean")), None)
        if result is None:
            continue
        for seed in run.seeds:
            curve = (read_json(summary_dir(summaries, run, seed) / "cloning.json") or {}).get("validation_curve")
            records = result.seed_records.get(seed) if result.seed_records else result.records
            if not curve or not records:
                continue
            for name, key in (("success", "success"), ("path", primary_metric(run.task))):
                value = curve[-1].get(f"eval/unheard/{key}")
                if value is not None:
                    pairs[name][0].append(float(value))
                    pairs[name][1].append(float(np.mean([r[key] for r in records])))
    return pairs


def _correlation_line(what: str, pairs: dict[str, tuple[list[float], list[float]]]) -> str:
    parts = []
    for name, label in (("success", "SR"), ("path", "SPL/DSPL")):
        xs, ys = pairs[name]
        r, n = correlation(xs, ys)
        if n == 0:
            continue
        value = "r not defined" if r != r else f"r = {r:.2f}"
        parts.append(f"{label} {value} over {n} pairs (validation {100 * np.mean(xs):.1f} against test "
                     f"{100 * np.mean(ys):.1f} on average)")
    return f"- {what}: " + ("; ".join(parts) if parts else "no pairs yet") + "."


def validation_sections(plan: LearningPlan, summaries: Path, run_results: dict[str, list[EvaluationResult]]
                        ) -> list[str]:
    """The report's section on validation against test (empty when no run has both)."""
    classic = _pairs(plan, summaries, run_results, folds=False)
    by_fold = _pairs(plan, summaries, run_results, folds=True)
    if not classic["success"][0] and not any(run.fold != CLASSIC_FOLD for run in plan.runs.values()):
        return []
    return ["## Does validation predict test?", "",
            "Pearson's correlation between each run's validation figure on unheard sounds (its last evaluation "
            "while cloning the oracle: val scenes, the val sounds, held out from training as the unheard ones "
            "are) and its test figure on unheard sounds (clean audio); SPL on the static task, DSPL on the "
            "dynamic one. Runs that start from another run's policy are left out (their validation is their "
            "start's). The goal is r >= 0.8.", "",
            _correlation_line("the classic split, across (run, seed)s", classic),
            _correlation_line("the sound folds, across (run, fold)s", by_fold), ""]


def exploratory_label(run: RunPlan, label: str) -> str:
    """``label`` with the exploratory mark when ``run`` was chosen after seeing test."""
    return label + EXPLORATORY if run.exploratory and not label.endswith(EXPLORATORY) else label
