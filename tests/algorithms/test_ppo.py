"""DAVNavPPO: padding-aware losses and gradients equal the padded ones, the auxiliary
spectrogram loss, the linear schedules, save/load, evaluate_policy, the benchmark."""

import numpy as np
import pytest
import torch as th
from sb3_contrib import RecurrentPPO
from sb3_contrib.common.recurrent.buffers import RecurrentDictRolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecMonitor

from sb3_davnav.algorithms import DAVNavPPO, PaddingAwareDictRolloutBuffer, PaddingAwareSamples, linear_schedule
from sb3_davnav.benchmarks.train import compare_padding, format_table, main, padding_factor, run
from sb3_davnav.policies import DAVNavPolicy

SMALL = {"profile": "small", "hidden_size": 32}


def small_model(tiny, n_envs=2, n_steps=16, seed=0, **kwargs):
    env = tiny.vec_env(n_envs=n_envs, seed=seed, policy="davnav", episode_length=(2, 9))
    return DAVNavPPO(DAVNavPolicy, env, n_steps=n_steps, n_epochs=1, seed=seed, policy_kwargs=SMALL, **kwargs)


def gradients(model):
    return [p.grad.clone() if p.grad is not None else th.zeros_like(p) for p in model.policy.parameters()]


@pytest.mark.slow
@pytest.mark.parametrize("batch_size", [None, 11])
def test_padding_aware_losses_and_gradients_equal_the_padded_ones(batch_size, tiny):
    model = small_model(tiny, n_steps=20, aux_spectrogram_coef=0.01, batch_size=batch_size)
    model.learn(40)
    buffer = model.rollout_buffer
    assert isinstance(buffer, PaddingAwareDictRolloutBuffer)
    results = {}
    for padded in (False, True):
        buffer.pad_observations = padded
        np.random.seed(7)  # the same random split of the buffer into minibatches
        results[padded] = []
        for samples in buffer.get(batch_size):
            assert isinstance(samples, PaddingAwareSamples) != padded
            losses = model.minibatch_losses(samples, clip_range=0.1, clip_range_vf=0.2)
            model.policy.optimizer.zero_grad()
            losses["loss"].backward()
            results[padded].append(({k: v.item() for k, v in losses.items()}, gradients(model), samples.mask))
    buffer.pad_observations = False
    assert any((mask == 0).any() for _, _, mask in results[True])  # padding was exercised
    assert len(results[True]) == len(results[False])
    for (aware, grads_aware, _), (padded, grads_padded, _) in zip(results[False], results[True]):
        losses = {"loss", "policy_loss", "value_loss", "entropy_loss", "aux_loss", "approx_kl", "clip_fraction"}
        assert set(aware) == losses
        for key in aware:
            assert aware[key] == pytest.approx(padded[key], abs=1e-5), key
        for a, p in zip(grads_aware, grads_padded):
            th.testing.assert_close(a, p, atol=1e-5, rtol=1e-4)


@pytest.mark.slow
def test_padding_aware_observations_are_not_padded(tiny):
    model = small_model(tiny, n_steps=20)
    model.learn(40)
    np.random.seed(0)
    samples = next(model.rollout_buffer.get(None))
    n_real = int(samples.mask.sum())
    assert n_real == 40 < samples.mask.numel()
    assert all(v.shape[0] == n_real for v in samples.observations.values())
    assert samples.actions.shape[0] == samples.mask.numel()


@pytest.mark.slow
def test_auxiliary_spectrogram_loss_is_optional_and_trained(tiny):
    plain = small_model(tiny)
    assert plain.policy.spectrogram_decoder is None
    plain.learn(32)
    assert "train/aux_loss" not in plain.logger.name_to_value

    model = small_model(tiny, aux_spectrogram_coef=0.01)
    decoder = model.policy.spectrogram_decoder
    assert decoder is not None
    optimised = {id(p) for group in model.policy.optimizer.param_groups for p in group["params"]}
    assert all(id(p) in optimised for p in decoder.parameters())
    before = [p.clone() for p in decoder.parameters()]
    model.learn(64)  # two updates: the last one of a linear decay has learning rate 0
    assert model.logger.name_to_value["train/aux_loss"] > 0
    assert any(not th.equal(b, p) for b, p in zip(before, decoder.parameters()))
    with pytest.raises(ValueError, match="aux_spectrogram_coef=-1"):
        small_model(tiny, aux_spectrogram_coef=-1)


@pytest.mark.slow
def test_linear_schedules_decay_learning_rate_and_clip_range(tiny):
    schedule = linear_schedule(2.5e-4)
    assert schedule(1.0) == pytest.approx(2.5e-4) and schedule(0.5) == pytest.approx(1.25e-4)
    assert schedule(0.0) == 0.0

    class Record(BaseCallback):
        def __init__(self):
            super().__init__()
            self.seen = []

        def _on_step(self):
            return True

        def _on_rollout_start(self):  # after the previous update
            if self.model._n_updates:
                lr = self.model.policy.optimizer.param_groups[0]["lr"]
                self.seen.append((lr, self.model.logger.name_to_value["train/clip_range"]))

    model = small_model(tiny, n_steps=8)  # the defaults are the thesis's linear decays
    record = Record()
    model.learn(48, callback=record)  # 3 updates, after 1/3, 2/3 and all of the steps
    expected = [(2.5e-4 * 2 / 3, 0.1 * 2 / 3), (2.5e-4 / 3, 0.1 / 3)]
    assert record.seen == [pytest.approx(e) for e in expected]


