"""The learning benchmark (``sb3-davnav bench learning``): its plan file is checked, a run
trains, is evaluated, is not run twice, and the report holds the tables, the runs and the
learning curve."""

from __future__ import annotations

import csv
import json
import warnings
from pathlib import Path

import pytest

from sb3_davnav.benchmarks import learning
from sb3_davnav.benchmarks.learning import plan as plan_module
from sb3_davnav.benchmarks.learning import runner
from sb3_davnav.benchmarks.learning.plots import plot_curves
from sb3_davnav.common.errors import InputError


def _plan(tmp_path, text, name="plan.yml"):
    """The plan of ``text``, written to ``tmp_path / name`` and loaded from there."""
    path = tmp_path / name
    path.write_text(text)
    return learning.load_plan(path)


def test_the_packaged_plan_has_the_thesis_models_tasks_and_the_audio_control():
    plan = learning.load_plan()
    for scenes in ("replica_like", "mp3d_like"):
        assert {(r.model, r.task) for r in plan.runs.values() if r.scenes == scenes and not r.audio_ablation} == {
            (m, t) for m in ("avnav", "avwan", "davnav") for t in ("static", "dynamic")
        }
    # Three seeds for every replica_like run, at least seed 0 on mp3d_like.
    assert all(r.seeds == (0, 1, 2) for r in plan.runs.values() if r.scenes == "replica_like" and r.fold == "classic")
    assert all(0 in r.seeds for r in plan.runs.values() if r.scenes == "mp3d_like")
    mp3d = plan.runs["davnav-dynamic-mp3d"]
    assert learning.run_config(plan, mp3d, 0).env.kwargs["scenes"] == "mp3d_like"
    assert plan.split == "test" and learning.default_paths(plan)[1].as_posix() == "docs/results.md"
    ablated = [r for r in plan.runs.values() if r.audio_ablation]
    assert [(r.model, r.task) for r in ablated] == [("davnav", "dynamic")]
    assert plan.final_episodes >= 50 and plan.recipe == "cpu" and set(plan.baselines) == {"random", "oracle"}
    cfg = learning.run_config(plan, ablated[0], 0)
    assert cfg.policy_kwargs["features_extractor_kwargs"]["audio_ablation"] is True
    assert cfg.cloning["decisions"] == ablated[0].cloning["decisions"] and cfg.eval_freq == 0


@pytest.mark.parametrize(
    "text, message",
    [
        ("runs: []", "needs a mapping 'runs'"),
        ("runs: {a: {model: davnav}}\nbudget: 3", "unknown key(s) budget"),
        ("runs: {a: {model: ppo}}", "model must be one of"),
        ("runs: {a: {model: davnav, steps: 3}}", "run 'a' has unknown key(s) steps"),
        ("runs: {a: {timesteps: -1}}", "timesteps must be an integer >= 0"),
        ("runs: {a: {model: davnav}, b: {start_from: c, timesteps: 9}}", "run 'b' start_from='c' must name another"),
        ("runs: {a: {model: davnav}, b: {start_from: a}}", "with timesteps 0: it would only repeat that run"),
        ("runs: {a: {model: davnav}, b: {model: avwan, start_from: a, timesteps: 9}}", "which trains another model"),
        ("runs: {a: {model: davnav}, b: {against: c}}", "run 'b' against='c' must name another run"),
        ("runs: {a: {task: static}, b: {task: dynamic, against: a}}", "they share no episodes"),
        ("runs: {a: {env_kwargs: {split: val}}}", "run 'a' env_kwargs split would change the task"),
    ],
)
def test_a_bad_plan_is_refused_naming_the_key(tmp_path, text, message):
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        _plan(tmp_path, text)


