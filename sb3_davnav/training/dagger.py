"""DAgger: cloning the shortest-path oracle in rounds, with validation episodes, the cpu
recipe's warm start.

* :func:`dagger_rounds` runs the rounds over a
  :class:`~sb3_davnav.algorithms.cloning.BehaviourCloning`: each round records decisions
  with the oracle's share falling from ``oracle_share`` in the first round to 0 in the last,
  the learner acting for the rest, and clones on everything recorded so far (Ross et al.
  2011). One round is plain behaviour cloning.
* :class:`ValidationCallback` lets the policy play validation episodes every few epochs
  and at the end of each round: the learning curve of this phase.
* :func:`clone_oracle` is the driver that ``sb3-davnav train`` (``TrainConfig.cloning``) and
  :class:`CloneOracleCallback` (rl-zoo, plain SB3 scripts) run: the settings of a recipe in,
  the summary that ``cloning.json`` keeps out.
"""

from __future__ import annotations

import os
import time
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Image

from sb3_davnav.algorithms.cloning import BehaviourCloning, CloningCallback
from sb3_davnav.envs.kinds import SOUNDS, Condition, EnvConfig, primary_metric
from sb3_davnav.evaluation.evaluate import ModelAgent, evaluate_in_process, fixed_episodes, summarize
from sb3_davnav.training.recipes import cloning_settings

if TYPE_CHECKING:
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.vec_env import VecEnv

__all__ = ["CloneOracleCallback", "ValidationCallback", "clone_oracle", "dagger_rounds", "dagger_share"]


class ValidationCallback(CloningCallback):
    """Deterministic validation episodes during cloning: ``episodes`` per sound split of the
    validation set, in ``eval_env``, every ``every`` epochs (0: never between) and after
    each round's last epoch.

    Figures go to the cloner's logger under ``cloning/<sounds>/success`` and ``spl``
    (``dspl`` on the dynamic task), with the top-down image ``cloning/heard/topdown``
    (``eval/`` tags are PPO's, in environment steps). :attr:`curve` keeps every evaluation
    (``epoch`` over the rounds, ``eval/<sounds>/<metric>``), :attr:`last` and
    :attr:`seconds` the round's last figures and its evaluation time.
    """

    def __init__(self, eval_env: EnvConfig, episodes: int, every: int = 0, verbose: int = 1) -> None:
        self.eval_env, self.episodes, self.every, self.verbose = eval_env, int(episodes), int(every), verbose
        self.primary = primary_metric(eval_env.task)
        self.curve: list[dict[str, float]] = []
        self.last: dict[str, float] = {}
        self.seconds = 0.0

    def on_learn_start(self, cloner: BehaviourCloning) -> None:
        self.last, self.seconds = {}, 0.0

    def on_epoch_end(self, cloner: BehaviourCloning, epoch: int, stats: dict[str, float]) -> bool:
        if (self.every and epoch % self.every == 0) or epoch == cloner.epochs:
            if self.verbose:  # the episodes take a while: say so before, not only after
                print(f"    validation: playing {self.episodes} episodes per sound split ({', '.join(SOUNDS)})...",
                      flush=True)
            clock = time.perf_counter()
            figures, frame = self.evaluate(cloner.model, render=cloner.logger is not None)
            self.seconds += time.perf_counter() - clock
            self.curve.append({"epoch": cloner.epochs_done, **figures})
            self.last.update(figures)
            if cloner.logger is not None:  # under cloning/, in cloning epochs
                for key, value in figures.items():
                    cloner.logger.record(key.replace("eval/", "cloning/", 1), value)
                if frame is not None:
                    cloner.logger.record(f"cloning/{SOUNDS[0]}/topdown", Image(frame, "HWC"),
                                         exclude=("stdout", "log", "json", "csv"))
        return True

    def evaluate(self, model: RecurrentPPO, render: bool = False) -> tuple[dict[str, float], np.ndarray | None]:
        """``eval/<sounds>/success`` and the primary metric per sound split, and (``render``)
        the final top-down frame of the first heard episode."""
        # Behind VecNormalize (rl-zoo's normalize) the model sees normalised observations.
        agent, figures, image = ModelAgent(model, obs_normalizer=model.get_vec_normalize_env()), {}, None
        for sounds in SOUNDS:
            config = self.eval_env.for_condition(Condition(sounds, "clean", "val"))
            records, frame = evaluate_in_process(agent, config, fixed_episodes(config, self.episodes),
                                                 render_first=render and sounds == SOUNDS[0])
            image = frame if frame is not None else image
            means = summarize(records)
            for key in ("success", self.primary):
                figures[f"eval/{sounds}/{key}"] = means[key]
        if self.verbose:
            shown = ", ".join(f"{k.split('/')[1]} SR {100 * v:.0f} %" for k, v in figures.items()
                              if k.endswith("/success"))
            print(f"    validation ({self.episodes} episodes per split): {shown}", flush=True)
        return figures, image


