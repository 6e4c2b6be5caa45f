"""Recurrent actor-critic policies for sb3-contrib's ``RecurrentPPO``: a GRU (or LSTM) core
shared by actor and critic, and action masking.

sb3-contrib's recurrent policy is LSTM-only and, with ``shared_lstm=True``, detaches the
critic from the core. AV-Nav, AV-WaN and DAV-Nav train one GRU for both heads, so
``GRUPolicy`` keeps sb3-contrib's buffer and state plumbing (a state is the tuple
``(hidden, cell)``; for a GRU the cell is zeros and unused) and replaces the parts that
compute: the core, how it is run over sequences, and the heads.

Private names of sb3-contrib 2.9 this relies on (pinned ``>=2.9,<2.10``):
``lstm_actor`` (RecurrentPPO reads ``num_layers`` and ``hidden_size`` from it),
``lstm_hidden_state_shape`` (``predict``), ``_process_sequence`` (overridden).
``tests/test_recurrent.py`` checks that re-evaluating the rollout buffer reproduces the
rollout's log-probabilities and values.
"""

from __future__ import annotations

import inspect
import os
import warnings
from typing import Any, cast

import torch as th
from gymnasium import spaces
from sb3_contrib.common.recurrent.policies import RecurrentMultiInputActorCriticPolicy
from sb3_contrib.common.recurrent.type_aliases import RNNStates
from stable_baselines3.common.distributions import CategoricalDistribution, Distribution
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_davnav.common.validation import check_choice
from sb3_davnav.policies.extractors import AVNavExtractor, AVWaNExtractor, DAVNavExtractor, profile_spec

RECURRENT_TYPES: tuple[str, ...] = ("gru", "lstm")
ACTION_MASK_KEY = "action_mask"

# Logit given to invalid actions: exp() of it underflows to exactly 0 probability, yet it
# stays finite, so rows where everything is masked (padding) never produce NaN.
MASKED_LOGIT = -1e8

RecurrentState = tuple[th.Tensor, th.Tensor]


def _state(states: RNNStates) -> RecurrentState:
    """The core's (hidden, cell) of sb3-contrib's state pair (actor and critic share one)."""
    return states.pi[0], states.pi[1]


def masked_logits(logits: th.Tensor, action_mask: th.Tensor) -> th.Tensor:
    """Logits (B, K) with the entries where ``action_mask`` (B, K) is 0 set to a large
    negative value. A row with no valid action (a padded row) is left unmasked."""
    valid = action_mask > 0.5
    valid = valid | ~valid.any(dim=-1, keepdim=True)
    return th.where(valid, logits, th.full_like(logits, MASKED_LOGIT))


def check_action_mask(action_mask: th.Tensor) -> th.Tensor:
    """``action_mask`` itself; a ValueError when it holds anything but 0 and 1 (a mask
    scaled by VecNormalize, whose defaults normalise every Dict key, would otherwise let
    invalid actions through without a sign)."""
    bad = (action_mask != 0) & (action_mask != 1)
    if bool(bad.any()):
        value = float(action_mask[bad][0])
        raise ValueError(
            f"{ACTION_MASK_KEY} must hold only 0 and 1 (1 = valid action), got {value:.4g}: a VecNormalize "
            f"normalising every key changes it; pass norm_obs_keys without {ACTION_MASK_KEY!r}"
        )
    return action_mask


