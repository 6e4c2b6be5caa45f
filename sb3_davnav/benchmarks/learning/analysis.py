"""The learning benchmark's analysis: what the report says from the intervals (does DAV-Nav
beat the other models, the heard/unheard gap, the audio control, the thesis's figures beside
the runs', the unheard sounds class by class, what improving on the cloned agent bought,
which choice wins on validation), as Markdown lines."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from sb3_davnav.benchmarks.learning.pairing import METRIC_NAMES, paired_difference
from sb3_davnav.benchmarks.learning.plan import LearningPlan
from sb3_davnav.benchmarks.learning.thesis import THESIS_MODELS, load_thesis, thesis_model
from sb3_davnav.common.statistics import (
    CONFIDENCE,
    difference_interval,
    format_interval,
    metric_interval,
    seed_bootstrap_means,
)
from sb3_davnav.envs.kinds import SOUNDS, primary_metric
from sb3_davnav.evaluation.evaluate import EvaluationResult

__all__ = ["audio_control", "by_class", "choices", "claim", "fine_tuning", "thesis_gaps", "versus"]


def audio_control(results: Sequence[EvaluationResult]) -> list[str]:
    """A line per (task, scenario, sounds) where a model and its audio-ablated control both
    ran: how many times the control's SR the model's is."""
    found: dict[tuple, dict[bool, EvaluationResult]] = {}
    for result in results:
        if result.agent in ("random", "oracle"):
            continue
        ablated = "no audio" in result.label
        base = result.label.replace(", no audio", "")
        key = (base, result.env.scenes, result.env.task, result.condition.scenario, result.condition.sounds)
        found.setdefault(key, {})[ablated] = result
    lines = []
    for (label, scenes, task, scenario, sounds), pair in sorted(found.items()):
        if True in pair and False in pair:
            rates = {k: r.summary["success"] for k, r in pair.items()}
            ratio = f"{rates[False] / rates[True]:.1f}x" if rates[True] > 0 else "the control never succeeded"
            lines.append(
                f"- {label}, {scenes}, {task} {scenario}, {sounds}: SR "
                f"{format_interval(rates[False], pair[False].intervals['success'])} with audio, "
                f"{format_interval(rates[True], pair[True].intervals['success'])} with the spectrogram zeroed ({ratio})"
            )
    return lines


def thesis_gaps(results: Sequence[EvaluationResult]) -> list[str]:
    """One line per model result on clean audio: its SR and SPL/DSPL (with their intervals)
    and, beside them as context, the thesis's for the same model on the dataset its scene
    family stands in for (no difference: another dataset, training and model size, which no
    interval here compares)."""
    thesis = load_thesis()
    lines = []
    for result in results:
        if result.agent in ("random", "oracle") or result.condition.scenario != "clean":
            continue
        scenes, task = result.env.scenes, result.env.task
        if scenes not in thesis.families:
            continue
        dataset, figures = thesis.families[scenes]
        model = next((m for m in figures[task] if result.label.startswith(m + " ")), None)
        if model is None or "no audio" in result.label:
            continue
        quoted = figures[task][model]
        offset = 0 if result.condition.sounds == "heard" else 3
        summary, bounds = result.summary, result.intervals
        primary = primary_metric(task)
        lines.append(
            f"- {result.label}, {scenes}, {task}, {result.condition.sounds}: SR "
            f"{format_interval(summary['success'], bounds['success'])} "
            f"(the thesis on {dataset}: {quoted[offset + 1]:.1f}), "
            f"{primary.upper()} {format_interval(summary[primary], bounds[primary])} "
            f"(the thesis on {dataset}: {quoted[offset]:.1f})"
        )
    return lines


def _class_groups(result: EvaluationResult, sound_class_of: Callable[[str], str]) -> dict[str, list[list[dict]]]:
    """A result's episodes by the class of their sound: class -> per-seed lists of records."""
    seeds = result.seed_records or {0: result.records}
    classes = sorted({sound_class_of(r["sound"]) for r in result.records})
    return {c: [[r for r in recs if sound_class_of(r["sound"]) == c] for _, recs in sorted(seeds.items())]
            for c in classes}