def dagger_share(oracle_share: float, index: int, rounds: int) -> float:
    """The oracle's share of round ``index`` (from 0) of ``rounds``: from ``oracle_share``
    in the first round linearly down to 0 in the last (one round: ``oracle_share``)."""
    return oracle_share * ((rounds - 1 - index) / (rounds - 1) if rounds > 1 else 1.0)


def _round_header(index: int, rounds: int, decisions: int, share: float) -> str:
    others = "the learner's" if index else "random moves"
    if share >= 1.0:
        whose = "all of them the oracle's"
    elif share <= 0.0:
        whose = f"all of them {others}"
    else:
        whose = f"{share:.0%} of them the oracle's, the rest {others}"
    return f"cloning the oracle, round {index + 1}/{rounds}: recording {decisions:,} decisions ({whose})"


def dagger_rounds(
    cloner: BehaviourCloning,
    decisions: int,
    rounds: int,
    oracle_share: float,
    validation: ValidationCallback | None = None,
    progress: bool = True,
    close_env: bool = False,
) -> list[dict[str, float]]:
    """DAgger's ``rounds`` rounds of ``decisions`` decisions each over ``cloner``, the
    oracle's share by :func:`dagger_share`, ``validation`` called after every epoch;
    ``close_env`` closes the envs once the last round is recorded. Returns each round's
    figures (with the round's last validation figures and its seconds)."""
    history = []
    for index in range(rounds):
        share = dagger_share(oracle_share, index, rounds)
        if progress:
            print(_round_header(index, rounds, decisions, share), flush=True)
        cloner.learn(decisions, callback=validation, oracle_share=share, close_env=close_env and index == rounds - 1)
        figures = dict(cloner.round)
        times = {"record_seconds": figures.pop("record_seconds"),
                 "eval_seconds": validation.seconds if validation is not None else 0.0,
                 "clone_seconds": figures.pop("clone_seconds")}
        last = validation.last if validation is not None else {}
        history.append({"round": index + 1, **figures, **last, **{k: round(v, 1) for k, v in times.items()}})
        if progress:
            spent = ", ".join(f"{k.split('_')[0]} {v:.0f} s" for k, v in times.items())
            print(f"  round {index + 1}: agreement with the oracle {figures['agreement']:.2f} ({spent})", flush=True)
    return history


