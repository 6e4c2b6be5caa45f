"""DAVNavPPO's cloning term: the oracle action stored with each observation is the one
the env gave for that very observation (DummyVecEnv and SubprocVecEnv, across episode ends
and rollouts), the loss is the cross-entropy toward it, and training with it moves the
policy toward the oracle."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from sb3_davnav.algorithms import DAVNavPPO, linear_schedule
from sb3_davnav.algorithms.ppo import PaddingAwareDictRolloutBuffer
from sb3_davnav.common.synthetic import SyntheticNavEnv

SMALL = {"profile": "small", "hidden_size": 16}


class TaggedOracle(gym.Wrapper):
    """Writes a counter into each observation and gives ``counter % 9`` as its oracle action,
    so a stored (observation, oracle action) pair can be checked for alignment."""

    def __init__(self, env: gym.Env, oracle_every: int = 1, constant: int | None = None) -> None:
        super().__init__(env)
        self.counter = 0
        self.oracle_every = oracle_every
        self.constant = constant

    def _tagged(self, obs: dict, info: dict) -> tuple[dict, dict]:
        self.counter += 1
        obs = dict(obs)
        obs["spectrogram"] = obs["spectrogram"].copy()
        obs["spectrogram"][0, 0, 0] = self.counter % 9
        if self.counter % self.oracle_every == 0:
            info = {**info, "oracle_action": self.counter % 9 if self.constant is None else self.constant}
        return obs, info

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self._tagged(obs, info)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        obs, info = self._tagged(obs, info)
        return obs, reward, terminated, truncated, info


def tagged_env(oracle_every: int = 1, constant: int | None = None) -> gym.Env:
    # No action mask: every oracle action stays valid.
    env = SyntheticNavEnv(
        policy="davnav", spectrogram_shape=(65, 26, 2), map_size=32, episode_length=(2, 7), action_mask=False
    )
    return Monitor(TaggedOracle(env, oracle_every, constant))


def stored_pairs(model: DAVNavPPO) -> tuple[np.ndarray, np.ndarray]:
    buffer = model.rollout_buffer
    assert isinstance(buffer, PaddingAwareDictRolloutBuffer) and buffer.oracle_actions is not None
    if not buffer.generator_ready:  # the arrays are (n_steps, n_envs) until the update
        tags = buffer.observations["spectrogram"][:, :, 0, 0, 0]
        return np.rint(tags).astype(int).ravel(), buffer.oracle_actions.ravel()
    tags = buffer.observations["spectrogram"][:, 0, 0, 0]
    return np.rint(tags).astype(int).ravel(), buffer.oracle_actions.ravel()


@pytest.mark.slow
@pytest.mark.parametrize("vec_env_cls", [DummyVecEnv, SubprocVecEnv])
def test_each_stored_oracle_action_belongs_to_its_observation(vec_env_cls):
    venv = vec_env_cls([tagged_env for _ in range(2)])
    try:
        model = DAVNavPPO(
            "DAVNavPolicy", venv, n_steps=12, batch_size=12, n_epochs=1, cloning_coef=0.5, policy_kwargs=SMALL
        )
        model.learn(72)  # three rollouts, several episode ends per env
        tags, oracle_actions = stored_pairs(model)
        assert len(tags) == 24
        np.testing.assert_array_equal(tags, oracle_actions)
    finally:
        venv.close()


@pytest.mark.slow
def test_observations_without_an_oracle_are_left_out():
    venv = DummyVecEnv([lambda: tagged_env(oracle_every=3)])
    model = DAVNavPPO(
        "DAVNavPolicy", venv, n_steps=18, batch_size=18, n_epochs=1, cloning_coef=1.0, policy_kwargs=SMALL
    )
    model.learn(18)
    tags, oracle_actions = stored_pairs(model)
    known = oracle_actions >= 0
    assert 0 < known.sum() < len(oracle_actions)
    np.testing.assert_array_equal(tags[known], oracle_actions[known])


@pytest.mark.slow
def test_the_cloning_term_pulls_the_policy_toward_the_oracle():
    venv = DummyVecEnv([lambda: tagged_env(constant=3) for _ in range(2)])
    model = DAVNavPPO(
        "DAVNavPolicy",
        venv,
        n_steps=32,
        batch_size=64,
        n_epochs=4,
        learning_rate=3e-3,
        ent_coef=0.0,
        cloning_coef=5.0,
        policy_kwargs=SMALL,
        seed=0,
    )
    model.learn(64)
    first = model.logger.name_to_value["train/cloning_loss"]
    model.learn(64 * 6, reset_num_timesteps=False)
    last = model.logger.name_to_value["train/cloning_loss"]
    assert last < 0.5 * first
    assert model.logger.name_to_value["train/oracle_agreement"] == pytest.approx(1.0)
    assert model.logger.name_to_value["train/cloning_coef"] == pytest.approx(5.0)


def test_a_decaying_cloning_weight_follows_its_schedule():
    venv = DummyVecEnv([tagged_env])
    model = DAVNavPPO(
        "DAVNavPolicy",
        venv,
        n_steps=8,
        batch_size=8,
        n_epochs=1,
        cloning_coef=linear_schedule(1.0),
        policy_kwargs=SMALL,
    )
    model._current_progress_remaining = 0.25
    assert model._cloning_weight() == pytest.approx(0.25)
    assert model.clones_oracle


def test_cloning_is_refused_without_its_buffer():
    venv = DummyVecEnv([tagged_env])
    with pytest.raises(ValueError, match="padding_aware"):
        DAVNavPPO("DAVNavPolicy", venv, cloning_coef=1.0, padding_aware=False, policy_kwargs=SMALL)
    with pytest.raises(ValueError, match="cloning_coef"):
        DAVNavPPO("DAVNavPolicy", venv, cloning_coef=-1.0, policy_kwargs=SMALL)


def test_the_cloning_state_is_not_saved(tmp_path):
    venv = DummyVecEnv([tagged_env])
    model = DAVNavPPO(
        "DAVNavPolicy", venv, n_steps=8, batch_size=8, n_epochs=1, cloning_coef=1.0, policy_kwargs=SMALL
    )
    model.learn(8)
    model.save(tmp_path / "m.zip")
    loaded = DAVNavPPO.load(tmp_path / "m.zip", env=venv)
    assert loaded.clones_oracle and getattr(loaded, "_last_oracle", None) is None
    th.manual_seed(0)
    loaded.learn(8)  # and it trains on after loading


def test_during_the_value_warm_up_only_the_value_head_learns():
    venv = DummyVecEnv([tagged_env for _ in range(2)])
    # Constant rate and clip: the thesis's linear decay reaches 0 at the end of each learn().
    model = DAVNavPPO("DAVNavPolicy", venv, n_steps=16, batch_size=32, n_epochs=2, value_warmup=2,
                      learning_rate=3e-4, clip_range=0.2, policy_kwargs=SMALL, seed=0)
    before = {name: p.detach().clone() for name, p in model.policy.named_parameters()}
    model.learn(64)  # two rollouts of 2 envs x 16 steps, two updates: both in the warm-up
    assert model.updates_done == 2
    changed = {name for name, p in model.policy.named_parameters() if not th.equal(p, before[name])}
    assert changed and all(name.startswith("value_net") for name in changed)
    model.learn(32, reset_num_timesteps=False)  # the third update trains everything
    changed = {name for name, p in model.policy.named_parameters() if not th.equal(p, before[name])}
    assert any(name.startswith("action_net") for name in changed) and any("lstm" in name for name in changed)
    with pytest.raises(ValueError, match="value_warmup"):
        DAVNavPPO("DAVNavPolicy", venv, value_warmup=-1, policy_kwargs=SMALL)


def test_the_actor_warm_up_scales_the_actor_s_steps_and_not_the_critic_s():
    # SGD: Adam's first step is about lr * sign(gradient), whose signs float noise can flip.
    kwargs = dict(n_steps=16, batch_size=32, n_epochs=1, learning_rate=1e-2, clip_range=0.2, seed=0,
                  policy_kwargs={**SMALL, "optimizer_class": th.optim.SGD})
    warm = DAVNavPPO("DAVNavPolicy", DummyVecEnv([tagged_env for _ in range(2)]), value_warmup=1, actor_warmup=3,
                     **kwargs)
    assert [warm.actor_lr_factor(k) for k in range(6)] == [0.0, 0.25, 0.5, 0.75, 1.0, 1.0]
    plain = DAVNavPPO("DAVNavPolicy", DummyVecEnv([tagged_env for _ in range(2)]), **kwargs)
    plain.policy.load_state_dict(warm.policy.state_dict())
    before = {name: p.detach().clone() for name, p in warm.policy.named_parameters()}
    # One update at a quarter of the actor's step against the plain one, on the same batch.
    warm.updates_done = 1
    for model in (warm, plain):  # the same actions and the same minibatch split
        th.manual_seed(0)
        np.random.seed(0)
        model.learn(32)
    plain_params = dict(plain.policy.named_parameters())
    for name, p in warm.policy.named_parameters():
        step, full = p.detach() - before[name], plain_params[name].detach() - before[name]
        share = 1.0 if name.startswith("value_net") else 0.25
        ulps = 4 * th.finfo(th.float32).eps * float(before[name].abs().max())  # float32 rounding of p - before
        assert th.allclose(step, share * full, atol=ulps, rtol=1e-4), name
    with pytest.raises(ValueError, match="actor_warmup"):
        DAVNavPPO("DAVNavPolicy", plain.env, actor_warmup=1.5, policy_kwargs=SMALL)


def test_the_value_warm_up_starts_the_head_at_the_mean_return_and_runs_at_its_own_rate():
    venv = DummyVecEnv([tagged_env for _ in range(2)])
    model = DAVNavPPO("DAVNavPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, value_warmup=2,
                      value_warmup_lr=1e-3, learning_rate=1e-5, clip_range=0.2, policy_kwargs=SMALL, seed=0)
    model.learn(32)  # one rollout, the first warm-up update
    mean_return = float(np.mean(model.rollout_buffer.returns))
    assert abs(mean_return) > 0.05  # the synthetic env's returns are not centred on 0
    # One Adam step at 1e-3 after the bias was set: within that step of the mean return.
    assert float(model.policy.value_net.bias.detach()) == pytest.approx(mean_return, abs=1.1e-3)
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(1e-3)
    with pytest.raises(ValueError, match="value_warmup_lr"):
        DAVNavPPO("DAVNavPolicy", venv, value_warmup_lr=0.0, policy_kwargs=SMALL)
