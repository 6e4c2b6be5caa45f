"""Behaviour cloning from the shortest-path oracle: a warm start for a recurrent policy.

An agent that starts from random weights has to walk a long way by ear before it first
stands on the source and says STOP, so PPO alone sees almost no successes in the few tens of
thousands of decisions a CPU affords (``docs/learning.md``; the probes: ``docs/probes.jsonl``).
The oracle of the training envs knows the way; cloning it gives the policy a first idea of
both skills - walking toward the louder side and stopping where the sound is loudest - in a
few minutes, and PPO refines it.

* :func:`collect_demonstrations` steps a VecEnv whose envs put the oracle's action in
  ``info["oracle_action"]`` (made with ``oracle_actions=True``). Each decision takes the
  oracle's action with probability ``oracle_share``, else the learner's own (or, before
  there is one, a random open waypoint other than STOP), so the data also holds states off
  the oracle's path and the way back from them (DAgger, Ross et al. 2011: a clone must learn
  to recover from its own mistakes). Every observation is recorded with the oracle's action
  for it, episode by episode; rounds of it are aggregated with :meth:`Demonstrations.extend`.
* :func:`behaviour_clone` trains the policy's cross-entropy toward the oracle on those
  episodes, cut into sequences that start from a zero recurrent state, as PPO's recurrent
  minibatches do; padded rows never reach the encoders.
* :class:`BehaviourCloning` is the two as an algorithm in SB3's shape:
  ``BehaviourCloning(model, env, ...).learn(total_decisions, callback=...)`` records and
  clones, logs per epoch, and calls a :class:`CloningCallback` after every epoch (the
  validation episodes of :mod:`sb3_davnav.training.dagger` are one). Calling ``learn`` again
  records more with the learner acting and clones on all of it: DAgger's rounds
  (:func:`sb3_davnav.training.dagger.dagger_rounds`).

Nothing here changes what is evaluated: the oracle is a training signal only, and the
cloned policy acts on its own observations.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
import torch as th
from sb3_contrib import RecurrentPPO
from sb3_contrib.common.recurrent.type_aliases import RNNStates
from stable_baselines3.common.vec_env import VecEnv

from sb3_davnav.common.threads import learner_threads
from sb3_davnav.common.validation import check_int, check_number
from sb3_davnav.envs.oracle import ORACLE_KEY

__all__ = [
    "BehaviourCloning",
    "CloningCallback",
    "Demonstrations",
    "behaviour_clone",
    "collect_demonstrations",
    "observation_buffer",
]
_MASK_KEY = "action_mask"


@dataclass
class Demonstrations:
    """Observations (float16 to halve the memory, one array per key) and the oracle's action
    for each, with the episodes as index ranges into them."""

    observations: dict[str, np.ndarray]
    oracle_actions: np.ndarray
    episodes: list[np.ndarray] = field(default_factory=list)
    stop_action: int = 0
    seconds: float = 0.0
    success_rate: float = float("nan")  # of the episodes the behaviour finished
    # The share of the decisions that lie in finished episodes the behaviour failed (500-step
    # walks, STOP off the source), and how many episodes were handed to the oracle at the
    # learner's horizon (collect_demonstrations' learner_horizon), of the last round.
    failure_share: float = 0.0
    handed_over: int = 0

    def extend(self, other: Demonstrations, observations: dict[str, np.ndarray] | None = None) -> Demonstrations:
        """These demonstrations and ``other``'s, in one (DAgger's aggregated data set).

        :param observations: arrays that already hold these observations followed by
            ``other``'s (both recorded into one buffer, :func:`observation_buffer`), used as
            they are; None: the observations are concatenated (a copy of both).
        """
        offset = len(self)
        if observations is None:
            observations = {k: np.concatenate([v, other.observations[k]]) for k, v in self.observations.items()}
        elif any(len(observations[k]) != offset + len(other) for k in self.observations):
            raise ValueError(f"extend: the observations given hold {len(next(iter(observations.values())))} rows, "
                             f"not these {offset} and the other's {len(other)}")
        return Demonstrations(
            observations=observations,
            oracle_actions=np.concatenate([self.oracle_actions, other.oracle_actions]),
            episodes=[*self.episodes, *(ep + offset for ep in other.episodes)],
            stop_action=self.stop_action,
            seconds=self.seconds + other.seconds,
            success_rate=other.success_rate,
            failure_share=other.failure_share,
            handed_over=other.handed_over,
        )

    def __len__(self) -> int:
        return len(self.oracle_actions)

    @property
    def stop_share(self) -> float:
        """The share of decisions where the oracle says STOP."""
        return float(np.mean(self.oracle_actions == self.stop_action)) if len(self) else 0.0


def _room(venv: VecEnv, decisions: int) -> int:
    """The rows a recording of ``decisions`` decisions may fill: its last step records every env."""
    return decisions + venv.num_envs - 1


def observation_buffer(venv: VecEnv, decisions: int, rounds: int = 1) -> dict[str, np.ndarray]:
    """Uninitialised float16 arrays for the observations of ``rounds`` recordings of
    ``decisions`` decisions each of ``venv`` (with the few rows a last step of all its envs
    may add to each): what :func:`collect_demonstrations` records into, round after round,
    so that DAgger's data set grows in place instead of being copied at each round (80k
    decisions of the small DAV-Nav are 5.4 GB). The memory is taken as rows are written."""
    rows = check_int("rounds", rounds, 1) * _room(venv, check_int("decisions", decisions, 1))
    return _observation_arrays(venv, rows)


def _observation_arrays(venv: VecEnv, rows: int) -> dict[str, np.ndarray]:
    spaces = venv.observation_space.spaces  # type: ignore[attr-defined]
    return {key: np.empty((rows, *space.shape), dtype=np.float16) for key, space in spaces.items()}


def _oracle_actions(venv: VecEnv, infos: list[dict], dones: np.ndarray | None) -> np.ndarray:
    out = np.empty(venv.num_envs, dtype=np.int64)
    # A VecEnvWrapper (VecNormalize) keeps reset_infos of its own that stay empty: read the
    # innermost VecEnv's.
    reset_infos = venv.unwrapped.reset_infos
    for i in range(venv.num_envs):
        info = reset_infos[i] if dones is not None and dones[i] else infos[i]
        if ORACLE_KEY not in info:
            raise ValueError(
                f"the training envs give no info[{ORACLE_KEY!r}]: make them with oracle_actions=True "
                "(sb3_davnav.envs.oracle.OracleActionInfo)"
            )
        out[i] = int(info[ORACLE_KEY])
    return out


def collect_demonstrations(
    venv: VecEnv,
    decisions: int,
    oracle_share: float = 0.5,
    seed: int = 0,
    stop_action: int | None = None,
    learner: Any = None,
    learner_horizon: int = 0,
    out: dict[str, np.ndarray] | None = None,
) -> Demonstrations:
    """Step ``venv`` for ``decisions`` decisions in all (over its envs), acting with the
    oracle's action with probability ``oracle_share`` and otherwise with ``learner``'s
    (sampled, its recurrent state carried) or, without a learner, a random open action other
    than STOP; record every observation and the oracle's action for it.

    :param venv: envs made with ``oracle_actions=True`` (Discrete actions; an
        ``action_mask`` observation, when there is one, decides which actions are open).
    :param decisions: observations to record, in all.
    :param oracle_share: probability of acting as the oracle (1: pure behaviour cloning data).
    :param seed: seed of the behaviour's own draws.
    :param stop_action: the STOP action (default: the centre waypoint with a mask, else 0).
    :param learner: a recurrent SB3 model whose sampled actions fill in for the oracle's
        (DAgger's rounds after the first); None for random moves.
    :param learner_horizon: with a learner, the most decisions of an episode that are not
        the oracle's: from then on the oracle acts until the episode ends, so a learner that
        is lost does not fill the round with a 500-step failure of near-identical states,
        while its states up to there keep the oracle's labels (0: no horizon).
    :param out: float16 arrays to record the observations into, from their first row (e.g.
        views into :func:`observation_buffer`), with room for ``decisions + num_envs - 1``
        rows; the result's observations are views of them. None: arrays of its own.
    """
    decisions = check_int("decisions", decisions, 1)
    oracle_share = check_number("oracle_share", oracle_share, 0.0, 1.0)
    learner_horizon = check_int("learner_horizon", learner_horizon, 0)
    n_actions = int(venv.action_space.n)  # type: ignore[attr-defined]
    stop_action = _stop_action(venv, n_actions) if stop_action is None else stop_action
    rng, started = np.random.default_rng(seed), time.perf_counter()
    obs = cast(dict[str, np.ndarray], venv.reset())  # a Dict observation space
    oracle_actions = _oracle_actions(venv, list(venv.unwrapped.reset_infos), np.ones(venv.num_envs, dtype=bool))
    out = _check_out(venv, decisions, obs, out)
    labels: list[int] = []
    current: list[list[int]] = [[] for _ in range(venv.num_envs)]
    episodes: list[np.ndarray] = []
    successes: list[float] = []
    handed_over = 0
    handed = np.zeros(venv.num_envs, dtype=bool)  # this episode's rest is the oracle's
    state, starts = None, np.ones(venv.num_envs, dtype=bool)
    while len(labels) < decisions:
        proposed = None
        if learner is not None:  # every env steps the learner's state, whoever acts
            proposed, state = learner.predict(obs, state=state, episode_start=starts, deterministic=False)
        actions, first = np.empty(venv.num_envs, dtype=np.int64), len(labels)  # env i's observation: row first + i
        for key, value in obs.items():
            out[key][first : first + venv.num_envs] = value
        for i in range(venv.num_envs):
            current[i].append(first + i)
            labels.append(int(oracle_actions[i]))
            if learner is not None and learner_horizon and not handed[i] and len(current[i]) > learner_horizon:
                handed[i], handed_over = True, handed_over + 1
            actions[i] = _behaviour_action(obs, i, oracle_actions[i], proposed, bool(handed[i]), oracle_share,
                                           n_actions, stop_action, rng)
        step_obs, _rewards, dones, infos = venv.step(actions)
        obs, starts = cast(dict[str, np.ndarray], step_obs), np.asarray(dones, dtype=bool)
        oracle_actions = _oracle_actions(venv, infos, dones)
        for i in map(int, np.flatnonzero(dones)):
            episodes.append(np.asarray(current[i], dtype=np.int64))
            successes.append(float(bool(infos[i].get("is_success", False))))
            current[i], handed[i] = [], False
    failed_decisions = sum(len(e) for e, success in zip(episodes, successes) if not success)  # finished ones
    episodes += [np.asarray(c, dtype=np.int64) for c in current if c]
    return Demonstrations(
        observations={key: out[key][: len(labels)] for key in obs},
        oracle_actions=np.asarray(labels, dtype=np.int64),
        episodes=episodes,
        stop_action=stop_action,
        seconds=time.perf_counter() - started,
        success_rate=float(np.mean(successes)) if successes else float("nan"),
        failure_share=failed_decisions / len(labels),
        handed_over=handed_over,
    )


def _stop_action(venv: VecEnv, n_actions: int) -> int:
    """The STOP action: the centre waypoint where an action mask is observed, else 0."""
    return n_actions // 2 if _MASK_KEY in getattr(venv.observation_space, "spaces", {}) else 0


def _behaviour_action(
    obs: dict[str, np.ndarray], i: int, oracle_action: int, proposed: np.ndarray | None, handed: bool,
    oracle_share: float, n_actions: int, stop_action: int, rng: np.random.Generator,
) -> int:
    """Env ``i``'s action while recording: the oracle's with probability ``oracle_share`` (or
    once the episode is handed to it), else the learner's ``proposed`` one, else a random open
    action other than STOP. The share is drawn for every env and decision, so the draws stay in
    step whoever acts."""
    if rng.random() < oracle_share or handed:
        return int(oracle_action)
    if proposed is not None:
        return int(proposed[i])
    return _random_open_action(obs, i, n_actions, stop_action, rng)


def _check_out(
    venv: VecEnv, decisions: int, obs: dict[str, np.ndarray], out: dict[str, np.ndarray] | None
) -> dict[str, np.ndarray]:
    """``out``, checked to hold a recording of ``decisions`` decisions of ``obs``'s keys (a
    buffer of its own when None)."""
    room = _room(venv, decisions)
    if out is None:
        return observation_buffer(venv, decisions)
    for key, value in obs.items():
        array = out.get(key)
        if array is None or array.dtype != np.float16 or array.shape[1:] != np.shape(value)[1:] or len(array) < room:
            raise ValueError(f"out[{key!r}] must be a float16 array of {room} rows of shape {np.shape(value)[1:]}, "
                             f"got {None if array is None else (array.dtype, array.shape)}")
    return out


def _random_open_action(
    obs: dict[str, np.ndarray], i: int, n_actions: int, stop_action: int, rng: np.random.Generator
) -> int:
    """A uniform draw among env ``i``'s open actions other than STOP (STOP if none is open)."""
    mask = obs[_MASK_KEY][i] > 0.5 if _MASK_KEY in obs else np.ones(n_actions, dtype=bool)
    mask[stop_action] = False
    choices = np.flatnonzero(mask)
    return int(rng.choice(choices)) if len(choices) else stop_action


