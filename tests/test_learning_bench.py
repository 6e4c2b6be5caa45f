"""The learning benchmark (``sb3-davnav bench learning``): its plan file is checked, a run
trains, is evaluated, is not run twice, and the report holds the tables, the runs and the
learning curve."""

from __future__ import annotations

import json
import warnings

import pytest

from sb3_davnav.benchmarks import learning
from sb3_davnav.common.errors import InputError


def test_the_packaged_plan_has_the_thesis_models_tasks_and_the_audio_control():
    plan = learning.load_plan()
    assert {(r.model, r.task) for r in plan.runs.values()} == {
        (m, t) for m in ("avnav", "avwan", "davnav") for t in ("static", "dynamic")
    }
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
    ],
)
def test_a_bad_plan_is_refused_naming_the_key(tmp_path, text, message):
    path = tmp_path / "plan.yml"
    path.write_text(text)
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        learning.load_plan(path)


@pytest.mark.slow
def test_a_run_trains_once_and_the_report_shows_it(tmp_path, scene_cache, capsys):
    plan_file = tmp_path / "plan.yml"
    plan_file.write_text(
        "final_episodes: 1\neval_episodes: 1\nbaselines: [oracle]\n"
        "runs:\n  tiny:\n    model: davnav\n    task: static\n    cloning: {decisions: 30, epochs: 2, eval_every: 1}\n"
        "  later:\n    model: avnav\n    task: static\n"
    )
    plan = learning.load_plan(plan_file)
    learning.run_plan(plan, ["tiny"], tmp_path / "runs", progress=False)
    bench = json.loads((tmp_path / "runs" / "tiny-seed0" / "bench.json").read_text())
    assert bench["finished"] and bench["timesteps"] == 0 and bench["command"] == "sb3-davnav bench learning --runs tiny"
    learning.run_plan(plan, ["tiny"], tmp_path / "runs", progress=False)
    assert "finished already" in capsys.readouterr().out
    report = learning.write_report(plan, tmp_path / "runs", tmp_path / "docs" / "results.md")
    text = report.read_text()
    assert "**Static AudioGoal, clean audio**" in text and "| DAV-Nav (small) |" in text and "| Oracle" in text
    assert "| tiny | 0 | 30 | 2 |" in text and "Not run yet: later (seed 0)." in text
    assert (tmp_path / "docs" / "results" / "curves-static.png").stat().st_size > 1000
    cloning = json.loads((tmp_path / "runs" / "tiny-seed0" / "cloning.json").read_text())
    assert [p["epoch"] for p in cloning["validation_curve"]] == [1, 2]
    # Why the figures differ from the thesis's quotes the run's own agreement with the oracle.
    assert f"clones the oracle at {100 * cloning['agreement']:.0f} % agreement" in text


def test_a_table_without_curves_plots_an_empty_figure_without_a_warning(tmp_path):
    # The audio control has no learning curve: its table's figure has nothing to label.
    pytest.importorskip("matplotlib")
    path = tmp_path / "curves.png"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert learning._plot({"control": []}, path, "dynamic", "epoch", "SR (%)")
    assert path.stat().st_size > 1000 and not list(tmp_path.glob(".*.tmp.png"))
