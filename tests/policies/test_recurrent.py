"""GRUPolicy: re-evaluating the rollout buffer reproduces the rollout, one core shared by
actor and critic with gradients from both, action masking everywhere, named policies."""

import numpy as np
import pytest
import torch as th
from sb3_contrib import RecurrentPPO
from sb3_contrib.common.recurrent.type_aliases import RNNStates
from torch import nn

from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.policies import (
    AVNavExtractor,
    AVNavPolicy,
    AVWaNPolicy,
    DAVNavExtractor,
    DAVNavPolicy,
    GRUPolicy,
    masked_logits,
)
from sb3_davnav.policies.recurrent import MASKED_LOGIT

SMALL = {"profile": "small"}


def small_policy_kwargs(recurrent_type="gru", extractor=DAVNavExtractor):
    return {
        "features_extractor_class": extractor,
        "features_extractor_kwargs": SMALL,
        "hidden_size": 32,
        "recurrent_type": recurrent_type,
    }


@pytest.mark.slow
@pytest.mark.parametrize("recurrent_type", ["gru", "lstm"])
@pytest.mark.parametrize("masked", [True, False])
def test_evaluate_actions_on_buffer_reproduces_the_rollout(recurrent_type, masked, tiny):
    policy, extractor = ("davnav", DAVNavExtractor) if masked else ("avnav", AVNavExtractor)
    env = tiny.vec_env(n_envs=2, seed=3, policy=policy, episode_length=(2, 7))
    # learning_rate 0: the update leaves the weights as they were during the rollout.
    model = RecurrentPPO(
        GRUPolicy, env, n_steps=12, n_epochs=1, batch_size=24, learning_rate=0.0, seed=0,
        policy_kwargs=small_policy_kwargs(recurrent_type, extractor),
    )
    model.learn(24)
    assert isinstance(model.policy.lstm_actor, nn.GRU if recurrent_type == "gru" else nn.LSTM)
    buffer = model.rollout_buffer
    assert buffer.episode_starts[1:].sum() > 0  # sequences restart inside the rollout
    np.random.seed(1)
    # minibatches of 7 start sequences mid-episode, from the stored recurrent states
    for samples in buffer.get(batch_size=7):
        mask = samples.mask > 0
        with th.no_grad():
            values, log_prob, entropy = model.policy.evaluate_actions(
                samples.observations, samples.actions.long().flatten(), samples.lstm_states, samples.episode_starts
            )
        th.testing.assert_close(log_prob[mask], samples.old_log_prob[mask], atol=1e-5, rtol=0)
        th.testing.assert_close(values.flatten()[mask], samples.old_values[mask], atol=1e-5, rtol=0)
        assert th.isfinite(entropy).all()


def test_one_core_and_the_critic_gradient_reaches_it(tiny):
    env = tiny.env("davnav")
    model = RecurrentPPO(GRUPolicy, tiny.vec_env(1), n_steps=4, policy_kwargs=small_policy_kwargs())
    policy = model.policy
    assert policy.lstm_critic is None and policy.critic is None
    assert policy.recurrent_core is policy.lstm_actor
    obs = tiny.obs_tensor(env, 4)
    states = (th.zeros(1, 4, 32), th.zeros(1, 4, 32))
    values, log_prob, _ = policy.evaluate_actions(
        obs, th.zeros(4, dtype=th.long), RNNStates(states, states), th.ones(4)
    )
    for name, loss in [("critic", values.sum()), ("actor", log_prob.sum())]:
        policy.zero_grad()
        loss.backward(retain_graph=True)
        core_grad = policy.lstm_actor.weight_ih_l0.grad
        encoder_grad = policy.features_extractor.depth_encoder.linear[0].weight.grad
        assert core_grad is not None and core_grad.abs().sum() > 0, name
        assert encoder_grad is not None and encoder_grad.abs().sum() > 0, name
    # every parameter, the GRU's included, is in the optimizer
    optimised = {id(p) for group in policy.optimizer.param_groups for p in group["params"]}
    assert {id(p) for p in policy.parameters()} == optimised


