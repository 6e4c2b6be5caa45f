"""Audio encoders that read time: shapes, selection through the extractor kwargs, and what
they see that the spectrum encoder cannot (the order of the frames)."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_davnav.policies import DAVNavPolicy
from sb3_davnav.policies.extractors import AVNavExtractor, AVWaNExtractor, DAVNavExtractor
from sb3_davnav.policies.layers import SpectrumEncoder
from sb3_davnav.policies.temporal import (
    TEMPORAL_ENCODERS,
    FramesGRUEncoder,
    TemporalSpectrumEncoder,
    temporal_encoder,
)


def space(frames: int = 69) -> spaces.Dict:
    return spaces.Dict({
        "depth": spaces.Box(0.0, 1.0, (128, 128, 1), np.float32),
        "spectrogram": spaces.Box(0.0, 30.0, (65, frames, 2), np.float32),
        "geometric_map": spaces.Box(0.0, 1.0, (32, 32, 2), np.float32),
        "acoustic_map": spaces.Box(0.0, 100.0, (8, 8, 1), np.float32),
    })


def batch(n: int, frames: int = 69, seed: int = 0) -> dict[str, th.Tensor]:
    rng = np.random.default_rng(seed)
    return {k: th.as_tensor(rng.random((n, *v.shape), np.float32)) for k, v in space(frames).spaces.items()
            if isinstance(v, spaces.Box)}


@pytest.mark.parametrize("kind", TEMPORAL_ENCODERS)
@pytest.mark.parametrize("frames", [69, 26])  # 44.1 kHz (Replica) and 16 kHz (MP3D)
def test_a_temporal_encoder_gives_the_embedding_size(kind, frames):
    encoder = temporal_encoder(kind, 2, (65, frames), 128)
    out = encoder(th.rand(5, 2, 65, frames))
    assert out.shape == (5, 128) and th.isfinite(out).all()
    out.sum().backward()
    assert all(p.grad is not None for p in encoder.parameters())


@pytest.mark.parametrize("kind", TEMPORAL_ENCODERS)
@pytest.mark.parametrize("extractor", [AVNavExtractor, AVWaNExtractor, DAVNavExtractor])
def test_every_extractor_takes_a_temporal_encoder(kind, extractor):
    model = extractor(space(), "small", audio_encoder=kind, audio_normalization="log")
    assert isinstance(model.audio_encoder, (TemporalSpectrumEncoder, FramesGRUEncoder))
    features = model(batch(3))
    assert features.shape == (3, model.features_dim)
    assert model.feature_slices["audio"].stop - model.feature_slices["audio"].start == 128


@pytest.mark.parametrize("kind", TEMPORAL_ENCODERS)
def test_a_temporal_encoder_hears_a_rhythm_that_spectrum_averages_away(kind):
    th.manual_seed(0)
    level = th.rand(4, 2, 65, 1) + 1.0
    frames = th.arange(68)
    knocks = th.where(frames % 2 == 0, 1.0, 0.0)  # a loud frame every other frame: a fast rhythm
    block = th.where(frames < 34, 1.0, 0.0)  # the same frames in one block: one long sound
    fast, slow = level * knocks, level * block
    # The same frames in another order: every band's mean (and maximum and spread) is the same.
    spectrum = SpectrumEncoder(2, (65, 68), 128)
    assert th.allclose(spectrum(fast), spectrum(slow), atol=1e-5)
    encoder = temporal_encoder(kind, 2, (65, 68), 128)
    assert (encoder(fast) - encoder(slow)).abs().max() > 1e-3


def test_a_policy_picks_the_encoder_from_its_extractor_kwargs():
    kwargs = {"profile": "small", "features_extractor_kwargs": {"audio_encoder": "temporal",
                                                                "audio_normalization": "log"}}
    policy = DAVNavPolicy(space(), spaces.Discrete(9), lambda _: 1e-3, **kwargs)
    assert isinstance(policy.features_extractor.audio_encoder, TemporalSpectrumEncoder)
    with pytest.raises(ValueError, match="mirror decoder"):
        DAVNavPolicy(space(), spaces.Discrete(9), lambda _: 1e-3, spectrogram_decoder=True, **kwargs)
    with pytest.raises(ValueError, match="audio_encoder"):
        DAVNavExtractor(space(), "small", audio_encoder="temporl")


def test_the_temporal_encoder_costs_about_what_the_spectrum_encoder_does_beside_the_small_profile():
    small = DAVNavExtractor(space(), "small", audio_encoder="spectrum")
    timed = DAVNavExtractor(space(), "small", audio_encoder="temporal")
    extra = sum(p.numel() for p in timed.parameters()) - sum(p.numel() for p in small.parameters())
    assert 0 < extra < 0.1 * sum(p.numel() for p in small.parameters())
