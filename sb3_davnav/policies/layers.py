"""The building blocks of the navigation extractors (:mod:`sb3_davnav.policies.extractors`):
torch modules and the rules that size them.

Layer shapes follow the thesis and the published code (see FACTS section 2):

- a *layout* is the (kernels, strides) of an encoder's three convolutions. The thesis
  layout is used when the input is large enough for it; smaller inputs (the 16 kHz
  spectrogram 65x26, small map crops) fall back to the MP3D audio layout, then to stride 1.
  So a 65x69 spectrogram gets kernels 8/4/3 strides 4/2/1, a 65x26 one kernels 5/3/3
  strides 2/2/1, a 200x200 map kernels 8/4/3 strides 4/2/1, all chosen from the space.
- every convolution is followed by a ReLU (the thesis text; the published code leaves
  out the third one), then one linear layer + ReLU embeds the flattened maps.

:class:`SpatialAudioEncoder` maps the spectrogram to a map-sized feature (DAV-Nav's fusion
input); its thesis form runs as :class:`PhaseUpsampler`, the transposed convolution and the
1 x 13 convolution computed in the stride's phase domain (same layers and parameters, exact
to float rounding, several times faster on CPUs). :class:`SpectrogramNormalization` is the
optional log scale of the audio input.

Inputs stay channels-last in memory (a permuted view of the (B, H, W, C) observation):
PyTorch's CPU convolutions are several times faster in that layout, backward above all.

"""

from __future__ import annotations

import math
from typing import ClassVar

import torch as th
from torch import nn
from torch.nn import functional as F

from sb3_davnav.common.validation import check_choice

__all__ = [
    "ACOUSTIC_MAP_LAYOUT",
    "AUDIO_ENCODERS",
    "AUDIO_NORMALIZATIONS",
    "AVNAV_DEPTH_LAYOUT",
    "MP3D_LAYOUT",
    "MP3D_SPECTROGRAM_HW",
    "REPLICA_SPECTROGRAM_HW",
    "STRIDE1_LAYOUT",
    "THESIS_LAYOUT",
    "ConvEncoder",
    "Layout",
    "PatchConvTranspose2d",
    "PhaseUpsampler",
    "Resize",
    "SpatialAudioEncoder",
    "SpectrogramNormalization",
    "SpectrumEncoder",
    "choose_layout",
    "conv_output_size",
    "layout_output_hw",
]

# (kernels, strides) of three convolutions.
Layout = tuple[tuple[int, int, int], tuple[int, int, int]]

THESIS_LAYOUT: Layout = ((8, 4, 3), (4, 2, 1))  # audio (Replica), maps, fusion, DAV-Nav depth
AVNAV_DEPTH_LAYOUT: Layout = ((8, 4, 3), (4, 2, 2))  # AV-Nav's depth CNN
MP3D_LAYOUT: Layout = ((5, 3, 3), (2, 2, 1))  # audio at 16 kHz, small inputs
ACOUSTIC_MAP_LAYOUT: Layout = ((5, 3, 3), (2, 1, 1))  # AV-WaN's acoustic map CNN
STRIDE1_LAYOUT: Layout = ((3, 3, 3), (1, 1, 1))  # last resort for tiny inputs

# The spectrograms (F, T) the thesis's spatial audio encoders are built for (-> 200x200).
REPLICA_SPECTROGRAM_HW = (65, 69)
MP3D_SPECTROGRAM_HW = (65, 26)


def conv_output_size(size: int, kernel: int, stride: int) -> int:
    """Output length of an unpadded convolution along one axis (may be <= 0)."""
    return (size - kernel) // stride + 1


def layout_output_hw(hw: tuple[int, int], layout: Layout) -> tuple[int, int]:
    """Height and width after the three convolutions of ``layout``."""
    h, w = hw
    for kernel, stride in zip(*layout):
        h, w = conv_output_size(h, kernel, stride), conv_output_size(w, kernel, stride)
    return h, w


def choose_layout(hw: tuple[int, int], candidates: tuple[Layout, ...], name: str) -> Layout:
    """The first layout of ``candidates`` that leaves at least one output cell for ``hw``
    (sizes only shrink, so checking the last layer is enough)."""
    for layout in candidates:
        if min(layout_output_hw(hw, layout)) >= 1:
            return layout
    raise ValueError(f"{name} of height x width {hw[0]}x{hw[1]} is too small for the encoder; need at least 7x7")


