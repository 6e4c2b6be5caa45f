"""Cloning the shortest-path oracle: the cpu recipe's warm start.

:func:`clone_oracle` records decisions in a run's own training envs (made with
``oracle_actions=True``, so ``info["oracle_action"]`` holds the oracle's action), clones the
oracle's actions into the policy (:mod:`sb3_davnav.algorithms.cloning`) and, every few
epochs, lets the policy play validation episodes: the learning curve of this phase, in
TensorBoard and in the summary it returns. It sits beside the callbacks (it evaluates, as
they do) and is run by ``sb3-davnav train`` (``TrainConfig.cloning``) and by
:class:`sb3_davnav.training.dagger.CloneOracleCallback` (rl-zoo, plain SB3 scripts).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Image

from sb3_davnav.common.threads import learner_threads
from sb3_davnav.envs.kinds import SOUNDS, Condition, EnvConfig, primary_metric
from sb3_davnav.evaluation.evaluate import ModelAgent, evaluate_in_process, fixed_episodes, summarize
from sb3_davnav.training.recipes import cloning_settings

if TYPE_CHECKING:
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.vec_env import VecEnv

__all__ = ["CloneOracleCallback", "clone_oracle"]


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
    into ``model``'s policy, in DAgger rounds: each round records ``decisions / rounds``
    decisions, the oracle acting with a share that falls from ``oracle_share`` in the first
    round to 0 in the last and the learner (in the first round: random open moves other than
    STOP) the rest, adds them to the data set and clones the oracle on all of it for
    ``epochs`` epochs (:mod:`sb3_davnav.algorithms.cloning`). One round (the default) is
    plain behaviour cloning.

    :param settings: keys of :data:`sb3_davnav.training.recipes.CLONING_DEFAULTS` over those defaults.
    :param eval_env: when given (with ``eval_episodes`` > 0), the policy plays that many
        deterministic episodes per sound split of the validation set, in this env, every
        ``eval_every`` epochs and at the end of each round: the learning curve.
    :param logger: an SB3 logger. Its x axis is the cloning epoch (counted over the rounds):
        per epoch ``cloning/loss`` and ``cloning/agreement`` (the share of decisions where
        the policy's most likely action is the oracle's); per evaluation
        ``cloning/<sounds>/success`` and ``spl`` (``dspl`` on the dynamic task) and the
        top-down image ``cloning/heard/topdown`` (``eval/`` tags are PPO's, in environment
        steps: one step unit per tag); per round
        ``cloning/decisions``, ``cloning/oracle_share`` and ``cloning/behaviour_success``
        (the success of the recorded behaviour).
    :param close_env: close ``venv`` once the last round is recorded (when no PPO follows:
        its worker processes hold gigabytes of audio caches while the policy learns).
    :return: the settings and figures of the rounds (``rounds_done``), for ``cloning.json``.
    """
    import torch as th

    from sb3_davnav.algorithms.cloning import behaviour_clone, collect_demonstrations, observation_buffer

    settings = cloning_settings(dict(settings or {}))
    rounds, epochs, every = settings["rounds"], settings["epochs"], settings["eval_every"]
    per_round = -(-settings["decisions"] // rounds)
    primary = primary_metric(eval_env.task) if eval_env is not None else "spl"
    evaluating = eval_env is not None and eval_episodes > 0
    started = time.perf_counter()
    demos, history, curve = None, [], []
    # Every round records into one buffer, so the aggregated data set is never copied.
    buffer = observation_buffer(venv, per_round, rounds)
    threads = th.get_num_threads()

    def evaluate(epoch: int) -> dict[str, float]:
        assert eval_env is not None
        # Behind VecNormalize (rl-zoo's normalize) the model sees normalised observations.
        agent, figures = ModelAgent(model, obs_normalizer=model.get_vec_normalize_env()), {}
        for sounds in SOUNDS:
            config = eval_env.for_condition(Condition(sounds, "clean", "val"))
            render = logger is not None and sounds == SOUNDS[0]  # the top-down image, as train's evaluations
            records, frame = evaluate_in_process(agent, config, fixed_episodes(config, eval_episodes),
                                                 render_first=render)
            if frame is not None:
                now["frame"] = frame
            means = summarize(records)
            for key in ("success", primary):
                figures[f"eval/{sounds}/{key}"] = means[key]
        curve.append({"epoch": epoch, **figures})
        if progress:
            shown = ", ".join(f"{k.split('/')[1]} SR {100 * v:.0f} %" for k, v in figures.items()
                              if k.endswith("/success"))
            print(f"    validation ({eval_episodes} episodes per split): {shown}", flush=True)
        return figures

    # The round being learned, for on_epoch.
    now: dict[str, Any] = {}

    def on_epoch(epoch: int, stats: dict[str, float]) -> None:
        step = now["first_epoch"] + epoch
        if progress:
            print(f"  cloning epoch {epoch}/{epochs}: agreement with the oracle {stats['agreement']:.2f}, "
                  f"loss {stats['loss']:.3f}", flush=True)
        figures: dict[str, float] = {}
        if evaluating and ((every and epoch % every == 0) or epoch == epochs):
            th.set_num_threads(threads)
            clock = time.perf_counter()
            figures = evaluate(step)
            now["times"]["eval_seconds"] += time.perf_counter() - clock
            th.set_num_threads(learner_threads(threads))
            now["last"].update(figures)
        if logger is not None:
            logger.record("cloning/loss", stats["loss"])
            logger.record("cloning/agreement", stats["agreement"])
            # Under cloning/, in cloning epochs: eval/ tags count PPO's environment steps.
            for key, value in figures.items():
                logger.record(key.replace("eval/", "cloning/", 1), value)
            frame = now.pop("frame", None)
            if frame is not None:
                logger.record(f"cloning/{SOUNDS[0]}/topdown", Image(frame, "HWC"),
                              exclude=("stdout", "log", "json", "csv"))
            if epoch == epochs:
                logger.record("cloning/decisions", now["decisions"])
                logger.record("cloning/oracle_share", now["share"])
                logger.record("cloning/behaviour_success", now["behaviour_success"])
            logger.dump(step)

    try:
        for index in range(rounds):
            share = settings["oracle_share"] * ((rounds - 1 - index) / (rounds - 1) if rounds > 1 else 1.0)
            if progress:
                others = "the learner's" if index else "random moves"
                if share >= 1.0:
                    whose = "all of them the oracle's"
                elif share <= 0.0:
                    whose = f"all of them {others}"
                else:
                    whose = f"{share:.0%} of them the oracle's, the rest {others}"
                print(f"cloning the oracle, round {index + 1}/{rounds}: recording {per_round:,} decisions "
                      f"({whose})", flush=True)
            clock = time.perf_counter()
            filled = 0 if demos is None else len(demos)
            part = collect_demonstrations(venv, per_round, share, seed=seed + index,
                                          learner=model if index > 0 else None,
                                          learner_horizon=settings["learner_horizon"],
                                          out={key: rows[filled:] for key, rows in buffer.items()})
            times = {"record_seconds": time.perf_counter() - clock, "eval_seconds": 0.0}
            if close_env and index == rounds - 1:
                venv.close()
            demos = part if demos is None else demos.extend(
                part, observations={key: rows[: filled + len(part)] for key, rows in buffer.items()})
            last: dict[str, float] = {}
            now.update(first_epoch=index * epochs, times=times, last=last, decisions=len(demos), share=share,
                       behaviour_success=part.success_rate)
            # The env workers wait while the policy learns: every core meanwhile, or the --threads asked for.
            th.set_num_threads(learner_threads(threads))
            stats = behaviour_clone(
                model,
                demos,
                epochs=epochs,
                sequences_per_batch=settings["sequences_per_batch"],
                sequence_length=settings["sequence_length"],
                learning_rate=settings["learning_rate"],
                seed=seed + index,
                on_epoch=on_epoch,
                stop_weight=settings["stop_weight"],
            )
            th.set_num_threads(threads)
            times["clone_seconds"] = stats["seconds"]
            record: dict[str, float] = {
                "round": index + 1,
                "decisions": len(demos),
                "oracle_share": share,
                "behaviour_success": part.success_rate,
                "failure_share": round(part.failure_share, 4),
                "handed_over": part.handed_over,
                "loss": stats["loss"],
                "agreement": stats["agreement"],
                **last,
                **{key: round(value, 1) for key, value in times.items()},
            }
            history.append(record)
            if progress:
                spent = ", ".join(f"{k.split('_')[0]} {v:.0f} s" for k, v in times.items())
                print(f"  round {index + 1}: agreement with the oracle {stats['agreement']:.2f} ({spent})", flush=True)
    finally:
        th.set_num_threads(threads)
    assert demos is not None
    summary = {
        **settings,
        "episodes": len(demos.episodes),
        "stop_share": demos.stop_share,
        "record_seconds": round(demos.seconds, 1),
        "loss": history[-1]["loss"],
        "agreement": history[-1]["agreement"],
        "rounds_done": history,
        "validation_curve": curve,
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
    Its figures are logged under ``cloning/`` and kept in :attr:`summary`.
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
        self.summary = clone_oracle(
            cast("RecurrentPPO", self.model), self.training_env, self.settings, eval_env, self.eval_episodes,
            seed=int(self.model.seed or 0), logger=self.logger, progress=self.verbose > 0,
        )
        # The recording stepped the envs: PPO starts from fresh episodes.
        self.model._last_obs = self.training_env.reset()  # type: ignore[assignment]
        self.model._last_episode_starts = np.ones((self.training_env.num_envs,), dtype=bool)

    def _on_step(self) -> bool:
        return True
