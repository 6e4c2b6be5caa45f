"""The arguments of :class:`~sb3_davnav.envs.audiogoal.AudioGoalEnv`, checked: each function
takes what a user passed and returns what the env keeps, or raises naming the field."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_davnav.common.errors import InputError, InputTypeError
from sb3_davnav.common.validation import check_choice, check_int, check_number
from sb3_davnav.datasets.base import SceneSource
from sb3_davnav.datasets.embedded import FAMILIES, EmbeddedSceneSource
from sb3_davnav.datasets.episodes import MIN_START_HOPS, Episode, ScenarioConfig, split_role
from sb3_davnav.world.sound_families import FAMILY_SEED
from sb3_davnav.world.sounds import PITCH_FACTORS, SPLIT_RULES, SPLITS, SoundBank, check_fold

SPECTROGRAM_HIGH = 30.0  # log1p magnitudes stay far below this


def _check_pair(name: str, value: Any, what: str = "") -> None:
    """Raise :class:`InputTypeError` unless ``value`` is a pair (not a string)."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise InputTypeError(f"{name} must be a pair (low, high){what}, got {value!r}")


def check_start_hops(value: Any) -> tuple[int, int | None]:
    """``(low, high)`` with ``MIN_START_HOPS <= low``, high None or ``>= low``."""
    if value is None:
        return (MIN_START_HOPS, None)
    _check_pair("start_hops", value)
    low = check_int("start_hops low", value[0], 1)
    high = None if value[1] is None else check_int("start_hops high (None for no bound)", value[1], low)
    return low, high


def check_pitch_range(value: Any) -> tuple[float, float] | None:
    """``(low, high)`` pitch factors within :data:`PITCH_FACTORS`, ``low <= high``; None off."""
    if value is None:
        return None
    _check_pair("pitch_range", value, " of pitch factors")
    low = check_number("pitch_range low", value[0], PITCH_FACTORS[0], PITCH_FACTORS[1])
    high = check_number("pitch_range high", value[1], low, PITCH_FACTORS[1])
    return (low, high) if (low, high) != (1.0, 1.0) else None


def scene_source(scenes: str | SceneSource) -> SceneSource:
    """The scene source an env's ``scenes`` names: an embedded family by name, or a source."""
    if isinstance(scenes, str):
        check_choice("scenes", scenes, sorted(FAMILIES))
        return EmbeddedSceneSource(scenes)
    if not isinstance(scenes, SceneSource):
        raise InputTypeError(f"scenes must be one of {sorted(FAMILIES)} or a SceneSource, got {scenes!r}")
    return scenes


def sound_bank(
    sounds: Any, sound_split: str, sound_split_file: str | None, sound_split_rule: str, sound_fold: int | str | None,
    sound_classes: int | None = None, sound_family_seed: int = FAMILY_SEED,
) -> tuple[SoundBank, str]:
    """(bank, split) of an env's sound kwargs: a split of the default bank (or of a diverse
    one, with ``sound_classes`` training classes), a folder of wav files or a
    :class:`SoundBank`, in ``sound_fold``'s splits; the split must hold a sound."""
    if sound_classes is not None or sound_family_seed != FAMILY_SEED:
        sounds, sound_split = diverse_bank(sounds, sound_split_rule, sound_fold, sound_classes, sound_family_seed)
    bank, split = _bank_and_split(sounds, sound_split, sound_split_file, sound_split_rule, sound_fold)
    if not bank.names(split):
        raise ValueError(f"sound split {split!r} of the sound bank is empty")
    return bank, split


def _bank_and_split(
    sounds: Any, sound_split: str, sound_split_file: str | None, sound_split_rule: str, sound_fold: int | str | None
) -> tuple[SoundBank, str]:
    check_choice("sound_split_rule", sound_split_rule, SPLIT_RULES)
    fold = check_fold(sound_fold)
    if isinstance(sounds, SoundBank):
        if sound_fold is not None and fold != sounds.fold:
            raise InputError(f"sound_fold={sound_fold!r}: a SoundBank has its own fold ({sounds.fold!r}); "
                             "make the bank with that fold or leave sound_fold out")
        return sounds, check_choice("sound_split", sound_split, SPLITS)
    if isinstance(sounds, str) and sounds in SPLITS:
        if sound_split_file is not None:
            raise ValueError("sound_split_file needs sounds=<a folder of wav files>")
        return SoundBank.default(sound_split_rule, fold), sounds
    if isinstance(sounds, (str, os.PathLike)) and Path(sounds).expanduser().is_dir():
        bank = SoundBank.from_path(sounds, sound_split_file, sound_split_rule, fold)
        return bank, check_choice("sound_split", sound_split, SPLITS)
    hint = {"train": " ('train' is a scene split: the training sounds are 'heard')",
            "test": " ('test' is a scene split: the test sounds are 'unheard')"}.get(str(sounds), "")
    raise ValueError(
        f"sounds must be one of {list(SPLITS)}, a folder of wav files or a SoundBank, got {sounds!r}"
        + (hint or (" (no such folder)" if isinstance(sounds, (str, os.PathLike)) else ""))
    )


