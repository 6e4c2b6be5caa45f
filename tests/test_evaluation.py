"""Evaluation: the fixed episode sets, the baselines, parallel evaluation, the thesis's tables
and the results files."""

from __future__ import annotations

import csv
import json

import pytest

import sb3_davnav  # noqa: F401
from sb3_davnav.evaluation.evaluate import (
    AgentSpec,
    Condition,
    EnvConfig,
    EvaluationResult,
    OracleAgent,
    RandomAgent,
    env_config_for,
    evaluate,
    evaluate_in_process,
    fixed_episodes,
    markdown_tables,
    summarize,
    write_results,
)


# ---------------------------------------------------------------------------- episodes
@pytest.mark.parametrize("task, scenario", [("static", "clean"), ("dynamic", "complex")])
def test_fixed_episodes_are_the_envs_own_fixed_set(task, scenario):
    config = env_config_for("avnav", task=task).for_condition(Condition("unheard", scenario, "val"))
    ours = fixed_episodes(config, 4)
    env = config.make(episodes="fixed")
    for episode in ours:
        env.reset()
        assert env.unwrapped.episode == episode
    assert all(e.dynamic == (task == "dynamic") for e in ours)
    assert all(e.sound in env.unwrapped.bank.names("val") for e in ours)  # unheard on val: val sounds


def test_condition_picks_sounds_that_training_never_used():
    assert Condition("heard", "clean", "test").sound_split == "heard"
    assert Condition("unheard", "clean", "test").sound_split == "unheard"
    assert Condition("unheard", "clean", "val").sound_split == "val"
    with pytest.raises(ValueError, match="sounds"):
        Condition("loud")
    config = env_config_for("davnav", complex_scenarios=True).for_condition(Condition("heard", "clean", "test"))
    assert config.kwargs["complex_scenarios"] is False and config.kwargs["split"] == "test"
    assert config.kwargs["maps"] == ["geometric"] and config.kwargs["waypoint_grid"] == 3


def test_oracle_walks_shortest_paths_and_random_is_reproducible():
    config = env_config_for("avnav", task="static").for_condition(Condition("heard", "clean", "test"))
    episodes = fixed_episodes(config, 8)
    oracle, _ = evaluate_in_process(OracleAgent(), config, episodes)
    assert all(r["success"] == 1.0 for r in oracle)
    # Shortest paths on the grid: SPL is exactly 1, the path is the start geodesic.
    assert all(r["spl"] == pytest.approx(1.0) for r in oracle)
    assert all(r["path_length"] == pytest.approx(r["geodesic_start"]) for r in oracle)
    first, _ = evaluate_in_process(RandomAgent(seed=3), config, episodes)
    again, _ = evaluate_in_process(RandomAgent(seed=3), config, episodes)
    assert first == again
    assert summarize(first)["spl"] < summarize(oracle)["spl"]


def test_parallel_evaluation_gives_the_same_records_as_one_process():
    config = env_config_for("davnav", map_size=32, max_episode_steps=12)
    agents = [AgentSpec("random", config, seed=1), AgentSpec("oracle", config)]
    conditions = [Condition("heard", "clean", "val"), Condition("unheard", "complex", "val")]
    serial = evaluate(agents, conditions, num_episodes=3, workers=1, progress=False)
    parallel = evaluate(agents, conditions, num_episodes=3, workers=2, progress=False)
    assert [r.records for r in serial] == [r.records for r in parallel]
    assert [(r.label, r.condition) for r in serial] == [
        ("Random", conditions[0]), ("Random", conditions[1]), ("Oracle", conditions[0]), ("Oracle", conditions[1])
    ]


# ---------------------------------------------------------------------------- tables
def _result(label, task, sounds, scenario, records):
    env = EnvConfig(f"{'Dynamic' if task == 'dynamic' else ''}AudioGoal-v0", {"scenes": "mp3d_like"})
    return EvaluationResult(label, label.lower(), env, Condition(sounds, scenario, "test"), records)


def _records(*rows):
    keys = ("success", "spl", "sna", "dspl", "dsna")
    base = {"num_actions": 10, "decisions": 5, "path_length": 3.0, "reward": 1.0, "collisions": 0}
    return [{"episode_id": i, **base, **dict(zip(keys, row))} for i, row in enumerate(rows)]


def test_tables_follow_the_thesis_layout():
    results = [
        _result("Ours", "static", "heard", "clean", _records((1, 0.8, 0.5, 0.7, 0.4), (0, 0, 0, 0, 0))),
        _result("Ours", "static", "unheard", "clean", _records((1, 0.6, 0.3, 0.6, 0.2))),
        _result("Ours", "static", "heard", "complex", _records((0, 0, 0, 0, 0))),
        _result("Ours", "dynamic", "heard", "clean", _records((1, 0.9, 0.6, 0.5, 0.25))),
    ]
    text = markdown_tables(results, intervals=False)
    blocks = text.strip().split("\n\n")
    assert len(blocks) == 3 * 2  # (title, table) per (task, scenario)
    static_clean = blocks[1].splitlines()
    assert static_clean[0] == "| Model | Heard SPL | Heard SR | Heard SNA | Unheard SPL | Unheard SR | Unheard SNA |"
    # Means in percent: SPL (0.8 + 0) / 2, SR 1/2, SNA 0.5/2; unheard 60, 100, 30.
    assert static_clean[2] == "| Ours | 40.0 | 50.0 | 25.0 | 60.0 | 100.0 | 30.0 |"
    assert "static AudioGoal, complex audio".lower() in blocks[2].lower()
    dynamic = blocks[5].splitlines()
    assert dynamic[0] == "| Model | Heard DSPL | Heard SR | Heard DSNA |"
    assert dynamic[2] == "| Ours | 50.0 | 100.0 | 25.0 |"
    assert "mp3d_like, test scenes" in blocks[4]