def by_class(results: Sequence[EvaluationResult]) -> list[str]:
    """The unheard sounds class by class (clean audio): each model's SR and SPL/DSPL per class
    with their intervals and episode counts; and, for a model on both tasks of a scene family,
    its static SR with the static episodes' classes weighted as the dynamic set's (the two
    fixed sets draw the unheard classes in different shares), against its dynamic SR."""
    from sb3_davnav.world.sound_synthesis import sound_class

    chosen = [r for r in results if r.condition.sounds == "unheard" and r.condition.scenario == "clean"
              and r.agent not in ("random", "oracle") and r.records and all("sound" in x for x in r.records)]
    lines: list[str] = []
    for scenes in sorted({r.env.scenes for r in chosen}, key=lambda f: f != "replica_like"):
        by_task: dict[str, dict[str, EvaluationResult]] = {}
        groups_of: dict[str, dict[str, dict[str, list[list[dict]]]]] = {}
        for task in ("dynamic", "static"):
            rows = [r for r in chosen if (r.env.scenes, r.env.task) == (scenes, task)]
            if not rows:
                continue
            by_task[task] = {r.label: r for r in rows}
            groups_of[task] = {r.label: _class_groups(r, sound_class) for r in rows}
            lines += _class_table(scenes, task, rows, groups_of[task])
        matched = _in_dynamic_shares(by_task, groups_of)
        if matched:
            lines += [f"**{scenes}: the static task's unheard SR with the dynamic set's class shares** "
                      "(each class's SR over the seeds, the static set's episodes of a class weighted by that "
                      "class's share of the dynamic set; intervals: seeds and episodes resampled within each "
                      "class)", "", *matched, ""]
    return lines


def _class_table(scenes: str, task: str, rows: Sequence[EvaluationResult],
                 groups: dict[str, dict[str, list[list[dict]]]]) -> list[str]:
    """The table of one scene family and task: each row's SR and path metric per class."""
    primary = primary_metric(task)
    classes = sorted({c for g in groups.values() for c in g})
    counts = {c: len(next(g[c] for g in groups.values() if c in g)[0]) for c in classes}
    head = " | ".join(f"{c} SR | {c} {primary.upper()}" for c in classes)
    lines = [f"**{scenes}, {task} task, unheard sounds, clean audio, by class** (episodes per seed: "
             + ", ".join(f"{c} {counts[c]}" for c in classes) + ")", "",
             f"| Model | {head} |", "|:--|" + "--:|" * (2 * len(classes))]
    for r in rows:
        cells = []
        for c in classes:
            per_seed = groups[r.label].get(c)
            if not per_seed:
                cells += ["-", "-"]
                continue
            for key in ("success", primary):
                values = [[float(x[key]) for x in recs] for recs in per_seed]
                mean = float(np.mean([np.mean(v) for v in values if v]))
                cells.append(format_interval(mean, metric_interval(key, values)))
        lines.append(f"| {r.label} | " + " | ".join(cells) + " |")
    lines.append("")
    return lines


def _in_dynamic_shares(by_task: dict[str, dict[str, EvaluationResult]],
                       groups_of: dict[str, dict[str, dict[str, list[list[dict]]]]]) -> list[str]:
    """A line per model on both tasks: its static SR with the dynamic set's class shares."""
    static, dynamic = by_task.get("static", {}), by_task.get("dynamic", {})
    matched = []
    for label in [name for name in dynamic if name in static]:
        dyn, sta = groups_of["dynamic"][label], groups_of["static"][label]
        if set(dyn) != set(sta):
            continue
        total = sum(len(recs) for per_seed in dyn.values() for recs in per_seed)
        weights = {c: sum(len(recs) for recs in dyn[c]) / total for c in dyn}
        draws = sum(weights[c] * seed_bootstrap_means([[float(x["success"]) for x in recs] for recs in sta[c]],
                                                      seed=k) for k, c in enumerate(sorted(sta)))
        weighted = sum(weights[c] * float(np.mean([np.mean([x["success"] for x in recs]) for recs in sta[c]]))
                       for c in sta)
        dyn_draws = seed_bootstrap_means(dynamic[label].per_seed("success"), seed=99)
        gap = dynamic[label].summary["success"] - weighted
        tails = [100 * (1 - CONFIDENCE) / 2, 100 * (1 + CONFIDENCE) / 2]
        gap_bounds = np.percentile(dyn_draws - draws, tails)
        matched.append(
            f"- {label}: static SR {format_interval(static[label].summary['success'])} as tested, "
            f"{format_interval(weighted, tuple(np.percentile(draws, tails)))} with the dynamic set's "
            f"class shares ({', '.join(f'{c} {100 * w:.0f} %' for c, w in sorted(weights.items()))}); dynamic "
            f"SR {format_interval(dynamic[label].summary['success'], dynamic[label].intervals['success'])}; the "
            f"gap {100 * gap:+.1f} [{100 * gap_bounds[0]:+.1f}, {100 * gap_bounds[1]:+.1f}] points")
    return matched


