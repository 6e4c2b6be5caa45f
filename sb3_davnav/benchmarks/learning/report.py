"""The learning benchmark's report: written from the runs' kept summaries alone (so that
``--report-only`` regenerates it on a fresh clone), as Markdown with the figures as CSV beside
it and the learning curves as PNG."""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from sb3_davnav.benchmarks.learning import analysis, folds
from sb3_davnav.benchmarks.learning.plan import (
    DEFAULT_SUMMARIES,
    LearningPlan,
    RunPlan,
    baseline_name,
    bench_file,
    run_folder,
    table_key,
)
from sb3_davnav.benchmarks.learning.plots import plot_curves
from sb3_davnav.benchmarks.learning.summaries import (
    baseline_results,
    over_seeds,
    read_json,
    results_of,
    summary_dir,
    validation_curve,
)
from sb3_davnav.benchmarks.learning.thesis import thesis_tables
from sb3_davnav.common.files import write_text_atomic
from sb3_davnav.envs.kinds import SOUNDS, primary_metric
from sb3_davnav.evaluation.evaluate import BASELINES, CSV_COLUMNS, EvaluationResult, markdown_tables
from sb3_davnav.world.sounds import CLASSIC_FOLD

__all__ = ["write_report"]


@dataclass
class _Kept:
    """What the report reads from the summaries: the results, the Runs table's rows, the curves."""

    results: list[EvaluationResult] = field(default_factory=list)
    run_results: dict[str, list[EvaluationResult]] = field(default_factory=dict)
    rows: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    # The fold runs' results (kept out of the classic tables, whose rows are by label) and baselines.
    fold_results: list[EvaluationResult] = field(default_factory=list)
    fold_missing: list[str] = field(default_factory=list)
    agreements: list[float] = field(default_factory=list)
    cloning_curves: dict[str, dict[str, list]] = field(default_factory=lambda: {"static": {}, "dynamic": {}})
    ppo: dict[str, dict[str, list]] = field(default_factory=lambda: {"static": {}, "dynamic": {}})


def _agreement_text(agreements: Sequence[float]) -> str:
    """The runs' final agreement with the oracle on their recorded decisions, as a figure
    beside the thesis's tables (why the figures differ: docs/learning.md)."""
    found = sorted(a for a in agreements if a == a)  # NaN: a run without cloning
    if not found:
        how = ""
    elif round(100 * found[0]) == round(100 * found[-1]):
        how = f"The runs' cloned policies agree with the oracle on {100 * found[0]:.0f} % of their recorded decisions. "
    else:
        how = (f"The runs' cloned policies agree with the oracle on {100 * found[0]:.0f}-{100 * found[-1]:.0f} % "
               "of their recorded decisions (by run). ")
    return how + "Why the figures differ from the thesis's: see docs/learning.md, \"How far from the thesis, and why\"."


def _seed_figures(results: Sequence[EvaluationResult], task: str) -> tuple[str, str]:
    """A seed's SR and path metric, heard / unheard, on clean audio (for the Runs table)."""
    found = {r.condition.sounds: r.summary for r in results if r.condition.scenario == "clean"}
    primary = primary_metric(task)
    return tuple(  # type: ignore[return-value]
        " / ".join(f"{100 * found[s][key]:.1f}" if s in found else "-" for s in SOUNDS)
        for key in ("success", primary)
    )


def _results_csv(results: Sequence[EvaluationResult]) -> str:
    """The report's figures as CSV: per row of a table and sound split, one line per seed
    (its mean and its interval over its episodes) and one ``mean`` line (the mean over seeds
    and the interval over seeds and episodes); metrics as fractions. ``agent`` names the
    run relative to the log root: ``<run>-seed<k>`` on a seed's line, ``<run>`` on the mean's."""
    columns = ["seed", *CSV_COLUMNS]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, extrasaction="ignore")
    writer.writeheader()
    for r in results:
        parts = [(str(seed), EvaluationResult(r.label, f"{r.agent}-seed{seed}", r.env, r.condition, recs))
                 for seed, recs in sorted(r.seed_records.items())] if len(r.seed_records) > 1 else []
        for seed, part in [*parts, ("mean" if parts else "", r)]:
            writer.writerow({"seed": seed, **part.csv_row()})
    return buffer.getvalue()