def _chunks(episodes: list[np.ndarray], length: int) -> list[np.ndarray]:
    return [ep[i : i + length] for ep in episodes for i in range(0, len(ep), length)]


def behaviour_clone(
    model: RecurrentPPO,
    demos: Demonstrations,
    epochs: int = 10,
    sequences_per_batch: int = 16,
    sequence_length: int = 64,
    learning_rate: float = 1e-3,
    max_grad_norm: float = 1.0,
    seed: int = 0,
    logger: Any = None,
    progress: bool = False,
    on_epoch: Callable[[int, dict[str, float]], bool | None] | None = None,
    stop_weight: float = 1.0,
) -> dict[str, float]:
    """Train ``model.policy`` (a :class:`~sb3_davnav.policies.GRUPolicy`) toward the oracle's
    actions of ``demos``: cross-entropy on sequences of at most ``sequence_length``
    decisions (each from a zero recurrent state), ``sequences_per_batch`` per gradient step,
    Adam at ``learning_rate`` (the policy's own optimizer, its rate restored afterwards).

    Logs ``cloning/loss`` and ``cloning/agreement`` (the share of decisions where the
    policy's most likely action is the oracle's) per epoch to ``logger`` when given, calls
    ``on_epoch(epoch, stats)`` after each epoch (``epoch`` from 1; the policy in evaluation
    mode meanwhile; returning False ends the cloning there), and returns the last epoch's
    values with ``seconds`` (the time spent learning, without ``on_epoch``'s).
    ``stop_weight`` weighs the decisions whose label is STOP in the cross-entropy (1: every
    decision alike), for a policy that stands on the source without calling STOP: STOP is
    about 5 % of the oracle's labels.
    """
    epochs = check_int("epochs", epochs, 1)
    sequences_per_batch = check_int("sequences_per_batch", sequences_per_batch, 1)
    sequence_length = check_int("sequence_length", sequence_length, 1)
    learning_rate = check_number("learning_rate", learning_rate, 0.0, low_open=True)
    stop_weight = check_number("stop_weight", stop_weight, 0.0, low_open=True)
    policy = model.policy
    policy.set_training_mode(True)
    optimizer = policy.optimizer
    saved_rates = [group["lr"] for group in optimizer.param_groups]
    for group in optimizer.param_groups:
        group["lr"] = learning_rate
    rng = np.random.default_rng(seed)
    core: Any = policy.lstm_actor  # the GRU (RecurrentPPO's name for the recurrent core)
    hidden_shape = (core.num_layers, core.hidden_size)
    device = policy.device
    chunks = _chunks(demos.episodes, sequence_length)
    elsewhere = 0.0  # seconds spent in on_epoch
    started = time.perf_counter()
    stats: dict[str, float] = {}
    try:
        for epoch in range(epochs):
            order = rng.permutation(len(chunks))
            losses, agreements, weights = [], [], []
            for start in range(0, len(order), sequences_per_batch):
                batch = [chunks[k] for k in order[start : start + sequences_per_batch]]
                loss, agreement, rows = _clone_step(policy, demos, batch, hidden_shape, device, stop_weight)
                optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(policy.parameters(), max_grad_norm)
                optimizer.step()
                losses.append(loss.item())
                agreements.append(agreement)
                weights.append(rows)
            stats = _epoch_stats(losses, agreements, weights, epoch, epochs, logger, progress)
            if on_epoch is not None:
                clock = time.perf_counter()
                policy.set_training_mode(False)
                go_on = on_epoch(epoch + 1, dict(stats))
                policy.set_training_mode(True)
                elsewhere += time.perf_counter() - clock
                if go_on is False:
                    break
    finally:
        for group, rate in zip(optimizer.param_groups, saved_rates):
            group["lr"] = rate
        policy.set_training_mode(False)
    stats["seconds"] = time.perf_counter() - started - elsewhere
    return stats