@pytest.mark.slow
def test_a_run_trains_once_and_the_report_shows_it(tmp_path, scene_cache, capsys):
    plan = _plan(
        tmp_path,
        "final_episodes: 1\neval_episodes: 1\nbaselines: [oracle]\n"
        "runs:\n  tiny:\n    model: davnav\n    task: static\n    cloning: {decisions: 30, epochs: 2, eval_every: 1}\n"
        "  later:\n    model: avnav\n    task: static\n"
        "  tuned:\n    model: davnav\n    task: static\n    start_from: tiny\n    timesteps: 64\n"
        "    label: DAV-Nav (small) + PPO\n    hyperparams: {n_steps: 8, batch_size: 16, value_warmup: 1}\n"
    )
    kept = tmp_path / "kept"
    learning.run_plan(plan, ["tiny"], tmp_path / "runs", progress=False, summaries=kept)
    bench = json.loads((tmp_path / "runs" / "tiny-seed0" / "bench.json").read_text())
    assert bench["finished"] and bench["timesteps"] == 0
    assert bench["command"] == f"sb3-davnav bench learning --config {tmp_path / 'plan.yml'} --runs tiny"
    learning.run_plan(plan, ["tiny"], tmp_path / "runs", progress=False, summaries=kept)
    assert "finished already" in capsys.readouterr().out
    # The summary is kept small (no model) and the report needs nothing else.
    assert not list(kept.rglob("*.zip")) and (kept / "tiny" / "seed0" / "evaluation" / "episodes.json").is_file()
    assert (kept / "baselines-static-clean" / "episodes.json").is_file()
    report = learning.write_report(plan, kept, tmp_path / "docs" / "results.md")
    text = report.read_text()
    assert "**Static AudioGoal, clean audio**" in text and "| DAV-Nav (small) |" in text and "| Oracle" in text
    assert "| tiny | replica_like | 0 |" in text and "| 30 | 2 |" in text
    assert "Not run yet: later (seed 0), tuned (seed 0)." in text
    assert (tmp_path / "docs" / "results" / "curves-static.png").stat().st_size > 1000
    cloning = json.loads((tmp_path / "runs" / "tiny-seed0" / "cloning.json").read_text())
    assert [p["epoch"] for p in cloning["validation_curve"]] == [1, 2]
    # Beside the thesis's figures: the run's own agreement with the oracle (the why: docs/learning.md).
    assert f"agree with the oracle on {100 * cloning['agreement']:.0f} % of their recorded decisions" in text
    # A run that starts from tiny's cloned policy: PPO on it, judged against it on the same episodes.
    learning.run_plan(plan, ["tuned"], tmp_path / "runs", progress=False, summaries=kept)
    run = json.loads((tmp_path / "runs" / "tuned-seed0" / "run.json").read_text())
    assert run["init_policy"] == str(tmp_path / "runs" / "tiny-seed0" / "cloned.zip") and run["cloning"] == {}
    assert not (tmp_path / "runs" / "tuned-seed0" / "cloning.json").exists()
    curves = json.loads((kept / "tuned" / "seed0" / "curves.json").read_text())
    # Two updates of 4 envs x 8 steps; SB3 logs an update's train/ figures with the next rollout's.
    assert len(curves["train/explained_variance"]) == 1 and len(curves["train/value_loss"]) == 1
    text = learning.write_report(plan, kept, tmp_path / "docs" / "results.md").read_text()
    assert "**DAV-Nav (small) + PPO (tuned) against DAV-Nav (small) (tiny), replica_like, static task" in text


def test_seeds_picks_which_seeds_of_each_run_this_process_does(tmp_path, monkeypatch):
    plan = _plan(tmp_path, "seeds: [0, 1, 2]\nbaselines: []\n"
                 "runs:\n  a: {model: davnav}\n  b: {model: avwan, seeds: [0]}\n")
    done = []
    monkeypatch.setattr(runner, "_run_one", lambda plan, run, seed, *rest, **kw: done.append((run.name, seed)))
    learning.run_plan(plan, None, tmp_path / "runs", progress=False, summaries=None, seeds=[1, 2])
    assert done == [("a", 1), ("a", 2)]
    learning.run_plan(plan, ["b"], tmp_path / "runs", progress=False, summaries=None)
    assert done[-1] == ("b", 0)
    with pytest.raises(InputError, match="--seeds 1: no run of b has that seed"):
        learning.run_plan(plan, ["b"], tmp_path / "runs", progress=False, summaries=None, seeds=[1])


