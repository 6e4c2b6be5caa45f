"""Behaviour cloning from the oracle: demonstrations record every observation with the
oracle's action for it, the behaviour mixes the oracle with random open moves (never a
random STOP), cloning lowers the cross-entropy toward the oracle, and a run with a cloning
warm start saves the cloned policy and does not clone again when resumed. BehaviourCloning's
learn() is collect_demonstrations + behaviour_clone composed by hand, to the bit, round
after round; its callback runs after every epoch (False ends the call there), it logs on the
epoch axis and refuses a recording its buffer has no room for."""

import json
import os

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.algorithms.cloning import (
    BehaviourCloning,
    CloningCallback,
    behaviour_clone,
    collect_demonstrations,
    observation_buffer,
)
from sb3_davnav.common.synthetic import SyntheticNavEnv

SMALL = {"profile": "small", "hidden_size": 16, "ortho_init": False}


class TaggedOracle(gym.Wrapper):
    """Tags each observation with a counter, gives ``counter % 9`` (or ``constant``) as the
    oracle's action for it, and records the actions it receives."""

    def __init__(self, env: gym.Env, constant: int | None = None, with_oracle: bool = True) -> None:
        super().__init__(env)
        self.counter = 0
        self.constant = constant
        self.with_oracle = with_oracle
        self.taken: list[tuple[int, int]] = []  # (tag of the observation acted on, action)

    def _tagged(self, obs: dict, info: dict) -> tuple[dict, dict]:
        self.counter += 1
        obs = dict(obs)
        obs["spectrogram"] = obs["spectrogram"].copy()
        obs["spectrogram"][0, 0, 0] = self.counter
        if self.with_oracle:
            info = {**info, "oracle_action": self.counter % 9 if self.constant is None else self.constant}
        return obs, info

    def reset(self, **kwargs):
        return self._tagged(*self.env.reset(**kwargs))

    def step(self, action):
        self.taken.append((self.counter, int(action)))
        obs, reward, terminated, truncated, info = self.env.step(action)
        obs, info = self._tagged(obs, info)
        return obs, reward, terminated, truncated, info


def vec(n_envs: int = 2, **kwargs) -> DummyVecEnv:
    def make():
        env = SyntheticNavEnv(
            policy="davnav",
            spectrogram_shape=(65, 26, 2),
            map_size=32,
            episode_length=(3, 8),
            action_mask=kwargs.pop("action_mask", True),
        )
        return Monitor(TaggedOracle(env, **kwargs))

    venv = DummyVecEnv([make for _ in range(n_envs)])
    venv.seed(0)
    return venv


def test_every_observation_is_recorded_with_the_oracles_action_for_it():
    venv = vec()
    demos = collect_demonstrations(venv, 60, oracle_share=0.5, seed=1)
    assert len(demos) == 60 and demos.stop_action == 4
    tags = np.rint(demos.observations["spectrogram"][:, 0, 0, 0].astype(np.float32)).astype(int)
    np.testing.assert_array_equal(demos.oracle_actions, tags % 9)
    assert demos.observations["depth"].dtype == np.float16
    covered = np.sort(np.concatenate(demos.episodes))
    np.testing.assert_array_equal(covered, np.arange(60))  # the episodes partition the records
    assert all(np.all(np.diff(ep) > 0) for ep in demos.episodes)


def test_the_behaviour_mixes_the_oracle_with_random_open_moves_but_never_a_random_stop():
    venv = vec(n_envs=1)
    collect_demonstrations(venv, 300, oracle_share=0.3, seed=2)
    taken = venv.envs[0].env.taken
    followed = [action == tag % 9 for tag, action in taken]
    assert 0.2 < np.mean(followed) < 0.55
    random_moves = [(tag, action) for tag, action in taken if action != tag % 9]
    assert all(action != 4 for _tag, action in random_moves)
    venv = vec(n_envs=1)
    collect_demonstrations(venv, 50, oracle_share=1.0)
    assert all(action == tag % 9 for tag, action in venv.envs[0].env.taken)