def versus(a: EvaluationResult, b: EvaluationResult, key: str, a_name: str, b_name: str) -> tuple[int, str]:
    """From the paired difference of ``key`` on the episodes both played
    (:func:`~sb3_davnav.benchmarks.learning.pairing.paired_difference`): +1 when its 95 %
    interval lies above 0, -1 below, 0 when it holds 0; and a sentence that says which, with
    the figures, the difference and what it is made of."""
    first = format_interval(a.summary[key], a.intervals[key])
    second = format_interval(b.summary[key], b.intervals[key])
    name = METRIC_NAMES[key]
    found = paired_difference(a, b, key)
    if found is None:
        return 0, f"{a_name} and {b_name} share no episodes: no verdict ({name} {first} against {second})"
    low, high = found.interval
    units = f"{found.seeds} and {len(b.seed_records) or 1} seeds, {found.scenes} scenes, {found.episodes} episodes"
    difference = f"paired difference {100 * found.mean:+.1f} [{100 * low:+.1f}, {100 * high:+.1f}]; {units}"
    if found.sign > 0:
        return 1, f"{a_name} beats {b_name} ({name} {first} against {second}; {difference})"
    if found.sign < 0:
        return -1, f"{b_name} beats {a_name} ({name} {second} against {first}; {difference})"
    return 0, (f"the paired interval holds 0: the benchmark cannot tell {a_name} and {b_name} apart "
               f"({name} {first} against {second}; {difference})")


def claim(results: Sequence[EvaluationResult]) -> list[str]:
    """What the benchmark says about the thesis's central claim, per scene family and task,
    from the intervals: does DAV-Nav beat AV-WaN and AV-Nav on unheard sounds? And is each
    model's heard/unheard gap the thesis's?"""
    rows: dict[tuple, dict[str, dict[str, EvaluationResult]]] = {}
    for result in results:
        model = thesis_model(result.label)
        if model is None or result.agent in ("random", "oracle") or result.condition.scenario != "clean":
            continue
        key = (result.env.scenes, result.env.task)
        rows.setdefault(key, {}).setdefault(model, {})[result.condition.sounds] = result
    thesis = load_thesis()
    lines: list[str] = []
    order = sorted(rows.items(), key=lambda item: (item[0][0] != "replica_like", item[0][0], item[0][1] != "static"))
    for (scenes, task), models in order:
        dataset, figures = thesis.families.get(scenes, ("", {}))
        lines += [f"**{scenes}, {task} task, unheard sounds, clean audio.**", ""]
        lines += _unheard_answer(task, models, dataset, figures)
        gaps = _heard_unheard_gaps(task, models, dataset, figures)
        if gaps:
            lines += ["The heard/unheard gap in SR (heard minus unheard, with its 95 % interval):", "", *gaps, ""]
    return lines


def _unheard_answer(task: str, models: dict[str, dict[str, EvaluationResult]], dataset: str,
                    figures: dict[str, dict[str, tuple[float, ...]]]) -> list[str]:
    """Does DAV-Nav beat AV-WaN and AV-Nav on unheard sounds (one table): the answer and its comparisons."""
    primary = primary_metric(task)
    ours = models.get("DAV-Nav", {}).get("unheard")
    if ours is None:
        return ["DAV-Nav has no result here yet: no answer.", ""]
    verdicts, said = [], []
    for other in ("AV-WaN", "AV-Nav"):
        theirs = models.get(other, {}).get("unheard")
        if theirs is None:
            said.append(f"- {other}: no result yet.")
            continue
        for metric in ("success", primary):
            verdict, text = versus(ours, theirs, metric, "DAV-Nav", other)
            verdicts.append(verdict)
            said.append(f"- {text[0].upper()}{text[1:]}.")
    if not verdicts:
        answer = "No answer yet: neither AV-WaN nor AV-Nav has a result here."
    elif all(v == 1 for v in verdicts) and len(verdicts) == 4:
        answer = f"Yes: DAV-Nav beats AV-WaN and AV-Nav on SR and {primary.upper()}."
    elif all(v == 0 for v in verdicts):
        answer = "Not shown: every paired interval holds 0, so the benchmark cannot tell them apart."
    elif any(v == -1 for v in verdicts) and not any(v == 1 for v in verdicts):
        answer = "No: a baseline model beats DAV-Nav where a paired interval excludes 0, and it wins nowhere."
    else:
        answer = "In part: DAV-Nav wins some comparisons; where the paired interval holds 0 it is not shown."
    if figures:
        quoted = ", ".join(f"{m} {figures[task][m][4]:.1f}" for m in THESIS_MODELS)
        answer += f" (For context, the thesis on {dataset}, another dataset, unheard SR: {quoted}.)"
    return [answer, "", *said, ""]