def test_a_table_without_curves_plots_an_empty_figure_without_a_warning(tmp_path):
    # The audio control has no learning curve: its table's figure has nothing to label.
    pytest.importorskip("matplotlib")
    path = tmp_path / "curves.png"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert plot_curves({"control": []}, path, "dynamic", "epoch", "SR (%)")
    assert path.stat().st_size > 1000 and not list(tmp_path.glob(".*.tmp.png"))


# ---------------------------------------------------------------------------- the report, from fixture summaries
_PLAN = """\
final_episodes: 40
seeds: [0, 1, 2]
runs:
  davnav-dynamic: {model: davnav, task: dynamic}
  avwan-dynamic: {model: avwan, task: dynamic}
  avnav-dynamic: {model: avnav, task: dynamic}
  davnav-dynamic-mp3d: {model: davnav, task: dynamic, scenes: mp3d_like, seeds: [0]}
  avwan-dynamic-mp3d: {model: avwan, task: dynamic, scenes: mp3d_like, seeds: [0]}
"""
# Successes out of 40 per (run, sound split): DAV-Nav clearly beats AV-WaN on unheard sounds on
# replica_like and the AV-Nav intervals overlap DAV-Nav's; on mp3d_like the two overlap.
_SUCCESSES = {
    "davnav-dynamic": {"heard": 36, "unheard": 36},
    "avwan-dynamic": {"heard": 36, "unheard": 8},
    "avnav-dynamic": {"heard": 34, "unheard": 34},
    "davnav-dynamic-mp3d": {"heard": 30, "unheard": 20},
    "avwan-dynamic-mp3d": {"heard": 30, "unheard": 19},
}
_LABELS = {"davnav": "DAV-Nav (small)", "avwan": "AV-WaN (small)", "avnav": "AV-Nav (small)"}


def _fixture_summaries(root, plan, split="test", successes=_SUCCESSES, path_scale=None):
    """Kept summaries of finished runs, made by hand: what a run's end copies (SPL/DSPL 0.6
    in each success, times ``path_scale[run]``)."""
    for run in plan.runs.values():
        for seed in run.seeds:
            folder = root / run.name / f"seed{seed}"
            (folder / "evaluation").mkdir(parents=True)
            bench = {"run": run.name, "seed": seed, "finished": True, "seconds": 600.0 + seed, "timesteps": 0,
                     "command": f"sb3-davnav bench learning --runs {run.name}"}
            (folder / "bench.json").write_text(json.dumps(bench))
            cloning = {"decisions": 1000, "epochs": 2, "agreement": 0.8, "seconds": 500.0, "record_seconds": 10.0,
                        "validation_curve": [{"epoch": 2, "eval/heard/success": 0.5, "eval/unheard/success": 0.4}]}
            (folder / "cloning.json").write_text(json.dumps(cloning))
            rows = []
            for sounds, wins in successes[run.name].items():
                scale = (path_scale or {}).get(run.name, 1.0)
                for i in range(plan.final_episodes):
                    won = float(i < wins)
                    rows.append({"model": run.label or _LABELS[run.model], "agent": "final.zip",
                                 "task": run.task, "env_id": "DynamicAudioGoal-v0", "scenes": run.scenes,
                                 "scene_split": split, "sounds": sounds, "scenario": "clean", "episode_id": i,
                                 "success": won, "spl": 0.6 * won * scale, "sna": 0.5 * won, "dspl": 0.6 * won * scale,
                                 "dsna": 0.5 * won, "num_actions": 20, "decisions": 8, "path_length": 5.0,
                                 "reward": 1.0, "collisions": 0})
            (folder / "evaluation" / "episodes.json").write_text(json.dumps(rows))
    # The oracle's table of one (scenes, task, scenario), as run_plan keeps it.
    oracle = [{"label": "Oracle (3x3 waypoints)", "agent": "oracle", "env_id": "DynamicAudioGoal-v0",
               "scenes": "replica_like", "sounds": sounds, "scenario": "clean", "scene_split": split,
               "records": [{"episode_id": i, "success": 1.0, "spl": 1.0, "sna": 1.0, "dspl": 0.9, "dsna": 0.9,
                            "num_actions": 10, "decisions": 4, "path_length": 5.0, "reward": 1.0, "collisions": 0}
                           for i in range(plan.final_episodes)]}
              for sounds in ("heard", "unheard")]
    name = plan_module.baseline_name(plan, "replica_like", "dynamic", "clean")
    (root / name).mkdir(parents=True, exist_ok=True)
    (root / name / "episodes.json").write_text(json.dumps(oracle))


