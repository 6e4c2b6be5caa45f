"""Callbacks: nav/ metrics against the episodes' own infos, evaluations with recurrent
state, TensorBoard scalars and images, best models, checkpoints after updates."""

from __future__ import annotations

import glob
import json
from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest
import torch

import sb3_davnav  # noqa: F401
from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.evaluation.callbacks import (
    NAV_METRICS,
    NavigationEvalCallback,
    NavigationMetricsCallback,
    UpdateCheckpointCallback,
    latest_checkpoint,
)
from sb3_davnav.evaluation.evaluate import (
    Condition,
    EnvConfig,
    ModelAgent,
    evaluate_in_process,
    fixed_episodes,
    read_metadata,
    summarize,
)

torch.set_num_threads(1)

TINY = EnvConfig(
    "DynamicAudioGoal-v0",
    {"action_space": "waypoints", "waypoint_grid": 3, "maps": ["geometric"], "map_size": 32},
    max_episode_steps=6,
)


class EpisodeLog(gym.Wrapper):
    """Keeps the last info of every finished episode (an independent record)."""

    finished: ClassVar[list] = []  # shared by the instances: one record of the whole test

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated or truncated:
            EpisodeLog.finished.append(dict(info))
        return obs, reward, terminated, truncated, info


def _vec_env(n_envs=2, subprocess=False, wrapper=None):
    return TINY.make_vec(n_envs, seed=0, subprocess=subprocess, wrapper_class=wrapper)


def _model(env, tb=None, n_steps=16):
    return DAVNavPPO(
        "DAVNavPolicy", env, n_steps=n_steps, policy_kwargs={"profile": "small"}, seed=0, tensorboard_log=tb
    )


def _scalars(tb_dir):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    (run,) = glob.glob(f"{tb_dir}/*")
    acc = EventAccumulator(run, size_guidance={"images": 0, "scalars": 0})
    acc.Reload()
    return acc


@pytest.mark.slow
def test_metrics_callback_means_equal_the_episodes_final_infos(tmp_path):
    EpisodeLog.finished = []
    env = _vec_env(wrapper=EpisodeLog)
    model = _model(env, tb=str(tmp_path))
    metrics = NavigationMetricsCallback(window=5)
    model.learn(64, callback=metrics)
    finished = EpisodeLog.finished
    assert metrics.episodes == len(finished) >= 5
    last = finished[-5:]  # the window: the five newest episodes
    means = metrics.means()
    for key in NAV_METRICS:
        assert means[key] == pytest.approx(np.mean([info[key] for info in last]))
    assert means["num_actions"] == pytest.approx(np.mean([info["num_actions"] for info in last]))
    assert means["dynamic"] == pytest.approx(np.mean([info["dynamic"] for info in last]))
    # TimeLimit of 6 decisions: lengths are decisions, between 1 and 6.
    assert 1 <= means["episode_length"] <= 6
    tags = _scalars(tmp_path).Tags()["scalars"]
    for key in (*NAV_METRICS, "episode_length", "collisions", "num_actions"):
        assert f"nav/{key}" in tags


@pytest.mark.slow
def test_metrics_callback_works_with_subprocess_envs(tmp_path):
    env = _vec_env(subprocess=True)
    try:
        model = _model(env, tb=str(tmp_path))
        metrics = NavigationMetricsCallback()
        model.learn(32, callback=metrics)
    finally:
        env.close()
    assert metrics.episodes >= 2
    assert set(metrics.means()) >= set(NAV_METRICS)
    assert "nav/spl" in _scalars(tmp_path).Tags()["scalars"]


def test_metrics_callback_rejects_an_empty_window():
    with pytest.raises(ValueError, match="window"):
        NavigationMetricsCallback(window=0)


class _ScriptedModel:
    """A stand-in model that records how predict is called and returns its state + 1."""

    action_space = gym.spaces.Discrete(9)

    def __init__(self):
        self.calls = []

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        self.calls.append((None if state is None else int(state), bool(episode_start[0]), deterministic))
        return np.array(4), (0 if state is None else state) + 1  # 4: STOP on a 3x3 lattice


def test_model_agent_resets_and_carries_the_recurrent_state():
    model = _ScriptedModel()
    agent = ModelAgent(model, deterministic=True)
    env = TINY.for_condition(Condition("heard", "clean", "val")).make()
    obs, _ = env.reset(seed=0)
    for episode in range(2):
        agent.reset(episode)
        for _ in range(3):
            agent.act(obs, env)
    # Each episode: first call with no state and episode_start=True, then the returned
    # state comes back with episode_start=False.
    expected = [(None, True, True), (1, False, True), (2, False, True)] * 2
    assert model.calls == expected


