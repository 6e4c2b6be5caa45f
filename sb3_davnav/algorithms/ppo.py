"""``DAVNavPPO``: sb3-contrib's RecurrentPPO with the thesis's settings, padding-aware
training and the optional spectrogram-reconstruction auxiliary loss.

Padding-aware training: RecurrentPPO cuts each minibatch into sequences at episode starts
and pads them all to the longest one; with short episodes the CNNs then run on several times
as many rows as there are transitions (docs/design.md). Here the buffer hands over the observations
unpadded, the encoders run only on the real rows, and their features are scattered back
into the padded layout before the recurrent core. Padded rows are masked out of every
loss, so the losses (and gradients) equal the padded computation's; a test checks it.

Cloning term (a training recipe, off by default): with ``cloning_coef > 0`` the envs must
put the oracle's action for each new observation in ``info["oracle_action"]`` (made with
``oracle_actions=True``, see :class:`~sb3_davnav.envs.oracle.OracleActionInfo`); the
cross-entropy of the policy toward it, weighted by the coefficient (a constant or a schedule
of the remaining progress, e.g. decaying to 0), is added to the PPO loss and logged as
``train/cloning_loss`` and ``train/oracle_agreement``. The policy still acts on its own in
every rollout (DAgger's states, not the oracle's); at evaluation there is no oracle.

Auxiliary task (an ablation in the thesis, off by default): a decoder maps the audio
embedding back to the spectrogram; its MSE, weighted by ``aux_spectrogram_coef`` (0.01 in
the thesis), is added to the PPO loss and logged as ``train/aux_loss``.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any, ClassVar, NamedTuple, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib import RecurrentPPO
from sb3_contrib.common.recurrent.buffers import RecurrentDictRolloutBuffer, create_sequencers
from sb3_contrib.common.recurrent.type_aliases import RecurrentDictRolloutBufferSamples, RNNStates
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule, TensorDict
from stable_baselines3.common.utils import LinearSchedule, explained_variance
from stable_baselines3.common.vec_env import VecNormalize
from torch.nn import functional as F

from sb3_davnav.envs.oracle import ORACLE_KEY
from sb3_davnav.policies.recurrent import AVNavPolicy, AVWaNPolicy, DAVNavPolicy, GRUPolicy

SelfDAVNavPPO = TypeVar("SelfDAVNavPPO", bound="DAVNavPPO")

THESIS_AUX_SPECTROGRAM_COEF = 0.01
# The value head's parameters (SB3's names): what the actor warm-up leaves at the full step.
_CRITIC_PREFIXES = ("value_net.", "mlp_extractor.value_net.", "lstm_critic.", "critic.")


def linear_schedule(initial: float, final: float = 0.0) -> Schedule:
    """A schedule going linearly from ``initial`` (start of training) to ``final`` (end),
    as the thesis decays the learning rate and the clip range. SB3 evaluates it after each
    rollout, so update k of N runs at ``initial + (final - initial) * k / N``."""
    return LinearSchedule(start=float(initial), end=float(final), end_fraction=1.0)


# The thesis's schedules: learning rate 2.5e-4 and clip range 0.1, both decaying to 0.
THESIS_LEARNING_RATE = linear_schedule(2.5e-4)
THESIS_CLIP_RANGE = linear_schedule(0.1)


class PaddingAwareSamples(NamedTuple):
    """A minibatch like sb3-contrib's ``RecurrentDictRolloutBufferSamples``, except that
    ``observations`` holds only the real rows (in the padded layout's order); every other
    field is padded, and ``mask`` marks the real rows."""

    observations: TensorDict
    actions: th.Tensor
    old_values: th.Tensor
    old_log_prob: th.Tensor
    advantages: th.Tensor
    returns: th.Tensor
    lstm_states: RNNStates
    episode_starts: th.Tensor
    mask: th.Tensor
    oracle_actions: th.Tensor | None = None


class PaddingAwareDictRolloutBuffer(RecurrentDictRolloutBuffer):
    """sb3-contrib's recurrent Dict buffer that does not pad observations.

    The real rows of a padded (n_seq, length) batch, read row-major, are the sequences one
    after another, i.e. exactly ``observations[batch_inds]``: no copy into padding is needed.
    Set ``pad_observations = True`` to get sb3-contrib's padded samples instead.
    """

    pad_observations: bool = False
    # (n_steps, n_envs) oracle action of each stored observation, -1 where none is known;
    # None unless the algorithm trains with a cloning term.
    oracle_actions: np.ndarray | None = None

    def reset(self) -> None:
        super().reset()
        if self.oracle_actions is not None:
            self.oracle_actions = np.full((self.buffer_size, self.n_envs), -1, dtype=np.int64)

    def get(self, batch_size: int | None = None):
        if self.oracle_actions is not None and not self.generator_ready:
            # The parent swaps and flattens its arrays on the first call; do the same here.
            self.oracle_actions = self.swap_and_flatten(self.oracle_actions)
        return super().get(batch_size)

    def _get_samples(  # type: ignore[override]
        self,
        batch_inds: np.ndarray,
        env_change: np.ndarray,
        env: VecNormalize | None = None,
    ) -> PaddingAwareSamples | RecurrentDictRolloutBufferSamples:
        if self.pad_observations:
            return super()._get_samples(batch_inds, env_change, env)
        self.seq_start_indices, self.pad, self.pad_and_flatten = create_sequencers(  # type: ignore[assignment]
            self.episode_starts[batch_inds], env_change[batch_inds], self.device
        )
        actions = self.pad(self.actions[batch_inds])
        n_seq, max_length = actions.shape[:2]
        starts = batch_inds[self.seq_start_indices]

        def first_states(hidden: np.ndarray, cell: np.ndarray) -> tuple[th.Tensor, th.Tensor]:
            # (n_envs * n_steps, n_layers, dim) -> (n_layers, n_seq, dim) at the sequence starts
            return (
                self.to_torch(hidden[starts].swapaxes(0, 1)).contiguous(),
                self.to_torch(cell[starts].swapaxes(0, 1)).contiguous(),
            )

        return PaddingAwareSamples(
            # Fancy indexing already copies: share that array instead of copying it again.
            observations={
                key: th.as_tensor(obs[batch_inds], device=self.device) for key, obs in self.observations.items()
            },
            actions=actions.reshape((n_seq * max_length, *self.actions.shape[1:])),
            old_values=self.pad_and_flatten(self.values[batch_inds]),
            old_log_prob=self.pad_and_flatten(self.log_probs[batch_inds]),
            advantages=self.pad_and_flatten(self.advantages[batch_inds]),
            returns=self.pad_and_flatten(self.returns[batch_inds]),
            lstm_states=RNNStates(
                first_states(self.hidden_states_pi, self.cell_states_pi),
                first_states(self.hidden_states_vf, self.cell_states_vf),
            ),
            episode_starts=self.pad_and_flatten(self.episode_starts[batch_inds]),
            mask=self.pad_and_flatten(np.ones_like(self.returns[batch_inds])),
            oracle_actions=None if self.oracle_actions is None else self.pad_and_flatten(
                self.oracle_actions[batch_inds].astype(np.float32) + 1.0
            ).long() - 1,  # padding (0 after the shift) becomes -1: no oracle
        )


class DAVNavPPO(RecurrentPPO):
    """Recurrent PPO for the AV-Nav / AV-WaN / DAV-Nav policies, with the thesis's PPO
    settings as defaults: clip 0.1 and learning rate 2.5e-4, both decaying linearly to 0;
    4 epochs of one minibatch (``batch_size=None``); 150 steps per rollout; value
    coefficient 0.5; entropy 0.02; max grad norm 0.5; gamma 0.99; GAE lambda 0.95.

    :param policy: a policy class, an alias ("DAVNavPolicy", "AVWaNPolicy", "AVNavPolicy",
        "GRUPolicy", or sb3-contrib's) or a dotted path ("sb3_davnav.policies.DAVNavPolicy").
    :param aux_spectrogram_coef: weight of the spectrogram-reconstruction MSE; 0 disables
        the auxiliary task (the thesis's ablation uses 0.01).
    :param padding_aware: run the encoders only on the real (unpadded) rows in training;
        needs a ``GRUPolicy``.
    :param cloning_coef: weight of the cross-entropy toward ``info["oracle_action"]`` (a
        float or a schedule of the remaining progress, 1 -> 0); 0 disables it. Needs
        ``padding_aware=True``.
    :param value_warmup: the first PPO updates in which only the value head learns (on the
        recurrent core's output, detached): for a policy that starts from behaviour
        cloning, whose value function knows nothing yet, so that neither its large errors
        nor noisy advantages reach the cloned core and actor. 0 (the thesis) disables it.
    :param value_warmup_lr: the learning rate of the value-warm-up updates (None: the
        schedule's). The value head of a cloned policy starts near 0 while the returns are
        near the success reward (10), and Adam moves a weight by about the learning rate per
        step: at 1e-4 the warm-up cannot even reach the returns' mean (its explained
        variance stays near 0). With a warm-up, the first update also sets the value head's
        bias to the mean return of its rollout, and this rate lets the head fit the rest.
    :param actor_warmup: the PPO updates after ``value_warmup`` over which the step size of
        everything but the value head (encoders, recurrent core, actor) rises linearly from
        ``1 / (actor_warmup + 1)`` of the learning rate to all of it (PIRLNav's actor
        learning-rate warm-up), logged as ``train/actor_lr_factor``; 0 disables it. Each
        optimizer step of those parameters is scaled by the factor, so Adam's state is
        the same as without it.

    The other parameters are RecurrentPPO's.
    """

    # What the parent's attributes hold here (SB3 types them by their base classes).
    policy: GRUPolicy
    rollout_buffer: RecurrentDictRolloutBuffer
    clip_range: Schedule
    clip_range_vf: Schedule | None

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        **RecurrentPPO.policy_aliases,
        "GRUPolicy": GRUPolicy,
        "AVNavPolicy": AVNavPolicy,
        "AVWaNPolicy": AVWaNPolicy,
        "DAVNavPolicy": DAVNavPolicy,
    }

    def __init__(
        self,
        policy: str | type[GRUPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = THESIS_LEARNING_RATE,
        n_steps: int = 150,
        batch_size: int | None = None,
        n_epochs: int = 4,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        clip_range: float | Schedule = THESIS_CLIP_RANGE,
        clip_range_vf: float | Schedule | None = None,
        normalize_advantage: bool = True,
        ent_coef: float = 0.02,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        target_kl: float | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        aux_spectrogram_coef: float = 0.0,
        padding_aware: bool = True,
        cloning_coef: float | Schedule = 0.0,
        value_warmup: int = 0,
        actor_warmup: int = 0,
        value_warmup_lr: float | None = None,
        _init_setup_model: bool = True,
    ) -> None:
        if not aux_spectrogram_coef >= 0.0:
            raise ValueError(f"aux_spectrogram_coef={aux_spectrogram_coef} must be >= 0")
        if not callable(cloning_coef) and not float(cloning_coef) >= 0.0:
            raise ValueError(f"cloning_coef={cloning_coef} must be >= 0 or a schedule")
        self.cloning_coef = cloning_coef
        if isinstance(value_warmup, bool) or not isinstance(value_warmup, int) or value_warmup < 0:
            raise ValueError(f"value_warmup={value_warmup!r} must be an integer >= 0 (PPO updates)")
        self.value_warmup = value_warmup
        if isinstance(actor_warmup, bool) or not isinstance(actor_warmup, int) or actor_warmup < 0:
            raise ValueError(f"actor_warmup={actor_warmup!r} must be an integer >= 0 (PPO updates)")
        self.actor_warmup = actor_warmup
        if value_warmup_lr is not None and not float(value_warmup_lr) > 0.0:
            raise ValueError(f"value_warmup_lr={value_warmup_lr!r} must be None or > 0")
        self.value_warmup_lr = None if value_warmup_lr is None else float(value_warmup_lr)
        self.updates_done = 0  # train() calls so far, saved with the model
        if batch_size is not None and batch_size < 2:
            raise ValueError(f"batch_size={batch_size} must be None (one minibatch) or >= 2")
        self.aux_spectrogram_coef = float(aux_spectrogram_coef)
        self.padding_aware = bool(padding_aware)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            batch_size=batch_size,
            n_epochs=n_epochs,
            gamma=gamma,
            gae_lambda=gae_lambda,
            clip_range=clip_range,
            clip_range_vf=clip_range_vf,
            normalize_advantage=normalize_advantage,
            ent_coef=ent_coef,
            vf_coef=vf_coef,
            max_grad_norm=max_grad_norm,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            target_kl=target_kl,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
        )

    def _get_policy_from_name(self, policy_name: str) -> type[BasePolicy]:
        if policy_name in self.policy_aliases:
            return self.policy_aliases[policy_name]
        if "." in policy_name:
            module_name, _, class_name = policy_name.rpartition(".")
            try:
                return getattr(importlib.import_module(module_name), class_name)
            except (ImportError, AttributeError) as error:
                raise ValueError(f"policy={policy_name!r} cannot be imported: {error}") from error
        raise ValueError(
            f"policy={policy_name!r} is unknown; allowed: {', '.join(self.policy_aliases)} "
            "or a dotted path such as 'sb3_davnav.policies.DAVNavPolicy'"
        )

    @property
    def clones_oracle(self) -> bool:
        """Whether training adds the cloning term (a schedule, or a constant above 0)."""
        return callable(self.cloning_coef) or float(self.cloning_coef) > 0.0

    def _cloning_weight(self) -> float:
        coef = self.cloning_coef
        return float(coef(self._current_progress_remaining)) if callable(coef) else float(coef)

    def _setup_model(self) -> None:
        if self.clones_oracle and not self.padding_aware:
            raise ValueError("cloning_coef > 0 needs padding_aware=True (its buffer keeps the oracle actions)")
        if self.aux_spectrogram_coef > 0.0:
            # The decoder is part of the policy, so it is optimised and saved with it.
            self.policy_kwargs = {**self.policy_kwargs, "spectrogram_decoder": True}
        super()._setup_model()
        if (self.padding_aware or self.aux_spectrogram_coef > 0.0) and not isinstance(self.policy, GRUPolicy):
            raise ValueError(
                f"padding_aware=True and the auxiliary spectrogram loss need a GRUPolicy, got "
                f"{type(self.policy).__name__}; pass padding_aware=False and aux_spectrogram_coef=0"
            )
        if self.padding_aware and not isinstance(self.observation_space, spaces.Dict):
            raise ValueError(
                f"padding_aware=True needs a spaces.Dict observation space, got {self.observation_space}; "
                "pass padding_aware=False"
            )
        if self.padding_aware:
            # Zero-filled arrays are not touched until written, so the parent's buffer costs nothing.
            hidden_state_shape = self.rollout_buffer.hidden_state_shape
            self.rollout_buffer = PaddingAwareDictRolloutBuffer(
                self.n_steps,
                self.observation_space,
                self.action_space,
                hidden_state_shape,
                self.device,
                gamma=self.gamma,
                gae_lambda=self.gae_lambda,
                n_envs=self.n_envs,
            )
            if self.clones_oracle:
                self.rollout_buffer.oracle_actions = np.full((self.n_steps, self.n_envs), -1, dtype=np.int64)
        self._last_oracle: np.ndarray | None = None

    def _oracle_of(self, infos: Sequence[dict], dones: np.ndarray | None) -> np.ndarray:
        """The oracle action of each env's newest observation: that of the step's info, or
        after an episode ended, that of the reset's info (the new episode's first one)."""
        # The innermost VecEnv's: a VecEnvWrapper (VecNormalize) keeps an empty list of its own.
        inner = self.env.unwrapped if self.env is not None else None
        reset_infos = getattr(inner, "reset_infos", None) or [{}] * len(infos)
        out = np.full(len(infos), -1, dtype=np.int64)
        for i, info in enumerate(infos):
            source = reset_infos[i] if dones is not None and dones[i] else info
            value = source.get(ORACLE_KEY)
            if value is not None:
                out[i] = int(value)
        return out

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_last_oracle"]

    def _setup_learn(self, *args: Any, **kwargs: Any) -> Any:
        result = super()._setup_learn(*args, **kwargs)
        if self.clones_oracle:
            # The oracle actions of the first observations come with the reset infos.
            self._last_oracle = self._oracle_of([{}] * self.n_envs, np.ones(self.n_envs, dtype=bool))
        return result

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        # RecurrentPPO calls this after each env step and before it adds the step to the
        # buffer, so the buffer's position is that of the observation the policy acted on.
        super()._update_info_buffer(infos, dones)
        buffer = self.rollout_buffer
        if (
            self.clones_oracle
            and isinstance(buffer, PaddingAwareDictRolloutBuffer)
            and buffer.oracle_actions is not None
        ):
            if self._last_oracle is not None and buffer.pos < buffer.buffer_size:
                buffer.oracle_actions[buffer.pos] = self._last_oracle
            self._last_oracle = self._oracle_of(infos, dones)

    def minibatch_losses(
        self,
        samples: PaddingAwareSamples | RecurrentDictRolloutBufferSamples,
        clip_range: float,
        clip_range_vf: float | None = None,
    ) -> dict[str, th.Tensor]:
        """The PPO losses of one minibatch, padded or padding-aware: ``loss`` (what is
        optimised), ``policy_loss``, ``value_loss``, ``entropy_loss``, ``aux_loss`` (when
        enabled), and the no-grad diagnostics ``approx_kl`` and ``clip_fraction``."""
        actions = samples.actions
        if isinstance(self.action_space, spaces.Discrete):
            actions = actions.long().flatten()
        mask = samples.mask > 1e-8
        valid_rows = mask if isinstance(samples, PaddingAwareSamples) else None
        values, distribution, features = self.policy.evaluate_distribution_and_features(
            samples.observations, samples.lstm_states, samples.episode_starts, valid_rows
        )
        log_prob, entropy = distribution.log_prob(actions), distribution.entropy()
        values = values.flatten()

        advantages = samples.advantages
        if self.normalize_advantage:
            advantages = (advantages - advantages[mask].mean()) / (advantages[mask].std() + 1e-8)
        ratio = th.exp(log_prob - samples.old_log_prob)
        surrogate = th.min(advantages * ratio, advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range))
        policy_loss = -th.mean(surrogate[mask])

        values_pred = values
        if clip_range_vf is not None:
            values_pred = samples.old_values + th.clamp(values - samples.old_values, -clip_range_vf, clip_range_vf)
        value_loss = th.mean(((samples.returns - values_pred) ** 2)[mask])
        entropy_loss = -th.mean((-log_prob if entropy is None else entropy)[mask])

        losses = {"policy_loss": policy_loss, "value_loss": value_loss, "entropy_loss": entropy_loss}
        loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
        if self.aux_spectrogram_coef > 0.0:
            spectrogram = samples.observations["spectrogram"]
            if valid_rows is None:  # padded rows are not transitions: leave them out
                features, spectrogram = features[mask], spectrogram[mask]
            losses["aux_loss"] = F.mse_loss(self.policy.reconstruct_spectrogram(features), spectrogram)
            loss = loss + self.aux_spectrogram_coef * losses["aux_loss"]
        oracle = getattr(samples, "oracle_actions", None)
        if self.clones_oracle and oracle is not None:
            known = mask & (oracle >= 0)
            if known.any():
                weight = self._cloning_weight()
                # A label the mask closed (the oracle's own actions never are) would give -1e8: clamp it.
                log_prob_oracle = distribution.log_prob(oracle.clamp(min=0)).clamp(min=-20.0)
                losses["cloning_loss"] = -th.mean(log_prob_oracle[known])
                loss = loss + weight * losses["cloning_loss"]
                with th.no_grad():
                    chosen = distribution.distribution.probs.argmax(dim=-1)  # type: ignore[union-attr]
                    losses["oracle_agreement"] = th.mean((chosen == oracle).float()[known])
        losses["loss"] = loss

        with th.no_grad():
            log_ratio = log_prob - samples.old_log_prob
            losses["approx_kl"] = th.mean(((th.exp(log_ratio) - 1) - log_ratio)[mask])
            losses["clip_fraction"] = th.mean((th.abs(ratio - 1) > clip_range).float()[mask])
        return losses

    def actor_lr_factor(self, update: int | None = None) -> float:
        """The share of the learning rate the non-value parameters move with in PPO update
        ``update`` (0-based; default the next one): 0 in the value warm-up, then rising
        linearly over ``actor_warmup`` updates, then 1."""
        k = self.updates_done if update is None else update
        if k < self.value_warmup:
            return 0.0
        return min(1.0, (k - self.value_warmup + 1) / (self.actor_warmup + 1))

    def train(self) -> None:
        """One PPO update over the rollout buffer (RecurrentPPO's, via ``minibatch_losses``);
        during the ``value_warmup`` first updates only the value head's loss, during the
        ``actor_warmup`` next ones the other parameters' steps scaled down."""
        warming_up = self.updates_done < self.value_warmup
        factor = self.actor_lr_factor()
        self.policy.detach_critic = warming_up
        try:
            self._train(warming_up, factor)
        finally:
            self.policy.detach_critic = False
        self.updates_done += 1
        self.logger.record("train/value_warmup", float(warming_up))
        if self.actor_warmup:
            self.logger.record("train/actor_lr_factor", factor)

    def _scaled_step(self, factor: float) -> None:
        """The optimizer's step, with the step of every parameter outside the value head
        scaled by ``factor`` (1: the plain step)."""
        if factor >= 1.0:
            self.policy.optimizer.step()
            return
        actor = [p for name, p in self.policy.named_parameters() if not name.startswith(_CRITIC_PREFIXES)]
        before = [p.detach().clone() for p in actor]
        self.policy.optimizer.step()
        with th.no_grad():
            for p, old in zip(actor, before):
                p.copy_(old + factor * (p - old))

    def _start_value_head(self) -> None:
        """The value head's bias set to the mean return of the rollout in the buffer (the
        first warm-up update's), so that the warm-up fits the returns' spread, not their
        offset from 0."""
        head = self.policy.value_net
        if isinstance(head, th.nn.Linear) and head.bias is not None:
            with th.no_grad():
                head.bias.fill_(float(np.mean(self.rollout_buffer.returns)))

    def _train(self, warming_up: bool, actor_factor: float = 1.0) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        if warming_up and self.updates_done == 0:
            self._start_value_head()
        if warming_up and self.value_warmup_lr is not None:
            for group in self.policy.optimizer.param_groups:
                group["lr"] = self.value_warmup_lr
            self.logger.record("train/learning_rate", self.value_warmup_lr)
        clip_range = self.clip_range(self._current_progress_remaining)
        clip_range_vf = None if self.clip_range_vf is None else self.clip_range_vf(self._current_progress_remaining)

        logs: dict[str, list[float]] = {}
        approx_kl_divs: list[float] = []
        continue_training = True
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            for samples in self.rollout_buffer.get(self.batch_size):
                losses = self.minibatch_losses(samples, clip_range, clip_range_vf)
                for name, value in losses.items():
                    logs.setdefault(name, []).append(value.item())
                approx_kl_divs.append(losses["approx_kl"].item())
                if self.target_kl is not None and approx_kl_divs[-1] > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kl_divs[-1]:.2f}")
                    break
                self.policy.optimizer.zero_grad()
                loss = self.vf_coef * losses["value_loss"] if warming_up else losses["loss"]
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                if warming_up:
                    self.policy.optimizer.step()  # only the value head has gradients
                else:
                    self._scaled_step(actor_factor)
            self._n_updates += 1
            if not continue_training:
                break

        explained_var = explained_variance(self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten())
        for name in ("entropy_loss", "value_loss", "aux_loss", "clip_fraction", "cloning_loss", "oracle_agreement"):
            if name in logs:
                self.logger.record(f"train/{name}", float(np.mean(logs[name])))
        self.logger.record("train/policy_gradient_loss", float(np.mean(logs["policy_loss"])))
        self.logger.record("train/approx_kl", float(np.mean(approx_kl_divs)))
        self.logger.record("train/loss", logs["loss"][-1])
        self.logger.record("train/explained_variance", explained_var)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        if clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)
        if self.clones_oracle:
            self.logger.record("train/cloning_coef", self._cloning_weight())

    def learn(
        self: SelfDAVNavPPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "DAVNavPPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfDAVNavPPO:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