def check_bare_env(action_space: str, waypoint_grid: int, maps: Sequence[str]) -> None:
    """The wrapper kwargs, which the bare env only takes at their defaults."""
    if action_space != "raw" or waypoint_grid != 3 or tuple(maps) != ():
        raise ValueError(
            "action_space, waypoint_grid and maps other than the defaults are applied by "
            "wrappers: make the env with gymnasium.make('AudioGoal-v0', ...) or wrap it with "
            "sb3_davnav.envs.wrappers (got "
            f"action_space={action_space!r}, waypoint_grid={waypoint_grid!r}, maps={maps!r})"
        )


def dynamic_fraction(fraction: float | None, dynamic: bool, split: str) -> float:
    """The share of episodes with a moving source: by default 0.5 on a training split, 1.0 on
    any other, when sources move; none when they do not."""
    if fraction is None:
        fraction = (0.5 if split_role(split) == "train" else 1.0) if dynamic else 0.0
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"dynamic_fraction must be in [0, 1], got {fraction!r}")
    if not dynamic and fraction > 0:
        raise ValueError(f"dynamic_fraction={fraction} needs dynamic=True (use DynamicAudioGoal-v0)")
    return float(fraction)


def scenario_config(complex_scenarios: bool | ScenarioConfig | None) -> ScenarioConfig | None:
    """The complex scenarios' settings: the thesis's for True, none for False."""
    if complex_scenarios is True:
        return ScenarioConfig()
    if complex_scenarios is False or complex_scenarios is None:
        return None
    if isinstance(complex_scenarios, ScenarioConfig):
        return complex_scenarios
    raise ValueError(f"complex_scenarios must be a bool or a ScenarioConfig, got {complex_scenarios!r}")


def observation_space(sample_rate: int) -> spaces.Dict:
    """Depth (128 x 128, normalised) and the binaural spectrogram of the scene's audio rate."""
    from sb3_davnav.world.spectrogram import spectrogram_shape

    return spaces.Dict({
        "depth": spaces.Box(0.0, 1.0, (128, 128, 1), np.float32),
        "spectrogram": spaces.Box(0.0, SPECTROGRAM_HIGH, spectrogram_shape(sample_rate), np.float32),
    })


def check_episodes(episodes: str | Sequence[Episode] | None) -> str | list[Episode] | None:
    """An env's ``episodes``: None (sampled), ``"fixed"`` or a non-empty list of :class:`Episode`."""
    if episodes is None:
        return None
    if isinstance(episodes, str):
        return check_choice("episodes", episodes, ["fixed"])
    given = list(episodes) if isinstance(episodes, (list, tuple)) else None
    wrong = None if given is None else next((e for e in given if not isinstance(e, Episode)), None)
    if given is None or wrong is not None:
        found = type(episodes).__name__ if given is None else f"a list holding {type(wrong).__name__}"
        raise InputError(f"episodes must be None, 'fixed' or a list of Episode, got {found}")
    if not given:
        raise ValueError("episodes must not be empty")
    return given


def diverse_bank(
    sounds: Any, rule: str, fold: int | str | None, sound_classes: int | None, seed: int
) -> tuple[Any, str]:
    """(the diverse bank, its split) of the kwargs ``sound_classes`` and ``sound_family_seed``."""
    if not (isinstance(sounds, str) and sounds in SPLITS):
        raise InputError(f"sound_classes={sound_classes!r} makes a procedural bank: sounds must be one of "
                         f"{list(SPLITS)}, got {sounds!r}")
    if sound_classes is None:
        raise InputError(f"sound_family_seed={seed!r} needs sound_classes (the training classes of a diverse bank)")
    return SoundBank.default(rule, check_fold(fold), sound_classes, seed), sounds


def rewards(scale: float, slack: float, success: float, wrong_stop: float) -> tuple[float, float, float, float]:
    """The reward's terms (:mod:`sb3_davnav.envs.reward`), each a finite number."""
    return (check_number("reward_scale", scale), check_number("slack_reward", slack),
            check_number("success_reward", success), check_number("wrong_stop_reward", wrong_stop))


def check_probability(name: str, value: float) -> float:
    """``value`` in [0, 1]."""
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be in [0, 1], got {value!r}")
    return float(value)