def test_the_report_is_generated_from_kept_summaries_with_intervals(tmp_path):
    plan = _plan(tmp_path, _PLAN)
    _fixture_summaries(tmp_path / "kept", plan)
    text = learning.write_report(plan, tmp_path / "kept", tmp_path / "docs" / "results.md").read_text()
    # The mean over three seeds with its interval, on replica_like; mp3d_like in a table of its own.
    assert "replica_like, test scenes, 40 episodes per split, models: the mean over 3 seeds" in text
    row = next(line for line in text.splitlines() if line.startswith("| DAV-Nav (small) | "))
    assert row.startswith("| DAV-Nav (small) | 54.0 [") and "| 90.0 [" in row
    assert "mp3d_like, test scenes, 40 episodes per split" in text
    # The baseline beside them, one evaluation: Wilson for its SR (40 of 40).
    assert "| Oracle (3x3 waypoints) | 90.0 [90.0, 90.0] | 100.0 [91.2, 100.0] |" in text
    # The Runs table: each seed's own figures.
    for seed in (0, 1, 2):
        assert f"| avwan-dynamic | replica_like | {seed} | 90.0 / 20.0 | 54.0 / 12.0 |" in text
    # The thesis's tables for both families, Matterport3D's beside mp3d_like.
    assert "Matterport3D (beside `mp3d_like`)" in text
    assert "| DAV-Nav | 63.9 | 95.0 | 36.7 | 29.9 | 46.3 | 17.6 |" in text
    # The CSV beside it: each seed's line and the mean over seeds, with the bounds.
    rows = list(csv.DictReader((tmp_path / "docs" / "results.csv").open()))
    davnav = [r for r in rows if r["model"] == "DAV-Nav (small)" and r["scenes"] == "replica_like"
              and r["sounds"] == "unheard"]
    assert [r["seed"] for r in davnav] == ["0", "1", "2", "mean"]
    assert all(float(r["success"]) == pytest.approx(0.9) for r in davnav)
    assert float(davnav[-1]["success_low"]) < 0.9 < float(davnav[-1]["success_high"])
    assert [r["seed"] for r in rows if r["model"].startswith("Oracle")] == ["", ""]
    # Generated twice, the same report: the intervals are seeded.
    again = learning.write_report(plan, tmp_path / "kept", tmp_path / "again" / "results.md").read_text()
    assert again == text