@pytest.mark.slow
def test_from_the_second_round_on_the_learner_acts_and_rounds_add_up():
    venv = vec(n_envs=2, constant=3)
    model = DAVNavPPO("DAVNavPolicy", venv, policy_kwargs=SMALL, seed=0)
    first = collect_demonstrations(venv, 30, oracle_share=0.0, seed=0)
    taken_before = len(venv.envs[0].env.taken)
    second = collect_demonstrations(venv, 40, oracle_share=0.0, seed=1, learner=model)
    stops = [action for _tag, action in venv.envs[0].env.taken[taken_before:] if action == 4]
    assert stops  # the untrained learner says STOP at times, the random moves never do
    both = first.extend(second)
    assert len(both) == 70 and len(both.episodes) == len(first.episodes) + len(second.episodes)
    np.testing.assert_array_equal(np.sort(np.concatenate(both.episodes)), np.arange(70))
    np.testing.assert_array_equal(both.observations["depth"][30:], second.observations["depth"])


class _Stubborn:
    """A learner that always proposes waypoint 0 (the oracle of vec(constant=3) never does)."""

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        return np.zeros(len(obs["depth"]), dtype=np.int64), state


def test_at_the_learners_horizon_the_oracle_acts_for_the_rest_of_the_episode():
    venv = vec(n_envs=1, constant=3)  # episodes of 3-8 decisions
    demos = collect_demonstrations(venv, 120, oracle_share=0.0, seed=0, learner=_Stubborn(), learner_horizon=2)
    actions = np.array([action for _tag, action in venv.envs[0].env.taken])
    assert len(actions) == len(demos) == 120 and len(demos.episodes) > 10
    for episode in demos.episodes:  # the k-th decision of an episode: the learner's for k < 2
        np.testing.assert_array_equal(actions[episode], [0 if k < 2 else 3 for k in range(len(episode))])
    assert demos.handed_over == sum(len(ep) > 2 for ep in demos.episodes)
    assert 0.0 <= demos.failure_share <= 1.0
    venv = vec(n_envs=1, constant=3)  # without a horizon the learner acts all along
    collect_demonstrations(venv, 40, oracle_share=0.0, learner=_Stubborn())
    assert all(action == 0 for _tag, action in venv.envs[0].env.taken)
    with pytest.raises(ValueError, match="learner_horizon"):
        collect_demonstrations(venv, 10, learner=_Stubborn(), learner_horizon=-1)


def test_rounds_recorded_into_one_buffer_are_the_concatenated_rounds_without_a_copy():
    venv = vec(n_envs=2)
    buffer = observation_buffer(venv, 25, rounds=2)  # 2 x 26 rows: a last step may record both envs
    first = collect_demonstrations(venv, 25, oracle_share=0.5, seed=0, out=buffer)
    second = collect_demonstrations(venv, 25, oracle_share=0.5, seed=1,
                                    out={key: rows[len(first):] for key, rows in buffer.items()})
    both = first.extend(second, observations={key: rows[: len(first) + len(second)] for key, rows in buffer.items()})
    assert np.shares_memory(both.observations["depth"], buffer["depth"])
    venv = vec(n_envs=2)  # the same rounds, each in arrays of its own, then concatenated
    copied = collect_demonstrations(venv, 25, oracle_share=0.5, seed=0).extend(
        collect_demonstrations(venv, 25, oracle_share=0.5, seed=1))
    assert len(both) == len(copied) >= 50
    for key, rows in copied.observations.items():
        np.testing.assert_array_equal(both.observations[key], rows)
    np.testing.assert_array_equal(both.oracle_actions, copied.oracle_actions)
    assert [list(ep) for ep in both.episodes] == [list(ep) for ep in copied.episodes]
    with pytest.raises(ValueError, match="the observations given hold"):
        first.extend(second, observations={key: rows[:10] for key, rows in buffer.items()})
    with pytest.raises(ValueError, match=r"out\['action_mask'\] must be a float16 array of 26 rows of shape \(9,\)"):
        collect_demonstrations(venv, 25, out={key: rows[:20] for key, rows in buffer.items()})


def test_demonstrations_need_the_oracles_action_in_info():
    with pytest.raises(ValueError, match="oracle_actions=True"):
        collect_demonstrations(vec(with_oracle=False), 10)
    with pytest.raises(ValueError, match="oracle_share"):
        collect_demonstrations(vec(), 10, oracle_share=1.5)


