"""Features extractors of the AV-Nav, AV-WaN and DAV-Nav agents.

Every extractor reads a ``spaces.Dict`` of float32, channels-last boxes and returns the
concatenation of one embedding per encoder. The boxes are not images to SB3 (no /255, no
transposing): each encoder permutes its input to channels-first itself. Their building
blocks (layouts, encoders, the spatial audio encoder) are in :mod:`sb3_davnav.policies.layers`,
and importable from here too.

Two profiles: ``"full"`` is the thesis model (512-d embeddings, 32/64/32 channels);
``"small"`` keeps the layouts with 8/16/16 channels and 128-d embeddings, and swaps the
spatial audio encoder for a cheap one, so that it trains on a CPU
(``python -m sb3_davnav.benchmarks.train`` measures both).

``audio_normalization="log"`` puts the spectrogram on a log scale before every audio
encoder (:class:`SpectrogramNormalization`): the SoundSpaces feature is ``log1p`` of
magnitudes that are mostly tiny (median 0.001, p99 1.3 on the embedded scenes), so in its
raw form the level and the left-right differences the agent must read are squeezed near 0.
``"none"`` (the default, the thesis) feeds the feature as it is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from sb3_davnav.common.validation import check_choice
from sb3_davnav.policies.layers import (
    ACOUSTIC_MAP_LAYOUT,
    AUDIO_ENCODERS,
    AUDIO_NORMALIZATIONS,
    AVNAV_DEPTH_LAYOUT,
    MP3D_LAYOUT,
    MP3D_SPECTROGRAM_HW,
    REPLICA_SPECTROGRAM_HW,
    STRIDE1_LAYOUT,
    THESIS_LAYOUT,
    ConvEncoder,
    Layout,
    PatchConvTranspose2d,
    PhaseUpsampler,
    Resize,
    SpatialAudioEncoder,
    SpectrogramNormalization,
    SpectrumEncoder,
    choose_layout,
    conv_output_size,
    layout_output_hw,
)
from sb3_davnav.policies.temporal import TEMPORAL_ENCODERS, temporal_encoder

ACTION_MASK = "action_mask"

__all__ = [
    # The building blocks, defined in sb3_davnav.policies.layers.
    "ACOUSTIC_MAP_LAYOUT",
    "AUDIO_ENCODERS",
    "AUDIO_NORMALIZATIONS",
    "AVNAV_DEPTH_LAYOUT",
    "MP3D_LAYOUT",
    "MP3D_SPECTROGRAM_HW",
    "PROFILES",
    "PROFILE_SPECS",
    "REPLICA_SPECTROGRAM_HW",
    "STRIDE1_LAYOUT",
    "THESIS_LAYOUT",
    "AVNavExtractor",
    "AVWaNExtractor",
    "ConvEncoder",
    "DAVNavExtractor",
    "Layout",
    "PatchConvTranspose2d",
    "PhaseUpsampler",
    "ProfileSpec",
    "Resize",
    "SpatialAudioEncoder",
    "SpectrogramNormalization",
    "SpectrumEncoder",
    "choose_layout",
    "conv_output_size",
    "layout_output_hw",
    "profile_spec",
]

PROFILES: tuple[str, ...] = ("full", "small")


@dataclass(frozen=True)
class ProfileSpec:
    """Sizes of one profile: conv channels of each encoder, embedding size per encoder,
    channels of the spatial audio encoder, default recurrent hidden size."""

    channels: tuple[int, int, int]
    features_dim: int
    spatial_channels: int
    hidden_size: int


PROFILE_SPECS: dict[str, ProfileSpec] = {
    "full": ProfileSpec(channels=(32, 64, 32), features_dim=512, spatial_channels=32, hidden_size=512),
    "small": ProfileSpec(channels=(8, 16, 16), features_dim=128, spatial_channels=8, hidden_size=128),
}


def profile_spec(profile: str) -> ProfileSpec:
    """The sizes of ``profile``; raises ValueError for an unknown one."""
    return PROFILE_SPECS[check_choice("profile", profile, PROFILES)]


def _box(observation_space: spaces.Dict, key: str, extractor: str) -> spaces.Box:
    """The 3-D (H, W, C) box ``key`` of the observation space, or a ValueError saying what is missing."""
    if not isinstance(observation_space, spaces.Dict):
        raise ValueError(f"{extractor} needs a spaces.Dict observation space, got {type(observation_space).__name__}")
    if key not in observation_space.spaces:
        raise ValueError(
            f"{extractor} needs the observation {key!r}; the space has {sorted(observation_space.spaces)}"
        )
    box = observation_space.spaces[key]
    if not isinstance(box, spaces.Box) or len(box.shape) != 3:
        raise ValueError(f"observation {key!r} must be a 3-D (H, W, C) Box, got {box}")
    return box


def _channels_first(x: th.Tensor) -> th.Tensor:
    """(B, H, W, C) -> a (B, C, H, W) view, i.e. channels-last memory: no copy, and the
    CPU convolution kernels for that layout are the fast ones."""
    return x.permute(0, 3, 1, 2)


class _MultiEncoderExtractor(BaseFeaturesExtractor):
    """Runs one encoder per named input and concatenates their embeddings.

    ``feature_slices`` names the columns of each embedding in the output, e.g. the audio
    embedding an auxiliary decoder reads. With ``mask_features`` the action mask (when the
    space has one) is appended as it is, so the recurrent core knows which waypoints are
    open. ``audio_ablation`` zeroes the spectrogram (and AV-WaN's acoustic map) before every
    encoder, in training and evaluation alike: the control that tells how much a model owes to what it hears.
    """

    # ConvEncoder or SpectrumEncoder: both give mirror_decoder().
    audio_encoder: Any

    def __init__(
        self,
        observation_space: spaces.Dict,
        profile: str,
        audio_normalization: str = "none",
        audio_encoder: str = "cnn",
        mask_features: bool = False,
        audio_ablation: bool = False,
    ) -> None:
        spec = profile_spec(profile)  # validate before building anything
        normalization = SpectrogramNormalization(audio_normalization)
        check_choice("audio_encoder", audio_encoder, AUDIO_ENCODERS + TEMPORAL_ENCODERS)
        super().__init__(observation_space, features_dim=1)  # the real size is set by _finish
        self.profile = profile
        self.spec = spec
        self.audio_normalization = normalization
        self.audio_encoder_kind = audio_encoder
        self.mask_features = bool(mask_features) and ACTION_MASK in observation_space.spaces
        self.audio_ablation = bool(audio_ablation)

    def _spectrogram(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        """The normalized spectrogram (zeros first under ``audio_ablation``), channels first."""
        spectrogram = observations["spectrogram"]
        if self.audio_ablation:
            spectrogram = th.zeros_like(spectrogram)
        return _channels_first(self.audio_normalization(spectrogram))

    def _audio_encoder(
        self, observation_space: spaces.Dict, extractor: str, channels: tuple[int, int, int], dim: int
    ) -> nn.Module:
        if self.audio_encoder_kind == "spectrum":
            box = _box(observation_space, "spectrogram", extractor)
            return SpectrumEncoder(box.shape[2], (box.shape[0], box.shape[1]), dim)
        if self.audio_encoder_kind in TEMPORAL_ENCODERS:  # sb3_davnav.policies.temporal
            box = _box(observation_space, "spectrogram", extractor)
            return temporal_encoder(self.audio_encoder_kind, box.shape[2], (box.shape[0], box.shape[1]), dim)
        return _audio_encoder(observation_space, extractor, channels, dim)

    def _with_mask(self, features: th.Tensor, observations: dict[str, th.Tensor]) -> th.Tensor:
        if not self.mask_features:
            return features
        return th.cat([features, observations[ACTION_MASK].float()], dim=1)

    def _finish(self, names: list[str], dims: list[int]) -> None:
        if self.mask_features:
            mask_size = int(self._observation_space[ACTION_MASK].shape[0])  # type: ignore[index]
            names, dims = [*names, ACTION_MASK], [*dims, mask_size]
        self._features_dim = sum(dims)
        start = 0
        self.feature_slices: dict[str, slice] = {}
        for name, dim in zip(names, dims):
            self.feature_slices[name] = slice(start, start + dim)
            start += dim

    def build_spectrogram_decoder(self) -> nn.Module:
        """A decoder from the audio embedding back to the spectrogram (B, F, T, C), for the
        auxiliary reconstruction loss; it mirrors the audio encoder."""
        decoder = self.audio_encoder.mirror_decoder()
        return nn.Sequential(decoder, _ChannelsLast())


class _ChannelsLast(nn.Module):
    def forward(self, x: th.Tensor) -> th.Tensor:
        return x.permute(0, 2, 3, 1)


def _audio_encoder(
    observation_space: spaces.Dict, extractor: str, channels: tuple[int, int, int], dim: int
) -> ConvEncoder:
    box = _box(observation_space, "spectrogram", extractor)
    hw = (box.shape[0], box.shape[1])
    layout = choose_layout(hw, (THESIS_LAYOUT, MP3D_LAYOUT, STRIDE1_LAYOUT), "spectrogram")
    return ConvEncoder(box.shape[2], hw, channels, layout, dim)


def _map_encoder(
    observation_space: spaces.Dict, key: str, extractor: str, channels: tuple[int, int, int], dim: int,
    layouts: tuple[Layout, ...], extra_channels: int = 0,
) -> ConvEncoder:
    box = _box(observation_space, key, extractor)
    hw = (box.shape[0], box.shape[1])
    return ConvEncoder(box.shape[2] + extra_channels, hw, channels, choose_layout(hw, layouts, key), dim)


class AVNavExtractor(_MultiEncoderExtractor):
    """AV-Nav (Chen et al. 2020): a depth CNN and an audio CNN, each to 512 (full profile),
    concatenated -> (B, 1024).

    Full profile: depth channels 32/64/64, kernels 8/4/3, strides 4/2/2; audio channels
    32/64/64 with the spectrogram's layout. Reads "depth" (H, W, 1) in [0, 1] and
    "spectrogram" (F, T, 2).
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        profile: str = "full",
        audio_normalization: str = "none",
        audio_encoder: str = "cnn",
        mask_features: bool = False,
        audio_ablation: bool = False,
    ) -> None:
        super().__init__(observation_space, profile, audio_normalization, audio_encoder, mask_features, audio_ablation)
        c = self.spec.channels
        channels = (c[0], c[1], c[1])  # AV-Nav's third conv keeps 64 channels
        dim = self.spec.features_dim
        self.depth_encoder = _map_encoder(
            observation_space,
            "depth",
            "AVNavExtractor",
            channels,
            dim,
            (AVNAV_DEPTH_LAYOUT, MP3D_LAYOUT, STRIDE1_LAYOUT),
        )
        self.audio_encoder = self._audio_encoder(observation_space, "AVNavExtractor", channels, dim)
        self._finish(["depth", "audio"], [dim, dim])

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        depth = self.depth_encoder(_channels_first(observations["depth"]))
        audio = self.audio_encoder(self._spectrogram(observations))
        return self._with_mask(th.cat([depth, audio], dim=1), observations)