def _read_seed(plan: LearningPlan, summaries: Path, run: RunPlan, seed: int, kept: _Kept
               ) -> list[EvaluationResult]:
    """One (run, seed)'s kept results, its Runs row and its curves added to ``kept``."""
    folder = summary_dir(summaries, run, seed)
    bench = read_json(bench_file(folder))
    found = results_of(folder) if bench and bench.get("finished") else []
    if not found:
        (kept.missing if run.fold == CLASSIC_FOLD else kept.fold_missing).append(f"{run.name} (seed {seed})")
        return []
    for result in found:
        result.label = folds.exploratory_label(run, result.label)
        if result.agent not in BASELINES:  # the run, relative to the log root: not a path of the machine that ran it
            result.agent = run_folder(Path(), run, seed).as_posix()
    cloning = read_json(folder / "cloning.json") or {}
    if run.start_from and not cloning:  # it starts from that run's cloned policy: its cloning
        cloning = {**(read_json(summary_dir(summaries, plan.runs[run.start_from], seed)
                                / "cloning.json") or {}), "seconds": 0.0, "record_seconds": 0.0}
    kept.agreements.append(float(cloning.get("agreement", float("nan"))))
    label = (found[0].label + (f" seed {seed}" if len(run.seeds) > 1 else "")
             + f" [{run.scenes}, {run.scenario}]")
    validation = {sounds: validation_curve(cloning, sounds) for sounds in SOUNDS}
    success = (read_json(folder / "curves.json") or {}).get("nav/success", []) if bench["timesteps"] else []
    if run.fold == CLASSIC_FOLD:  # the fold runs' curves would crowd the plots
        for sounds, points in validation.items():
            kept.cloning_curves[run.task][f"{label}, {sounds}"] = points
        if success:
            kept.ppo[run.task][label] = [tuple(point) for point in success]
    last = " / ".join(f"{100 * points[-1][1]:.0f}" if points else "-" for points in validation.values())
    ppo_seconds = bench["seconds"] - cloning.get("seconds", 0.0)
    speed = f"{bench['timesteps'] / max(ppo_seconds, 1e-9):.0f}" if bench["timesteps"] else "-"
    record = cloning.get("record_seconds", 0.0)
    # A run that starts from another's cloned policy spent no time cloning: its start's run did.
    cloned_minutes = (f"{cloning.get('seconds', 0) / 60:.1f}" if not run.start_from
                      else f"0 ({run.start_from}'s)")
    recorded = f"{cloning.get('decisions', 0) / record:.0f}" if record > 0 else "-"
    sr, path = _seed_figures(found, run.task)
    kept.rows.append(
        f"| {run.name}{' (exploratory)' if run.exploratory else ''} | {run.scenes} | {seed} | {sr} | {path} "
        f"| {cloning.get('decisions', 0):,} "
        f"| {cloning.get('epochs', 0)} | {cloning.get('agreement', float('nan')):.2f} | {last} "
        f"| {bench['timesteps']:,} | {bench['seconds'] / 60:.1f} | {cloned_minutes} "
        f"| {recorded} | {speed} | `{bench['command']}` |"
    )
    return found


def _read_kept(plan: LearningPlan, summaries: Path) -> _Kept:
    """Every run's kept summaries (the mean over seeds of each), then the baselines of each table."""
    kept = _Kept()
    for run in plan.runs.values():
        by_seed = {}
        for seed in run.seeds:
            found = _read_seed(plan, summaries, run, seed, kept)
            if found:
                by_seed[seed] = found
        kept.run_results[run.name] = over_seeds(by_seed)
        if len(by_seed) > 1:  # the mean over seeds is the run's, not its first seed's
            for result in kept.run_results[run.name]:
                result.agent = run.name if result.agent not in BASELINES else result.agent
        if run.fold == CLASSIC_FOLD:
            kept.results += kept.run_results[run.name]
        else:
            kept.fold_results += kept.run_results[run.name]
    for scenes, task, scenario, fold in sorted({table_key(r) for r in plan.runs.values()}, key=str):
        found = baseline_results(summaries / baseline_name(plan, scenes, task, scenario, fold))
        if fold == CLASSIC_FOLD:
            kept.results += found
        else:
            kept.fold_results += found
    return kept


