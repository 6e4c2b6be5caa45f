"""Callbacks: navigation metrics and evaluations in TensorBoard, checkpoints, progress.

* :class:`NavigationMetricsCallback` logs rolling means of the training episodes' success,
  SPL, SNA, DSPL, DSNA, length and collisions under ``nav/``.
* :class:`NavigationEvalCallback` evaluates the model every ``eval_freq`` steps on separate
  heard and unheard evaluation envs (deterministic actions, recurrent state carried through
  each episode), logs ``eval/heard/spl``, ``eval/unheard/dspl``... and a top-down image of
  an episode, and keeps the best model.
* :class:`UpdateCheckpointCallback` saves the model right after a PPO update, so a resumed
  run continues from a consistent point.
* :class:`StartDistanceCurriculum` widens the start-to-source distance of the training
  episodes as training goes on (a training recipe; evaluation episodes never change).
* :class:`NavigationProgressCallback` is a plain tqdm bar (no rich needed) with the latest
  success rate and SPL or DSPL.
* :class:`HParamsCallback` writes the run's hyperparameters (SB3's ``HParam``: the PPO
  settings, the policy's profile, and what the caller adds) to TensorBoard's HParams tab.

Every tag has one step unit: PPO's environment steps for ``nav/``, ``eval/``, ``train/``,
``rollout/``; cloning epochs for ``cloning/`` (the cloning's validation episodes are
``cloning/heard/success``..., never ``eval/``), written to event files of their own (a
``cloning`` folder beside PPO's: ``tb/cloning`` of ``sb3-davnav train``, ``<PPO's
TensorBoard folder>/cloning`` under rl-zoo's
:class:`~sb3_davnav.training.dagger.CloneOracleCallback`), so that no event file holds two
step units. HParams name only the metrics the run's callbacks log (:func:`ppo_hparam_metrics`).

The first two need no arguments, so rl-zoo's ``callback:`` key can name them::

    callback:
      - sb3_davnav.evaluation.callbacks.NavigationMetricsCallback
      - sb3_davnav.evaluation.callbacks.NavigationEvalCallback:
          eval_freq: 50000
          n_eval_episodes: 20
"""

from __future__ import annotations

import json
import os
import re
import warnings
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import HParam, Image

from sb3_davnav.common.files import write_text_atomic
from sb3_davnav.common.validation import check_int, check_subset
from sb3_davnav.datasets.episodes import MIN_START_HOPS
from sb3_davnav.envs.kinds import SOUNDS, Condition, EnvConfig, primary_metric
from sb3_davnav.evaluation.evaluate import ModelAgent, evaluate_in_process, fixed_episodes, summarize
from sb3_davnav.formats.model_files import save_model, vecnormalize_path

if TYPE_CHECKING:
    pass

__all__ = [
    "NAV_METRICS",
    "HParamsCallback",
    "NavigationEvalCallback",
    "NavigationMetricsCallback",
    "NavigationProgressCallback",
    "StartDistanceCurriculum",
    "UpdateCheckpointCallback",
    "checkpoints",
    "describe_ppo_phases",
    "latest_checkpoint",
    "log_hparams",
    "model_hparams",
    "ppo_hparam_metrics",
]

NAV_METRICS: tuple[str, ...] = ("success", "spl", "sna", "dspl", "dsna")
_ONLY_TENSORBOARD = ("stdout", "log", "json", "csv")
# The PPO settings HParams shows (schedules at their start value).
_PPO_HPARAMS = (
    "learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range", "clip_range_vf",
    "normalize_advantage", "ent_coef", "vf_coef", "max_grad_norm", "target_kl", "seed",
)
# What the HParams tab compares runs by: PPO's logged figures (those the run's callbacks log:
# ppo_hparam_metrics), and the cloning's.
PPO_HPARAM_METRICS = ("eval/heard/success", "eval/unheard/success", "eval/heard/dspl", "eval/unheard/dspl",
                      "eval/heard/spl", "eval/unheard/spl", "nav/success")
CLONING_HPARAM_METRICS = ("cloning/heard/success", "cloning/unheard/success", "cloning/agreement")