def _epoch_stats(
    losses: list[float], agreements: list[float], weights: list[int], epoch: int, epochs: int, logger: Any,
    progress: bool,
) -> dict[str, float]:
    """An epoch's loss and agreement (means over its batches, weighted by their rows),
    logged at step ``epoch`` and printed as asked."""
    stats = {
        "loss": float(np.average(losses, weights=weights)),
        "agreement": float(np.average(agreements, weights=weights)),
    }
    if logger is not None:
        logger.record("cloning/loss", stats["loss"])
        logger.record("cloning/agreement", stats["agreement"])
        logger.dump(epoch)
    if progress:
        print(f"behaviour cloning epoch {epoch + 1}/{epochs}: loss {stats['loss']:.3f}, "
              f"agreement with the oracle {stats['agreement']:.3f}", flush=True)
    return stats


def _clone_step(
    policy: Any, demos: Demonstrations, batch: list[np.ndarray], hidden_shape: tuple[int, int], device: th.device,
    stop_weight: float = 1.0,
) -> tuple[th.Tensor, float, int]:
    n_seq = len(batch)
    length = max(len(c) for c in batch)
    valid = np.zeros((n_seq, length), dtype=bool)
    starts = np.zeros((n_seq, length), dtype=np.float32)
    actions = np.zeros((n_seq, length), dtype=np.int64)
    for j, chunk in enumerate(batch):
        valid[j, : len(chunk)] = True
        starts[j, 0] = 1.0
        actions[j, : len(chunk)] = demos.oracle_actions[chunk]
    rows = np.concatenate(batch)
    obs = {key: th.as_tensor(arr[rows], dtype=th.float32, device=device) for key, arr in demos.observations.items()}
    zeros = th.zeros((hidden_shape[0], n_seq, hidden_shape[1]), device=device)
    states = RNNStates((zeros, zeros), (zeros, zeros))
    valid_rows = th.as_tensor(valid.reshape(-1), device=device)
    _values, distribution, _features = policy.evaluate_distribution_and_features(
        obs, states, th.as_tensor(starts.reshape(-1), device=device), valid_rows
    )
    target = th.as_tensor(actions.reshape(-1), device=device)
    # A label the mask closed (the oracle's own actions never are) would give -1e8: clamp it.
    log_prob = distribution.log_prob(target).clamp(min=-20.0)
    if stop_weight == 1.0:
        loss = -log_prob[valid_rows].mean()
    else:  # a weighted mean: the STOP labels count stop_weight times
        weight = th.where(target == demos.stop_action, stop_weight, 1.0)[valid_rows]
        loss = -(log_prob[valid_rows] * weight).sum() / weight.sum()
    with th.no_grad():
        chosen = distribution.distribution.probs.argmax(dim=-1)
        agreement = float((chosen == target)[valid_rows].float().mean())
    return loss, agreement, int(valid_rows.sum())