def test_tables_give_each_metric_its_interval():
    # 5 of 10 succeed: SR 50.0 with the Wilson interval [23.7, 76.3]; the path metric is
    # constant, so its bootstrap interval has no width.
    records = _records(*[(1, 0.5, 0.4, 0.5, 0.4)] * 5, *[(0, 0.5, 0.4, 0.5, 0.4)] * 5)
    text = markdown_tables([_result("Ours", "dynamic", "heard", "clean", records)])
    title, table = text.strip().split("\n\n")
    assert "[95 % interval] (Wilson for SR, bootstrap for the rest)" in title
    assert table.splitlines()[2] == "| Ours | 50.0 [50.0, 50.0] | 50.0 [23.7, 76.3] | 40.0 [40.0, 40.0] |"


def test_a_result_of_several_seeds_is_the_mean_over_seeds_with_their_interval():
    # Seed 0 always succeeds, seed 1 never: SR 50 over seeds, and the interval spans both.
    seeds = {0: _records(*[(1, 1, 1, 1, 1)] * 4), 1: _records(*[(0, 0, 0, 0, 0)] * 2)}
    result = _result("Ours", "dynamic", "heard", "clean", seeds[0] + seeds[1])
    result.seed_records = seeds
    assert result.summary["success"] == pytest.approx(0.5) and result.summary["episodes"] == 6
    low, high = result.intervals["success"]
    assert low == 0.0 and high == 1.0
    assert "models: the mean over 2 seeds" in markdown_tables([result])


def test_results_files_hold_means_and_every_episode(tmp_path):
    results = [
        _result("Ours", "dynamic", "heard", "clean", _records((1, 0.9, 0.6, 0.5, 0.25), (0, 0, 0, 0, 0))),
        _result("Oracle", "dynamic", "heard", "clean", _records((1, 1, 1, 0.9, 0.9))),
    ]
    paths = write_results(results, tmp_path / "out")
    rows = list(csv.DictReader(paths["csv"].open()))
    assert [r["model"] for r in rows] == ["Ours", "Oracle"]
    assert float(rows[0]["dspl"]) == pytest.approx(0.25) and float(rows[0]["success"]) == pytest.approx(0.5)
    assert rows[0]["task"] == "dynamic" and rows[0]["scenes"] == "mp3d_like" and rows[0]["episodes"] == "2"
    # Each metric's 95 % interval beside it: Wilson for SR (1 of 2), the bootstrap for DSPL.
    assert float(rows[0]["success_low"]) == pytest.approx(0.0945, abs=1e-4)
    assert float(rows[0]["success_high"]) == pytest.approx(0.9055, abs=1e-4)
    assert 0.0 <= float(rows[0]["dspl_low"]) <= 0.25 <= float(rows[0]["dspl_high"]) <= 0.5
    assert float(rows[1]["dspl_low"]) == float(rows[1]["dspl_high"]) == pytest.approx(0.9)
    episodes = json.loads(paths["episodes"].read_text())
    assert len(episodes) == 3 and episodes[2]["model"] == "Oracle" and episodes[2]["dspl"] == 0.9
    assert paths["markdown"].read_text() == markdown_tables(results)


def test_parallel_evaluation_on_own_sounds_from_a_folder(wav_folder):
    from sb3_davnav.world.sounds import SoundBank

    conditions = [Condition("heard", "clean", "val"), Condition("unheard", "clean", "val")]
    for sounds in (SoundBank.from_folder(wav_folder), str(wav_folder)):  # a bank (pickled) or its path
        config = env_config_for("davnav", map_size=32, max_episode_steps=6, sounds=sounds)
        results = evaluate([AgentSpec("oracle", config)], conditions, num_episodes=2, workers=2, progress=False)
        bank = SoundBank.from_path(wav_folder)
        assert {r["sound"] for r in results[0].records} <= set(bank.names("heard"))
        assert {r["sound"] for r in results[1].records} <= set(bank.names("val"))


def test_the_test_task_is_the_thesis_s_whatever_truncation_the_model_trained_with(tmp_path, capsys):
    from sb3_davnav.cli import main
    from sb3_davnav.envs.kinds import Condition, env_config_for
    from sb3_davnav.evaluation.evaluate import AgentSpec, evaluate, markdown_tables

    trained = env_config_for("davnav", map_size=32, max_episode_steps=2)  # a training shortcut, stored in a model
    conditions = [Condition("heard", "clean", "test")]
    (full,) = evaluate([AgentSpec("oracle", trained)], conditions, 2, workers=1, progress=False)
    assert full.env.max_episode_steps is None and full.summary["success"] == 1.0
    assert "truncated" not in markdown_tables([full])
    (cut,) = evaluate([AgentSpec("oracle", trained)], conditions, 2, workers=1, progress=False, max_episode_steps=2)
    assert cut.summary["decisions"] <= 2 and cut.summary["success"] < 1.0
    assert "episodes truncated at 2 decisions" in markdown_tables([cut]).splitlines()[0]
    # Both in one call: two tables, each saying what it measured.
    assert markdown_tables([full, cut]).count("**Dynamic AudioGoal") == 2
    assert main(["evaluate", "oracle", "--like", "davnav", "--episodes", "1", "--workers", "1", "--max-episode-steps",
                 "2", "-o", str(tmp_path / "e")]) == 0
    assert "episodes truncated at 2 decisions" in capsys.readouterr().out
