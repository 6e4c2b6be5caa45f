"""Training recipes: *how* an agent is trained, never *what* it is evaluated on.

The evaluated task is always the thesis's (STOP required, 500 primitive steps, its metrics,
its fixed episode sets); a recipe only decides the training: PPO's settings, training-only
env kwargs (reward shaping, the oracle's action in ``info``), options of the policy, a
cloning of the oracle first and a curriculum. Two are named: ``thesis`` (the thesis's
settings exactly, for a GPU and 7.5M steps) and ``cpu`` (the default of ``sb3-davnav
train``, the quickstart and ``zoo_configs/*_small.yml``: it learns the task in minutes on
two CPU cores). What each piece of ``cpu`` is, and what it bought in the ablations:
``docs/learning.md``.

    from sb3_davnav.training.recipes import recipe
    recipe("cpu").hyperparams["learning_rate"]  # as a zoo file has them ("lin_1.0"...):
    DAVNavPPO("DAVNavPolicy", venv, **sb3_davnav.formats.zoo.scheduled(recipe("cpu").hyperparams))
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from sb3_davnav.common.errors import InputError
from sb3_davnav.common.validation import check_choice, check_int, check_number

# Cloning the oracle (sb3_davnav.training.dagger.clone_oracle): decisions recorded in
# all, in how many DAgger rounds, the oracle's share of the first round's decisions, the
# cloning's epochs per round, sequences and learning rate, every how many epochs the
# policy is evaluated on validation episodes (0: only at the end of each round), the
# weight of the STOP labels in the cross-entropy (1: as any other), and in DAgger's rounds
# after the first the most decisions of an episode the learner acts before the oracle
# takes over (0: no horizon).
CLONING_DEFAULTS: dict[str, Any] = {
    "decisions": 20_000,
    "rounds": 1,
    "oracle_share": 0.5,
    "epochs": 12,
    "learning_rate": 1e-3,
    "sequence_length": 64,
    "sequences_per_batch": 16,
    "eval_every": 4,
    "stop_weight": 1.0,
    "learner_horizon": 0,
}


def cloning_settings(settings: Mapping[str, Any]) -> dict[str, Any]:
    """``settings`` over :data:`CLONING_DEFAULTS`, checked; InputError (a ValueError) naming a bad key."""
    if not isinstance(settings, Mapping):
        raise InputError(f"the cloning settings must be a mapping of {', '.join(CLONING_DEFAULTS)}, got {settings!r}")
    unknown = sorted(set(settings) - set(CLONING_DEFAULTS))
    if unknown:
        raise InputError(f"unknown cloning setting(s) {', '.join(unknown)}; allowed: {', '.join(CLONING_DEFAULTS)}")
    out = {**CLONING_DEFAULTS, **settings}
    for name in ("decisions", "rounds", "epochs", "sequence_length", "sequences_per_batch"):
        out[name] = check_int(name, out[name], 1)
    for name in ("eval_every", "learner_horizon"):  # 0: off
        out[name] = check_int(name, out[name], 0)
    out["oracle_share"] = check_number("oracle_share", out["oracle_share"], 0.0, 1.0)
    out["learning_rate"] = check_number("learning_rate", out["learning_rate"], 0.0, low_open=True)
    out["stop_weight"] = check_number("stop_weight", out["stop_weight"], 0.0, low_open=True)
    return out


__all__ = ["CLONING_DEFAULTS", "RECIPES", "Recipe", "cloning_settings", "recipe"]


@dataclass(frozen=True)
class Recipe:
    """One way to train: PPO's arguments over the thesis's defaults (``hyperparams``, with
    rl-zoo's ``lin_<x>`` schedules), training-only env kwargs, features-extractor and other
    policy options, a behaviour-cloning warm start (``cloning``, keys of
    ``sb3_davnav.training.recipes.CLONING_DEFAULTS``; empty: none), the number of envs, and the entropy
    coefficient of each model kind when it differs from ``hyperparams``."""

    name: str
    summary: str
    hyperparams: Mapping[str, Any] = field(default_factory=dict)
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    extractor_kwargs: Mapping[str, Any] = field(default_factory=dict)
    policy_kwargs: Mapping[str, Any] = field(default_factory=dict)
    cloning: Mapping[str, Any] = field(default_factory=dict)
    n_envs: int = 5
    thesis_entropy: bool = True  # take each model kind's own entropy coefficient (0.2 AV-Nav)
    timesteps: int = 7_500_000  # PPO steps when the run does not say (the thesis: 10k updates x 150 x 5)


#: The training recipes by name: ``thesis`` (the thesis's PPO exactly) and ``cpu`` (cloning
#: the oracle first; the default of ``sb3-davnav train`` and of the quickstart).
RECIPES: dict[str, Recipe] = {
    "thesis": Recipe(
        name="thesis",
        summary="the thesis's PPO settings, reward and models exactly (for a GPU and 7.5M steps)",
    ),
    "cpu": Recipe(
        name="cpu",
        summary="behaviour cloning of the oracle (PPO after it optional, with a cloning term); "
        "the raw spectrogram through a spectrum audio encoder, no mask features (learns in minutes on 2 cores)",
        hyperparams={
            "learning_rate": 1e-4,
            "clip_range": 0.1,
            "n_steps": 128,
            "batch_size": 256,
            "n_epochs": 4,
            "ent_coef": 0.01,
            # The fine-tuning that led on validation (docs/ablations/finetune.md): the value
            # head learns alone for 30 updates at 1e-3, and the cloning term decays from 1.0
            # to 0 over the run (imitation early, the task's reward alone at the end).
            "cloning_coef": "lin_1.0",
            "value_warmup": 30,
            "value_warmup_lr": 1e-3,
        },
        env_kwargs={"oracle_actions": True},
        extractor_kwargs={"audio_normalization": "none", "audio_encoder": "spectrum", "mask_features": False},
        policy_kwargs={"ortho_init": False},
        cloning={"decisions": 20_000, "rounds": 1, "oracle_share": 0.5, "epochs": 12, "eval_every": 4},
        n_envs=4,
        thesis_entropy=False,
        timesteps=0,
    ),
}


def recipe(name: str) -> Recipe:
    """The recipe called ``name`` (``thesis`` or ``cpu``)."""
    return RECIPES[check_choice("recipe", name, RECIPES)]
