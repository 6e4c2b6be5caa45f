"""The extractors' audio options: the log mid/side normalization, the spectrum encoder and
the action mask as a feature; and that the defaults stay the thesis's."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_davnav.policies import DAVNavPolicy
from sb3_davnav.policies.extractors import AVNavExtractor, AVWaNExtractor, DAVNavExtractor
from sb3_davnav.policies.layers import SpectrogramNormalization, SpectrumEncoder


def space(mask: bool = True) -> spaces.Dict:
    boxes: dict[str, spaces.Space] = {
        "depth": spaces.Box(0.0, 1.0, (128, 128, 1), np.float32),
        "spectrogram": spaces.Box(0.0, 30.0, (65, 69, 2), np.float32),
        "geometric_map": spaces.Box(0.0, 1.0, (32, 32, 2), np.float32),
        "acoustic_map": spaces.Box(0.0, 100.0, (8, 8, 1), np.float32),
    }
    if mask:
        boxes["action_mask"] = spaces.Box(0.0, 1.0, (9,), np.float32)
    return spaces.Dict(boxes)


def batch(n: int = 3, seed: int = 0) -> dict[str, th.Tensor]:
    rng = np.random.default_rng(seed)
    return {
        k: th.as_tensor(v.sample() if k != "spectrogram" else rng.random((65, 69, 2), np.float32) * 0.5)
        .expand(n, *(v.shape or ()))
        .clone()
        for k, v in space().spaces.items()
    }


def test_log_normalization_gives_level_and_interaural_difference_channels():
    norm = SpectrogramNormalization("log")
    quiet = th.full((1, 65, 69, 2), 0.01)
    left_louder = quiet.clone()
    left_louder[..., 0] = 0.1
    out_quiet, out_left = norm(quiet), norm(left_louder)
    assert out_left.shape == (1, 65, 69, 2)
    assert th.allclose(out_quiet[..., 1], th.zeros(1))  # equal ears: no side signal
    assert (out_left[..., 1] > 0).all()  # louder on the left: positive side
    assert (out_left[..., 0] > out_quiet[..., 0]).all()  # louder overall: higher mid
    assert th.equal(SpectrogramNormalization("none")(left_louder), left_louder)
    with pytest.raises(ValueError, match="audio_normalization"):
        SpectrogramNormalization("db")


def test_the_spectrum_encoder_averages_over_time():
    encoder = SpectrumEncoder(2, (65, 69), 16)
    x = th.rand(4, 2, 65, 69)
    shuffled = x[..., th.randperm(69)]  # the time order does not matter, only the average
    assert encoder(x).shape == (4, 16)
    assert th.allclose(encoder(x), encoder(shuffled), atol=1e-5)


@pytest.mark.parametrize("extractor", [AVNavExtractor, AVWaNExtractor, DAVNavExtractor])
def test_every_extractor_takes_the_audio_options(extractor):
    plain = extractor(space(), "small")
    options = extractor(space(), "small", audio_normalization="log", audio_encoder="spectrum", mask_features=True)
    assert options.features_dim == plain.features_dim + 9
    assert options.feature_slices["action_mask"] == slice(plain.features_dim, plain.features_dim + 9)
    obs = batch()
    features = options(obs)
    assert features.shape == (3, options.features_dim)
    assert th.equal(features[:, options.feature_slices["action_mask"]], obs["action_mask"])


def test_mask_features_are_skipped_without_a_mask():
    extractor = DAVNavExtractor(space(mask=False), "small", mask_features=True)
    assert extractor.features_dim == DAVNavExtractor(space(mask=False), "small").features_dim
    assert "action_mask" not in extractor.feature_slices


def test_the_defaults_are_the_thesis_model():
    extractor = DAVNavExtractor(space(), "full")
    assert extractor.audio_normalization.mode == "none"
    assert extractor.audio_encoder_kind == "cnn" and not extractor.mask_features
    with pytest.raises(ValueError, match="audio_encoder"):
        DAVNavExtractor(space(), "small", audio_encoder="mlp")


def test_the_auxiliary_decoder_needs_the_cnn_encoder():
    kwargs = {"profile": "small", "features_extractor_kwargs": {"audio_encoder": "spectrum"}}
    with pytest.raises(ValueError, match="mirror decoder"):
        DAVNavPolicy(space(), spaces.Discrete(9), lambda _: 1e-3, spectrogram_decoder=True, **kwargs)


@pytest.mark.parametrize("extractor", [AVNavExtractor, AVWaNExtractor, DAVNavExtractor])
def test_the_audio_ablation_hears_nothing(extractor):
    ablated = extractor(space(), "small", audio_ablation=True, audio_normalization="log")
    quiet = batch(seed=1)
    loud = {key: value.clone() for key, value in quiet.items()}
    quiet["spectrogram"] = quiet["spectrogram"] * 0.0
    loud["spectrogram"] = loud["spectrogram"] + 3.0
    loud["acoustic_map"] = loud["acoustic_map"] + 50.0  # AV-WaN's acoustic map is heard too
    assert th.equal(ablated(quiet), ablated(loud))
    hearing = extractor(space(), "small", audio_normalization="log")
    assert not th.equal(hearing(quiet), hearing(loud))