def ppo_hparam_metrics(callbacks: Sequence[Any]) -> tuple[str, ...]:
    """The tags of PPO's figures that ``callbacks`` (a run's, CallbackLists opened) log, for
    the HParams tab: ``nav/success`` and the primary metric with a
    :class:`NavigationMetricsCallback`, ``eval/<sounds>/success`` and the primary metric
    per sound split with a :class:`NavigationEvalCallback`; nothing for a metric no callback
    logs."""
    found: list[str] = []
    pending = list(callbacks)
    while pending:
        callback = pending.pop(0)
        pending.extend(getattr(callback, "callbacks", []))  # a CallbackList
        if isinstance(callback, NavigationEvalCallback):
            primary = getattr(callback, "primary", "spl")  # set when the callback is initialised
            found += [f"eval/{sounds}/{key}" for sounds in callback.sounds for key in ("success", primary)]
        elif isinstance(callback, NavigationMetricsCallback):
            found += ["nav/success", *(f"nav/{key}" for key in ("spl", "dspl"))]
    return tuple(dict.fromkeys(found))


def describe_ppo_phases(model: Any) -> str | None:
    """The console line of the recipe's PPO phases that a plain run would not show: the
    value warm-up (updates in which only the value head learns) and the cloning term toward
    the oracle's actions (its weight at the start and end); None when the model has neither."""
    parts = []
    warmup = int(getattr(model, "value_warmup", 0) or 0)
    if warmup:
        lr = getattr(model, "value_warmup_lr", None)
        parts.append(f"the value head learns alone for the first {warmup} updates"
                     + (f" at learning rate {lr:g}" if lr else ""))
    coef = getattr(model, "cloning_coef", 0.0)
    if callable(coef):
        parts.append(f"a cloning term toward the oracle's actions, weight {coef(1.0):g} at the start, "
                     f"{coef(0.0):g} at the end")
    elif coef and float(coef) > 0:
        parts.append(f"a cloning term toward the oracle's actions, weight {float(coef):g}")
    return "PPO: " + "; ".join(parts) if parts else None


def _hparam_value(value: Any) -> bool | int | float | str:
    if isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if value is None:
        return "none"
    if callable(value):  # an SB3 schedule: its value at the start of training
        try:
            return float(value(1.0))
        except Exception:  # a schedule of another shape: say what it is
            return getattr(value, "__name__", type(value).__name__)
    return str(value)


def model_hparams(model: Any) -> dict[str, bool | int | float | str]:
    """The algorithm, policy, profile, env count and PPO settings of ``model``, as HParam
    values."""
    out: dict[str, Any] = {"algorithm": type(model).__name__, "policy": type(model.policy).__name__}
    profile = getattr(model.policy, "profile", None)
    if profile is not None:
        out["profile"] = profile
    out["n_envs"] = getattr(model, "n_envs", None)
    for name in _PPO_HPARAMS:
        if hasattr(model, name):
            out[name] = getattr(model, name)
    if "learning_rate" in out and hasattr(model, "lr_schedule"):
        out["learning_rate"] = model.lr_schedule
    return {k: _hparam_value(v) for k, v in out.items()}


def log_hparams(logger: Any, hparams: dict[str, Any], metrics: Sequence[str] = PPO_HPARAM_METRICS) -> None:
    """Record ``hparams`` (values made bool, int, float or str) with SB3's ``HParam`` for
    TensorBoard's HParams tab, ``metrics`` the logged tags it shows beside them (written on
    the logger's next dump)."""
    values = {k: _hparam_value(v) for k, v in hparams.items()}
    logger.record("hparams", HParam(values, {m: 0.0 for m in metrics}), exclude=_ONLY_TENSORBOARD)


class HParamsCallback(BaseCallback):
    """Writes the run's hyperparameters to TensorBoard's HParams tab when training starts:
    :func:`model_hparams` of the model, then ``hparams`` (recipe, task, decisions...) over
    them. Works in an rl-zoo file's ``callback:`` list too."""

    def __init__(self, hparams: dict[str, Any] | None = None, metrics: Sequence[str] | None = None,
                 verbose: int = 0) -> None:
        super().__init__(verbose)
        self.hparams = dict(hparams or {})
        self.metrics = None if metrics is None else tuple(metrics)

    def _on_training_start(self) -> None:
        # By default, the figures the run's callbacks log (learn()'s CallbackList), no others.
        metrics = self.metrics
        if metrics is None:
            metrics = ppo_hparam_metrics([self.locals.get("callback")] if self.locals.get("callback") else [])
        log_hparams(self.logger, {**model_hparams(self.model), **self.hparams}, metrics)
        self.logger.dump(self.num_timesteps)

    def _on_step(self) -> bool:
        return True