class ConvEncoder(nn.Module):
    """Three convolutions with ReLUs, flatten, a linear layer and a ReLU.

    Input (B, C, H, W) channels-first; output (B, features_dim).
    """

    def __init__(
        self,
        in_channels: int,
        in_hw: tuple[int, int],
        channels: tuple[int, int, int],
        layout: Layout,
        features_dim: int,
    ) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.in_hw = in_hw
        self.channels = channels
        self.layout = layout
        layers: list[nn.Module] = []
        previous = in_channels
        for out_channels, kernel, stride in zip(channels, *layout):
            layers += [nn.Conv2d(previous, out_channels, kernel_size=kernel, stride=stride), nn.ReLU()]
            previous = out_channels
        self.out_hw = layout_output_hw(in_hw, layout)
        flat = channels[-1] * self.out_hw[0] * self.out_hw[1]
        self.cnn = nn.Sequential(*layers, nn.Flatten())
        self.linear = nn.Sequential(nn.Linear(flat, features_dim), nn.ReLU())
        self.features_dim = features_dim

    def forward(self, x: th.Tensor) -> th.Tensor:
        return self.linear(self.cnn(x))

    def forward_parts(self, parts: list[th.Tensor]) -> th.Tensor:
        """``forward`` of the inputs concatenated along channels, without concatenating:
        the first convolution is summed over the parts' slices of its weight. Same result;
        but PyTorch then computes input gradients only for the parts that need them, and
        for a strided convolution on CPU that is the slow part of backward."""
        first = self.cnn[0]
        assert isinstance(first, nn.Conv2d)
        out: th.Tensor | None = None
        start = 0
        for i, part in enumerate(parts):
            stop = start + part.shape[1]
            term = F.conv2d(part, first.weight[:, start:stop], first.bias if i == 0 else None, stride=first.stride)
            out = term if out is None else out + term
            start = stop
        if start != self.in_channels or out is None:
            raise ValueError(f"the parts have {start} channels in all, the encoder takes {self.in_channels}")
        return self.linear(self.cnn[1:](out))

    def mirror_decoder(self) -> nn.Module:
        """A decoder (B, features_dim) -> (B, C, H, W) that mirrors this encoder.

        Transposed convolutions with the same kernels and strides in reverse order; the
        output padding restores the rows an unpadded strided convolution dropped, so the
        output has exactly the input's shape.
        """
        sizes = [self.in_hw]
        for kernel, stride in zip(*self.layout):
            h, w = sizes[-1]
            sizes.append((conv_output_size(h, kernel, stride), conv_output_size(w, kernel, stride)))
        layers: list[nn.Module] = [
            nn.Linear(self.features_dim, self.channels[-1] * sizes[-1][0] * sizes[-1][1]),
            nn.ReLU(),
            nn.Unflatten(1, (self.channels[-1], sizes[-1][0], sizes[-1][1])),
        ]
        out_channels = (self.in_channels, *self.channels[:-1])
        for i in reversed(range(3)):
            kernel, stride = self.layout[0][i], self.layout[1][i]
            h_in, w_in = sizes[i]
            padding = ((h_in - kernel) % stride, (w_in - kernel) % stride)
            layers.append(
                nn.ConvTranspose2d(
                    self.channels[i], out_channels[i], kernel_size=kernel, stride=stride, output_padding=padding
                )
            )
            if i > 0:
                layers.append(nn.ReLU())
        return nn.Sequential(*layers)


class Resize(nn.Module):
    """Resizes (B, C, H, W) maps to ``size`` x ``size`` by bilinear interpolation
    (antialiased when shrinking); the identity when the size already matches."""

    def __init__(self, size: int) -> None:
        super().__init__()
        self.size = size

    def forward(self, x: th.Tensor) -> th.Tensor:
        h, w = x.shape[-2:]
        if (h, w) == (self.size, self.size):
            return x
        shrink = h > self.size or w > self.size
        return F.interpolate(x, size=(self.size, self.size), mode="bilinear", align_corners=False, antialias=shrink)


