"""Audio encoders that read time: what :class:`~sb3_davnav.policies.layers.SpectrumEncoder`
averages away.

``spectrum`` (the cpu recipe's) keeps each band's mean over the clip: the level, the
interaural level difference per band and the spectral shape, but not the rhythm, the onsets
or the decays that tell a knock from a hum. The encoders here keep that mean and add a
summary of the clip's course in time, at about ``spectrum``'s cost next to the depth and map
CNNs of the small profile:

* ``"temporal"`` (:class:`TemporalSpectrumEncoder`): every frame's bands (both channels)
  projected to ``frame_dim`` features, two 1-D convolutions over time (kernels 5, the second
  dilated 2: a receptive field of 13 frames, about 190 ms at 44.1 kHz), then each feature's
  mean, maximum and standard deviation over time; those and the band means through a
  two-layer MLP.
* ``"frames_gru"`` (:class:`FramesGRUEncoder`): the same frame projection, a GRU over the
  frames, its last state and the band means through the MLP.

Pick one with ``features_extractor_kwargs={"audio_encoder": "temporal"}`` (a plan run's or a
zoo file's extractor kwargs alike). Neither has a mirror decoder, so the auxiliary
spectrogram loss needs ``"cnn"``.
"""

from __future__ import annotations

import torch as th
from torch import nn

__all__ = ["TEMPORAL_ENCODERS", "FramesGRUEncoder", "TemporalSpectrumEncoder", "temporal_encoder"]

TEMPORAL_ENCODERS: tuple[str, ...] = ("temporal", "frames_gru")


class _ConvSummary(nn.Module):
    """Two 1-D convolutions over time, then each feature's mean, max and standard deviation:
    (B, D, T) -> (B, 3 D)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.conv = nn.Sequential(
            nn.Conv1d(dim, dim, 5, padding=2), nn.ReLU(),
            nn.Conv1d(dim, dim, 5, padding=4, dilation=2), nn.ReLU(),
        )

    def forward(self, frames: th.Tensor) -> th.Tensor:
        h = self.conv(frames)
        return th.cat([h.mean(dim=-1), h.amax(dim=-1), h.std(dim=-1, unbiased=False)], dim=1)


class _GRUSummary(nn.Module):
    """A GRU over the frames, its last state: (B, D, T) -> (B, D)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.gru = nn.GRU(dim, dim, batch_first=True)

    def forward(self, frames: th.Tensor) -> th.Tensor:
        _, last = self.gru(frames.transpose(1, 2))
        return last[0]


class _TimeEncoder(nn.Module):
    """Band means, the frame projection, a summary of the frames over time, the MLP head."""

    def __init__(self, in_channels: int, in_hw: tuple[int, int], features_dim: int, frame_dim: int,
                 summary: nn.Module, summary_dim: int, hidden: int) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.in_hw = in_hw
        self.features_dim = features_dim
        bands = in_channels * in_hw[0]
        # (B, C*F, T) -> (B, frame_dim, T): the same projection of every frame.
        self.frames = nn.Sequential(nn.Conv1d(bands, frame_dim, 1), nn.ReLU())
        self.summary = summary
        self.head = nn.Sequential(
            nn.Linear(bands + summary_dim, hidden), nn.ReLU(), nn.Linear(hidden, features_dim), nn.ReLU()
        )

    def forward(self, x: th.Tensor) -> th.Tensor:  # (B, C, F, T) -> (B, features_dim)
        bands = x.flatten(1, 2)  # (B, C*F, T)
        means = bands.mean(dim=-1)
        return self.head(th.cat([means, self.summary(self.frames(bands))], dim=1))

    def mirror_decoder(self) -> nn.Module:
        raise ValueError(
            f"the {type(self).__name__} audio encoder has no mirror decoder: the auxiliary spectrogram loss "
            "needs audio_encoder='cnn'"
        )


class TemporalSpectrumEncoder(_TimeEncoder):
    """Band means plus a 1-D CNN over frames summarised by its mean, max and standard
    deviation over time: (B, C, F, T) -> (B, features_dim). See the module docstring."""

    def __init__(self, in_channels: int, in_hw: tuple[int, int], features_dim: int, hidden: int = 128,
                 frame_dim: int = 32) -> None:
        super().__init__(in_channels, in_hw, features_dim, frame_dim, _ConvSummary(frame_dim), 3 * frame_dim, hidden)


class FramesGRUEncoder(_TimeEncoder):
    """Band means plus a GRU's last state over the projected frames: (B, C, F, T) ->
    (B, features_dim). See the module docstring."""

    def __init__(self, in_channels: int, in_hw: tuple[int, int], features_dim: int, hidden: int = 128,
                 frame_dim: int = 32) -> None:
        super().__init__(in_channels, in_hw, features_dim, frame_dim, _GRUSummary(frame_dim), frame_dim, hidden)


def temporal_encoder(kind: str, in_channels: int, in_hw: tuple[int, int], features_dim: int) -> _TimeEncoder:
    """The encoder ``kind`` of :data:`TEMPORAL_ENCODERS` for a (C, F, T) spectrogram."""
    if kind == "temporal":
        return TemporalSpectrumEncoder(in_channels, in_hw, features_dim)
    if kind == "frames_gru":
        return FramesGRUEncoder(in_channels, in_hw, features_dim)
    raise ValueError(f"audio_encoder must be one of {list(TEMPORAL_ENCODERS)} here, got {kind!r}")