class NavigationMetricsCallback(BaseCallback):
    """Logs rolling means over the last ``window`` training episodes, read from the step
    infos at each episode's end: ``nav/success``, ``nav/spl``, ``nav/sna``, ``nav/dspl``,
    ``nav/dsna``, ``nav/episode_length`` (decisions), ``nav/num_actions`` (primitive
    actions), ``nav/collisions`` (steps that ended in a collision, per episode) and
    ``nav/dynamic`` (the share of episodes with a moving source).

    It reads only ``infos`` and ``dones``, so it works with any VecEnv (DummyVecEnv,
    SubprocVecEnv) and under rl-zoo. The means are recorded at each rollout's end and
    written with the algorithm's other logs.
    """

    def __init__(self, window: int = 100, verbose: int = 0) -> None:
        super().__init__(verbose)
        if int(window) < 1:
            raise ValueError(f"window must be >= 1 episode, got {window!r}")
        self.window = int(window)
        self.buffers: dict[str, deque] = {}
        self.episodes = 0

    def _on_training_start(self) -> None:
        # The recipe's phases, said once (rl-zoo's console too): a warm-up and a decaying term change the curves.
        phases = describe_ppo_phases(self.model)
        if phases is not None and self.model.num_timesteps == 0:
            print(phases, flush=True)

    def _init_callback(self) -> None:
        n = self.training_env.num_envs
        self._lengths = np.zeros(n, dtype=np.int64)
        self._collisions = np.zeros(n, dtype=np.int64)
        keys = (*NAV_METRICS, "episode_length", "num_actions", "collisions", "dynamic")
        self.buffers = {key: deque(maxlen=self.window) for key in keys}

    def _on_step(self) -> bool:
        infos: Sequence[dict] = self.locals["infos"]
        dones = self.locals["dones"]
        for i, (info, done) in enumerate(zip(infos, dones)):
            self._lengths[i] += 1
            self._collisions[i] += int(bool(info.get("collision", False)))
            if not done:
                continue
            if "spl" in info:  # an AudioGoal episode: its metrics are on the last step's info
                for key in NAV_METRICS:
                    self.buffers[key].append(float(info[key]))
                self.buffers["num_actions"].append(float(info["num_actions"]))
                self.buffers["dynamic"].append(float(bool(info.get("dynamic", False))))
                self.buffers["episode_length"].append(float(self._lengths[i]))
                self.buffers["collisions"].append(float(self._collisions[i]))
                self.episodes += 1
            self._lengths[i] = 0
            self._collisions[i] = 0
        return True

    def means(self) -> dict[str, float]:
        """The current rolling means (empty before the first episode ends)."""
        return {key: float(np.mean(values)) for key, values in self.buffers.items() if values}

    def _on_rollout_end(self) -> None:
        for key, value in self.means().items():
            self.logger.record(f"nav/{key}", value)