def _heard_unheard_gaps(task: str, models: dict[str, dict[str, EvaluationResult]], dataset: str,
                        figures: dict[str, dict[str, tuple[float, ...]]]) -> list[str]:
    """Each model's heard/unheard gap in SR with its interval, against the thesis's."""
    gaps = []
    for model in THESIS_MODELS:
        pair = models.get(model, {})
        if "heard" not in pair or "unheard" not in pair:
            continue
        heard, unheard = pair["heard"], pair["unheard"]
        gap = heard.summary["success"] - unheard.summary["success"]
        low, high = difference_interval(heard.per_seed("success"), unheard.per_seed("success"))
        text = (f"- {model}: heard SR {format_interval(heard.summary['success'], heard.intervals['success'])}, "
                f"unheard {format_interval(unheard.summary['success'], unheard.intervals['success'])}: "
                f"gap {100 * gap:+.1f} [{100 * low:+.1f}, {100 * high:+.1f}]")
        if figures:  # context only: a point on another dataset, not a test of this interval
            thesis_gap = (figures[task][model][1] - figures[task][model][4]) / 100
            text += f" (for context, the thesis's gap on {dataset}: {100 * thesis_gap:+.1f})"
        gaps.append(text + ".")
    return gaps


def fine_tuning(plan: LearningPlan, run_results: dict[str, list[EvaluationResult]]) -> list[str]:
    """For each run that starts from another's cloned policy (or names a run it is judged
    ``against``): what it changed against that run, per sound split, with paired intervals,
    and whether it clears the bar."""
    lines: list[str] = []
    for run in plan.runs.values():
        base = run.baseline_run
        if not base or run.name not in run_results or base not in run_results:
            continue
        primary = primary_metric(run.task)
        mine = {(r.condition.scenario, r.condition.sounds): r for r in run_results[run.name]}
        theirs = {(r.condition.scenario, r.condition.sounds): r for r in run_results[base]}
        said, clears = [], []
        for key in sorted(set(mine) & set(theirs), key=lambda k: (k[0], k[1] != "heard")):
            parts = []
            for metric in ("success", primary):
                found = paired_difference(mine[key], theirs[key], metric)
                if found is None:
                    continue
                low, high = found.interval
                parts.append(f"{METRIC_NAMES[metric]} {100 * found.mean:+.1f} [{100 * low:+.1f}, {100 * high:+.1f}]")
                units = f"{found.seeds} seeds, {found.scenes} scenes, {found.pairs} (seed, episode) pairs"
                if key[0] == "clean":
                    clears.append(found.mean >= 0.05 if metric == primary else found.mean >= -0.02)
            if parts:
                said.append(f"- {key[1]} sounds, {key[0]} audio ({units}): {', '.join(parts)}.")
        if said:
            first = run_results[run.name][0].label
            verdict = "clears the bar" if clears and all(clears) else "does not clear the bar"
            lines += [f"**{first} ({run.name}) against {run_results[base][0].label} "
                      f"({base}), {run.scenes}, {run.task} task: it {verdict}.**", "", *said, ""]
    return lines


def choices(results: Sequence[EvaluationResult], paired: Sequence[str] = ()) -> list[str]:
    """For a plan on validation episodes: each pair of rows of a table compared on SR and
    the path metric, from the intervals (which choice wins, or that they cannot be told
    apart); the rows ``paired`` (fine-tuned runs, judged against their start in a section of
    their own) are left out."""
    tables: dict[tuple, dict[str, dict[str, EvaluationResult]]] = {}
    for result in results:
        if result.agent in ("random", "oracle") or result.label in paired:
            continue
        key = (result.env.scenes, result.env.task, result.condition.scenario)
        tables.setdefault(key, {}).setdefault(result.label, {})[result.condition.sounds] = result
    lines: list[str] = []
    for (scenes, task, scenario), rows in sorted(tables.items()):
        labels = list(rows)
        for sounds in SOUNDS:
            said = []
            for i, first in enumerate(labels):
                for second in labels[i + 1 :]:
                    if sounds in rows[first] and sounds in rows[second]:
                        for metric in ("success", primary_metric(task)):
                            _verdict, text = versus(rows[first][sounds], rows[second][sounds], metric, first,
                                                     second)
                            said.append(f"- {text[0].upper()}{text[1:]}.")
            if said:
                lines += [f"**{scenes}, {task} task, {sounds} sounds, {scenario} audio.**", "", *said, ""]
    return lines
