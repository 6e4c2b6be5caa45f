"""Complex audio scenarios (thesis section 5.3, Algorithm 1).

Per episode: a second sound plays at the target's position in 50 % of episodes (convolved
with the target's RIR at full amplitude), and a distractor is enabled in 50 % of episodes,
at a random node other than the agent's and the source's, with a random sound of the same
split other than the target and the second sound. Per step: an enabled distractor is
audible with probability 0.5, and SpecAugment draws one of {none, frequency, time, both}
uniformly; the masks take the spectrogram's mean value.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ScenarioConfig", "EpisodeScenario", "draw_scenario", "spec_augment", "SPEC_AUGMENT_MODES"]

SPEC_AUGMENT_MODES: tuple[str, ...] = ("none", "frequency", "time", "both")


@dataclass(frozen=True)
class ScenarioConfig:
    """The probabilities and mask sizes of the complex scenarios."""

    second_sound_probability: float = 0.5
    distractor_probability: float = 0.5
    distractor_audible_probability: float = 0.5
    frequency_mask: int = 12  # F, in spectrogram bins
    time_mask: int | None = None  # T, in frames; None = 32 at 44.1 kHz, 12 at 16 kHz

    def __post_init__(self) -> None:
        for name in ("second_sound_probability", "distractor_probability", "distractor_audible_probability"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"ScenarioConfig.{name} must be in [0, 1], got {value}")
        if self.frequency_mask < 0 or (self.time_mask is not None and self.time_mask < 0):
            raise ValueError("ScenarioConfig mask sizes must be >= 0")

    def time_mask_for(self, sample_rate: int) -> int:
        if self.time_mask is not None:
            return self.time_mask
        return 32 if sample_rate > 30000 else 12


@dataclass(frozen=True)
class EpisodeScenario:
    """What one episode's complex scenario drew: None where a part is off."""

    second_sound: str | None = None
    distractor_sound: str | None = None
    distractor_node: int | None = None

    def to_dict(self) -> dict:
        return {
            "second_sound": self.second_sound,
            "distractor_sound": self.distractor_sound,
            "distractor_node": self.distractor_node,
        }

    @classmethod
    def from_dict(cls, d: dict | None) -> EpisodeScenario:
        d = d or {}
        node = d.get("distractor_node")
        return cls(d.get("second_sound"), d.get("distractor_sound"), None if node is None else int(node))


def draw_scenario(
    rng: np.random.Generator,
    config: ScenarioConfig,
    sounds: list[str],
    target: str,
    num_nodes: int,
    agent_node: int,
    source_node: int,
) -> EpisodeScenario:
    """Draw an episode's second sound and distractor from ``sounds`` (the split's sounds)."""
    others = [s for s in sounds if s != target]
    second = None
    if others and rng.random() < config.second_sound_probability:
        second = others[int(rng.integers(len(others)))]
    distractor_sound = distractor_node = None
    if rng.random() < config.distractor_probability:
        pool = [s for s in others if s != second]
        nodes = [n for n in range(num_nodes) if n not in (agent_node, source_node)]
        if pool and nodes:
            distractor_sound = pool[int(rng.integers(len(pool)))]
            distractor_node = int(nodes[int(rng.integers(len(nodes)))])
    return EpisodeScenario(second, distractor_sound, distractor_node)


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