@pytest.mark.slow
def test_eval_callback_logs_splits_keeps_best_and_matches_a_direct_evaluation(tmp_path):
    env = _vec_env()
    model = _model(env, tb=str(tmp_path / "tb"))
    best = tmp_path / "best"
    evaluator = NavigationEvalCallback(eval_freq=32, n_eval_episodes=2, best_model_save_path=str(best), verbose=0)
    model.learn(32, callback=evaluator)
    assert evaluator.evaluations == 1
    # The callback found the env through the training env's spec and evaluated on val scenes.
    assert evaluator.env_config.kwargs["map_size"] == 32
    for sounds in ("heard", "unheard"):
        config = TINY.for_condition(Condition(sounds, "clean", "val"))
        records, _ = evaluate_in_process(ModelAgent(model), config, fixed_episodes(config, 2))
        assert evaluator.last_results[sounds] == pytest.approx(summarize(records))
    acc = _scalars(tmp_path / "tb")
    tags = acc.Tags()
    for sounds in ("heard", "unheard"):
        for key in ("spl", "dspl", "success", "sna", "dsna", "episode_length"):
            assert f"eval/{sounds}/{key}" in tags["scalars"]
    assert "eval/mean/dspl" in tags["scalars"]  # the dynamic task's primary metric, the mean over splits
    assert "eval/dspl" not in tags["scalars"]  # no unprefixed tag beside eval/heard/dspl
    assert tags["images"] == ["eval/heard/topdown"]
    assert (best / "best_model.zip").is_file()
    score = json.loads((best / "best_model.json").read_text())
    assert score["metric"] == "dspl" and score["score"] == pytest.approx(evaluator.best_score)
    assert read_metadata(best / "best_model.zip")["env_id"] == "DynamicAudioGoal-v0"
    # A resumed run reads the best score back instead of starting from -inf.
    again = NavigationEvalCallback(eval_freq=32, n_eval_episodes=1, best_model_save_path=str(best), verbose=0)
    again.init_callback(model)
    assert again.best_score == pytest.approx(score["score"])


@pytest.mark.slow
def test_eval_callback_validates_its_arguments():
    with pytest.raises(ValueError, match="eval_freq"):
        NavigationEvalCallback(eval_freq=0)
    with pytest.raises(ValueError, match="sounds"):
        NavigationEvalCallback(sounds=("heard", "loud"))
    with pytest.raises(ValueError, match="scene_split"):
        NavigationEvalCallback(scene_split="train")


@pytest.mark.slow
def test_checkpoints_are_saved_after_updates_and_pruned(tmp_path):
    env = _vec_env()
    model = _model(env)
    saver = UpdateCheckpointCallback(save_freq=32, save_dir=tmp_path, metadata={"label": "x"}, keep=2)
    model.learn(160, callback=saver)  # rollouts of 32 steps: updates end at 32, 64, ..., 160
    files = sorted(p.name for p in tmp_path.glob("step_*.zip"))
    assert files == ["step_0000000096.zip", "step_0000000128.zip"]  # the newest two; 160 ends the run
    assert latest_checkpoint(tmp_path).name == "step_0000000128.zip"
    meta = read_metadata(tmp_path / "step_0000000128.zip")
    assert meta["num_timesteps"] == 128 and meta["label"] == "x"
    loaded = DAVNavPPO.load(tmp_path / "step_0000000128.zip")
    assert loaded.num_timesteps == 128


@pytest.mark.slow
def test_an_interrupted_save_counts_only_trained_steps(tmp_path):
    env = _vec_env()
    model = _model(env)
    saver = UpdateCheckpointCallback(save_freq=10_000, save_dir=tmp_path)
    model.learn(32, callback=saver)
    # Mid-rollout: 8 steps into a rollout that was never trained on.
    saver.update_timesteps, saver.in_update, model.num_timesteps = 32, False, 40
    path = saver.save_now()
    assert path.name == "step_0000000032.zip"
    assert DAVNavPPO.load(path).num_timesteps == 32
    assert model.num_timesteps == 40  # the live model is left as it was
    # During an update: the collected rollout counts.
    saver.in_update, model.num_timesteps = True, 48
    assert saver.save_now().name == "step_0000000048.zip"