class NavigationEvalCallback(BaseCallback):
    """Every ``eval_freq`` environment steps, plays ``n_eval_episodes`` deterministic
    episodes per sound split (``heard``: the training sounds; ``unheard``: sounds never
    trained on) in unseen scenes, and logs ``eval/<split>/<metric>`` for success, spl, sna,
    dspl, dsna, episode_length and reward, plus ``eval/mean/<primary>`` (the mean over splits
    of ``dspl`` on the dynamic task, ``spl`` on the static one: what the best model is kept by).

    The episodes are the first ``n_eval_episodes`` of the fixed ``scene_split`` sets, so
    every evaluation meets the same ones; the model's recurrent state is reset at each
    episode start and carried through it. Every ``image_freq``-th evaluation also writes
    the top-down view of the first heard episode (agent path blue, source red, shortest
    path green) to TensorBoard's image tab. With ``best_model_save_path`` the model with the
    best primary metric is saved there as ``best_model.zip`` (its score in
    ``best_model.json``, read back on a resumed run).

    :param env_config: the evaluation env before the condition is applied; by default that
        of the training env (its ``spec``), so rl-zoo configs need not repeat it.
    :param complex_scenarios: evaluate with complex audio; by default as the training env.
    :param metadata: stored in the best model file (see :func:`~sb3_davnav.formats.model_files.save_model`).
    """

    def __init__(
        self,
        eval_freq: int = 50_000,
        n_eval_episodes: int = 20,
        sounds: Sequence[str] = SOUNDS,
        scene_split: str = "val",
        complex_scenarios: bool | None = None,
        deterministic: bool = True,
        best_model_save_path: str | None = None,
        image_freq: int = 1,
        env_config: EnvConfig | dict | None = None,
        metadata: dict | None = None,
        verbose: int = 1,
    ) -> None:
        super().__init__(verbose)
        # rl-zoo's YAML may give 5e4: whole floats count as the integers they are
        whole: list[Any] = [int(v) if isinstance(v, float) and float(v).is_integer() else v
                            for v in (eval_freq, n_eval_episodes)]
        eval_freq, n_eval_episodes = check_int("eval_freq", whole[0], 1), check_int("n_eval_episodes", whole[1], 1)
        check_int("image_freq (0: no images)", image_freq, 0)
        check_subset("sounds", sounds, SOUNDS)
        Condition(scene_split=scene_split)  # validates the split name
        self.eval_freq = int(eval_freq)
        self.n_eval_episodes = int(n_eval_episodes)
        self.sounds = tuple(sounds)
        self.scene_split = scene_split
        self.complex_scenarios = complex_scenarios
        self.deterministic = bool(deterministic)
        self.best_model_save_path = best_model_save_path
        self.image_freq = int(image_freq)
        self.env_config = EnvConfig.from_json(env_config) if isinstance(env_config, dict) else env_config
        self.metadata = metadata
        self.evaluations = 0
        self.best_score = -np.inf
        self.last_results: dict[str, dict[str, float]] = {}
        self._last_eval_step = 0

    def _init_callback(self) -> None:
        if self.env_config is None:
            spec = self.training_env.get_attr("spec", indices=[0])[0]
            self.env_config = EnvConfig.from_spec(spec)
        scenario = self.complex_scenarios
        if scenario is None:
            scenario = bool(self.env_config.kwargs.get("complex_scenarios", False))
        self.conditions = {
            s: Condition(s, "complex" if scenario else "clean", self.scene_split) for s in self.sounds
        }
        self.configs = {s: self.env_config.for_condition(c) for s, c in self.conditions.items()}
        self.episodes = {s: fixed_episodes(cfg, self.n_eval_episodes) for s, cfg in self.configs.items()}
        self.primary = primary_metric(self.env_config.task)
        self._last_eval_step = self.num_timesteps
        if self.best_model_save_path is not None:
            Path(self.best_model_save_path).mkdir(parents=True, exist_ok=True)
            score_file = Path(self.best_model_save_path) / "best_model.json"
            if score_file.is_file():  # a resumed run keeps the best score it had
                try:
                    self.best_score = float(json.loads(score_file.read_text())["score"])
                except (OSError, ValueError, KeyError, TypeError) as error:  # torn or edited by hand
                    warnings.warn(
                        f"{score_file} cannot be read ({type(error).__name__}: {error}); the next evaluation "
                        "counts as the best so far", stacklevel=1,
                    )

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last_eval_step >= self.eval_freq:
            self._last_eval_step = self.num_timesteps
            self.run_evaluation()
        return True

    def run_evaluation(self) -> dict[str, dict[str, float]]:
        """Evaluate now; log and return the means per sound split."""
        # Behind VecNormalize (rl-zoo's normalize) the model sees normalised observations.
        normalizer = self.model.get_vec_normalize_env()
        agent = ModelAgent(self.model, deterministic=self.deterministic, obs_normalizer=normalizer)
        with_image = self.image_freq > 0 and self.evaluations % self.image_freq == 0
        results = {}
        for i, (sounds, config) in enumerate(self.configs.items()):
            render_first = with_image and i == 0
            records, frame = evaluate_in_process(agent, config, self.episodes[sounds], render_first=render_first)
            summary = summarize(records)
            results[sounds] = summary
            for key in (*NAV_METRICS, "decisions", "reward"):
                name = "episode_length" if key == "decisions" else key
                self.logger.record(f"eval/{sounds}/{name}", summary[key])
            if frame is not None:
                self.logger.record(f"eval/{sounds}/topdown", Image(frame, "HWC"), exclude=_ONLY_TENSORBOARD)
        self.evaluations += 1
        score = float(np.mean([r[self.primary] for r in results.values()]))
        self.logger.record(f"eval/mean/{self.primary}", score)
        self.last_results = results
        if self.verbose >= 1:
            from tqdm.auto import tqdm

            parts = ", ".join(
                f"{s}: {self.primary.upper()} {100 * r[self.primary]:.1f} SR {100 * r['success']:.1f}"
                for s, r in results.items()
            )
            tqdm.write(f"eval at {self.num_timesteps} steps - {parts}")
        if self.best_model_save_path is not None and score > self.best_score:
            self.best_score = score
            folder = Path(self.best_model_save_path)
            save_model(self.model, folder / "best_model.zip", self._metadata())
            write_text_atomic(
                folder / "best_model.json",
                json.dumps({"score": score, "metric": self.primary, "timesteps": int(self.num_timesteps)}),
            )
        self.logger.dump(self.num_timesteps)
        return results

    def _metadata(self) -> dict:
        if self.metadata is not None:
            return {**self.metadata, "num_timesteps": int(self.num_timesteps)}
        assert self.env_config is not None
        return {**self.env_config.to_json(), "num_timesteps": int(self.num_timesteps)}