@pytest.mark.slow
def test_save_load_round_trip_predicts_the_same(tmp_path, tiny):
    model = small_model(tiny, aux_spectrogram_coef=0.01)
    model.learn(32)
    path = tmp_path / "davnav.zip"
    model.save(path)
    loaded = DAVNavPPO.load(path, env=tiny.vec_env(n_envs=2, policy="davnav"))
    assert loaded.aux_spectrogram_coef == 0.01 and loaded.padding_aware
    assert isinstance(loaded.rollout_buffer, PaddingAwareDictRolloutBuffer)
    obs = tiny.observations(tiny.env("davnav"), 6, seed=4)
    rng = np.random.default_rng(0)
    state = rng.standard_normal((1, 6, 32)).astype(np.float32)
    states = (state, np.zeros_like(state))
    starts = np.array([True, False, False, True, False, False])
    actions, new_states = model.predict(obs, states, starts, deterministic=True)
    loaded_actions, loaded_states = loaded.predict(obs, states, starts, deterministic=True)
    np.testing.assert_array_equal(actions, loaded_actions)
    np.testing.assert_allclose(new_states[0], loaded_states[0], atol=1e-6)
    loaded.learn(32)  # training continues after loading

    eval_env = VecMonitor(tiny.vec_env(n_envs=1, policy="davnav", seed=9))
    mean, std = evaluate_policy(loaded, eval_env, n_eval_episodes=3)
    assert np.isfinite(mean) and np.isfinite(std)


@pytest.mark.slow
def test_works_inside_plain_recurrent_ppo_and_rejects_unsupported_policies(tiny):
    env = tiny.vec_env(n_envs=2, policy="davnav")
    model = RecurrentPPO(DAVNavPolicy, env, n_steps=8, batch_size=16, n_epochs=1, policy_kwargs=SMALL)
    model.learn(16)
    assert isinstance(model.rollout_buffer, RecurrentDictRolloutBuffer)
    with pytest.raises(ValueError, match="need a GRUPolicy"):
        DAVNavPPO("MultiInputLstmPolicy", env, n_steps=8)
    padded = DAVNavPPO(DAVNavPolicy, env, n_steps=8, padding_aware=False, policy_kwargs=SMALL)
    assert not isinstance(padded.rollout_buffer, PaddingAwareDictRolloutBuffer)
    padded.learn(16)


def test_padding_factor_counts_sequences_like_sb3_contrib():
    starts = np.zeros((6, 2))
    starts[0] = 1
    starts[2, 0] = 1  # env 0: sequences of 2 and 4; env 1: one of 6
    assert padding_factor(starts) == pytest.approx(3 * 6 / 12)


@pytest.mark.slow
def test_benchmark_run_returns_one_record_per_policy_and_profile(tiny):
    records = run(
        policies=("avnav", "davnav"), profiles=("small",), n_envs=2, n_steps=8, n_epochs=1,
        total_updates=1, repeats=1, env_factory=tiny.factory,
    )
    assert [(r["policy"], r["profile"]) for r in records] == [("avnav", "small"), ("davnav", "small")]
    for r in records:
        assert r["steps_per_s"] > 0 and r["padding_factor"] >= 1 and r["parameters"] > 0
    assert "davnav" in format_table(records)
    with pytest.raises(ValueError, match=r"profile must be one of .*, got 'medium'"):
        run(policies=("avnav",), profiles=("medium",), env_factory=tiny.factory)


def test_synthetic_env_follows_the_gymnasium_api_and_is_seeded(tiny):
    import warnings

    from gymnasium.utils.env_checker import check_env

    env = tiny.env("avwan")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # float boxes that are not images: expected
        check_env(env, skip_render_check=True)
    a, b = tiny.observations(tiny.env("avwan"), 12, seed=3), tiny.observations(tiny.env("avwan"), 12, seed=3)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert set(a) == {"depth", "spectrogram", "geometric_map", "acoustic_map", "action_mask"}
    assert a["action_mask"].shape == (12, 81) and (a["action_mask"][:, 40] == 1).all()
    assert "action_mask" not in tiny.env("davnav", action_mask=False).observation_space.spaces


@pytest.mark.slow
def test_benchmark_command_line_and_padding_comparison(capsys, tiny):
    threads = th.get_num_threads()
    records = main(argv=["--policies", "avnav", "--profiles", "small", "--n-envs", "1", "--n-steps", "8",
                         "--n-epochs", "1", "--repeats", "1", "--warmup", "0"])
    out = capsys.readouterr().out
    assert len(records) == 1 and "avnav" in out
    # A line before and after each measurement, ahead of the table.
    assert "bench train 1/1: avnav small, 1 repeat(s) of 0 + 2 updates ..." in out
    assert out.index("bench train 1/1: avnav small done in") < out.index("training env steps per second")
    assert th.get_num_threads() == threads  # restored
    result = compare_padding(profile="small", n_envs=2, n_steps=8, n_epochs=1, repeats=1, warmup_updates=0,
                             env_factory=tiny.factory)
    assert result["aware"]["padding_aware"] and not result["padded"]["padding_aware"]
    assert result["speedup"] > 0
