"""Complex audio scenarios (thesis section 5.3, Algorithm 1).

Per episode: a second sound plays at the target's position in 50 % of episodes (convolved
with the target's RIR at full amplitude), and a distractor is enabled in 50 % of episodes,
at a random node other than the agent's and the source's, with a random sound of the same
split other than the target and the second sound. Per step: an enabled distractor is
audible with probability 0.5, and SpecAugment draws one of {none, frequency, time, both}
uniformly; the masks take the spectrogram's mean value.

The per-episode draws are part of an episode's record (:class:`EpisodeScenario`, drawn by
:func:`draw_scenario` with the :class:`ScenarioConfig` probabilities), so they live with the
episodes in :mod:`sb3_davnav.datasets.episodes`; this module adds the per-step SpecAugment.
"""

from __future__ import annotations

import numpy as np

from sb3_davnav.datasets.episodes import EpisodeScenario, ScenarioConfig, draw_scenario

__all__ = ["SPEC_AUGMENT_MODES", "EpisodeScenario", "ScenarioConfig", "draw_scenario", "spec_augment"]

SPEC_AUGMENT_MODES: tuple[str, ...] = ("none", "frequency", "time", "both")


def spec_augment(
    spectrogram: np.ndarray, rng: np.random.Generator, frequency_mask: int, time_mask: int
) -> tuple[np.ndarray, str]:
    """Apply one SpecAugment draw to a (F, T, C) spectrogram; returns (new array, mode).

    A frequency mask covers ``f ~ U{0..F-1}`` consecutive bins from ``f0 ~ U{0..bins-f}``;
    a time mask likewise with ``T`` over frames. Masked cells take the spectrogram's mean.
    """
    mode = SPEC_AUGMENT_MODES[int(rng.integers(len(SPEC_AUGMENT_MODES)))]
    if mode == "none":
        return spectrogram, mode
    out = np.array(spectrogram, dtype=np.float32, copy=True)
    value = np.float32(spectrogram.mean())
    bins, frames = out.shape[0], out.shape[1]
    if mode in ("frequency", "both") and frequency_mask > 0:
        f = int(rng.integers(0, min(frequency_mask, bins)))
        f0 = int(rng.integers(0, bins - f + 1))
        out[f0 : f0 + f] = value
    if mode in ("time", "both") and time_mask > 0:
        t = int(rng.integers(0, min(time_mask, frames)))
        t0 = int(rng.integers(0, frames - t + 1))
        out[:, t0 : t0 + t] = value
    return out, mode
