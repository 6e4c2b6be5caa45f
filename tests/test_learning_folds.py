"""The learning benchmark over the sound-class folds: the plan's fold entries, the knob from the
plan to the env, and the report's fold sections (paired verdicts, classes, validation against
test) on hand-made summaries."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from sb3_davnav.benchmarks import learning
from sb3_davnav.benchmarks.learning import plan as plan_module
from sb3_davnav.common.errors import InputError
from sb3_davnav.world.sound_synthesis import SOUND_CLASSES
from sb3_davnav.world.sounds import SOUND_FOLDS, fold_classes

FOLDS = list(range(SOUND_FOLDS))


def _plan(tmp_path: Path, text: str) -> learning.LearningPlan:
    path = tmp_path / "plan.yml"
    path.write_text(text)
    return learning.load_plan(path)


def test_the_packaged_plan_runs_every_model_and_task_over_the_folds_at_todays_budgets():
    plan = learning.load_plan()
    fold_runs = [run for run in plan.runs.values() if run.fold != "classic"]
    cells = {(r.scenes, r.model, r.task) for r in fold_runs}
    models = ("avnav", "avwan", "davnav")
    assert cells == {("replica_like", m, t) for m in models for t in ("static", "dynamic")} | {
        ("mp3d_like", m, "dynamic") for m in models}
    for scenes, model, task in cells:
        runs = [r for r in fold_runs if (r.scenes, r.model, r.task) == (scenes, model, task)]
        assert sorted(r.fold for r in runs) == FOLDS and all(r.seeds == (0,) for r in runs)
        today = next(r for r in plan.runs.values() if r.fold == "classic" and not r.audio_ablation
                     and not r.label and (r.scenes, r.model, r.task) == (scenes, model, task))
        assert all(r.cloning == today.cloning and r.timesteps == today.timesteps for r in runs)
    # Each run's training env and its evaluation carry the run's fold.
    run = plan.runs["davnav-dynamic-folds-fold3"]
    cfg = learning.run_config(plan, run, 0)
    assert cfg.env.kwargs["sound_fold"] == 3 and cfg.env.make().unwrapped.sound_fold == 3
    assert "sound_fold" not in learning.run_config(plan, plan.runs["davnav-dynamic"], 0).env.kwargs
    assert plan_module.baseline_name(plan, "replica_like", "dynamic", "clean", 3) == "baselines-dynamic-clean-fold3"
    assert plan_module.baseline_env("replica_like", "dynamic", "clean", 3).kwargs["sound_fold"] == 3
    # An entry's name stands for its folds' runs.
    assert plan.expand(["davnav-dynamic-folds"]) == [f"davnav-dynamic-folds-fold{k}" for k in FOLDS]
    # The runs chosen after seeing test say so.
    exploratory = {name for name, r in plan.runs.items() if r.exploratory}
    assert exploratory == {"davnav-dynamic-dagger-ppo-decay", "davnav-static-dagger-ppo-decay"}


@pytest.mark.parametrize("text, message", [
    ("runs: {a: {fold: 7}}", "run a fold must be a sound fold 0-4 or 'classic'"),
    ("runs: {a: {folds: [0, 9]}}", "run a folds must be a sound fold 0-4 or 'classic'"),
    ("runs: {a: {folds: [0, 0]}}", "run 'a' folds must be distinct folds 0-4"),
    ("runs: {a: {folds: [classic, 1]}}", "run 'a' folds must be distinct folds 0-4"),
    ("runs: {a: {folds: 3}}", "run 'a' folds must be a list of sound folds"),
    ("runs: {a: {folds: [1], fold: 1}}", "run 'a' has both fold and folds"),
    ("runs: {a: {fold: 1}, b: {fold: 2, against: a}}", "another task, scene family, audio or sound fold"),
])
def test_bad_folds_in_a_plan_are_refused_in_one_line(tmp_path, text, message):
    with pytest.raises(InputError) as error:
        _plan(tmp_path, text)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_a_fold_entrys_links_name_the_same_folds_run(tmp_path):
    plan = _plan(tmp_path, "runs:\n  a: {folds: [1, 2]}\n  b: {folds: [1, 2], against: a}\n")
    assert plan.runs["b-fold2"].against == "a-fold2" and plan.runs["a-fold1"].group == "a"
    with pytest.raises(InputError, match="run must be one of"):
        plan.expand(["c"])


# ---------------------------------------------------------------------------- the report, hand-made summaries
_LABELS = {"davnav": "DAV-Nav (small)", "avwan": "AV-WaN (small)"}
_EPISODES = 40  # per fold and sound split: 4 scenes x 10 episodes


def _records(fold: int, sounds: str, rate: dict[str, float], seed: int) -> list[dict]:
    """Episodes of one fold: the sounds of the split's classes in turn, won at the class's rate
    (on unheard sounds; heard ones at the model's rate ``*``)."""
    classes = fold_classes(SOUND_CLASSES, fold)[sounds if sounds == "unheard" else "heard"]
    rng = np.random.default_rng([fold, seed, len(sounds)])
    rows = []
    for i in range(_EPISODES):
        cls = classes[i % len(classes)]
        won = float(rng.random() < (rate.get(cls, rate["*"]) if sounds == "unheard" else rate["*"]))
        rows.append({"episode_id": i, "scene_index": i // 10, "sound": f"{cls}_01", "success": won,
                     "spl": 0.6 * won, "sna": 0.5 * won, "dspl": 0.6 * won, "dsna": 0.5 * won, "num_actions": 20,
                     "decisions": 8, "path_length": 5.0, "reward": 1.0, "collisions": 0})
    return rows


def _kept(root: Path, plan: learning.LearningPlan, rates: dict[str, dict[str, float]]) -> None:
    for run in plan.runs.values():
        for seed in run.seeds:
            folder = root / run.name / f"seed{seed}"
            (folder / "evaluation").mkdir(parents=True)
            bench = {"run": run.name, "seed": seed, "finished": True, "seconds": 60.0, "timesteps": 0,
                     "command": "sb3-davnav bench learning"}
            (folder / "bench.json").write_text(json.dumps(bench))
            rate = rates[run.model]
            rows = [{"model": _LABELS[run.model], "agent": "final.zip", "task": run.task,
                     "env_id": "DynamicAudioGoal-v0", "scenes": run.scenes, "fold": run.fold, "scene_split": "test",
                     "sounds": sounds, "scenario": "clean", **r}
                    for sounds in ("heard", "unheard") for r in _records(int(run.fold), sounds, rate, seed)]
            (folder / "evaluation" / "episodes.json").write_text(json.dumps(rows))
            unheard = np.mean([r["success"] for r in rows if r["sounds"] == "unheard"])
            curve = [{"epoch": 12, "eval/unheard/success": float(unheard) * 0.9 + 0.05,
                      "eval/unheard/dspl": 0.6 * float(unheard) + 0.01 * int(run.fold)}]
            (folder / "cloning.json").write_text(json.dumps({"decisions": 100, "epochs": 12, "agreement": 0.8,
                                                             "seconds": 50.0, "validation_curve": curve}))


_FOLD_PLAN = ("final_episodes: 40\nbaselines: []\nruns:\n"
              "  davnav-dynamic-folds: {model: davnav, folds: [0, 1, 2, 3, 4], seeds: [0]}\n"
              "  avwan-dynamic-folds: {model: avwan, folds: [0, 1, 2, 3, 4], seeds: [0]}\n")


def test_the_fold_section_gives_paired_verdicts_classes_and_the_validation_correlation(tmp_path):
    plan = _plan(tmp_path, _FOLD_PLAN)
    # DAV-Nav hears every class well; AV-WaN misses one unheard class of every fold, and hears the rest as well.
    missed = {"alarm": 0.05, "bird": 0.05, "beep": 0.05, "bell": 0.05, "engine": 0.05}
    _kept(tmp_path / "kept", plan, {"davnav": {"*": 0.85}, "avwan": {"*": 0.85, **missed}})
    text = learning.write_report(plan, tmp_path / "kept", tmp_path / "results.md").read_text()
    folds = text.split("## Over the sound folds")[1]
    assert "Finished: 10 of the plan's 10 (run, fold, seed)s." in folds
    assert "| DAV-Nav (small) | 0, 1, 2, 3, 4 |" in folds and "| AV-WaN (small) | 0, 1, 2, 3, 4 |" in folds
    assert "5 folds, 5 (fold, seed)s, 20 (fold, scene)s, 200 episodes" in folds
    lines = [line for line in folds.splitlines() if line.startswith("- unheard SR, DAV-Nav (small) minus AV-WaN")]
    assert len(lines) == 1 and "DAV-Nav (small) is ahead" in lines[0]
    heard = [line for line in folds.splitlines() if line.startswith("- heard SR, DAV-Nav (small) minus AV-WaN")]
    assert len(heard) == 1 and "cannot tell DAV-Nav (small) and AV-WaN (small) apart" in heard[0]
    # Every class once, from the fold in which it is unheard, with both models' figures.
    rows = [line for line in folds.splitlines() if line.startswith("| ") and line.split(" | ")[1].isdigit()]
    assert sorted(line.split(" | ")[0][2:] for line in rows) == sorted(SOUND_CLASSES)
    bell = next(line for line in rows if line.startswith("| bell |"))
    assert bell.split(" | ")[1] == str(next(f for f in FOLDS if "bell" in fold_classes(SOUND_CLASSES, f)["unheard"]))
    # Validation against test, across (run, fold)s, with its value and its pairs.
    said = text.split("## Does validation predict test?")[1]
    line = next(x for x in said.splitlines() if x.startswith("- the sound folds, across (run, fold)s"))
    assert "SR r = 1.00 over 10 pairs" in line and "SPL/DSPL r = " in line
    # docs/results.csv: the fold and its unheard classes on every fold row.
    rows = list(csv.DictReader(open(tmp_path / "results.csv")))
    by_fold = {row["fold"]: row["unheard_classes"] for row in rows}
    assert set(by_fold) == {str(f) for f in FOLDS}
    assert by_fold["3"] == "+".join(fold_classes(SOUND_CLASSES, 3)["unheard"])


def test_a_fold_run_not_run_yet_is_counted_not_listed_with_the_classic_runs(tmp_path):
    plan = _plan(tmp_path, _FOLD_PLAN)
    text = learning.write_report(plan, tmp_path / "none", tmp_path / "results.md").read_text()
    assert "Finished: 0 of the plan's 10 (run, fold, seed)s. Not run yet: davnav-dynamic-folds-fold0 (seed 0)" in text
    assert "\nNot run yet: davnav-dynamic-folds" not in text  # not in the Runs table's list


def test_a_lead_that_lives_in_one_fold_cannot_be_told_apart(tmp_path):
    plan = _plan(tmp_path, _FOLD_PLAN)
    _kept(tmp_path / "kept", plan, {"davnav": {"*": 0.85}, "avwan": {"*": 0.85, "bell": 0.0}})
    text = learning.write_report(plan, tmp_path / "kept", tmp_path / "results.md").read_text()
    line = next(x for x in text.splitlines() if x.startswith("- unheard SR, DAV-Nav (small) minus AV-WaN"))
    assert "+" in line.split(": ")[1][:2] and "cannot tell DAV-Nav (small) and AV-WaN (small) apart" in line


@pytest.mark.slow
def test_a_fold_run_trains_on_its_fold_and_its_files_record_it(tmp_path, scene_cache):
    plan = _plan(tmp_path, "final_episodes: 1\neval_episodes: 1\nbaselines: [oracle]\nruns:\n"
                           "  tiny: {model: davnav, task: static, folds: [2], cloning: {decisions: 30, epochs: 1}}\n")
    kept = tmp_path / "kept"
    learning.run_plan(plan, ["tiny"], tmp_path / "runs", progress=False, summaries=kept)
    classes = fold_classes(SOUND_CLASSES, 2)
    run = json.loads((tmp_path / "runs" / "tiny-fold2-seed0" / "run.json").read_text())
    assert run["env"]["env_kwargs"]["sound_fold"] == 2 and run["sounds"] == {"fold": 2, "classes": classes}
    assert run["environment"]["packages"]["torch"] and run["environment"]["cpu_capability"]
    bench = json.loads((kept / "tiny-fold2" / "seed0" / "bench.json").read_text())
    assert bench["sounds"]["fold"] == 2 and "threads" in bench["environment"]
    rows = json.loads((kept / "tiny-fold2" / "seed0" / "evaluation" / "episodes.json").read_text())
    assert {(r["fold"], r["unheard_classes"]) for r in rows} == {(2, "+".join(classes["unheard"]))}
    unheard = [r["sound"] for r in rows if r["sounds"] == "unheard"]
    assert unheard and all(n.rsplit("_", 1)[0] in classes["unheard"] for n in unheard)
    oracle = json.loads((kept / "baselines-static-clean-fold2" / "episodes.json").read_text())
    assert {row["fold"] for row in oracle} == {2}
    text = learning.write_report(plan, kept, tmp_path / "results.md").read_text()
    assert "Finished: 1 of the plan's 1 (run, fold, seed)s." in text and "| DAV-Nav (small) | 2 |" in text