def test_what_the_benchmark_says_follows_the_intervals(tmp_path):
    plan = _plan(tmp_path, _PLAN)
    _fixture_summaries(tmp_path / "kept", plan)
    text = learning.write_report(plan, tmp_path / "kept", tmp_path / "results.md").read_text()
    said = text.split("## What the benchmark says")[1].split("## Against the thesis")[0]
    replica, mp3d = said.split("**mp3d_like, dynamic task")
    # replica_like: 90 % against AV-WaN's 20 % separates; against AV-Nav's 85 % it does not.
    # Verdicts from paired differences on the same episodes: the interval of the difference against 0.
    assert "DAV-Nav beats AV-WaN (SR 90.0 [" in replica and "paired difference +70.0 [+" in replica
    assert "The paired interval holds 0: the benchmark cannot tell DAV-Nav and AV-Nav apart (SR 90.0 [" in replica
    assert "In part:" in replica and "the intervals do not overlap" not in text
    assert ("(For context, the thesis on Replica, another dataset, unheard SR: DAV-Nav 36.0, AV-WaN 38.7, "
            "AV-Nav 35.0.)") in replica
    # The heard/unheard gap, the thesis's beside it as context only: no "like" or "beyond the thesis's".
    assert "- DAV-Nav: heard SR 90.0 [" in replica and "gap +0.0 [" in replica
    assert "(for context, the thesis's gap on Replica: +57.1)" in replica
    assert "gap +70.0 [" in replica and "(for context, the thesis's gap on Replica: +50.1)" in replica
    assert "like the thesis's" not in text and "than the thesis's" not in text
    # mp3d_like, one seed: 50 % against 47.5 %, paired, cannot be told apart; AV-Nav has no result.
    assert "The paired interval holds 0: the benchmark cannot tell DAV-Nav and AV-WaN apart" in mp3d
    assert "- AV-Nav: no result yet." in mp3d and "Not shown:" in mp3d
    assert "DAV-Nav beats" not in mp3d
    # The figures are the data's, not written in: swap the models' results and the verdict turns.
    swapped = {**_SUCCESSES, "davnav-dynamic": _SUCCESSES["avwan-dynamic"],
               "avwan-dynamic": _SUCCESSES["davnav-dynamic"]}
    _fixture_summaries(tmp_path / "swapped", plan, successes=swapped)
    text = learning.write_report(plan, tmp_path / "swapped", tmp_path / "swapped.md").read_text()
    assert "AV-WaN beats DAV-Nav (SR 90.0 [" in text and "AV-Nav beats DAV-Nav" in text and "No: " in text


def test_the_summaries_of_several_machines_merge_by_copying_them_into_one_folder(tmp_path):
    import shutil

    plan = _plan(tmp_path, _PLAN)
    _fixture_summaries(tmp_path / "one", plan)
    whole = learning.write_report(plan, tmp_path / "one", tmp_path / "a" / "results.md").read_text()
    # Two machines, each with its own --summaries: one kept the DAV-Nav runs, the other the rest.
    for machine, keep in (("node1", lambda name: name.startswith("davnav")),
                          ("node2", lambda name: not name.startswith("davnav"))):
        for folder in (tmp_path / "one").iterdir():
            if keep(folder.name):
                shutil.copytree(folder, tmp_path / machine / folder.name)
    alone = learning.write_report(plan, tmp_path / "node1", tmp_path / "alone.md").read_text()
    assert "Not run yet: avwan-dynamic (seed 0)" in alone
    for machine in ("node1", "node2"):  # rsync -a node:kept/ merged/
        shutil.copytree(tmp_path / machine, tmp_path / "merged", dirs_exist_ok=True)
    merged = learning.write_report(plan, tmp_path / "merged", tmp_path / "b" / "results.md").read_text()
    assert "Not run yet" not in merged
    assert merged.replace(str(tmp_path / "merged"), "KEPT") == whole.replace(str(tmp_path / "one"), "KEPT")


def test_a_kept_summary_holds_the_per_episode_results_and_no_model(tmp_path):
    run = tmp_path / "run"
    (run / "evaluation").mkdir(parents=True)
    (run / "checkpoints").mkdir()
    (run / "final.zip").write_bytes(b"model")
    (run / "checkpoints" / "model_100_steps.zip").write_bytes(b"model")
    (run / "bench.json").write_text(json.dumps({"finished": True, "timesteps": 0}))
    (run / "cloning.json").write_text(json.dumps({"decisions": 3}, indent=4))
    episodes = [{"episode_id": 0, "success": 1.0, "spl": 0.5}, {"episode_id": 1, "success": 0.0, "spl": 0.0}]
    (run / "evaluation" / "episodes.json").write_text(json.dumps(episodes, indent=1))
    (run / "evaluation" / "results.csv").write_text("model,success,success_low\n")
    kept = learning.keep_summary(run, tmp_path / "kept" / "r" / "seed0")
    assert sorted(p.relative_to(kept).as_posix() for p in kept.rglob("*") if p.is_file()) == [
        "bench.json", "cloning.json", "curves.json", "evaluation/episodes.json", "evaluation/results.csv"]
    assert json.loads((kept / "evaluation" / "episodes.json").read_text()) == episodes