@pytest.mark.slow
def test_cloning_lowers_the_cross_entropy_toward_the_oracle_and_restores_the_learning_rate():
    venv = vec(constant=3, action_mask=False)
    demos = collect_demonstrations(venv, 200, oracle_share=0.5)
    model = DAVNavPPO("DAVNavPolicy", venv, learning_rate=1e-4, policy_kwargs=SMALL, seed=0)
    first = behaviour_clone(model, demos, epochs=1, learning_rate=3e-3)
    last = behaviour_clone(model, demos, epochs=4, learning_rate=3e-3)
    assert last["loss"] < 0.5 * first["loss"] and last["agreement"] == pytest.approx(1.0)
    assert [g["lr"] for g in model.policy.optimizer.param_groups] == [pytest.approx(1e-4)]


@pytest.mark.slow
def test_a_run_clones_once_and_resumes_from_the_cloned_policy(tmp_path, scene_cache):
    from sb3_davnav.training.config import train_config
    from sb3_davnav.training.run import run_training

    cfg = train_config(
        "davnav",
        "static",
        map_size=32,
        timesteps=32,
        n_envs=1,
        vec_env="dummy",
        eval_freq=0,
        eval_episodes=1,
        final_episodes=0,
        save_freq=10**6,
    )
    cfg.hyperparams.update(n_steps=32, batch_size=32, n_epochs=1)
    cfg.cloning.update(decisions=40, epochs=1, rounds=2)  # two DAgger rounds of 20 decisions
    log_dir = tmp_path / "run"
    result = run_training(cfg, log_dir, progress=False)
    summary = json.loads((log_dir / "cloning.json").read_text())
    assert summary["decisions"] == 40 and 0.0 <= summary["agreement"] <= 1.0
    rounds = summary["rounds_done"]
    assert [r["decisions"] for r in rounds] == [20, 40] and [r["oracle_share"] for r in rounds] == [0.5, 0.0]
    assert all("eval/heard/success" in r and "eval/unheard/spl" in r for r in rounds)
    assert [point["epoch"] for point in summary["validation_curve"]] == [1, 2]  # epochs counted over rounds
    assert (log_dir / "cloned.zip").is_file() and result.model_path.is_file()
    (log_dir / "cloning.json").unlink()
    (log_dir / "final.zip").unlink()
    run_training(cfg, log_dir, resume=True, progress=False)
    assert not (log_dir / "cloning.json").exists()  # resumed from the checkpoint: no second cloning


def test_the_stop_weight_counts_each_stop_label_that_many_times():
    import torch as th

    from sb3_davnav.algorithms.cloning import _chunks, _clone_step

    venv = vec()  # labels counter % 9: about one in nine is the centre waypoint, STOP
    demos = collect_demonstrations(venv, 150, oracle_share=0.5)
    model = DAVNavPPO("DAVNavPolicy", venv, policy_kwargs=SMALL, seed=0)
    policy, core = model.policy, model.policy.lstm_actor
    batch = _chunks(demos.episodes, 64)[:6]
    labels = demos.oracle_actions[np.concatenate(batch)]
    stops, others = int((labels == demos.stop_action).sum()), int((labels != demos.stop_action).sum())
    assert stops and others

    def loss(weight):
        with th.no_grad():
            return float(_clone_step(policy, demos, batch, (core.num_layers, core.hidden_size), policy.device,
                                     weight)[0])

    on_stops, on_others = loss(1e9), loss(1e-9)  # all the weight on one kind of label
    for weight in (1.0, 3.0):
        expected = (weight * stops * on_stops + others * on_others) / (weight * stops + others)
        assert loss(weight) == pytest.approx(expected, rel=1e-4)
    assert on_stops != pytest.approx(on_others)
    with pytest.raises(ValueError, match="stop_weight"):
        behaviour_clone(model, demos, epochs=1, stop_weight=0.0)


# ---------------------------------------------------------------- BehaviourCloning
def _parameters(model) -> list[np.ndarray]:
    return [p.detach().numpy().copy() for p in model.policy.parameters()]


class _Recording(CloningCallback):
    def __init__(self, stop_after: int | None = None) -> None:
        self.calls: list[tuple[str, int]] = []
        self.stop_after = stop_after

    def on_learn_start(self, cloner):
        self.calls.append(("start", cloner.epochs_done))

    def on_epoch_end(self, cloner, epoch, stats):
        assert not cloner.model.policy.training and set(stats) == {"loss", "agreement"}
        self.calls.append(("epoch", epoch))
        return self.stop_after is None or epoch < self.stop_after

    def on_learn_end(self, cloner):
        self.calls.append(("end", cloner.epochs_done))


