"""Policies for audio-visual navigation: features extractors and the GRU actor-critic with
action masking. The algorithm that trains them, ``DAVNavPPO``, is in
:mod:`sb3_davnav.algorithms` (also ``sb3_davnav.DAVNavPPO``)."""

from sb3_davnav.policies.extractors import (
    PROFILES,
    AVNavExtractor,
    AVWaNExtractor,
    DAVNavExtractor,
    SpatialAudioEncoder,
)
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
    "DAVNavPolicy",
    "GRUPolicy",
    "SpatialAudioEncoder",
    "masked_logits",
]
