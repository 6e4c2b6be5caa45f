"""The binaural spectrogram against independent computations of SoundSpaces' recipe."""

import numpy as np
import pytest
import torch

from sb3_davnav.world.spectrogram import binaural_spectrogram, spectrogram_shape


def reference_spectrogram(audio: np.ndarray) -> np.ndarray:
    """Straightforward float64 version: np.pad reflect, explicit DFT matrix, loop pooling."""
    n_fft, hop, win_length = 512, 160, 400
    k = np.arange(win_length)
    hann = 0.5 - 0.5 * np.cos(2 * np.pi * k / win_length)  # periodic Hann
    window = np.zeros(n_fft)
    left = (n_fft - win_length) // 2
    window[left : left + win_length] = hann
    t = np.arange(n_fft)
    dft = np.exp(-2j * np.pi * np.outer(t, np.arange(n_fft // 2 + 1)) / n_fft)

    channels = []
    for x in audio.astype(np.float64):
        x = np.pad(x, n_fft // 2, mode="reflect")
        num_frames = 1 + (len(x) - n_fft) // hop
        frames = np.stack([x[i * hop : i * hop + n_fft] * window for i in range(num_frames)])
        mag = np.abs(frames @ dft).T  # (257, frames)
        rows, cols = -(-mag.shape[0] // 4), -(-mag.shape[1] // 4)
        padded = np.zeros((rows * 4, cols * 4))
        padded[: mag.shape[0], : mag.shape[1]] = mag
        pooled = np.empty((rows, cols))
        for r in range(rows):
            for c in range(cols):
                pooled[r, c] = padded[4 * r : 4 * r + 4, 4 * c : 4 * c + 4].mean()
        channels.append(np.log1p(pooled))
    return np.stack(channels, axis=-1)


@pytest.mark.parametrize("num_samples", [44100, 16000, 1000, 257])
def test_matches_reference(num_samples):
    rng = np.random.default_rng(num_samples)
    audio = rng.standard_normal((2, num_samples)) * np.array([[1.0], [0.3]])
    ours = binaural_spectrogram(audio)
    ref = reference_spectrogram(audio)
    assert ours.shape == ref.shape == spectrogram_shape(num_samples)
    np.testing.assert_allclose(ours, ref, atol=1e-4, rtol=0)


def test_matches_torch_stft_with_reflect_padding():
    # torch.stft centres the 400-sample window in the 512 frame, as librosa does.
    rng = np.random.default_rng(1)
    audio = rng.uniform(-1, 1, (2, 16000)).astype(np.float32)
    mag = torch.stft(
        torch.from_numpy(audio),
        n_fft=512,
        hop_length=160,
        win_length=400,
        window=torch.hann_window(400, periodic=True),
        center=True,
        pad_mode="reflect",
        return_complex=True,
    ).abs()  # (2, 257, 101)
    mag = torch.nn.functional.pad(mag, (0, 3, 0, 3))  # zero-pad to whole 4x4 blocks
    pooled = torch.nn.functional.avg_pool2d(mag, 4)
    expected = torch.log1p(pooled).permute(1, 2, 0).numpy()
    np.testing.assert_allclose(binaural_spectrogram(audio), expected, atol=1e-4, rtol=0)


@pytest.mark.parametrize(("rate", "shape"), [(44100, (65, 69, 2)), (16000, (65, 26, 2))])
def test_one_second_shapes(rate, shape):
    spec = binaural_spectrogram(np.zeros((2, rate), dtype=np.float32))
    assert spec.shape == shape == spectrogram_shape(rate)
    assert spec.dtype == np.float32
    assert spec.flags.c_contiguous
    assert not spec.any()  # silence -> log1p(0) everywhere


def test_tone_lands_in_its_frequency_row_and_channel():
    rate, freq = 16000, 2000.0
    t = np.arange(rate) / rate
    audio = np.stack([np.sin(2 * np.pi * freq * t), np.zeros(rate)])
    spec = binaural_spectrogram(audio)
    expected_row = int(round(freq * 512 / rate)) // 4  # bin 64 -> pooled row 16
    assert np.argmax(spec[:, 10, 0]) == expected_row
    assert not spec[..., 1].any()  # right channel silent: channel order kept


def test_buffers_reused_across_lengths_do_not_leak():
    rng = np.random.default_rng(2)
    long = rng.standard_normal((2, 44100))
    short = rng.standard_normal((2, 16000))
    first = binaural_spectrogram(long)
    first_copy = first.copy()
    first[:] = -1  # the caller owns the result; the next call must not see this
    binaural_spectrogram(short)
    np.testing.assert_array_equal(binaural_spectrogram(long), first_copy)


def test_concurrent_threads_get_correct_results():
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(4)
    clips = [rng.standard_normal((2, 16000)) for _ in range(8)]
    expected = [binaural_spectrogram(c) for c in clips]
    with ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(binaural_spectrogram, clips * 4))
    for i, result in enumerate(results):
        np.testing.assert_array_equal(result, expected[i % len(clips)])


def test_float64_and_float32_inputs_agree():
    rng = np.random.default_rng(3)
    audio = rng.standard_normal((2, 8000))
    np.testing.assert_allclose(
        binaural_spectrogram(audio), binaural_spectrogram(audio.astype(np.float32)), atol=1e-5
    )


@pytest.mark.parametrize(
    ("audio", "message"),
    [
        (np.zeros(1000), r"shape \(2, n\)"),
        (np.zeros((3, 1000)), r"shape \(2, n\)"),
        (np.zeros((2, 100)), "at least 257"),
        (np.full((2, 1000), np.nan), "finite"),
        (np.zeros((2, 1000), dtype=complex), "real float"),
        ([[0.0] * 1000] * 2, "numpy array"),
    ],
)
def test_bad_input_raises(audio, message):
    with pytest.raises(ValueError, match=message):
        binaural_spectrogram(audio)


def test_shape_rejects_bad_length():
    with pytest.raises(ValueError, match="num_samples"):
        spectrogram_shape(10)
    with pytest.raises(ValueError, match="num_samples"):
        spectrogram_shape(1000.0)


def test_fft_backends_agree_and_leave_torch_threads_alone(monkeypatch):
    from sb3_davnav.world import fft

    audio = np.random.default_rng(3).standard_normal((2, 44100)).astype(np.float32)
    results = {}
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        for backend in fft.BACKENDS:
            monkeypatch.setattr(fft, "BACKEND", backend)
            results[backend] = binaural_spectrogram(audio)
            assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(threads)
    np.testing.assert_allclose(results["torch"], results["scipy"], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(results["torch"], reference_spectrogram(audio), rtol=1e-4, atol=1e-4)


def test_fft_backend_can_be_forced_and_a_bad_name_is_named(monkeypatch):
    from sb3_davnav.world import fft

    monkeypatch.setenv("SB3_DAVNAV_FFT", "scipy")
    assert fft._choose_backend() == "scipy"
    monkeypatch.setenv("SB3_DAVNAV_FFT", "fftw")
    with pytest.raises(ValueError, match=r"SB3_DAVNAV_FFT='fftw'.*torch, scipy"):
        fft._choose_backend()
