"""Training algorithms, one module each (as Stable-Baselines3 keeps one folder per
algorithm): :class:`DAVNavPPO`, sb3-contrib's RecurrentPPO with padding-aware training, the
auxiliary spectrogram loss and the optional cloning term."""

from sb3_davnav.algorithms.ppo import (
    DAVNavPPO,
    PaddingAwareDictRolloutBuffer,
    PaddingAwareSamples,
    linear_schedule,
)

__all__ = ["DAVNavPPO", "PaddingAwareDictRolloutBuffer", "PaddingAwareSamples", "linear_schedule"]