def test_latest_checkpoint_orders_by_steps_not_by_name(tmp_path):
    assert latest_checkpoint(tmp_path) is None
    for steps in (9, 10, 100):
        (tmp_path / f"step_{steps}.zip").write_bytes(b"")
    (tmp_path / "final.zip").write_bytes(b"")
    assert latest_checkpoint(tmp_path).name == "step_100.zip"


# ---------------------------------------------------------------------------- HParams, step units
def _events(run_dir):
    """(scalar tag -> steps, image tags, hparams names) of a TensorBoard run folder."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from tensorboard.plugins.hparams import plugin_data_pb2

    acc = EventAccumulator(str(run_dir), size_guidance={"images": 0, "scalars": 0})
    acc.Reload()
    steps = {tag: [e.step for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}
    names = set()
    for content in acc.PluginTagToContent("hparams").values():
        data = plugin_data_pb2.HParamsPluginData.FromString(content)
        if data.HasField("session_start_info"):
            names |= set(data.session_start_info.hparams)
    return steps, acc.Tags()["images"], names


@pytest.mark.slow
def test_a_run_writes_its_hparams_and_gives_every_tag_one_step_unit(tmp_path, tiny_run):
    from sb3_davnav.training.run import run_training

    cfg = tiny_run(timesteps=32, eval_freq=16, eval_episodes=1,
                   cloning={"decisions": 24, "epochs": 2, "eval_every": 1})
    cfg.hyperparams.update(n_steps=16, batch_size=16)
    run_training(cfg, tmp_path, progress=False)
    cloning, images, names = _events(tmp_path / "tb" / "cloning")
    assert {"recipe", "profile", "cloning_decisions", "learning_rate", "n_steps", "gamma"} <= names
    assert cloning["cloning/heard/success"] == [1, 2] and cloning["cloning/agreement"] == [1, 2]
    assert not [tag for tag in cloning if tag.startswith("eval/")]  # eval/ counts PPO steps only
    assert "cloning/heard/topdown" in images  # the quickstart's run has its image, as train's
    (ppo_run,) = (tmp_path / "tb").glob("DAVNavPPO_*")
    ppo, images, names = _events(ppo_run)
    assert {"recipe", "profile", "timesteps", "n_steps", "clip_range", "ent_coef"} <= names
    assert ppo["eval/heard/success"] == [16, 32] and "eval/heard/topdown" in images
    # HParams name only figures the run logs, in each event folder.
    for folder, logged in ((tmp_path / "tb" / "cloning", cloning), (ppo_run, ppo)):
        named = _hparam_metrics(folder)
        assert named and named <= set(logged), named - set(logged)


def _hparam_metrics(run_dir) -> set[str]:
    """The metric tags a TensorBoard run folder's HParams name."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from tensorboard.plugins.hparams import plugin_data_pb2

    acc = EventAccumulator(str(run_dir))
    acc.Reload()
    found = set()
    for content in acc.PluginTagToContent("hparams").values():
        data = plugin_data_pb2.HParamsPluginData.FromString(content)
        found |= {info.name.tag for info in data.experiment.metric_infos}
    return found


def test_the_hparams_metrics_are_what_the_run_s_callbacks_log_and_the_recipe_s_phases_are_said():
    from types import SimpleNamespace

    from stable_baselines3.common.callbacks import CallbackList

    from sb3_davnav.evaluation.callbacks import (
        HParamsCallback,
        NavigationEvalCallback,
        NavigationMetricsCallback,
        describe_ppo_phases,
        ppo_hparam_metrics,
    )

    evaluator = NavigationEvalCallback(eval_freq=10, n_eval_episodes=1, sounds=("heard",))
    evaluator.primary = "dspl"  # set when the callback is initialised, from its env
    assert ppo_hparam_metrics([CallbackList([HParamsCallback(), evaluator])]) == (
        "eval/heard/success", "eval/heard/dspl")
    assert ppo_hparam_metrics([NavigationMetricsCallback()]) == ("nav/success", "nav/spl", "nav/dspl")
    assert ppo_hparam_metrics([HParamsCallback()]) == ()  # nothing logged, nothing named
    cpu = SimpleNamespace(value_warmup=30, value_warmup_lr=1e-3, cloning_coef=lambda progress: 1.0 * progress)
    assert describe_ppo_phases(cpu) == ("PPO: the value head learns alone for the first 30 updates at learning rate "
                                        "0.001; a cloning term toward the oracle's actions, weight 1 at the start, "
                                        "0 at the end")
    assert describe_ppo_phases(SimpleNamespace(value_warmup=0, cloning_coef=0.0)) is None
