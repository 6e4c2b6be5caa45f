"""Agents named as a user names them (on the command line, in a script): model files, run
folders and the baselines, each turned into an :class:`~sb3_davnav.evaluation.evaluate.AgentSpec`
with the env it acts in, every model checked against its env before any evaluation starts."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_davnav.common.errors import InputError
from sb3_davnav.common.validation import MAX_SEED, check_choice, check_device, check_int
from sb3_davnav.envs.kinds import MODEL_KINDS, SCENE_FAMILIES, EnvConfig, env_config_for
from sb3_davnav.evaluation.evaluate import BASELINES, AgentSpec
from sb3_davnav.formats.model_files import (
    check_model_fits_env,
    load_model,
    load_obs_normalizer,
    read_env_config,
    resolve_model_path,
)
from sb3_davnav.world.sounds import check_fold

__all__ = ["agent_specs", "model_files_of"]


def model_files_of(names: Sequence[str], best: bool = False, last_checkpoint: bool = False) -> list[str]:
    """Model files for the agents named (baselines kept by name): a run folder (rl-zoo's or
    ``sb3-davnav train``'s) gives the model rl-zoo's enjoy would load, or with ``best`` /
    ``last_checkpoint`` (rl-zoo's --load-best, --load-last-checkpoint) that one; which file was
    taken is said on stderr."""
    if best and last_checkpoint:
        raise InputError("--load-best and --load-last-checkpoint exclude each other")
    choice = "best" if best else "last-checkpoint" if last_checkpoint else None
    out = []
    for name in names:
        if name in BASELINES:
            out.append(name)
            continue
        path, note = resolve_model_path(name, choice if Path(name).suffix != ".zip" else None)
        if note:
            print(note, file=sys.stderr)
        out.append(str(path))
    return out


def agent_specs(
    names: Sequence[str], device: str | None = None, trust: bool = False, task: str | None = None,
    scenes: str | None = None, sound_fold: int | str | None = None, like: str | None = None, seed: int | None = None,
) -> list[AgentSpec]:
    """The agents ``names`` (model files and :data:`BASELINES`), each with the env it acts in:
    a model's own (``task``, ``scenes``, ``sound_fold`` override it), the baselines' that of
    the first model, or of the model kind ``like`` (AV-Nav's when no model is named). Two
    models of one label are told apart by file; ``seed`` is the baselines' seed."""
    device = check_device("--device", device or AgentSpec.device)
    specs: list[AgentSpec] = []
    model_envs: list[EnvConfig] = []
    for name in names:
        if name in BASELINES:
            continue
        env_cfg, label = _model_env(name, device, trust, task, scenes, sound_fold)
        model_envs.append(env_cfg)
        specs.append(AgentSpec(name, env_cfg, label, device=device, trust_model_file=trust))
    if like is not None or not model_envs:
        kind = check_choice("model", like or "avnav", MODEL_KINDS)
        given: dict[str, Any] = {k: v for k, v in (("task", task), ("scenes", scenes)) if v}
        baseline_env = env_config_for(kind, **given)  # env_config_for's own defaults for the rest
        if sound_fold is not None:
            baseline_env.kwargs["sound_fold"] = check_fold(sound_fold, "--sound-fold")
    else:
        baseline_env = model_envs[0]
    labels = [s.label for s in specs]
    for spec in specs:  # two models of one kind: tell them apart by file
        if labels.count(spec.label) > 1:
            spec.label = f"{spec.label} [{Path(spec.name).stem}]"
    seed = AgentSpec.seed if seed is None else check_int("--seed", seed, 0, MAX_SEED)
    return [AgentSpec(name, baseline_env, seed=seed) if name in BASELINES else specs.pop(0) for name in names]


def _model_env(
    name: str, device: str, trust: bool, task: str | None, scenes: str | None, sound_fold: int | str | None
) -> tuple[EnvConfig, str]:
    """(env, label) of the model file ``name``, checked: its env builds and fits the model."""
    model = load_model(name, device=device, trust=trust)
    load_obs_normalizer(name)  # its VecNormalize statistics too: refused now, not in the evaluation's workers
    env_cfg, meta = read_env_config(name, model, trust=trust)
    if task:
        env_cfg = env_cfg.with_task(task)
    if scenes:
        env_cfg.kwargs["scenes"] = check_choice("scenes", scenes, SCENE_FAMILIES)
    if sound_fold is not None:
        env_cfg.kwargs["sound_fold"] = check_fold(sound_fold, "--sound-fold")
    try:
        env = env_cfg.make()
    except ValueError as error:
        raise InputError(f"{name}: its env cannot be built ({error})") from None
    try:
        check_model_fits_env(model, env, name)
    finally:
        env.close()
    return env_cfg, meta.get("label") or Path(name).stem