class AVWaNExtractor(_MultiEncoderExtractor):
    """AV-WaN (Chen et al. 2021): geometric-map CNN, acoustic-map CNN and audio CNN, each to
    512 (full profile), concatenated -> (B, 1536).

    Full profile: channels 32/64/32; geometric map kernels 8/4/3 strides 4/2/1 (200x200);
    acoustic map kernels 5/3/3 strides 2/1/1. Reads "geometric_map" (M, M, 2),
    "acoustic_map" (A, A, 1) and "spectrogram" (F, T, 2).
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        profile: str = "full",
        audio_normalization: str = "none",
        audio_encoder: str = "cnn",
        mask_features: bool = False,
        audio_ablation: bool = False,
    ) -> None:
        super().__init__(observation_space, profile, audio_normalization, audio_encoder, mask_features, audio_ablation)
        c, dim = self.spec.channels, self.spec.features_dim
        self.geometric_map_encoder = _map_encoder(
            observation_space, "geometric_map", "AVWaNExtractor", c, dim, (THESIS_LAYOUT, MP3D_LAYOUT, STRIDE1_LAYOUT)
        )
        self.acoustic_map_encoder = _map_encoder(
            observation_space, "acoustic_map", "AVWaNExtractor", c, dim, (ACOUSTIC_MAP_LAYOUT, STRIDE1_LAYOUT)
        )
        self.audio_encoder = self._audio_encoder(observation_space, "AVWaNExtractor", c, dim)
        self._finish(["geometric_map", "acoustic_map", "audio"], [dim, dim, dim])

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        geometric = self.geometric_map_encoder(_channels_first(observations["geometric_map"]))
        acoustic_map = observations["acoustic_map"]
        if self.audio_ablation:  # the acoustic map is made of what the agent heard
            acoustic_map = th.zeros_like(acoustic_map)
        acoustic = self.acoustic_map_encoder(_channels_first(acoustic_map))
        audio = self.audio_encoder(self._spectrogram(observations))
        return self._with_mask(th.cat([geometric, acoustic, audio], dim=1), observations)


class DAVNavExtractor(_MultiEncoderExtractor):
    """DAV-Nav (the thesis): depth encoder, audio encoder, and an audio-visual fusion
    encoder over [geometric map, spatial audio map] (4 channels); each to 512 (full
    profile), concatenated -> (B, 1536) in the order depth, audio, fusion.

    The spatial audio encoder maps the raw spectrogram to a 2-channel map of the geometric
    map's size M with transposed convolutions (see ``SpatialAudioEncoder``). Full profile:
    channels 32/64/32, depth and fusion kernels 8/4/3 strides 4/2/1 (the published code;
    the thesis text says stride 2 for the third depth layer). Reads "depth" (H, W, 1),
    "spectrogram" (F, T, 2) and "geometric_map" (M, M, 2); the acoustic map is not used.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        profile: str = "full",
        audio_normalization: str = "none",
        audio_encoder: str = "cnn",
        mask_features: bool = False,
        audio_ablation: bool = False,
    ) -> None:
        super().__init__(observation_space, profile, audio_normalization, audio_encoder, mask_features, audio_ablation)
        c, dim = self.spec.channels, self.spec.features_dim
        self.depth_encoder = _map_encoder(
            observation_space, "depth", "DAVNavExtractor", c, dim, (THESIS_LAYOUT, MP3D_LAYOUT, STRIDE1_LAYOUT)
        )
        self.audio_encoder = self._audio_encoder(observation_space, "DAVNavExtractor", c, dim)
        spectrogram = _box(observation_space, "spectrogram", "DAVNavExtractor")
        geometric = _box(observation_space, "geometric_map", "DAVNavExtractor")
        if geometric.shape[0] != geometric.shape[1]:
            raise ValueError(f"geometric_map must be square, got shape {geometric.shape}")
        self.map_size = geometric.shape[0]
        self.spatial_audio_encoder = SpatialAudioEncoder(
            spectrogram.shape[2],
            (spectrogram.shape[0], spectrogram.shape[1]),
            self.map_size,
            self.spec.spatial_channels,
            exact=profile == "full",
        )
        self.fusion_encoder = _map_encoder(
            observation_space, "geometric_map", "DAVNavExtractor", c, dim,
            (THESIS_LAYOUT, MP3D_LAYOUT, STRIDE1_LAYOUT), extra_channels=2,
        )
        self._finish(["depth", "audio", "fusion"], [dim, dim, dim])

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        spectrogram = self._spectrogram(observations)
        depth = self.depth_encoder(_channels_first(observations["depth"]))
        audio = self.audio_encoder(spectrogram)
        # The fusion encoder sees [geometric map, spatial audio] (4 channels). Both parts go
        # in channels-last (several times faster on CPU than contiguous NCHW, above all in
        # backward), and separately, so no input gradient is computed for the map.
        spatial_audio = self.spatial_audio_encoder(spectrogram).permute(0, 2, 3, 1).contiguous()
        geometric = _channels_first(observations["geometric_map"])
        fused = self.fusion_encoder.forward_parts([geometric, _channels_first(spatial_audio)])
        return self._with_mask(th.cat([depth, audio, fused], dim=1), observations)