def _split_text(results: Sequence[EvaluationResult]) -> str:
    """Which sounds and scenes the tables hold: the classic split's unheard classes and each
    family's test scenes (the fold runs have their own section)."""
    scenes: dict[str, set] = {}
    for r in results:
        scenes.setdefault(r.env.scenes, set()).update(x["scene_index"] for x in r.records if "scene_index" in x)
    if not results:
        return ""
    unheard = "+".join(results[0].env.sound_classes()["classes"]["unheard"])
    counted = ", ".join(f"{family} {len(found)}" for family, found in sorted(scenes.items()) if found)
    return (f" The tables: the classic sound split (unheard {unheard}; the sound folds have a section of their "
            f"own)" + (f", test scenes per family: {counted}" if counted else "") + ".")


def _head(plan: LearningPlan, summaries: Path, output: Path, results: Sequence[EvaluationResult]) -> list[str]:
    """The title, what the report is made of, the tables and the link to the CSV."""
    families = sorted({r.scenes for r in plan.runs.values()}, key=lambda f: f != "replica_like")
    seeds = sorted({len(r.seeds) for r in plan.runs.values() if r.fold == CLASSIC_FOLD} or {1})
    episodes = "test" if plan.split == "test" else "validation (val scenes; unheard: the val sounds)"
    csv_name = output.with_suffix(".csv").name
    return [
        "# Learning benchmark" + (" on validation episodes" if plan.split != "test" else ""),
        "",
        f"Made by `sb3-davnav bench learning --report-only` from the plan `{Path(plan.source).name}` "
        f"(recipe `{plan.recipe}`, {plan.profile} profile, {', '.join(families)}) and the run summaries kept in "
        f"`{summaries.as_posix()}`; never edited by hand. {plan.final_episodes} {episodes} episodes per sound "
        f"split, deterministic actions; {'/'.join(map(str, seeds))} training seed{'' if seeds == [1] else 's'} per "
        "run, each model's row "
        "the mean over its seeds with its 95 % interval in brackets (seeds and episodes resampled; with one "
        "seed: Wilson for SR, the bootstrap over episodes for the rest). Heard: the training sounds in unseen "
        "scenes; unheard: sounds never trained on." + _split_text(results),
        "",
        markdown_tables(results) if results else "_No run has finished yet._",
        "",
        f"The figures as CSV, each seed's and the mean over seeds with the bounds of the intervals: "
        f"[{csv_name}]({csv_name}); every episode in the summaries' `evaluation/episodes.json`.",
        "",
    ]


def _runs_table(plan: LearningPlan, kept: _Kept) -> list[str]:
    """The Runs table: each seed's own figures, budgets and times."""
    split_name = "test" if plan.split == "test" else "val"
    lines = [
        "## Runs",
        "",
        f"| run | scenes | seed | {split_name} SR heard / unheard (%) | {split_name} SPL or DSPL heard / unheard "
        "| cloned decisions | epochs | agreement with the oracle | validation SR heard / unheard (%) "
        "| PPO steps | wall time (min) | of it cloning the oracle (min) | recorded decisions/s "
        "| PPO steps/s | command |",
        "|:--|:--|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|:--|",
        *kept.rows,
        "",
        "Each seed's own figures (clean audio; SPL on the static task, DSPL on the dynamic one). Wall time "
        "includes the final evaluation of the model (the baselines are evaluated once per table, apart). "
        "Validation SR: the last evaluation during the cloning, on validation episodes.",
        "",
    ]
    if kept.missing:
        lines += [f"Not run yet: {', '.join(kept.missing)}.", ""]
    return lines


def _test_sections(plan: LearningPlan, summaries: Path, kept: _Kept) -> list[str]:
    """A plan on test episodes: what the benchmark says, the thesis's tables, the classes."""
    lines: list[str] = []
    said = analysis.claim(kept.results)
    if said:
        lines += ["## What the benchmark says", "",
                  "Generated from paired differences: both models play the same episodes, and a model beats "
                  "another only where the 95 % interval of their difference (scenes, episodes within a scene "
                  "and seeds resampled) excludes 0; where it holds 0 the benchmark cannot tell them apart. The "
                  "classic sound split only: one draw of unheard classes (the sound folds below give every "
                  "class its turn).", "", *said]
    families = sorted({r.scenes for r in plan.runs.values()}, key=lambda f: f != "replica_like")
    tasks = sorted({r.task for r in plan.runs.values()}, reverse=True)
    lines += ["## Against the thesis", "", *thesis_tables(families, tasks)]
    gaps = analysis.thesis_gaps(kept.results) + analysis.audio_control(kept.results)
    if gaps:
        lines += ["Each model's figures with, for context only, the thesis's for the same model on the dataset "
                  "its scene family stands in for (other scenes, sounds, training and model size: no interval "
                  "here compares the two), and what the audio bought:", "", *gaps, ""]
    lines += [_agreement_text(kept.agreements), ""]
    classes = analysis.by_class(kept.results)
    if classes:
        lines += ["## Unheard sounds, class by class", "",
                  "Which unheard classes the models miss: the test set's unheard episodes split by the class "
                  "of their sound (clean audio; the mean over seeds, [95 % interval]).", "", *classes]
    lines += folds.fold_sections(plan, kept.run_results, kept.fold_results, kept.fold_missing)
    lines += folds.validation_sections(plan, summaries, kept.run_results)
    return lines


