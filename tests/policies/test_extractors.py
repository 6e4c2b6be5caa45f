"""Features extractors: layer shapes chosen from the observation space, output sizes,
the spatial audio map's size, the CPU-fast layers against plain PyTorch, validation."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from torch import nn
from torch.nn import functional as F

from sb3_davnav.policies.extractors import (
    MP3D_LAYOUT,
    REPLICA_SPECTROGRAM_HW,
    THESIS_LAYOUT,
    AVNavExtractor,
    AVWaNExtractor,
    ConvEncoder,
    DAVNavExtractor,
    PatchConvTranspose2d,
    PhaseUpsampler,
    SpatialAudioEncoder,
    choose_layout,
)


def dict_space(spectrogram=(65, 69, 2), map_size=200, acoustic=20):
    return spaces.Dict(
        {
            "depth": spaces.Box(0.0, 1.0, (128, 128, 1), np.float32),
            "spectrogram": spaces.Box(0.0, 10.0, spectrogram, np.float32),
            "geometric_map": spaces.Box(0.0, 1.0, (map_size, map_size, 2), np.float32),
            "acoustic_map": spaces.Box(0.0, 1.0, (acoustic, acoustic, 1), np.float32),
        }
    )


def convs(module: nn.Module) -> list[tuple[str, int, int, tuple, tuple]]:
    return [
        (type(m).__name__, m.in_channels, m.out_channels, m.kernel_size, m.stride)
        for m in module.modules()
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d))
    ]


def test_full_davnav_replica_layers_are_the_thesis_ones():
    extractor = DAVNavExtractor(dict_space((65, 69, 2), 200))
    three = [((8, 8), (4, 4)), ((4, 4), (2, 2)), ((3, 3), (1, 1))]
    for encoder, in_channels in [
        (extractor.depth_encoder, 1),
        (extractor.audio_encoder, 2),
        (extractor.fusion_encoder, 4),
    ]:
        layers = convs(encoder)
        assert [(layer[1], layer[2]) for layer in layers] == [(in_channels, 32), (32, 64), (64, 32)]
        assert [(layer[3], layer[4]) for layer in layers] == three
        assert encoder.linear[0].out_features == 512
    assert extractor.audio_encoder.out_hw == (4, 5)  # 65x69 -> 15x16 -> 6x7 -> 4x5
    assert extractor.fusion_encoder.out_hw == (21, 21)  # 200 -> 49 -> 23 -> 21
    assert convs(extractor.spatial_audio_encoder) == [
        ("ConvTranspose2d", 2, 32, (8, 8), (3, 3)),
        ("Conv2d", 32, 2, (1, 13), (1, 1)),
    ]
    assert extractor.features_dim == 3 * 512
    assert list(extractor.feature_slices) == ["depth", "audio", "fusion"]


def test_full_davnav_mp3d_layers_are_the_thesis_ones():
    extractor = DAVNavExtractor(dict_space((65, 26, 2), 200))
    assert [(layer[3], layer[4]) for layer in convs(extractor.audio_encoder)] == [
        ((5, 5), (2, 2)),
        ((3, 3), (2, 2)),
        ((3, 3), (1, 1)),
    ]
    assert extractor.audio_encoder.out_hw == (13, 3)  # 65x26 -> 31x11 -> 15x5 -> 13x3
    assert convs(extractor.spatial_audio_encoder) == [
        ("ConvTranspose2d", 2, 32, (5, 2), (3, 4)),
        ("ConvTranspose2d", 32, 32, (4, 2), (1, 2)),
        ("Conv2d", 32, 2, (1, 5), (1, 1)),
    ]


@pytest.mark.parametrize("spectrogram", [(65, 69, 2), (65, 26, 2)])
def test_thesis_spatial_audio_encoder_gives_200x200_without_resizing(spectrogram):
    encoder = SpatialAudioEncoder(2, spectrogram[:2], 200, channels=4, exact=True)
    x = th.rand(1, 2, *spectrogram[:2])
    out = encoder(x)
    assert out.shape == (1, 2, 200, 200)
    # the layers alone already give 200x200, i.e. the final resize is the identity
    no_resize = x
    for layer in encoder.net[:-1]:
        no_resize = layer(no_resize)
    assert th.equal(no_resize, out)


@pytest.mark.parametrize("profile", ["full", "small"])
@pytest.mark.parametrize("spectrogram", [(65, 69, 2), (65, 26, 2)])
@pytest.mark.parametrize("map_size", [24, 64, 211])
def test_spatial_audio_map_matches_the_geometric_map(profile, spectrogram, map_size):
    channels = 4 if profile == "full" else 8
    encoder = SpatialAudioEncoder(2, spectrogram[:2], map_size, channels, exact=profile == "full")
    out = encoder(th.rand(2, 2, *spectrogram[:2]))
    assert out.shape == (2, 2, map_size, map_size)
    assert out.min() >= 0.0  # ends with a ReLU


def test_layout_is_chosen_from_the_input_size():
    assert choose_layout((65, 69), (THESIS_LAYOUT, MP3D_LAYOUT), "spectrogram") == THESIS_LAYOUT
    assert choose_layout((65, 26), (THESIS_LAYOUT, MP3D_LAYOUT), "spectrogram") == MP3D_LAYOUT
    assert choose_layout((200, 200), (THESIS_LAYOUT, MP3D_LAYOUT), "map") == THESIS_LAYOUT
    assert choose_layout((32, 32), (THESIS_LAYOUT, MP3D_LAYOUT), "map") == MP3D_LAYOUT
    with pytest.raises(ValueError, match="map of height x width 6x6"):
        choose_layout((6, 6), (THESIS_LAYOUT, MP3D_LAYOUT), "map")


@pytest.mark.parametrize("cls,keys,full_dim", [
    (AVNavExtractor, ("depth", "audio"), 1024),
    (AVWaNExtractor, ("geometric_map", "acoustic_map", "audio"), 1536),
    (DAVNavExtractor, ("depth", "audio", "fusion"), 1536),
])
def test_small_profile_output_and_size(cls, keys, full_dim, tiny):
    policy = {AVNavExtractor: "avnav", AVWaNExtractor: "avwan", DAVNavExtractor: "davnav"}[cls]
    env = tiny.env(policy)
    small, full = cls(env.observation_space, profile="small"), cls(env.observation_space, profile="full")
    assert full.features_dim == full_dim and small.features_dim == len(keys) * 128
    assert tuple(small.feature_slices) == keys
    n_small, n_full = (sum(p.numel() for p in e.parameters()) for e in (small, full))
    assert n_small * 4 < n_full
    out = small(tiny.obs_tensor(env, 3))
    assert out.shape == (3, small.features_dim) and out.dtype == th.float32
    assert th.isfinite(out).all() and (out >= 0).all()  # the embeddings end with ReLUs


def test_extractor_uses_observations_as_given_channels_last(tiny):
    env = tiny.env("davnav")
    extractor = DAVNavExtractor(env.observation_space, profile="small")
    obs = tiny.obs_tensor(env, 2)
    out = extractor(obs)
    # Scaling depth (a float box, not an image) changes the depth embedding only: no /255,
    # no hidden normalisation, one column block per encoder.
    scaled = dict(obs, depth=obs["depth"] * 0.5)
    out2 = extractor(scaled)
    depth, rest = extractor.feature_slices["depth"], slice(extractor.feature_slices["audio"].start, None)
    assert not th.allclose(out[:, depth], out2[:, depth])
    assert th.equal(out[:, rest], out2[:, rest])


def test_unknown_profile_and_missing_observation_are_rejected(tiny):
    space = dict_space((65, 26, 2), tiny.MAP)
    with pytest.raises(ValueError, match=r"profile must be one of \['full', 'small'\], got 'tiny'"):
        DAVNavExtractor(space, profile="tiny")
    without_map = spaces.Dict({k: v for k, v in space.spaces.items() if k != "geometric_map"})
    with pytest.raises(ValueError, match="'geometric_map'"):
        DAVNavExtractor(without_map)
    with pytest.raises(ValueError, match="'acoustic_map'"):
        AVWaNExtractor(spaces.Dict({k: v for k, v in space.spaces.items() if k != "acoustic_map"}))
    with pytest.raises(ValueError, match="geometric_map of height x width 5x5"):
        DAVNavExtractor(dict_space((65, 26, 2), 5))


@pytest.mark.parametrize("in_hw,size", [((16, 17), 64), ((16, 6), 64), ((3, 5), 7), ((16, 17), 200)])
def test_patch_conv_transpose_equals_pytorch_transposed_convolution(in_hw, size):
    layer = PatchConvTranspose2d(3, 2, in_hw, size)
    x = th.randn(2, 3, *in_hw)
    reference = F.conv_transpose2d(x, layer.weight, layer.bias, stride=layer.stride)
    top, left = layer.crop
    assert reference.shape[-2] >= size and reference.shape[-1] >= size
    out = layer(x)
    assert out.shape == (2, 2, size, size)
    th.testing.assert_close(out, reference[:, :, top : top + size, left : left + size], rtol=1e-5, atol=1e-6)


def test_forward_parts_equals_forward_of_the_concatenation():
    encoder = ConvEncoder(4, (32, 32), (4, 8, 4), MP3D_LAYOUT, 16)
    a, b = th.rand(2, 2, 32, 32), th.rand(2, 2, 32, 32, requires_grad=True)
    whole = encoder(th.cat([a, b], dim=1))
    (grad_whole,) = th.autograd.grad(whole.sum(), encoder.cnn[0].weight)
    parts = encoder.forward_parts([a, b])
    (grad_parts,) = th.autograd.grad(parts.sum(), encoder.cnn[0].weight)
    th.testing.assert_close(parts, whole, rtol=1e-5, atol=1e-6)
    th.testing.assert_close(grad_parts, grad_whole, rtol=1e-5, atol=1e-5)
    with pytest.raises(ValueError, match="3 channels in all"):
        encoder.forward_parts([a, b[:, :1]])


@pytest.mark.parametrize("spectrogram", [(65, 69, 2), (65, 26, 2)])
def test_spectrogram_decoder_mirrors_the_audio_encoder(spectrogram, tiny):
    extractor = DAVNavExtractor(dict_space(spectrogram, tiny.MAP), profile="small")
    decoder = extractor.build_spectrogram_decoder()
    audio = th.rand(3, extractor.feature_slices["audio"].stop - extractor.feature_slices["audio"].start)
    assert decoder(audio).shape == (3, *spectrogram)
    kernels = [m.kernel_size for m in decoder.modules() if isinstance(m, nn.ConvTranspose2d)]
    assert kernels == [m.kernel_size for m in extractor.audio_encoder.modules() if isinstance(m, nn.Conv2d)][::-1]


@pytest.mark.parametrize("kernel,stride,width_kernel,in_hw", [
    (8, 3, 13, (65, 69)),  # the Replica spatial audio encoder
    (8, 3, 13, (7, 9)),
    (5, 2, 3, (6, 4)),
    (3, 3, 1, (4, 5)),
    (2, 4, 6, (3, 3)),  # kernel below the stride: gaps between patches
])
def test_phase_upsampler_equals_the_pytorch_layers_forward_and_backward(kernel, stride, width_kernel, in_hw):
    th.manual_seed(0)
    layer = PhaseUpsampler(2, 5, 3, kernel=kernel, stride=stride, width_kernel=width_kernel).double()
    x = th.randn(3, *in_hw, 2, dtype=th.float64).permute(0, 3, 1, 2).requires_grad_()  # channels-last
    expected = F.relu(layer.conv(F.relu(layer.transposed(x))))
    out = layer(x)
    assert out.shape == expected.shape == (3, 3, *layer.output_hw(in_hw))
    th.testing.assert_close(out, expected, rtol=1e-10, atol=1e-12)
    grad = th.randn_like(out)
    got = th.autograd.grad(out, [x, *layer.parameters()], grad)
    want = th.autograd.grad(expected, [x, *layer.parameters()], grad)
    for g, w in zip(got, want):
        th.testing.assert_close(g, w, rtol=1e-9, atol=1e-11)


def test_replica_spatial_encoder_loads_state_dicts_saved_with_the_plain_layers():
    """A model saved when the Replica encoder was Sequential(ConvT, ReLU, Conv, ReLU) still loads."""
    th.manual_seed(0)
    enc = SpatialAudioEncoder(2, REPLICA_SPECTROGRAM_HW, 200, channels=4, exact=True)
    up = enc.net[0]
    legacy = {"net.0.weight": up.transposed.weight.detach().clone() + 1.0,
              "net.0.bias": up.transposed.bias.detach().clone(),
              "net.2.weight": up.conv.weight.detach().clone() - 1.0, "net.2.bias": up.conv.bias.detach().clone()}
    fresh = SpatialAudioEncoder(2, REPLICA_SPECTROGRAM_HW, 200, channels=4, exact=True)
    fresh.load_state_dict(legacy)
    th.testing.assert_close(fresh.net[0].transposed.weight, legacy["net.0.weight"])
    th.testing.assert_close(fresh.net[0].conv.weight, legacy["net.2.weight"])