class GRUPolicy(RecurrentMultiInputActorCriticPolicy):
    """Actor-critic with ONE recurrent core (GRU by default) feeding a linear actor and a
    linear critic; the gradients of both heads flow into the core and the extractor.

    When the observation space has ``"action_mask"`` (a (K,) box of 0/1, 1 = valid) and
    the action space is ``Discrete(K)``, invalid actions get zero probability in rollouts
    (``forward``), in ``predict`` / ``get_distribution`` and in ``evaluate_actions``.

    :param hidden_size: units of the recurrent core (512 in the thesis).
    :param n_layers: recurrent layers (1 in the thesis).
    :param recurrent_type: ``"gru"`` (the thesis) or ``"lstm"``.
    :param recurrent_kwargs: extra keyword arguments for ``nn.GRU`` / ``nn.LSTM``.
    :param net_arch: MLP layers between the core and each head; ``[]`` (linear heads) by default.
    :param spectrogram_decoder: also build an audio decoder for the auxiliary spectrogram
        reconstruction loss (``DAVNavPPO(aux_spectrogram_coef > 0)`` sets it); the extractor
        must provide ``build_spectrogram_decoder()`` and ``feature_slices["audio"]``.

    The other parameters are those of sb3-contrib's ``RecurrentActorCriticPolicy``.
    """

    #: Set by an algorithm while it trains the value head alone (DAVNavPPO's value warm-up).
    detach_critic: bool = False

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.Tanh,
        ortho_init: bool = True,
        use_sde: bool = False,
        log_std_init: float = 0.0,
        full_std: bool = True,
        use_expln: bool = False,
        squash_output: bool = False,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        hidden_size: int = 512,
        n_layers: int = 1,
        recurrent_type: str = "gru",
        recurrent_kwargs: dict[str, Any] | None = None,
        spectrogram_decoder: bool = False,
    ) -> None:
        check_choice("recurrent_type", recurrent_type, RECURRENT_TYPES)
        if hidden_size < 1 or n_layers < 1:
            raise ValueError(f"hidden_size={hidden_size} and n_layers={n_layers} must both be >= 1")
        recurrent_kwargs = dict(recurrent_kwargs or {})
        if recurrent_kwargs.get("batch_first", False):
            raise ValueError("recurrent_kwargs batch_first=True is not supported: the core runs time-major")
        self._check_action_mask(observation_space, action_space)
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch=[] if net_arch is None else net_arch,
            activation_fn=activation_fn,
            ortho_init=ortho_init,
            use_sde=use_sde,
            log_std_init=log_std_init,
            full_std=full_std,
            use_expln=use_expln,
            squash_output=squash_output,
            features_extractor_class=features_extractor_class,
            features_extractor_kwargs=features_extractor_kwargs,
            share_features_extractor=True,
            normalize_images=normalize_images,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            lstm_hidden_size=hidden_size,
            n_lstm_layers=n_layers,
            # shared_lstm=True gives one core and no critic LSTM; unlike sb3-contrib we do
            # not detach the critic from it (see forward / evaluate_actions).
            shared_lstm=True,
            enable_critic_lstm=False,
            lstm_kwargs=recurrent_kwargs,
        )
        self.hidden_size = hidden_size
        self.n_layers = n_layers
        self.recurrent_type = recurrent_type
        spaces_ = observation_space.spaces if isinstance(observation_space, spaces.Dict) else {}
        self.has_action_mask = ACTION_MASK_KEY in spaces_
        if recurrent_type == "gru":
            # The name stays `lstm_actor`: RecurrentPPO reads the state shape from it.
            # sb3-contrib types the slot as an LSTM; its buffer and predict only read the state's shape.
            self.lstm_actor = nn.GRU(  # type: ignore[assignment]
                self.features_dim, hidden_size, num_layers=n_layers, **recurrent_kwargs
            )
        self.spectrogram_decoder = self._spectrogram_decoder() if spectrogram_decoder else None
        # The parent built its optimizer before the core and decoder were replaced/added.
        # As SB3 builds it: every torch optimizer takes lr, which Optimizer's own signature does not say.
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )

    def _spectrogram_decoder(self) -> nn.Module:
        """The auxiliary decoder of the spectrogram, which the extractor's audio encoder builds."""
        build = getattr(self.features_extractor, "build_spectrogram_decoder", None)
        if build is None or "audio" not in getattr(self.features_extractor, "feature_slices", {}):
            raise ValueError(
                f"spectrogram_decoder=True needs an extractor with an audio encoder, "
                f"got {type(self.features_extractor).__name__}"
            )
        return build()

    @staticmethod
    def _check_action_mask(observation_space: spaces.Space, action_space: spaces.Space) -> None:
        if not (isinstance(observation_space, spaces.Dict) and ACTION_MASK_KEY in observation_space.spaces):
            return
        mask = observation_space.spaces[ACTION_MASK_KEY]
        if not isinstance(action_space, spaces.Discrete):
            raise ValueError(f"an {ACTION_MASK_KEY!r} observation needs a Discrete action space, got {action_space}")
        if not isinstance(mask, spaces.Box) or mask.shape != (int(action_space.n),):
            raise ValueError(
                f"observation {ACTION_MASK_KEY!r} must be a Box of shape ({int(action_space.n)},) "
                f"to match {action_space}, got {mask}"
            )

    @property
    def recurrent_core(self) -> nn.GRU | nn.LSTM:
        """The recurrent core shared by actor and critic."""
        return self.lstm_actor

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            hidden_size=self.hidden_size,
            n_layers=self.n_layers,
            recurrent_type=self.recurrent_type,
            recurrent_kwargs=self.lstm_kwargs,
            spectrogram_decoder=self.spectrogram_decoder is not None,
        )
        return data

    @staticmethod
    def _process_sequence(  # type: ignore[override]  # sb3-contrib's annotation: its state is a tuple too
        features: th.Tensor,
        lstm_states: RecurrentState,
        episode_starts: th.Tensor,
        lstm: nn.GRU | nn.LSTM,
    ) -> tuple[th.Tensor, RecurrentState]:
        """Runs the core over (n_seq * length) rows of ``features``, resetting the state at
        episode starts. Returns the outputs (n_seq * length, hidden) and the last state
        ``(hidden, cell)``; a GRU's cell is zeros.

        sb3-contrib's buffer cuts sequences at episode starts, so a start can only be a
        sequence's first row: then one call over the whole sequence is exact and we avoid
        the step-by-step loop (kept for starts anywhere else).
        """
        is_gru = isinstance(lstm, nn.GRU)
        n_seq = lstm_states[0].shape[1]
        sequence = features.reshape((n_seq, -1, lstm.input_size)).swapaxes(0, 1)  # (length, n_seq, F)
        starts = episode_starts.reshape((n_seq, -1)).swapaxes(0, 1)  # (length, n_seq)

        def step(x: th.Tensor, state: RecurrentState, start: th.Tensor) -> tuple[th.Tensor, RecurrentState]:
            keep = (1.0 - start).view(1, n_seq, 1)
            if is_gru:
                out, hidden = lstm(x, keep * state[0])
                return out, (hidden, th.zeros_like(hidden))
            out, (hidden, cell) = lstm(x, (keep * state[0], keep * state[1]))
            return out, (hidden, cell)

        if sequence.shape[0] == 1 or not th.any(starts[1:] != 0.0):
            output, state = step(sequence, lstm_states, starts[0])
        else:
            outputs, state = [], lstm_states
            for x, start in zip(sequence, starts):
                out, state = step(x.unsqueeze(0), state, start)
                outputs.append(out)
            output = th.cat(outputs)
        return th.flatten(output.transpose(0, 1), start_dim=0, end_dim=1), state

    def _distribution(self, latent_pi: th.Tensor, action_mask: th.Tensor | None) -> Distribution:
        """The action distribution of the actor's latent, with invalid actions masked."""
        if action_mask is None or not self.has_action_mask:
            return self._get_action_dist_from_latent(latent_pi)
        assert isinstance(self.action_dist, CategoricalDistribution)
        logits = masked_logits(self.action_net(latent_pi), action_mask)
        return self.action_dist.proba_distribution(action_logits=logits)

    def _heads(
        self, features: th.Tensor, states: RecurrentState, episode_starts: th.Tensor, action_mask: th.Tensor | None
    ) -> tuple[Distribution, th.Tensor, RecurrentState]:
        """Core, then actor and critic on the same core output (no detach, unless an
        algorithm sets ``detach_critic`` to train the value head alone)."""
        latent, states = self._process_sequence(features, states, episode_starts, self.lstm_actor)
        distribution = self._distribution(self.mlp_extractor.forward_actor(latent), action_mask)
        critic_input = latent.detach() if self.detach_critic else latent
        values = self.value_net(self.mlp_extractor.forward_critic(critic_input))
        return distribution, values, states

    def _features(self, obs: dict[str, th.Tensor]) -> th.Tensor:
        """The extractor's features (one extractor serves actor and critic here)."""
        features = self.extract_features(obs)
        assert isinstance(features, th.Tensor), "GRUPolicy shares one features extractor"
        return features

    def _action_mask(self, obs: dict[str, th.Tensor] | th.Tensor) -> th.Tensor | None:
        if self.has_action_mask and isinstance(obs, dict):
            return check_action_mask(obs[ACTION_MASK_KEY].float())
        return None

    def forward(  # type: ignore[override]  # the recurrent signature, as sb3-contrib's own override
        self,
        obs: dict[str, th.Tensor],
        lstm_states: RNNStates,
        episode_starts: th.Tensor,
        deterministic: bool = False,
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor, RNNStates]:
        """Rollout step: actions, values, log-probabilities and the new state (the same
        state tuple serves actor and critic)."""
        features, mask = self._features(obs), self._action_mask(obs)
        distribution, values, states = self._heads(features, _state(lstm_states), episode_starts, mask)
        actions = distribution.get_actions(deterministic=deterministic)
        log_prob = distribution.log_prob(actions)
        actions = actions.reshape((-1, *self.action_space.shape))  # type: ignore[misc]
        return actions, values, log_prob, RNNStates(states, states)

    def get_distribution(  # type: ignore[override]  # the recurrent signature, as sb3-contrib's own
        self,
        obs: dict[str, th.Tensor],
        lstm_states: RecurrentState,
        episode_starts: th.Tensor,
    ) -> tuple[Distribution, RecurrentState]:
        """The (masked) action distribution and the new state; used by ``predict``."""
        latent, states = self._process_sequence(self._features(obs), lstm_states, episode_starts, self.lstm_actor)
        latent_pi = self.mlp_extractor.forward_actor(latent)
        return self._distribution(latent_pi, self._action_mask(obs)), states

    def predict_values(  # type: ignore[override]  # the recurrent signature, as sb3-contrib's own
        self,
        obs: dict[str, th.Tensor],
        lstm_states: RecurrentState,
        episode_starts: th.Tensor,
    ) -> th.Tensor:
        """Values (B, 1) of the observations; used for bootstrapping."""
        latent, _ = self._process_sequence(self._features(obs), lstm_states, episode_starts, self.lstm_actor)
        return self.value_net(self.mlp_extractor.forward_critic(latent))

    def evaluate_actions(  # type: ignore[override]  # dict observations and the padding mask
        self,
        obs: dict[str, th.Tensor],
        actions: th.Tensor,
        lstm_states: RNNStates,
        episode_starts: th.Tensor,
        valid_rows: th.Tensor | None = None,
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """Values, log-probabilities of ``actions`` and entropies for a (padded) batch of
        sequences, as sb3-contrib's ``RecurrentPPO.train`` calls it.

        :param valid_rows: optional bool (n_seq * length,) mask of the real rows of the
            padded batch; then ``obs`` holds only those rows (in order) and the encoders run
            on them alone, their features scattered back before the core.
        """
        values, distribution, _ = self.evaluate_distribution_and_features(obs, lstm_states, episode_starts, valid_rows)
        entropy = distribution.entropy()
        assert entropy is not None  # categorical and Gaussian distributions have one
        return values, distribution.log_prob(actions), entropy

    def evaluate_distribution_and_features(
        self,
        obs: dict[str, th.Tensor],
        lstm_states: RNNStates,
        episode_starts: th.Tensor,
        valid_rows: th.Tensor | None = None,
    ) -> tuple[th.Tensor, Distribution, th.Tensor]:
        """Values and the (masked) action distribution for a (padded) batch of sequences,
        and the extractor's features, one row per row of ``obs``; ``valid_rows`` as in
        :meth:`evaluate_actions`."""
        features = self._features(obs)
        action_mask = self._action_mask(obs)
        core_input = features
        if valid_rows is not None:
            core_input = features.new_zeros((valid_rows.shape[0], features.shape[1]))
            core_input[valid_rows] = features
            if action_mask is not None:
                padded_mask = action_mask.new_zeros((valid_rows.shape[0], action_mask.shape[1]))
                padded_mask[valid_rows] = action_mask
                action_mask = padded_mask
        distribution, values, _ = self._heads(core_input, _state(lstm_states), episode_starts, action_mask)
        return values, distribution, features

    def reconstruct_spectrogram(self, features: th.Tensor) -> th.Tensor:
        """The auxiliary decoder's spectrogram (B, F, T, C) from extractor features (B, D)."""
        if self.spectrogram_decoder is None:
            raise ValueError("this policy was built with spectrogram_decoder=False")
        audio = features[:, cast(Any, self.features_extractor).feature_slices["audio"]]
        return self.spectrogram_decoder(audio)


# The profile of AV-Nav / AV-WaN / DAV-Nav policies given none (in policy_kwargs or
# features_extractor_kwargs): full, or this variable's value. rl-zoo's -optimize replaces a
# zoo file's policy_kwargs with its sampler's, so the variable is how its trials keep small.
PROFILE_ENV = "SB3_DAVNAV_POLICY_PROFILE"
_warned_full_on_cpu = False


def _warn_full_profile_on_cpu(policy: nn.Module, given: bool) -> None:
    """Once per process: a full-profile policy built where no GPU is, naming how to keep
    the small one."""
    global _warned_full_on_cpu
    if _warned_full_on_cpu or th.cuda.is_available():
        return
    _warned_full_on_cpu = True
    parameters = sum(p.numel() for p in policy.parameters())
    how = "was asked for" if given else "is the default when policy_kwargs name no profile"
    warnings.warn(
        f"{type(policy).__name__} is built with the full profile (the thesis model, {parameters / 1e6:.2f}M "
        f"parameters) on a machine without a GPU; the full profile {how}. For a CPU pass profile='small' in "
        f"policy_kwargs; under rl-zoo's -optimize, whose sampler replaces the zoo file's policy_kwargs, set "
        f"{PROFILE_ENV}=small to keep it.",
        UserWarning,
        stacklevel=3,
    )


def _takes_profile(extractor: type) -> bool:
    """Whether an extractor class takes ``profile`` (the project's do)."""
    return "profile" in inspect.signature(extractor).parameters


class _NamedGRUPolicy(GRUPolicy):
    """A GRUPolicy with a default extractor and a ``profile`` that sizes both the extractor
    and the core (full: 512, small: 128 hidden units). Without ``profile``, that of
    ``features_extractor_kwargs``, else the ``SB3_DAVNAV_POLICY_PROFILE`` environment
    variable's, else ``full`` (the thesis model; built without a GPU, it warns once)."""

    default_extractor: type[BaseFeaturesExtractor] = CombinedExtractor

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        profile: str | None = None,
        hidden_size: int | None = None,
        features_extractor_class: type[BaseFeaturesExtractor] | None = None,
        features_extractor_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        extractor_kwargs = dict(features_extractor_kwargs or {})
        given = profile is not None or "profile" in extractor_kwargs
        if profile is None:
            profile = str(extractor_kwargs.get("profile", os.environ.get(PROFILE_ENV) or "full"))
        spec = profile_spec(profile)
        extractor = features_extractor_class or self.default_extractor
        # The project's extractors are sized by the profile; another (a plain SB3 one, a
        # user's own) gets only the kwargs it is given.
        if _takes_profile(extractor) and extractor_kwargs.setdefault("profile", profile) != profile:
            raise ValueError(
                f"profile={profile!r} disagrees with features_extractor_kwargs profile={extractor_kwargs['profile']!r}"
            )
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            features_extractor_class=extractor,
            features_extractor_kwargs=extractor_kwargs,
            hidden_size=spec.hidden_size if hidden_size is None else hidden_size,
            **kwargs,
        )
        self.profile = profile
        if profile == "full":
            _warn_full_profile_on_cpu(self, given)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["profile"] = self.profile
        return data


class AVNavPolicy(_NamedGRUPolicy):
    """AV-Nav: ``AVNavExtractor`` (depth + audio) -> GRU -> linear actor and critic over
    raw actions. Other arguments as ``GRUPolicy``."""

    default_extractor = AVNavExtractor


class AVWaNPolicy(_NamedGRUPolicy):
    """AV-WaN: ``AVWaNExtractor`` (geometric map + acoustic map + audio) -> GRU -> masked
    waypoint actor and critic. Other arguments as ``GRUPolicy``."""

    default_extractor = AVWaNExtractor


class DAVNavPolicy(_NamedGRUPolicy):
    """DAV-Nav: ``DAVNavExtractor`` (depth + audio + fusion of geometric and spatial audio
    maps) -> GRU -> masked waypoint actor and critic. Other arguments as ``GRUPolicy``."""

    default_extractor = DAVNavExtractor