def _validation_sections(plan: LearningPlan, kept: _Kept) -> list[str]:
    """A plan on validation episodes: which choice wins."""
    tuned_labels = [r.label for run in plan.runs.values() if run.start_from
                    for r in kept.run_results.get(run.name, [])]
    found = analysis.choices(kept.results, tuned_labels)
    if not found:
        return []
    return ["## Which choice wins", "",
            "Generated from the intervals above: one choice beats another only where their 95 % "
            "intervals do not overlap. Validation episodes only: the test episodes are kept for the "
            "final tables.", "", *found]


def _improvements(plan: LearningPlan, kept: _Kept) -> list[str]:
    """Each run judged against another (``start_from``, ``against``), paired."""
    tuned = analysis.fine_tuning(plan, kept.run_results)
    if not tuned:
        return []
    return ["## What improving on the cloned agent bought", "",
            "Each fine-tuned run against the run whose cloned policy it starts from (`start_from`), and each "
            "other recipe against the run it names (`against`: DAgger against plain cloning), on the same "
            f"seeds and {'test' if plan.split == 'test' else 'validation'} episodes: the mean difference "
            "(the run minus the one it is judged against, percentage points) with its paired 95 % interval "
            "(scenes, episodes within a scene and seeds resampled, one episode draw for both runs; seed k of the "
            "two is one training, resampled together). The bar: at least +5 DSPL (SPL on the static task) on "
            "heard and on unheard sounds, at most 2 points of SR lost.", "", *tuned]


def _figures(kept: _Kept, figures: Path) -> list[str]:
    """The learning curves as PNG in ``figures``, and their links."""
    lines: list[str] = []
    for task in ("dynamic", "static"):
        if kept.cloning_curves[task] and plot_curves(kept.cloning_curves[task], figures / f"curves-{task}.png",
                                                     f"{task.capitalize()} task: cloning the oracle",
                                                     "cloning epoch", "validation success (%)"):
            lines += [f"![{task} learning curves]({figures.name}/curves-{task}.png)", ""]
        if kept.ppo[task] and plot_curves(kept.ppo[task], figures / f"ppo-{task}.png",
                                          f"{task.capitalize()} task: PPO after cloning",
                                          "PPO environment steps", "training success, last 100 episodes (%)"):
            lines += [f"![{task} PPO curves]({figures.name}/ppo-{task}.png)", ""]
    return lines


def write_report(
    plan: LearningPlan, summaries: str | Path = DEFAULT_SUMMARIES, output: str | Path = "docs/results.md"
) -> Path:
    """Write the report from the runs' kept summaries in ``summaries``; the report never reads
    a run folder, so it regenerates on a fresh clone.

    :param plan: the plan whose runs and baselines the report shows
    :param summaries: where the kept summaries are (``<run>/seed<k>/`` and the baselines' folders)
    :param output: the Markdown report; the CSV goes beside it (``.csv``), the PNGs into the
        folder of its name (``docs/results.md``: ``docs/results/``)
    :return: ``output``
    """
    summaries, output = Path(summaries), Path(output)
    kept = _read_kept(plan, summaries)
    lines = _head(plan, summaries, output, kept.results) + _runs_table(plan, kept)
    lines += _test_sections(plan, summaries, kept) if plan.split == "test" else _validation_sections(plan, kept)
    lines += _improvements(plan, kept)
    lines += _figures(kept, output.with_suffix(""))
    output.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(output, "\n".join(lines))
    write_text_atomic(output.with_suffix(".csv"), _results_csv(kept.results + kept.fold_results))
    return output