_CHECKPOINT = re.compile(r"^step_(\d+)\.zip$")


def checkpoints(folder: str | os.PathLike) -> list[tuple[int, Path]]:
    """The checkpoints of ``folder`` as (steps, path), fewest steps first."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted((int(m.group(1)), p) for p in folder.iterdir() if (m := _CHECKPOINT.match(p.name)))


def latest_checkpoint(folder: str | os.PathLike) -> Path | None:
    """The checkpoint of ``folder`` with the most steps, or None when there is none."""
    found = checkpoints(folder)
    return found[-1][1] if found else None


class UpdateCheckpointCallback(BaseCallback):
    """Saves ``step_<timesteps>.zip`` in ``save_dir`` every ``save_freq`` environment steps,
    right after a PPO update (at the next rollout's start), so the file holds the weights,
    optimizer state and step count of a finished update: resuming from it loses nothing
    but the episodes in progress. Keeps the newest ``keep`` files.

    :meth:`save_now` saves at any moment (an interrupted run): mid-rollout with the step
    count of the last update (the unfinished rollout was never trained on); during an
    update with the rollout counted (its data has been partly trained on).
    """

    def __init__(
        self,
        save_freq: int,
        save_dir: str | os.PathLike,
        metadata: dict | None = None,
        keep: int = 3,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if int(save_freq) < 1:
            raise ValueError(f"save_freq must be >= 1 step, got {save_freq!r}")
        if int(keep) < 1:
            raise ValueError(f"keep must be >= 1 file, got {keep!r}")
        self.save_freq = int(save_freq)
        self.save_dir = Path(save_dir)
        self.metadata = metadata or {}
        self.keep = int(keep)
        self.update_timesteps = 0
        self.in_update = False
        self._last_save = 0

    def _on_training_start(self) -> None:
        self.save_dir.mkdir(parents=True, exist_ok=True)
        self.update_timesteps = self._last_save = self.num_timesteps

    def _on_rollout_end(self) -> None:
        self.in_update = True  # the algorithm trains on the rollout next

    def _on_rollout_start(self) -> None:
        self.in_update = False
        self.update_timesteps = self.num_timesteps
        if self.num_timesteps - self._last_save >= self.save_freq:
            self.save_now()

    def _on_step(self) -> bool:
        return True

    def save_now(self) -> Path:
        """Save a checkpoint of the model as it is, counted as described above."""
        steps_now = self.model.num_timesteps
        steps = steps_now if self.in_update else self.update_timesteps
        self.model.num_timesteps = steps
        try:
            path = save_model(
                self.model,
                self.save_dir / f"step_{steps:010d}.zip",
                {**self.metadata, "num_timesteps": int(steps)},
            )
        finally:
            self.model.num_timesteps = steps_now
        self._last_save = steps
        for _steps, old in checkpoints(self.save_dir)[: -self.keep]:
            old.unlink()
            vecnormalize_path(old).unlink(missing_ok=True)
        return path


class StartDistanceCurriculum(BaseCallback):
    """Training episodes that start close to the source and move away as training goes on.

    At ``t`` environment steps the sampled episodes have a start-to-source geodesic within
    :meth:`hops_range` ``(low(t), high(t))`` grid steps: ``low`` grows linearly from
    ``min_hops`` at step 0 to the task's own minimum (4, SoundSpaces' filter) at
    ``full_at_step``, ``high`` from ``start_max_hops`` to ``end_max_hops``; from
    ``full_at_step`` on the range is ``(4, end_max_hops)``, with ``end_max_hops=None`` (the
    default) the task's own distribution. Set on every env of the training VecEnv at each
    rollout's start (``env_method("set_start_hops")``), logged as ``curriculum/min_hops`` and
    ``curriculum/max_hops`` (0: no bound). Decided by the step count alone, so a resumed run
    continues where it was.

    Why: a new agent that must walk 10 hops by ear and then STOP on the right node almost
    never gets there, so it never sees the success reward (or, when it imitates the oracle,
    the oracle's STOP); from a hop or two away it does, often.
    """

    def __init__(
        self,
        full_at_step: int,
        start_max_hops: int = 6,
        end_max_hops: int | None = None,
        min_hops: int = MIN_START_HOPS,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if int(full_at_step) < 0:
            raise ValueError(f"full_at_step must be >= 0, got {full_at_step!r}")
        if not 1 <= int(min_hops) <= int(start_max_hops):
            raise ValueError(f"need 1 <= min_hops <= start_max_hops, got {min_hops!r} and {start_max_hops!r}")
        if end_max_hops is not None and int(end_max_hops) < max(int(start_max_hops), MIN_START_HOPS):
            raise ValueError(f"end_max_hops must be None or >= start_max_hops and 4, got {end_max_hops!r}")
        self.full_at_step = int(full_at_step)
        self.start_max_hops = int(start_max_hops)
        self.end_max_hops = None if end_max_hops is None else int(end_max_hops)
        self.min_hops = int(min_hops)

    def hops_range(self, step: int) -> tuple[int, int | None]:
        """``(low, high)`` of the start distance at ``step`` (high None: no bound)."""
        if step >= self.full_at_step:
            return max(MIN_START_HOPS, self.min_hops), self.end_max_hops
        fraction = step / max(self.full_at_step, 1)
        low = int(round(self.min_hops + (max(MIN_START_HOPS, self.min_hops) - self.min_hops) * fraction))
        end = self.end_max_hops if self.end_max_hops is not None else 2 * self.start_max_hops + 10
        high = int(round(self.start_max_hops + (end - self.start_max_hops) * fraction))
        return low, max(high, low)

    def max_hops(self, step: int) -> int | None:
        """The upper bound of the start distance at ``step`` (None: no bound)."""
        return self.hops_range(step)[1]

    def _apply(self) -> None:
        low, high = self.hops_range(self.num_timesteps)
        self.training_env.env_method("set_start_hops", (low, high))
        self.logger.record("curriculum/min_hops", low)
        self.logger.record("curriculum/max_hops", 0 if high is None else high)

    def _on_training_start(self) -> None:
        self._apply()

    def _on_rollout_start(self) -> None:
        self._apply()

    def _on_step(self) -> bool:
        return True


class NavigationProgressCallback(BaseCallback):
    """A tqdm progress bar over the run's steps (plain tqdm: no rich needed), with the
    latest rolling success rate and SPL/DSPL of ``metrics`` when given; periodic plain lines
    when the output is not a terminal (:func:`sb3_davnav.common.progress.progress_bar`).

    Not SB3's ``ProgressBarCallback``: that one needs rich (``tqdm.rich``), redraws in place
    even in a log file, and has no place for the navigation metrics."""

    def __init__(self, metrics: NavigationMetricsCallback | None = None, primary: str = "spl") -> None:
        super().__init__()
        self.metrics = metrics
        self.primary = primary
        self.bar: Any = None

    def _on_training_start(self) -> None:
        from sb3_davnav.common.progress import progress_bar

        total = int(self.locals["total_timesteps"])
        self.bar = progress_bar(
            total=total,
            initial=self.model.num_timesteps,
            unit="step",
            desc="train",
            dynamic_ncols=True,
            mininterval=0.5,
        )

    def _on_step(self) -> bool:
        self.bar.update(self.model.num_timesteps - self.bar.n)
        return True

    def _on_rollout_end(self) -> None:
        if self.metrics is not None:
            means = self.metrics.means()
            if means:
                self.bar.set_postfix(
                    SR=f"{100 * means['success']:.1f}", **{self.primary.upper(): f"{100 * means[self.primary]:.1f}"}
                )

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.update(self.model.num_timesteps - self.bar.n)
            self.bar.close()