class _Records(Logger):
    def __init__(self) -> None:
        super().__init__(None, [])
        self.dumps: list[tuple[int, dict]] = []

    def dump(self, step: int = 0) -> None:
        self.dumps.append((step, dict(self.name_to_value)))
        super().dump(step)


@pytest.mark.slow
def test_two_learn_calls_are_the_dagger_rounds_composed_by_hand_to_the_bit():
    # The cloner learns on every core; by hand too (the thread count moves float rounding).
    threads = th.get_num_threads()
    th.set_num_threads(max(threads, os.cpu_count() or 1))
    try:
        _learn_calls_against_by_hand()
    finally:
        th.set_num_threads(threads)


def _learn_calls_against_by_hand():
    th.manual_seed(0)
    by_hand = DAVNavPPO("DAVNavPolicy", vec(n_envs=2), policy_kwargs=SMALL, seed=0)
    venv = by_hand.get_env()
    buffer = observation_buffer(venv, 40, rounds=2)
    first = collect_demonstrations(venv, 40, 0.5, seed=7, out=buffer)
    behaviour_clone(by_hand, first, epochs=2, learning_rate=3e-3, seed=7)
    second = collect_demonstrations(venv, 40, 0.0, seed=8, learner=by_hand,
                                    out={k: v[len(first):] for k, v in buffer.items()})
    both = first.extend(second, observations={k: v[: len(first) + len(second)] for k, v in buffer.items()})
    behaviour_clone(by_hand, both, epochs=2, learning_rate=3e-3, seed=8)

    th.manual_seed(0)
    model = DAVNavPPO("DAVNavPolicy", vec(n_envs=2), policy_kwargs=SMALL, seed=0)
    logger = _Records()
    cloner = BehaviourCloning(model, model.get_env(), epochs=2, learning_rate=3e-3, seed=7,
                              buffer_size=len(buffer["depth"]), logger=logger)
    callback = _Recording()
    cloner.learn(40, callback=callback, oracle_share=0.5)
    assert cloner.round["decisions"] == len(first) and cloner.round["oracle_share"] == 0.5
    cloner.learn(40, callback=callback, oracle_share=0.0)

    for mine, theirs in zip(_parameters(model), _parameters(by_hand)):
        np.testing.assert_array_equal(mine, theirs)
    np.testing.assert_array_equal(cloner.demonstrations.oracle_actions, both.oracle_actions)
    assert np.shares_memory(cloner.demonstrations.observations["depth"], cloner._buffer["depth"])
    assert callback.calls == [("start", 0), ("epoch", 1), ("epoch", 2), ("end", 2),
                              ("start", 2), ("epoch", 1), ("epoch", 2), ("end", 4)]
    assert cloner.rounds_done == 2 and cloner.epochs_done == 4
    assert [step for step, _ in logger.dumps] == [1, 2, 3, 4]
    assert "cloning/decisions" not in logger.dumps[0][1]  # a round's figures at its last epoch
    assert logger.dumps[3][1]["cloning/decisions"] == len(both) and logger.dumps[3][1]["cloning/oracle_share"] == 0.0
    assert {"cloning/loss", "cloning/agreement"} <= set(logger.dumps[0][1])


def test_a_callback_that_returns_false_ends_the_call_after_that_epoch_and_the_buffer_bounds_recordings():
    model = DAVNavPPO("DAVNavPolicy", vec(n_envs=1), policy_kwargs=SMALL, seed=0)
    cloner = BehaviourCloning(model, model.get_env(), epochs=5, seed=0, buffer_size=30)
    callback = _Recording(stop_after=2)
    cloner.learn(20, callback=callback)
    assert callback.calls == [("start", 0), ("epoch", 1), ("epoch", 2), ("end", 2)]
    assert cloner.epochs_done == 2 and len(cloner.demonstrations) == 20
    with pytest.raises(ValueError, match="buffer_size"):
        cloner.learn(20)
    with pytest.raises(ValueError, match="oracle_share"):
        BehaviourCloning(model, model.get_env(), oracle_share=1.5)