def test_a_validation_plan_judges_choices_on_validation_episodes_only(tmp_path):
    plan = _plan(
        tmp_path,
        "split: val\nfinal_episodes: 40\nseeds: [0, 1]\nbaselines: []\nruns:\n"
        "  recipe: {model: davnav, task: dynamic, label: 'DAV-Nav (small), recipe'}\n"
        "  raw_no_mask:\n    model: davnav\n    task: dynamic\n    label: 'DAV-Nav (small), raw, no mask'\n"
        "    policy_kwargs: {features_extractor_kwargs: {audio_normalization: none, mask_features: false}}\n"
    )
    cfg = learning.run_config(plan, plan.runs["raw_no_mask"], 1)
    extractor = cfg.policy_kwargs["features_extractor_kwargs"]
    assert extractor["audio_normalization"] == "none" and extractor["mask_features"] is False
    assert extractor["audio_encoder"] == "spectrum"  # the recipe's other settings stay
    assert cfg.label == "DAV-Nav (small), raw, no mask" and cfg.seed == 1
    assert cfg.final_episodes == 0  # run_training's table is the test set's: the benchmark evaluates on val
    assert plan_module.baseline_name(plan, "replica_like", "dynamic", "clean") == "baselines-dynamic-clean-val"
    _fixture_summaries(tmp_path / "kept", plan, split="val",
                       successes={"recipe": {"heard": 20, "unheard": 20}, "raw_no_mask": {"heard": 38, "unheard": 22}})
    text = learning.write_report(plan, tmp_path / "kept", tmp_path / "results.md").read_text()
    assert "replica_like, val scenes, 40 episodes per split, models: the mean over 2 seeds" in text
    assert "## What the benchmark says" not in text and "## Against the thesis" not in text
    choices = text.split("## Which choice wins")[1]
    assert "DAV-Nav (small), raw, no mask beats DAV-Nav (small), recipe (SR 95.0 [" in choices
    assert "cannot tell DAV-Nav (small), recipe and DAV-Nav (small), raw, no mask apart (SR 50.0 [" in choices


def test_the_validation_plan_of_the_recipe_choice_plays_no_test_episode():
    plan = learning.load_plan(Path(__file__).resolve().parent.parent / "docs" / "ablations" / "validation.yml")
    assert plan.split == "val" and plan.final_episodes >= 200 and set(plan.runs) == {"recipe", "raw_no_mask"}
    assert all(r.seeds == (0, 1) for r in plan.runs.values())
    summaries, output = learning.default_paths(plan)
    assert output.parts[-3:] == ("docs", "ablations", "validation.md")
    assert summaries.parts[-3:] == ("docs", "ablations", "validation-runs")
    recipe, raw = (learning.run_config(plan, plan.runs[name], 0) for name in ("recipe", "raw_no_mask"))
    assert recipe.final_episodes == raw.final_episodes == 0  # no test table at the end of training
    assert recipe.policy_kwargs["features_extractor_kwargs"]["audio_normalization"] == "log"
    assert raw.policy_kwargs["features_extractor_kwargs"]["mask_features"] is False