def demonstrations_memory(decisions: int, observation_space: Any) -> int:
    """Bytes that ``decisions`` recorded observations take (float16)."""
    per = sum(2 * math.prod(space.shape) for space in observation_space.spaces.values())
    return int(decisions) * per


class CloningCallback:
    """What :meth:`BehaviourCloning.learn` calls as it goes: SB3's callback idea at the scale
    of cloning epochs. Override what you need; :meth:`on_epoch_end` returning False ends the
    cloning of that ``learn`` call after the epoch (as ``_on_step`` does in SB3)."""

    def on_learn_start(self, cloner: BehaviourCloning) -> None:
        """After the recording of a ``learn`` call, before its first epoch."""

    def on_epoch_end(self, cloner: BehaviourCloning, epoch: int, stats: dict[str, float]) -> bool:
        """After each epoch (``epoch`` from 1 within the ``learn`` call; ``cloner.epochs_done``
        counts them over all calls) with its ``loss`` and ``agreement``: the policy in
        evaluation mode, torch on the threads of the caller of ``learn``. What it records to
        ``cloner.logger`` is dumped with the epoch's figures."""
        return True

    def on_learn_end(self, cloner: BehaviourCloning) -> None:
        """After the last epoch of a ``learn`` call (``cloner.round`` holds its figures)."""


