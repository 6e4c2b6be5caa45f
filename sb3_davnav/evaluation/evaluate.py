"""Evaluation: agents, deterministic episodes on the fixed episode sets, results tables.

An *agent* acts in an env built from an :class:`~sb3_davnav.envs.kinds.EnvConfig`: a trained
model (a ``.zip`` of RecurrentPPO or DAVNavPPO, its recurrent state carried through the
episode) or one of the baselines ``random`` (uniform over the valid actions) and ``oracle``
(the env's shortest-path action, a ceiling). A :class:`~sb3_davnav.envs.kinds.Condition`
says which episodes it is evaluated on: the scene split (``val``/``test``), the sounds
(``heard`` = training sounds, ``unheard`` = sounds never trained on) and the audio (``clean``
or ``complex`` scenarios). Each condition has a fixed episode set (val 500, test 1000
episodes), so every agent meets the same episodes.

:func:`evaluate` runs agents over conditions in parallel worker processes; :func:`markdown_tables`
lays the means out as the thesis does (SPL, SR, SNA on the static task; DSPL, SR, DSNA on the
dynamic one, in percent), each with its 95 % confidence interval (:mod:`sb3_davnav.common.statistics`:
Wilson for SR, a bootstrap for the path metrics, over seeds and episodes for a result of
several seeds); :func:`write_results` adds a CSV (means and interval bounds) and the
per-episode JSON (to recompute them).

The env configs and conditions are in :mod:`sb3_davnav.envs.kinds`, model files in
:mod:`sb3_davnav.formats.model_files`; their names are importable from here as well, as they were
before those modules existed.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import gymnasium as gym
import numpy as np

from sb3_davnav.common.errors import InputError, ModelFileError
from sb3_davnav.common.files import write_text_atomic
from sb3_davnav.common.statistics import format_interval, metric_interval
from sb3_davnav.common.threads import max_processes, one_thread_in_workers
from sb3_davnav.common.validation import check_int
from sb3_davnav.datasets.episodes import fixed_set_size
from sb3_davnav.envs.audiogoal import bare_env
from sb3_davnav.envs.kinds import (
    MODEL_KINDS,
    SCENARIOS,
    SCENE_SPLITS,
    SOUNDS,
    TASKS,
    TRAINING_ONLY_KEYS,
    Condition,
    EnvConfig,
    ModelKind,
    env_config_for,
    task_env_id,
)
from sb3_davnav.formats.model_files import (
    check_model_fits_env,
    load_model,
    load_obs_normalizer,
    read_env_config,
    read_metadata,
    resolve_model_path,
    save_model,
)

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.vec_env import VecNormalize

__all__ = [
    "BASELINES",
    "INTERVAL_METRICS",
    # Defined in sb3_davnav.envs.kinds and sb3_davnav.formats.model_files; importable from here too.
    "MODEL_KINDS",
    "SCENARIOS",
    "SCENE_SPLITS",
    "SOUNDS",
    "TASKS",
    "TRAINING_ONLY_KEYS",
    "Agent",
    "AgentSpec",
    "Condition",
    "EnvConfig",
    "EvaluationResult",
    "ModelAgent",
    "ModelFileError",
    "ModelKind",
    "OracleAgent",
    "RandomAgent",
    "check_model_fits_env",
    "env_config_for",
    "evaluate",
    "evaluate_in_process",
    "fixed_episodes",
    "load_model",
    "make_agent",
    "markdown_tables",
    "read_env_config",
    "read_metadata",
    "run_episode",
    "save_model",
    "summarize",
    "task_env_id",
    "write_results",
]

BASELINES: tuple[str, ...] = ("random", "oracle")
# What each table reports per sound split, in the thesis's order (metric key, column name).
TABLE_METRICS: dict[str, tuple[tuple[str, str], ...]] = {
    "static": (("spl", "SPL"), ("success", "SR"), ("sna", "SNA")),
    "dynamic": (("dspl", "DSPL"), ("success", "SR"), ("dsna", "DSNA")),
}
# The metrics that get a 95 % confidence interval (sb3_davnav.common.statistics) in tables and CSV.
INTERVAL_METRICS: tuple[str, ...] = ("success", "spl", "sna", "dspl", "dsna")
_EPISODE_FIELDS = ("success", "spl", "sna", "dspl", "dsna", "num_actions", "path_length", "geodesic_start")
_SUMMARY_FIELDS = (
    "success", "spl", "sna", "dspl", "dsna", "num_actions", "decisions", "path_length", "reward", "collisions",
)


# ---------------------------------------------------------------------------- agents
class Agent(Protocol):
    """Chooses actions in an env, one episode at a time."""

    def reset(self, episode_seed: int) -> None: ...

    def act(self, observation: dict, env: gym.Env) -> Any: ...


class ModelAgent:
    """A trained recurrent model; its recurrent state is carried from step to step and
    reset at each episode's start (``episode_start``). ``obs_normalizer``: the VecNormalize
    the model was trained behind (its ``normalize_obs`` is applied to each observation)."""

    def __init__(
        self, model: BaseAlgorithm, deterministic: bool = True, obs_normalizer: VecNormalize | None = None
    ) -> None:
        self.model = model
        self.deterministic = deterministic
        self.obs_normalizer = obs_normalizer
        self._state: Any = None
        self._start = True

    def reset(self, episode_seed: int) -> None:
        self._state, self._start = None, True

    def act(self, observation: dict, env: gym.Env) -> Any:
        if self.obs_normalizer is not None:
            observation = self.obs_normalizer.normalize_obs(observation)  # type: ignore[assignment]
        action, self._state = self.model.predict(
            observation, state=self._state, episode_start=np.array([self._start]), deterministic=self.deterministic
        )
        self._start = False
        return int(action) if isinstance(self.model.action_space, gym.spaces.Discrete) else np.asarray(action)


class RandomAgent:
    """Uniform over the valid actions (the action mask when there is one). Its draws are
    seeded per episode, so results do not depend on how episodes are split over workers."""

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)
        self._rng = np.random.default_rng(seed)

    def reset(self, episode_seed: int) -> None:
        self._rng = np.random.default_rng([self.seed, int(episode_seed)])

    def act(self, observation: dict, env: gym.Env) -> Any:
        space = env.action_space
        if isinstance(space, gym.spaces.Discrete):
            if "action_mask" in observation:
                return int(self._rng.choice(np.flatnonzero(observation["action_mask"] > 0.5)))
            return int(self._rng.integers(space.n))
        assert isinstance(space, gym.spaces.Box)
        return self._rng.uniform(space.low, space.high).astype(space.dtype)


class OracleAgent:
    """The env's shortest-path action toward the source's current node (raw or waypoint
    form); a ceiling for the table, not a learner."""

    def reset(self, episode_seed: int) -> None:
        pass

    def act(self, observation: dict, env: gym.Env) -> Any:
        if isinstance(env.action_space, gym.spaces.Box):
            raise ValueError("the oracle has no continuous-action form: evaluate it with raw or waypoint actions")
        return int(env.get_wrapper_attr("oracle_action")())


@dataclass
class AgentSpec:
    """An agent to evaluate: ``name`` is ``random``, ``oracle`` or a model file; ``env`` is
    the env it acts in before a condition is applied."""

    name: str
    env: EnvConfig
    label: str = ""
    device: str = field(default="cpu", metadata={"help": "torch device of the model"})
    seed: int = field(default=0, metadata={"help": "seed of the random baseline"})
    trust_model_file: bool = field(
        default=False,
        metadata={"help": "load a model file that needs unpickling (which can run any code): only files you trust"},
    )

    def __post_init__(self) -> None:
        if not self.label:
            self.label = self.name.capitalize() if self.name in BASELINES else Path(self.name).stem


def make_agent(spec: AgentSpec) -> Agent:
    """The agent of ``spec`` (loading the model file for a model)."""
    if spec.name == "random":
        return RandomAgent(spec.seed)
    if spec.name == "oracle":
        return OracleAgent()
    path, _note = resolve_model_path(spec.name)  # a run folder: the model rl-zoo's enjoy loads
    # A run trained behind VecNormalize (rl-zoo's normalize) is evaluated with its statistics.
    model = load_model(path, device=spec.device, trust=spec.trust_model_file)
    return ModelAgent(model, obs_normalizer=load_obs_normalizer(path))


# ---------------------------------------------------------------------------- episodes
def fixed_episodes(config: EnvConfig, num_episodes: int | None = None) -> list:
    """The first ``num_episodes`` of the fixed episode set of ``config``'s split (all of
    it when None: val 500, test 1000; a SoundSpaces split's are its file's): the episodes
    ``episodes="fixed"`` replays. A split's role is its name's first word (``test_telephone``
    is a test split: :func:`~sb3_davnav.datasets.episodes.split_role`)."""
    split = config.kwargs.get("split", "train")
    size = fixed_set_size(split)
    if size is None:
        raise InputError(f"only val and test splits (val, test, test_telephone, test_multiple_unheard...) have "
                         f"fixed episode sets, got split={split!r}")
    if num_episodes is not None:
        check_int(f"episodes (of the fixed {split} set)", num_episodes, 1, size)
    env = config.make()
    try:
        return bare_env(env).fixed_episode_set(num_episodes)
    finally:
        env.close()


def run_episode(
    agent: Agent, env: gym.Env, episode: Any = None, render: bool = False
) -> tuple[dict, np.ndarray | None]:
    """Play one episode (``episode``: an :class:`~sb3_davnav.datasets.episodes.Episode`, or None
    for the env's next one). Returns its record (the env's metrics at the last step, plus
    ``decisions``, ``reward`` and ``collisions``) and, with ``render``, the final top-down
    frame (agent path blue, source path red, shortest path green)."""
    obs, info = env.reset(options={"episode": episode} if episode is not None else None)
    base = bare_env(env)
    assert base.episode is not None  # reset() set it
    agent.reset(int(base.episode.seed))
    reward_sum, decisions, collisions = 0.0, 0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(agent.act(obs, env))
        reward_sum += float(reward)
        decisions += 1
        collisions += int(bool(info.get("collision", False)))
        if terminated or truncated:
            break
    ep = base.episode
    assert ep is not None
    record: dict[str, Any] = {
        "episode_id": int(ep.episode_id),
        "scene_index": int(ep.scene_index),
        "sound": ep.sound,
        "dynamic": bool(ep.dynamic),
        **{key: float(info[key]) for key in _EPISODE_FIELDS},
        "decisions": decisions,
        "reward": reward_sum,
        "collisions": collisions,
    }
    record["num_actions"] = int(record["num_actions"])
    frame = env.render() if render else None
    return record, frame  # type: ignore[return-value]  # an rgb_array env renders an array


def evaluate_in_process(
    agent: Agent,
    config: EnvConfig,
    episodes: Sequence[Any],
    render_first: bool = False,
    progress: Callable[[int], None] | None = None,
) -> tuple[list[dict], np.ndarray | None]:
    """Play ``episodes`` in this process in an env of ``config``. Returns the records and,
    with ``render_first``, the final frame of the first episode."""
    env = config.make(render_mode="rgb_array") if render_first else config.make()
    records, frame = [], None
    try:
        for i, episode in enumerate(episodes):
            record, image = run_episode(agent, env, episode, render=render_first and i == 0)
            if image is not None:
                frame = image
            records.append(record)
            if progress is not None:
                progress(1)
    finally:
        env.close()
    return records, frame


# Per worker process: agents and envs built once, reused by every chunk of episodes.
_WORKER_AGENTS: dict[str, Agent] = {}
_WORKER_ENVS: dict[str, gym.Env] = {}


def _worker_run(spec: AgentSpec, config: EnvConfig, episodes: list) -> list[dict]:
    agent_key = f"{spec.name}|{spec.device}|{spec.seed}"
    if agent_key not in _WORKER_AGENTS:
        _WORKER_AGENTS[agent_key] = make_agent(spec)
    env_key = json.dumps(config.to_json(), sort_keys=True)
    if env_key not in _WORKER_ENVS:
        _WORKER_ENVS[env_key] = config.make()
    agent, env = _WORKER_AGENTS[agent_key], _WORKER_ENVS[env_key]
    return [run_episode(agent, env, episode)[0] for episode in episodes]


@dataclass
class EvaluationResult:
    """One agent on one condition: the per-episode records and their means. A result of
    several training seeds (the benchmark's) has ``seed_records``, each seed's records;
    ``records`` are then all of them, the summary the mean over seeds of each seed's mean,
    and the intervals over seeds and episodes."""

    label: str
    agent: str
    env: EnvConfig
    condition: Condition
    records: list[dict]
    seed_records: dict[int, list[dict]] = field(default_factory=dict)

    def _groups(self) -> list[list[dict]]:
        return [recs for recs in self.seed_records.values() if recs] if self.seed_records else [self.records]

    @property
    def summary(self) -> dict[str, float]:
        groups = self._groups()
        if len(groups) == 1:
            return summarize(groups[0])
        summaries = [summarize(recs) for recs in groups]
        out = {key: float(np.mean([s[key] for s in summaries])) for key in _SUMMARY_FIELDS}
        return {"episodes": sum(len(recs) for recs in groups), **out}

    @property
    def intervals(self) -> dict[str, tuple[float, float]]:
        """The 95 % interval of each of INTERVAL_METRICS (fractions; see
        :func:`sb3_davnav.common.statistics.metric_interval`)."""
        return {key: metric_interval(key, self.per_seed(key)) for key in INTERVAL_METRICS}

    def per_seed(self, key: str) -> list[list[float]]:
        """The per-episode values of ``key``, a list per seed (one list without ``seed_records``)."""
        return [[r[key] for r in recs] for recs in self._groups()]

    def labels(self) -> dict[str, Any]:
        """What names the result in ``results.csv`` and ``episodes.json``: model, agent, task,
        env id, scenes, the sound-class fold and its unheard classes (joined by ``+``) and the
        condition."""
        sounds = self.env.sound_classes()
        return {
            "model": self.label,
            "agent": self.agent,
            "task": self.env.task,
            "env_id": self.env.env_id,
            "scenes": self.env.scenes,
            "fold": sounds["fold"],
            "unheard_classes": "+".join(sounds["classes"]["unheard"]),
            "scene_split": self.condition.scene_split,
            "sounds": self.condition.sounds,
            "scenario": self.condition.scenario,
        }

    def csv_row(self) -> dict[str, Any]:
        """Its row of ``results.csv`` (:data:`CSV_COLUMNS`): the labels, the means and the bounds
        of the 95 % intervals (``<metric>_low``, ``<metric>_high``)."""
        bounds = {f"{k}_{end}": v for k, pair in self.intervals.items() for end, v in zip(("low", "high"), pair)}
        return {**self.labels(), **{k: v for k, v in {**self.summary, **bounds}.items() if k in CSV_COLUMNS}}


def summarize(records: Sequence[dict]) -> dict[str, float]:
    """Means over episodes: ``success`` (SR), ``spl``, ``sna``, ``dspl``, ``dsna`` (0-1),
    ``num_actions``, ``decisions``, ``path_length`` (metres), ``reward``, ``collisions``,
    and ``episodes``."""
    out: dict[str, float] = {"episodes": len(records)}
    for key in _SUMMARY_FIELDS:
        out[key] = float(np.mean([r[key] for r in records])) if records else float("nan")
    return out


def evaluate(
    agents: Sequence[AgentSpec],
    conditions: Sequence[Condition],
    num_episodes: int | None = None,
    workers: int = 1,
    progress: bool = True,
    max_episode_steps: int | None = None,
) -> list[EvaluationResult]:
    """Every agent on every condition's fixed episode set (its first ``num_episodes``).

    The task is the thesis's whatever the agents were trained with: an episode ends on STOP
    or after 500 primitive steps, the truncation a run may train with (its env's
    ``max_episode_steps``, a training shortcut stored in the model) left out.
    ``max_episode_steps`` truncates every episode at that many decisions instead, and the
    tables say so (:func:`markdown_tables`).

    With ``workers`` > 1 the episodes are spread over that many processes (each loads the
    model once); results do not depend on ``workers``. Returns one result per (agent,
    condition), in that order.
    """
    from sb3_davnav.common.progress import progress_bar

    check_int("workers", workers, 1, max_processes())
    jobs = []  # (agent spec, env config of the condition, condition, episodes)
    for spec in agents:
        for condition in conditions:
            config = replace(spec.env.for_condition(condition), max_episode_steps=max_episode_steps)
            jobs.append((spec, config, condition, fixed_episodes(config, num_episodes)))
    total = sum(len(job[3]) for job in jobs)
    records: list[list[dict]] = [[] for _ in jobs]
    with progress_bar(total=total, desc="evaluate", unit="episode", disable=not progress, dynamic_ncols=True) as bar:
        if workers == 1:
            for i, (spec, config, _condition, episodes) in enumerate(jobs):
                bar.set_postfix_str(f"{spec.label} {_condition.sounds}/{_condition.scenario}")
                records[i], _ = evaluate_in_process(make_agent(spec), config, episodes, progress=bar.update)
        else:
            # Small chunks keep every worker busy to the end; spawn, not fork: forking a
            # process that holds torch's thread pools can deadlock.
            chunk = max(1, math.ceil(total / (workers * 4)))
            spawn = get_context("spawn")
            with ProcessPoolExecutor(workers, mp_context=spawn, initializer=one_thread_in_workers) as pool:
                futures = {}
                for i, (spec, config, _condition, episodes) in enumerate(jobs):
                    for start in range(0, len(episodes), chunk):
                        part = episodes[start : start + chunk]
                        futures[pool.submit(_worker_run, spec, config, part)] = i
                for future in as_completed(futures):
                    part_records = future.result()
                    records[futures[future]].extend(part_records)
                    bar.update(len(part_records))
    results = []
    for (spec, config, condition, _episodes), recs in zip(jobs, records):
        recs.sort(key=lambda r: r["episode_id"])
        results.append(EvaluationResult(spec.label, spec.name, config, condition, recs))
    return results


# ---------------------------------------------------------------------------- tables
def markdown_tables(results: Sequence[EvaluationResult], intervals: bool = True) -> str:
    """Markdown tables in the thesis's layout: one per (task, scenes, scene split, audio),
    a row per agent, and per sound split the columns SPL, SR, SNA (static) or DSPL, SR,
    DSNA (dynamic), in percent, each with its 95 % interval (``74.0 [61.9, 84.0]``;
    ``intervals=False``: the means alone). Results of truncated episodes (an env with
    ``max_episode_steps``) get their own table, whose title says at how many decisions."""
    groups: dict[tuple, list[EvaluationResult]] = {}
    for result in results:
        key = (result.env.task, result.env.scenes, result.condition.scene_split, result.condition.scenario,
               result.env.max_episode_steps)
        groups.setdefault(key, []).append(result)
    blocks = []
    for (task, scenes, scene_split, scenario, truncated), group in groups.items():
        sounds = [s for s in SOUNDS if any(r.condition.sounds == s for r in group)]
        metrics = TABLE_METRICS[task]
        counts = sorted({len(r._groups()[0]) for r in group})
        # Rows of several seeds (a benchmark's models) beside rows of one (its baselines).
        seeds = sorted({len(r._groups()) for r in group if len(r._groups()) > 1})
        over = f", models: the mean over {'/'.join(map(str, seeds))} seeds" if seeds else ""
        how = (" (over seeds and episodes; rows of one seed: Wilson for SR, bootstrap for the rest)" if seeds
               else " (Wilson for SR, bootstrap for the rest)")
        title = (
            f"**{task.capitalize()} AudioGoal, {scenario} audio** - {scenes}, {scene_split} scenes, "
            f"{'/'.join(map(str, counts))} episodes per split{over}, deterministic actions"
            + (f", episodes truncated at {truncated} decisions (not the task's 500 primitive steps)" if truncated
               else "")
            + (f"; [95 % interval]{how}" if intervals else "")
        )
        header = ["Model"] + [f"{s.capitalize()} {name}" for s in sounds for _key, name in metrics]
        lines = [title, "", "| " + " | ".join(header) + " |", "|:--" + "|--:" * (len(header) - 1) + "|"]
        rows: dict[str, dict[str, EvaluationResult]] = {}
        for result in group:
            rows.setdefault(result.label, {})[result.condition.sounds] = result
        for label, by_sounds in rows.items():
            cells = [label]
            for s in sounds:
                summary = by_sounds[s].summary if s in by_sounds else {}
                bounds = by_sounds[s].intervals if s in by_sounds and intervals else {}
                cells += [format_interval(summary.get(key, float("nan")), bounds.get(key)) for key, _name in metrics]
            lines.append("| " + " | ".join(cells) + " |")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n"


CSV_COLUMNS = (
    "model", "agent", "task", "env_id", "scenes", "fold", "unheard_classes", "scene_split", "sounds", "scenario",
    "episodes",
    "success", "spl", "sna", "dspl", "dsna", "num_actions", "decisions", "path_length", "reward", "collisions",
    *(f"{key}_{end}" for key in INTERVAL_METRICS for end in ("low", "high")),
)


def write_results(results: Sequence[EvaluationResult], output_dir: str | os.PathLike) -> dict[str, Path]:
    """Write ``results.md`` (the tables), ``results.csv`` (one row per agent and condition,
    metrics as fractions, with the bounds of their 95 % intervals in ``<metric>_low`` and
    ``<metric>_high``) and ``episodes.json`` (every episode's record, to recompute them) to
    ``output_dir``."""
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"markdown": out / "results.md", "csv": out / "results.csv", "episodes": out / "episodes.json"}
    write_text_atomic(paths["markdown"], markdown_tables(results))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_COLUMNS)
    writer.writeheader()
    episodes = []
    for r in results:
        writer.writerow(r.csv_row())
        labels = r.labels()
        episodes += [{**labels, **record} for record in r.records]
    write_text_atomic(paths["csv"], buffer.getvalue())
    write_text_atomic(paths["episodes"], json.dumps(episodes, indent=1))
    return paths