def test_the_fine_tuned_row_is_judged_against_its_cloned_start_on_the_same_episodes(tmp_path):
    plan = _plan(
        tmp_path,
        "final_episodes: 40\nseeds: [0, 1]\nbaselines: []\nruns:\n"
        "  davnav-dynamic: {model: davnav, task: dynamic}\n"
        "  davnav-dynamic-ppo: {model: davnav, task: dynamic, start_from: davnav-dynamic, timesteps: 5000,\n"
        "                       label: 'DAV-Nav (small) + PPO', hyperparams: {target_kl: 0.02, actor_warmup: 4}}\n"
        "  davnav-dynamic-dagger: {model: davnav, task: dynamic, against: davnav-dynamic, label: DAgger,\n"
        "                          cloning: {rounds: 2}}\n"
    )
    cfg = learning.run_config(plan, plan.runs["davnav-dynamic-ppo"], 1)
    assert cfg.hyperparams["target_kl"] == 0.02 and cfg.hyperparams["actor_warmup"] == 4
    assert cfg.hyperparams["learning_rate"] == 1e-4  # the recipe's other PPO settings stay
    assert cfg.label == "DAV-Nav (small) + PPO" and cfg.timesteps == 5000
    slack = _plan(tmp_path, "runs: {a: {env_kwargs: {slack_reward: -0.05}}}", "slack.yml")
    env = learning.run_config(slack, slack.runs["a"], 0).env
    assert env.kwargs["slack_reward"] == -0.05 and env.kwargs["oracle_actions"] is True  # over the recipe's
    from sb3_davnav.envs.kinds import Condition

    assert "slack_reward" not in env.for_condition(Condition("heard", "clean", "test")).kwargs
    successes = {"davnav-dynamic": {"heard": 30, "unheard": 20}, "davnav-dynamic-ppo": {"heard": 30, "unheard": 20},
                 "davnav-dynamic-dagger": {"heard": 30, "unheard": 20}}
    # The same successes, each 1.25x as short a path: DSPL 45.0 -> 56.2 heard (+11.2), 30.0 -> 37.5 unheard.
    _fixture_summaries(tmp_path / "kept", plan, successes=successes,
                       path_scale={"davnav-dynamic-ppo": 1.25, "davnav-dynamic-dagger": 1.02})
    for seed in (0, 1):  # a fine-tuned run keeps no cloning of its own
        (tmp_path / "kept" / "davnav-dynamic-ppo" / f"seed{seed}" / "cloning.json").unlink()
    text = learning.write_report(plan, tmp_path / "kept", tmp_path / "results.md").read_text()
    tuned = text.split("## What improving on the cloned agent bought")[1]
    assert "**DAV-Nav (small) + PPO (davnav-dynamic-ppo) against DAV-Nav (small) (davnav-dynamic)" in tuned
    assert "it clears the bar" in tuned
    # Paired: the same episodes on both sides, so the interval of an exact +11.2 on every success is tight.
    assert "- heard sounds, clean audio (2 seeds, 40 scenes, 80 (seed, episode) pairs): SR +0.0 [+0.0, +0.0], " \
        "DSPL +11.2 [+" in tuned
    assert "- unheard sounds, clean audio (2 seeds, 40 scenes, 80 (seed, episode) pairs): SR +0.0 [+0.0, +0.0], " \
        "DSPL +7.5 [+" in tuned
    # A run that names the one it is judged against (DAgger against plain cloning), paired the same way.
    dagger = tuned.split("**DAgger (davnav-dynamic-dagger) against DAV-Nav (small) (davnav-dynamic)")[1]
    assert dagger.startswith(", replica_like, dynamic task: it does not clear the bar.**")
    # Its Runs row shows the cloning it starts from.
    row = next(line for line in text.splitlines() if line.startswith("| davnav-dynamic-ppo | replica_like | 0 |"))
    assert "| 1,000 | 2 | 0.80 |" in row and "| 0 (davnav-dynamic's) | - |" in row
    # One point of DSPL more is not enough.
    _fixture_summaries(tmp_path / "small", plan, successes=successes, path_scale={"davnav-dynamic-ppo": 1.02})
    text = learning.write_report(plan, tmp_path / "small", tmp_path / "small.md").read_text()
    assert "it does not clear the bar" in text.split("## What improving on the cloned agent bought")[1]


