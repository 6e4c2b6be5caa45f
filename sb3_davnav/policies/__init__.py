"""Policies for audio-visual navigation: features extractors, the GRU actor-critic with
action masking, and DAVNavPPO (RecurrentPPO with padding-aware training and the
auxiliary spectrogram loss)."""

from sb3_davnav.policies.extractors import (
    PROFILES,
    AVNavExtractor,
    AVWaNExtractor,
    DAVNavExtractor,
    SpatialAudioEncoder,
)
from sb3_davnav.policies.ppo import DAVNavPPO, PaddingAwareDictRolloutBuffer, linear_schedule
from sb3_davnav.policies.recurrent import (
    RECURRENT_TYPES,
    AVNavPolicy,
    AVWaNPolicy,
    DAVNavPolicy,
    GRUPolicy,
    masked_logits,
)

__all__ = [
    "PROFILES",
    "RECURRENT_TYPES",
    "AVNavExtractor",
    "AVNavPolicy",
    "AVWaNExtractor",
    "AVWaNPolicy",
    "DAVNavExtractor",
    "DAVNavPPO",
    "DAVNavPolicy",
    "GRUPolicy",
    "PaddingAwareDictRolloutBuffer",
    "SpatialAudioEncoder",
    "linear_schedule",
    "masked_logits",
]