def test_process_sequence_equals_a_step_by_step_reference():
    gru = nn.GRU(5, 3)
    n_seq, length = 3, 6
    features = th.randn(n_seq * length, 5)
    h0 = th.randn(1, n_seq, 3)
    for starts in [[0, 0, 0], [1, 0, 1], None]:
        episode_starts = th.zeros(n_seq, length)
        if starts is None:
            episode_starts[1, 3] = 1.0  # a reset in the middle: the loop path
        else:
            episode_starts[:, 0] = th.tensor(starts, dtype=th.float32)
        out, (h, c) = GRUPolicy._process_sequence(features, (h0, th.zeros_like(h0)), episode_starts.flatten(), gru)
        expected, hidden = [], []
        for s in range(n_seq):
            state = h0[:, s : s + 1]
            for t in range(length):
                if episode_starts[s, t]:
                    state = th.zeros_like(state)
                y, state = gru(features[s * length + t].view(1, 1, 5), state)
                expected.append(y.view(3))
            hidden.append(state)
        th.testing.assert_close(out, th.stack(expected), rtol=1e-5, atol=1e-6)
        th.testing.assert_close(h, th.cat(hidden, dim=1), rtol=1e-5, atol=1e-6)
        assert th.equal(c, th.zeros_like(h))


def test_masked_logits_give_zero_probability_and_stay_finite():
    logits = th.tensor([[1.0, 2.0, 3.0], [0.5, 0.5, 0.5], [1.0, -1.0, 4.0]])
    mask = th.tensor([[1.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    probs = th.softmax(masked_logits(logits, mask), dim=-1)
    assert probs[0, 1] == 0.0 and probs[2, 0] == 0.0 and probs[2, 2] == 0.0
    th.testing.assert_close(probs[0, [0, 2]], th.softmax(th.tensor([1.0, 3.0]), dim=0))
    th.testing.assert_close(probs[1], th.full((3,), 1 / 3))  # nothing valid (padding): unmasked
    assert th.isfinite(masked_logits(logits, mask)).all()


@pytest.mark.slow
def test_masking_in_rollouts_predict_distribution_and_training_loss(tiny):
    vec = tiny.vec_env(n_envs=2, seed=5, policy="davnav", episode_length=(3, 8))
    kwargs = {"profile": "small", "hidden_size": 32}
    model = DAVNavPPO(DAVNavPolicy, vec, n_steps=16, n_epochs=1, seed=0, policy_kwargs=kwargs)
    model.learn(64)  # rollouts: the env counts actions its mask forbade
    assert sum(vec.get_attr("invalid_actions")) == 0 and sum(vec.get_attr("actions_taken")) >= 64

    env = tiny.env("davnav")
    obs = tiny.observations(env, 32, seed=2)
    invalid = obs["action_mask"] < 0.5
    assert invalid.any()
    for deterministic in (True, False):
        actions, _ = model.predict(obs, deterministic=deterministic)
        assert not invalid[np.arange(32), actions].any()

    policy = model.policy
    obs_t = {k: th.as_tensor(v) for k, v in obs.items()}
    zeros = (th.zeros(1, 32, 32), th.zeros(1, 32, 32))
    with th.no_grad():
        distribution, _ = policy.get_distribution(obs_t, zeros, th.ones(32))
        assert (distribution.distribution.probs[th.as_tensor(invalid)] == 0).all()
        # evaluate_actions (the training loss): each row's first forbidden action (if any)
        chosen = th.as_tensor(np.where(invalid.any(axis=1), invalid.argmax(axis=1), 4))
        _, log_prob, entropy = policy.evaluate_actions(obs_t, chosen, RNNStates(zeros, zeros), th.ones(32))
        # independent reference: softmax of the unmasked logits over the valid actions only
        latent, _ = policy._process_sequence(policy.extract_features(obs_t), zeros, th.ones(32), policy.lstm_actor)
        logits = policy.action_net(latent)
    for i in range(32):
        valid = th.as_tensor(~invalid[i])
        p = th.softmax(logits[i][valid], dim=0)
        th.testing.assert_close(entropy[i], -(p * p.log()).sum(), rtol=1e-4, atol=1e-5)
        if invalid[i].any():
            assert log_prob[i] < MASKED_LOGIT / 2
        else:
            th.testing.assert_close(log_prob[i], th.log_softmax(logits[i], dim=0)[4])


def test_named_policies_defaults_and_dotted_names(tiny, monkeypatch):
    env = tiny.vec_env(1, policy="davnav")
    model = RecurrentPPO(DAVNavPolicy, env, n_steps=4, policy_kwargs=SMALL)
    assert isinstance(model.policy.features_extractor, DAVNavExtractor)
    assert model.policy.lstm_actor.hidden_size == 128  # the small profile's core
    import warnings

    from sb3_davnav.policies import recurrent

    monkeypatch.setattr(recurrent, "_warned_full_on_cpu", False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        full = DAVNavPolicy(env.observation_space, env.action_space, lambda _: 1e-3)
    # The default profile is the full one, which warns where there is no GPU.
    assert [str(w.message) for w in caught if "full profile" in str(w.message)] or th.cuda.is_available()
    assert full.lstm_actor.hidden_size == 512 and isinstance(full.lstm_actor, nn.GRU)
    assert full.features_extractor.profile == "full"

    import rl_zoo3.utils

    assert rl_zoo3.utils.get_class_by_name("sb3_davnav.policies.DAVNavPolicy") is DAVNavPolicy
    for name in ("DAVNavPolicy", "sb3_davnav.policies.recurrent.DAVNavPolicy"):
        assert isinstance(DAVNavPPO(name, env, n_steps=4, policy_kwargs=SMALL).policy, DAVNavPolicy)
    assert isinstance(
        DAVNavPPO("AVWaNPolicy", tiny.vec_env(1, policy="avwan"), n_steps=4, policy_kwargs=SMALL).policy, AVWaNPolicy
    )
    assert isinstance(
        DAVNavPPO("AVNavPolicy", tiny.vec_env(1, policy="avnav"), n_steps=4, policy_kwargs=SMALL).policy, AVNavPolicy
    )


def test_bad_policy_arguments_are_rejected(tiny):
    env = tiny.env("davnav")
    space, actions, lr = env.observation_space, env.action_space, lambda _: 1e-3
    with pytest.raises(ValueError, match=r"recurrent_type must be one of \['gru', 'lstm'\], got 'rnn'"):
        others = {k: v for k, v in small_policy_kwargs().items() if k != "recurrent_type"}
        GRUPolicy(space, actions, lr, recurrent_type="rnn", **others)
    with pytest.raises(ValueError, match=r"profile must be one of .*, got 'big'"):
        DAVNavPolicy(space, actions, lr, profile="big")
    with pytest.raises(ValueError, match="disagrees"):
        DAVNavPolicy(space, actions, lr, profile="full", features_extractor_kwargs={"profile": "small"})
    # Without the policy's own profile, the extractor's sizes both (the thesis's full one when
    # neither says).
    taken = DAVNavPolicy(space, actions, lr, features_extractor_kwargs={"profile": "small"})
    assert taken.profile == "small" and taken.features_extractor.profile == "small"
    import warnings

    with warnings.catch_warnings():  # the full profile on a CPU warns: tested on its own
        warnings.filterwarnings("ignore", message="DAVNavPolicy is built with the full profile")
        assert DAVNavPolicy(space, actions, lr).profile == "full"
    from gymnasium import spaces

    with pytest.raises(ValueError, match=r"'action_mask' must be a Box of shape \(4,\)"):
        DAVNavPolicy(space, spaces.Discrete(4), lr, profile="small")
    with pytest.raises(ValueError, match="spectrogram_decoder=True needs an extractor with an audio encoder"):
        GRUPolicy(space, actions, lr, spectrogram_decoder=True, hidden_size=8)
    with pytest.raises(ValueError, match="policy='NoSuchPolicy' is unknown"):
        DAVNavPPO("NoSuchPolicy", tiny.vec_env(1), n_steps=4)


def test_the_full_profile_on_a_cpu_warns_once_and_the_environment_keeps_small(tiny, monkeypatch):
    """rl-zoo's -optimize replaces policy_kwargs: its trials fell back to the full profile
    without a word."""
    import warnings

    from sb3_davnav.policies import recurrent

    if th.cuda.is_available():
        pytest.skip("the warning is for machines without a GPU")
    monkeypatch.setattr(recurrent, "_warned_full_on_cpu", False)
    monkeypatch.delenv(recurrent.PROFILE_ENV, raising=False)
    sampled = {"net_arch": dict(pi=[64], vf=[64]), "activation_fn": nn.ReLU}  # what the sampler leaves
    with pytest.warns(UserWarning, match=r"full profile \(the thesis model, .*M parameters\).*"
                      r"SB3_DAVNAV_POLICY_PROFILE=small"):
        assert DAVNavPPO("DAVNavPolicy", tiny.env(), policy_kwargs=sampled, n_steps=8).policy.profile == "full"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        DAVNavPPO("DAVNavPolicy", tiny.env(), n_steps=8)  # once per process
        monkeypatch.setattr(recurrent, "_warned_full_on_cpu", False)
        monkeypatch.setenv(recurrent.PROFILE_ENV, "small")
        assert DAVNavPPO("DAVNavPolicy", tiny.env(), policy_kwargs=sampled, n_steps=8).policy.profile == "small"