def test_the_unheard_classes_are_reported_one_by_one_and_the_static_sr_in_the_dynamic_class_shares(tmp_path):
    plan = _plan(tmp_path, """\
final_episodes: 40
seeds: [0]
runs:
  davnav-dynamic: {model: davnav, task: dynamic}
  davnav-static: {model: davnav, task: static}
""")
    _fixture_summaries(tmp_path / "kept", plan, successes={
        "davnav-dynamic": {"heard": 40, "unheard": 30}, "davnav-static": {"heard": 40, "unheard": 10}})
    # Unheard: every bell episode succeeds, no bird episode does; the dynamic set holds 30 bells
    # and 10 birds, the static set 10 and 30: SR 75 and 25 as tested, the same agent in both.
    for name, bells in (("davnav-dynamic", 30), ("davnav-static", 10)):
        path = tmp_path / "kept" / name / "seed0" / "evaluation" / "episodes.json"
        rows = json.loads(path.read_text())
        for row in rows:
            row["env_id"] = "DynamicAudioGoal-v0" if name.endswith("dynamic") else "AudioGoal-v0"
            row["sound"] = "speech_01" if row["sounds"] == "heard" else (
                "bell_02" if row["episode_id"] < bells else "bird_03")
        path.write_text(json.dumps(rows))
    text = learning.write_report(plan, tmp_path / "kept", tmp_path / "results.md").read_text()
    section = text.split("## Unheard sounds, class by class")[1]
    assert "dynamic task, unheard sounds, clean audio, by class** (episodes per seed: bell 30, bird 10)" in section
    assert "static task, unheard sounds, clean audio, by class** (episodes per seed: bell 10, bird 30)" in section
    rows = [line for line in section.splitlines() if line.startswith("| DAV-Nav (small) |")]
    assert len(rows) == 2 and all(row.startswith("| DAV-Nav (small) | 100.0 [") for row in rows)
    assert all(row.endswith("| 0.0 [0.0, 0.0] |") and "| 0.0 [0.0, " in row for row in rows)  # bird: SR, path
    matched = next(line for line in section.splitlines() if line.startswith("- DAV-Nav (small): static SR"))
    assert "static SR 25.0 as tested, 75.0 [75.0, 75.0] with the dynamic set's class shares (bell 75 %, bird 25 %)" \
        in matched
    assert "dynamic SR 75.0 [" in matched and "the gap +0.0 [" in matched


def test_the_thesis_figures_are_data_beside_the_plan_and_a_bad_file_is_refused(tmp_path):
    from sb3_davnav.benchmarks.learning.thesis import THESIS_FILE, load_thesis

    assert THESIS_FILE.parent == learning.DEFAULT_PLAN.parent and THESIS_FILE.suffix == ".yml"
    thesis = load_thesis()
    dataset, figures = thesis.families["mp3d_like"]
    assert dataset == "Matterport3D" and figures["dynamic"]["DAV-Nav"] == (63.9, 95.0, 36.7, 29.9, 46.3, 17.6)
    assert set(thesis.families) == {"replica_like", "mp3d_like"} and "7.5M PPO steps" in thesis.setting
    bad = tmp_path / "thesis.yml"
    bad.write_text("setting: x\nfamilies:\n  replica_like:\n    dataset: Replica\n    static:\n      DAV-Nav: [1, 2]\n")
    with pytest.raises(InputError, match="replica_like static DAV-Nav: six figures"):
        load_thesis(bad)


def test_the_learning_package_keeps_its_modules_and_functions_short():
    import ast

    for path in Path(learning.__file__).parent.glob("*.py"):
        text = path.read_text()
        assert len(text.splitlines()) <= 600, path.name
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef):
                assert node.end_lineno - node.lineno + 1 <= 80, f"{path.name}: {node.name}"