class PatchConvTranspose2d(nn.ConvTranspose2d):
    """A transposed convolution whose kernel equals its stride (each input cell paints its
    own patch), sized so that an (h, w) input gives exactly ``size`` x ``size``: stride
    ceil(size / h) by ceil(size / w), and the excess rows and columns cropped evenly from
    both sides (as ConvTranspose2d's padding and output_padding would).

    Computed as one matrix product and a reshape, which on CPUs is several times faster
    than PyTorch's general transposed convolution; the result is the same.
    """

    bias: th.Tensor  # always built with one (ConvTranspose2d's default)

    def __init__(self, in_channels: int, out_channels: int, in_hw: tuple[int, int], size: int) -> None:
        stride = (math.ceil(size / in_hw[0]), math.ceil(size / in_hw[1]))
        super().__init__(in_channels, out_channels, kernel_size=stride, stride=stride)
        self.in_hw = in_hw
        self.size = size
        excess = (in_hw[0] * stride[0] - size, in_hw[1] * stride[1] - size)
        self.crop = (excess[0] // 2, excess[1] // 2)  # the rest (an odd excess) comes off the end

    def forward(self, x: th.Tensor, output_size: list[int] | None = None) -> th.Tensor:
        """(B, C_in, h, w) -> (B, C_out, size, size), channels-last in memory.
        ``output_size`` is ConvTranspose2d's argument; the size is fixed here."""
        b, c, h, w = x.shape
        sh, sw = self.stride
        weight = self.weight.reshape(c, -1)  # (C_in, C_out * sh * sw)
        patches = x.permute(0, 2, 3, 1).reshape(-1, c) @ weight
        # Assemble channels-last (B, H, W, C): the layout the fast CPU convolutions use.
        out = patches.reshape(b, h, w, self.out_channels, sh, sw).permute(0, 1, 4, 2, 5, 3)
        out = out.reshape(b, h * sh, w * sw, self.out_channels)
        top, left = self.crop
        out = out[:, top : top + self.size, left : left + self.size] + self.bias
        return out.permute(0, 3, 1, 2)


class PhaseUpsampler(nn.Module):
    """``ReLU(Conv2d(ReLU(ConvTranspose2d(x))))`` for a square transposed convolution
    (kernel ``k``, stride ``s``) followed by a 1 x ``t`` convolution, computed in the
    stride's phase domain: the same function and the same parameters (``transposed`` and
    ``conv``, laid out as PyTorch's layers), faster on CPUs, backward included (docs/design.md).

    Why: the transposed convolution of a 2-channel spectrogram to a 32 x 200 x 212 map is a
    matrix product with two rows followed by a scatter-add, which PyTorch's CPU kernels run
    far below their speed, and the 1 x 13 convolution back to 2 channels is as wasteful. In
    the phase domain both are ordinary convolutions with many channels:

    - output pixel ``(s u + p, s v + q)`` of the transposed convolution only meets kernel
      taps ``(s a + p, s b + q)``, so all ``s * s`` phases together are one convolution
      ``C_in -> s * C * s`` with a ceil(k / s)-square kernel of flipped taps;
    - the 1 x ``t`` convolution keeps the row phase ``p`` and mixes column phases: per row
      phase a convolution ``C * s -> 2 * s`` with a 1 x ceil((s - 1 + t) / s) kernel whose
      taps are ``conv.weight`` gathered by ``s m + q' - q`` (zero outside ``[0, t)``), i.e. a
      grouped convolution with ``s`` groups;
    - the result is interleaved back (a pixel shuffle) and cropped to the true size.
    It is fastest on channels-last inputs, the layout that a permuted (B, H, W, C)
    observation already has; the output is a (B, O, H, W) view of the uncropped result.
    """

    _column: th.Tensor  # registered buffers
    _column_valid: th.Tensor

    def __init__(self, in_channels: int, channels: int, out_channels: int, kernel: int, stride: int, width_kernel: int):
        super().__init__()
        self.transposed = nn.ConvTranspose2d(in_channels, channels, kernel_size=kernel, stride=stride)
        self.conv = nn.Conv2d(channels, out_channels, kernel_size=(1, width_kernel))
        self.kernel, self.stride, self.width_kernel = kernel, stride, width_kernel
        self.taps = -(-kernel // stride)  # transposed-convolution taps per phase and axis
        self.width_taps = -(-(stride - 1 + width_kernel) // stride)
        s = stride
        # conv.weight column of (output phase q, input phase q', phase tap m): s m + q' - q
        taps = th.arange(self.width_taps)[None, None, :]
        column = taps * s + th.arange(s)[None, :, None] - th.arange(s)[:, None, None]
        self.register_buffer("_column", column.clamp(0, width_kernel - 1), persistent=False)
        self.register_buffer("_column_valid", (column >= 0) & (column < width_kernel), persistent=False)

    def output_hw(self, hw: tuple[int, int]) -> tuple[int, int]:
        """(H, W) of the result for an (h, w) input."""
        full = ((hw[0] - 1) * self.stride + self.kernel, (hw[1] - 1) * self.stride + self.kernel)
        return full[0], full[1] - self.width_kernel + 1

    def _phase_weights(self) -> tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor]:
        s, a, k = self.stride, self.taps, self.kernel
        w = self.transposed.weight  # (C_in, C, k, k)
        c_in, c = w.shape[:2]
        w = F.pad(w, (0, a * s - k, 0, a * s - k)).reshape(c_in, c, a, s, a, s).flip(2).flip(4)
        first = w.permute(3, 1, 5, 0, 2, 4).reshape(s * c * s, c_in, a, a)  # out channels (p, c, q)
        assert self.transposed.bias is not None and self.conv.bias is not None  # both built with one
        first_bias = self.transposed.bias[None, :, None].expand(s, c, s).reshape(-1)
        w2 = self.conv.weight[:, :, 0, :]  # (O, C, t)
        o = w2.shape[0]
        second = w2[:, :, self._column] * self._column_valid  # (O, C, q, q', m)
        second = second.permute(0, 2, 1, 3, 4).reshape(o * s, c * s, 1, self.width_taps)  # (o, q) <- (c, q')
        second_bias = self.conv.bias[:, None].expand(o, s).reshape(-1)
        return first, first_bias, second.repeat(s, 1, 1, 1), second_bias.repeat(s)

    def forward(self, x: th.Tensor) -> th.Tensor:
        b, _, h, w = x.shape
        s = self.stride
        first, first_bias, second, second_bias = self._phase_weights()
        out_h, out_w = self.output_hw((h, w))
        # Phase columns the second convolution reads: one more per output phase column, and
        # (when the kernel is narrower than the stride) past the transposed output's end,
        # where only zero taps meet them.
        extra = max(0, -(-out_w // s) - 1 + self.width_taps - (w + self.taps - 1))
        if extra:
            x = F.pad(x, (0, extra))
        y = F.relu(F.conv2d(x, first, first_bias, padding=self.taps - 1), inplace=True)
        z = F.relu(F.conv2d(y, second, second_bias, groups=s))  # (B, (p, o, q), h', w')
        hp, wp = z.shape[-2:]
        o = self.conv.out_channels
        z = z.reshape(b, s, o, s, hp, wp).permute(0, 2, 4, 1, 5, 3).reshape(b, o, hp * s, wp * s)
        return z[:, :, :out_h, :out_w]


class SpatialAudioEncoder(nn.Module):
    """Maps the binaural spectrogram (B, C, F, T) to a 2-channel map (B, 2, M, M) aligned
    with the geometric map, with transposed convolutions.

    ``exact=True`` builds the thesis encoders when the spectrogram is 65x69 (Replica:
    ConvT(k8, s3), Conv(k(1,13))) or 65x26 (MP3D: ConvT(k(5,2), s(3,4)),
    ConvT(k(4,2), s(1,2)), Conv(k(1,5))); both give 200x200, resized to M when M != 200.
    The Replica encoder runs as a :class:`PhaseUpsampler` (same layers, same parameters,
    faster on CPUs). Otherwise (``exact=False``, or another spectrogram) a cheap
    encoder that never holds a many-channel M x M tensor: a 4x4 stride-4 convolution to ``channels`` coarse cells,
    then a non-overlapping transposed convolution (``PatchConvTranspose2d``) straight to
    the 2 x M x M map. Every layer is followed by a ReLU.
    """

    COARSE = 4  # spectrogram bins per coarse cell in the cheap encoder

    def __init__(self, in_channels: int, spectrogram_hw: tuple[int, int], map_size: int, channels: int, exact: bool):
        super().__init__()
        self.map_size = map_size
        c = channels
        if exact and spectrogram_hw == REPLICA_SPECTROGRAM_HW:
            # ConvT(k8, s3) + ReLU + Conv(k(1, 13)) + ReLU, computed in the phase domain.
            layers: list[nn.Module] = [
                PhaseUpsampler(in_channels, c, 2, kernel=8, stride=3, width_kernel=13),
                Resize(map_size),
            ]
        elif exact and spectrogram_hw == MP3D_SPECTROGRAM_HW:
            layers = [
                nn.ConvTranspose2d(in_channels, c, kernel_size=(5, 2), stride=(3, 4)),
                nn.ReLU(inplace=True),
                nn.ConvTranspose2d(c, c, kernel_size=(4, 2), stride=(1, 2)),
                nn.ReLU(inplace=True),
                nn.Conv2d(c, 2, kernel_size=(1, 5)),
                nn.ReLU(),
                Resize(map_size),
            ]
        else:
            coarse = (min(self.COARSE, spectrogram_hw[0]), min(self.COARSE, spectrogram_hw[1]))
            cells = (spectrogram_hw[0] // coarse[0], spectrogram_hw[1] // coarse[1])
            layers = [
                nn.Conv2d(in_channels, c, kernel_size=coarse, stride=coarse),
                nn.ReLU(inplace=True),
                PatchConvTranspose2d(c, 2, cells, map_size),
                nn.ReLU(),
            ]
        self.net = nn.Sequential(*layers)

    # Models saved before the Replica encoder became a PhaseUpsampler hold its layers as
    # net.0 (ConvTranspose2d) and net.2 (Conv2d); the parameters are the same.
    _LEGACY_REPLICA_KEYS: ClassVar[dict[str, str]] = {
        "net.0.weight": "net.0.transposed.weight", "net.0.bias": "net.0.transposed.bias",
        "net.2.weight": "net.0.conv.weight", "net.2.bias": "net.0.conv.bias",
    }

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        if isinstance(self.net[0], PhaseUpsampler) and prefix + "net.0.weight" in state_dict:
            for old, new in self._LEGACY_REPLICA_KEYS.items():
                if prefix + old in state_dict:
                    state_dict[prefix + new] = state_dict.pop(prefix + old)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def forward(self, spectrogram: th.Tensor) -> th.Tensor:
        return self.net(spectrogram)


AUDIO_NORMALIZATIONS: tuple[str, ...] = ("none", "log")
AUDIO_ENCODERS: tuple[str, ...] = ("cnn", "spectrum")


class SpectrumEncoder(nn.Module):
    """The spectrogram's mean over time, per frequency bin and channel, through a two-layer
    MLP with ReLUs: (B, C, F, T) -> (B, features_dim).

    Why: the cues an agent navigates by in a one-second clip - the level (distance), the
    interaural level difference per band (direction) and the spectral shape (which sound) -
    are averages over time; the time axis holds the clip's own rhythm, which says nothing
    about where the source is. Averaging first leaves C x F inputs (130 at 65 bins, two
    channels), which a small network learns from in a few thousand samples, where a strided
    CNN over the whole F x T image needs many more (the measurement: docs/design.md).
    With ``"log"`` normalization the channels are mid and side, so the side input is the
    interaural level difference per band.
    """

    def __init__(self, in_channels: int, in_hw: tuple[int, int], features_dim: int, hidden: int = 128) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.in_hw = in_hw
        self.features_dim = features_dim
        self.net = nn.Sequential(
            nn.Linear(in_channels * in_hw[0], hidden), nn.ReLU(), nn.Linear(hidden, features_dim), nn.ReLU()
        )

    def forward(self, x: th.Tensor) -> th.Tensor:
        return self.net(x.mean(dim=-1).flatten(1))

    def mirror_decoder(self) -> nn.Module:
        raise ValueError(
            "the spectrum audio encoder has no mirror decoder: the auxiliary spectrogram loss needs audio_encoder='cnn'"
        )


class SpectrogramNormalization(nn.Module):
    """``"log"``: each ear's spectrogram on a log scale, ``l = (log(x + 1e-3) - mean) / std``
    with fixed constants measured on random walks in the embedded scenes (mean -4.65, std
    2.47), then as *mid* and *side* channels, ``[(l_left + l_right) / 2, 3 (l_left -
    l_right)]``: the level (the distance cue) and the interaural level difference (the
    direction cue, a few tenths after scaling, hence the gain of 3) each get a channel of
    their own instead of being a small difference of two large inputs. ``"none"``: the
    identity (the thesis). Fixed, so it needs no statistics, behaves the same in training
    and evaluation, and saves nothing. (B, F, T, C) in and out; with one channel, only the
    log scale."""

    EPS = 1e-3
    MEAN = -4.65
    STD = 2.47
    SIDE_GAIN = 3.0

    def __init__(self, mode: str = "none") -> None:
        super().__init__()
        self.mode = check_choice("audio_normalization", mode, AUDIO_NORMALIZATIONS)

    def forward(self, x: th.Tensor) -> th.Tensor:
        if self.mode == "none":
            return x
        level = (th.log(x + self.EPS) - self.MEAN) * (1.0 / self.STD)
        if level.shape[-1] != 2:
            return level
        left, right = level[..., 0], level[..., 1]
        return th.stack([(left + right) * 0.5, (left - right) * self.SIDE_GAIN], dim=-1)