class BehaviourCloning:
    """Behaviour cloning of the shortest-path oracle, shaped like an SB3 algorithm:
    ``learn(total_decisions, callback)`` records decisions in ``env``
    (:func:`collect_demonstrations`), adds them to the data set and clones the oracle into
    ``model``'s policy on all of it for ``epochs`` epochs (:func:`behaviour_clone`).

    The behaviour acts as the oracle with probability ``oracle_share`` and otherwise, in the
    first ``learn`` call, with random open moves other than STOP, in later calls with the
    policy being learned: calling ``learn`` again with a falling share is DAgger
    (:func:`sb3_davnav.training.dagger.dagger_rounds`). Call ``k`` (from 0) draws from
    ``seed + k``, for the recording and the cloning alike.

    While the policy learns torch runs on every core (the env workers wait meanwhile), the
    callbacks on the caller's threads.

    :param model: a recurrent SB3 model with a :class:`~sb3_davnav.policies.GRUPolicy`
        (``DAVNavPPO``); its policy learns, with its own optimizer.
    :param env: its training envs, made with ``oracle_actions=True``.
    :param epochs: cloning epochs per ``learn`` call.
    :param oracle_share: the oracle's share of the decisions (``learn`` may give another).
    :param learning_rate: Adam's rate while cloning (the optimizer's own is restored after).
    :param sequence_length: decisions per sequence (each from a zero recurrent state).
    :param sequences_per_batch: sequences per gradient step.
    :param stop_weight: the weight of the STOP labels in the cross-entropy (1: as any other).
    :param learner_horizon: in calls after the first, the most decisions of an episode the
        learner acts before the oracle takes over (0: no horizon).
    :param seed: the seed of the first call's draws.
    :param buffer_size: rows to hold every observation ``learn`` will record, in all calls
        (``decisions + env.num_envs - 1`` per call): the data set grows in place. None:
        each call's recording is concatenated to the data set (a copy).
    :param logger: an SB3 logger; x axis the cloning epoch (:attr:`epochs_done`): per epoch
        ``cloning/loss`` and ``cloning/agreement``, after each call's last epoch
        ``cloning/decisions``, ``cloning/oracle_share`` and ``cloning/behaviour_success``.
    :param verbose: 1 for a line per epoch.
    """

    def __init__(
        self,
        model: RecurrentPPO,
        env: VecEnv,
        epochs: int = 12,
        oracle_share: float = 0.5,
        learning_rate: float = 1e-3,
        sequence_length: int = 64,
        sequences_per_batch: int = 16,
        stop_weight: float = 1.0,
        learner_horizon: int = 0,
        seed: int = 0,
        buffer_size: int | None = None,
        logger: Any = None,
        verbose: int = 0,
    ) -> None:
        self.model, self.env = model, env
        self.epochs = check_int("epochs", epochs, 1)
        self.oracle_share = check_number("oracle_share", oracle_share, 0.0, 1.0)
        self.learning_rate = check_number("learning_rate", learning_rate, 0.0, low_open=True)
        self.sequence_length = check_int("sequence_length", sequence_length, 1)
        self.sequences_per_batch = check_int("sequences_per_batch", sequences_per_batch, 1)
        self.stop_weight = check_number("stop_weight", stop_weight, 0.0, low_open=True)
        self.learner_horizon = check_int("learner_horizon", learner_horizon, 0)
        self.seed = check_int("seed", seed, 0)
        self.logger, self.verbose = logger, verbose
        self._buffer = None
        if buffer_size is not None:
            self._buffer = _observation_arrays(env, check_int("buffer_size", buffer_size, 1))
        self.demonstrations: Demonstrations | None = None  # the data set, all calls aggregated
        self.rounds_done = 0  # learn calls finished
        self.epochs_done = 0  # cloning epochs over all calls: the logger's x axis
        self.round: dict[str, float] = {}  # the figures of the last learn call

    def learn(
        self, total_decisions: int, callback: CloningCallback | None = None, oracle_share: float | None = None,
        close_env: bool = False,
    ) -> BehaviourCloning:
        """Record ``total_decisions`` decisions, add them to the data set and clone on all of
        it for ``epochs`` epochs, calling ``callback`` after each; ``close_env`` closes the env
        once recorded (nothing else steps it: its workers' memory is freed meanwhile)."""
        share = self.oracle_share if oracle_share is None else check_number("oracle_share", oracle_share, 0.0, 1.0)
        callback = callback or CloningCallback()
        part = self._record(total_decisions, share)
        if close_env:
            self.env.close()
        callback.on_learn_start(self)
        threads = th.get_num_threads()
        learning_threads = learner_threads(threads)  # every core, or the --threads asked for

        def on_epoch(epoch: int, stats: dict[str, float]) -> bool:
            th.set_num_threads(threads)
            try:
                return self._on_epoch(callback, epoch, stats, last=(part, share))
            finally:
                th.set_num_threads(learning_threads)

        assert self.demonstrations is not None
        th.set_num_threads(learning_threads)
        try:
            stats = behaviour_clone(
                self.model, self.demonstrations, epochs=self.epochs, sequences_per_batch=self.sequences_per_batch,
                sequence_length=self.sequence_length, learning_rate=self.learning_rate,
                seed=self.seed + self.rounds_done, on_epoch=on_epoch, stop_weight=self.stop_weight,
            )
        finally:
            th.set_num_threads(threads)
        self.rounds_done += 1
        self.round = {
            "decisions": len(self.demonstrations), "oracle_share": share, "behaviour_success": part.success_rate,
            "failure_share": round(part.failure_share, 4), "handed_over": part.handed_over,
            "loss": stats["loss"], "agreement": stats["agreement"],
            "record_seconds": part.seconds, "clone_seconds": stats["seconds"],
        }
        callback.on_learn_end(self)
        return self

    def _record(self, decisions: int, share: float) -> Demonstrations:
        """One recording, added to the data set (in the buffer when there is one)."""
        filled = 0 if self.demonstrations is None else len(self.demonstrations)
        out = None
        if self._buffer is not None:
            room = filled + _room(self.env, decisions)
            if room > len(next(iter(self._buffer.values()))):
                raise ValueError(f"learn({decisions}): the buffer_size leaves no room for {decisions} more decisions "
                                 f"after {filled} (it needs {room} rows)")
            out = {key: rows[filled:] for key, rows in self._buffer.items()}
        part = collect_demonstrations(
            self.env, decisions, share, seed=self.seed + self.rounds_done,
            learner=self.model if self.rounds_done > 0 else None, learner_horizon=self.learner_horizon, out=out,
        )
        if self.demonstrations is None:
            self.demonstrations = part
        else:
            rows = None if self._buffer is None else {k: v[: filled + len(part)] for k, v in self._buffer.items()}
            self.demonstrations = self.demonstrations.extend(part, observations=rows)
        return part

    def _on_epoch(
        self, callback: CloningCallback, epoch: int, stats: dict[str, float], last: tuple[Demonstrations, float]
    ) -> bool:
        self.epochs_done += 1
        if self.verbose:
            print(f"  cloning epoch {epoch}/{self.epochs}: agreement with the oracle {stats['agreement']:.2f}, "
                  f"loss {stats['loss']:.3f}", flush=True)
        go_on = callback.on_epoch_end(self, epoch, stats) is not False
        if self.logger is not None:
            self.logger.record("cloning/loss", stats["loss"])
            self.logger.record("cloning/agreement", stats["agreement"])
            if epoch == self.epochs or not go_on:  # the call's last epoch
                assert self.demonstrations is not None
                self.logger.record("cloning/decisions", len(self.demonstrations))
                self.logger.record("cloning/oracle_share", last[1])
                self.logger.record("cloning/behaviour_success", last[0].success_rate)
            self.logger.dump(self.epochs_done)
        return go_on