def clone_oracle(
    model: RecurrentPPO,
    venv: VecEnv,
    settings: dict | None = None,
    eval_env: EnvConfig | None = None,
    eval_episodes: int = 10,
    seed: int = 0,
    logger: Any = None,
    progress: bool = True,
    close_env: bool = False,
) -> dict:
    """Clone the shortest-path oracle of ``venv``'s envs (made with ``oracle_actions=True``)
    into ``model``'s policy in DAgger rounds (:func:`dagger_rounds`): ``decisions / rounds``
    decisions a round, ``epochs`` epochs of cloning after each.

    :param settings: keys of :data:`sb3_davnav.training.recipes.CLONING_DEFAULTS` over those defaults.
    :param eval_env: when given (with ``eval_episodes`` > 0), the policy plays that many
        deterministic episodes per sound split of the validation set, in this env, every
        ``eval_every`` epochs and at the end of each round (:class:`ValidationCallback`).
    :param logger: an SB3 logger, x axis the cloning epoch counted over the rounds
        (:class:`~sb3_davnav.algorithms.cloning.BehaviourCloning` and
        :class:`ValidationCallback` say what they log).
    :param close_env: close ``venv`` once the last round is recorded (when no PPO follows:
        its worker processes hold gigabytes of audio caches while the policy learns).
    :return: the settings and figures of the rounds (``rounds_done``), for ``cloning.json``.
    """
    settings = cloning_settings(dict(settings or {}))
    rounds = settings["rounds"]
    per_round = -(-settings["decisions"] // rounds)
    started = time.perf_counter()
    cloner = BehaviourCloning(
        model, venv, epochs=settings["epochs"], learning_rate=settings["learning_rate"],
        sequence_length=settings["sequence_length"], sequences_per_batch=settings["sequences_per_batch"],
        stop_weight=settings["stop_weight"], learner_horizon=settings["learner_horizon"], seed=seed,
        # Every round records into one buffer, so the aggregated data set is never copied.
        buffer_size=rounds * (per_round + venv.num_envs - 1), logger=logger, verbose=int(progress),
    )
    validation = None
    if eval_env is not None and eval_episodes > 0:
        validation = ValidationCallback(eval_env, eval_episodes, settings["eval_every"], verbose=int(progress))
    history = dagger_rounds(cloner, per_round, rounds, settings["oracle_share"], validation, progress, close_env)
    demos = cloner.demonstrations
    assert demos is not None
    summary = {
        **settings,
        "episodes": len(demos.episodes),
        "stop_share": demos.stop_share,
        "record_seconds": round(demos.seconds, 1),
        "loss": history[-1]["loss"],
        "agreement": history[-1]["agreement"],
        "rounds_done": history,
        "validation_curve": validation.curve if validation is not None else [],
        "seconds": round(time.perf_counter() - started, 1),
    }
    if progress:
        print(f"cloning the oracle done in {summary['seconds'] / 60:.1f} min", flush=True)
    return summary


class CloneOracleCallback(BaseCallback):
    """Runs :func:`~sb3_davnav.training.dagger.clone_oracle` once, when training starts
    from step 0, then lets the algorithm (PPO) go on from the policy it gave: the cpu
    recipe's warm start where the run is not ``sb3-davnav train``'s own, e.g. under rl-zoo::

        callback:
          - sb3_davnav.training.dagger.CloneOracleCallback:
              decisions: 20000
              epochs: 12

    The training envs must be made with ``oracle_actions=True``. The keyword arguments are
    those of :data:`sb3_davnav.training.recipes.CLONING_DEFAULTS`, plus ``eval_episodes`` (validation
    episodes per sound split after each round, in an env like the training env's; 0: none).
    Its figures are logged under ``cloning/``, in cloning epochs, to event files of their own
    (the ``cloning`` folder in PPO's TensorBoard folder, beside PPO's, which count environment
    steps), and kept in :attr:`summary`.
    """

    def __init__(self, eval_episodes: int = 10, verbose: int = 1, **settings: Any) -> None:
        super().__init__(verbose)
        self.settings = cloning_settings(settings)
        self.eval_episodes = int(eval_episodes)
        self.summary: dict | None = None

    def _on_training_start(self) -> None:
        if self.summary is not None or self.model.num_timesteps > 0:
            return
        eval_env = None
        if self.eval_episodes > 0:
            spec = self.training_env.get_attr("spec", [0])[0]
            eval_env = EnvConfig.from_spec(spec) if spec is not None else None
        # cloning/ counts cloning epochs: its own event files (<PPO's folder>/cloning), not PPO's, which count steps.
        from stable_baselines3.common.logger import TensorBoardOutputFormat, configure

        folder, logger = self.logger.get_dir(), None
        if folder and any(isinstance(f, TensorBoardOutputFormat) for f in self.logger.output_formats):
            logger = configure(os.path.join(folder, "cloning"), ["tensorboard"])
        try:
            self.summary = clone_oracle(
                cast("RecurrentPPO", self.model), self.training_env, self.settings, eval_env, self.eval_episodes,
                seed=int(self.model.seed or 0), logger=logger, progress=self.verbose > 0,
            )
        finally:
            if logger is not None:
                logger.close()
        # The recording stepped the envs: PPO starts from fresh episodes.
        self.model._last_obs = self.training_env.reset()  # type: ignore[assignment]
        self.model._last_episode_starts = np.ones((self.training_env.num_envs,), dtype=bool)

    def _on_step(self) -> bool:
        return True
