"""The binaural spectrogram the AudioGoal agents hear, computed as SoundSpaces 1.0 did.

Per channel: the magnitude STFT (``n_fft`` 512, hop 160 samples, a periodic Hann window of
400 samples zero-padded to 512 in the frame's centre, centred frames with reflect padding of
256 samples at both ends, no scaling), then 4 x 4 mean pooling over (frequency, time) where the
incomplete edge blocks are padded with zeros before averaging 16 values, then ``log1p``.
The two channels are stacked last, so the result is ``(65, T, 2)``: 65 frequency rows and
``T = ceil((1 + n // 160) / 4)`` time columns (69 for one second at 44.1 kHz, 26 at 16 kHz).

Reflect padding is librosa's behaviour before 0.9, which is what the published models were
trained on; librosa 0.9 changed its default to zero padding, so a fresh librosa does not
reproduce these features.

This runs once per environment step, so the per-length set-up (window, frame view geometry,
scratch buffers) is made once per thread and reused, and both channels go through one real
FFT, on PyTorch's MKL when it has it (:mod:`sb3_davnav.world.fft` says why): one second at
44.1 kHz took 1.8 ms against 2.75 ms with scipy's FFT on this project's Intel machine.
"""

from __future__ import annotations

import threading

import numpy as np
import scipy.signal

from sb3_davnav.world import fft

__all__ = [
    "HOP_LENGTH",
    "MIN_SAMPLES",
    "N_FFT",
    "POOL",
    "WIN_LENGTH",
    "binaural_spectrogram",
    "spectrogram_shape",
]

N_FFT = 512
HOP_LENGTH = 160
WIN_LENGTH = 400
POOL = 4  # mean-pooling block, in frequency bins and in frames

_NUM_BINS = N_FFT // 2 + 1  # 257
_PAD = N_FFT // 2  # centring pad at each end, samples
# The 400-sample window sits in the middle of the 512-sample frame; the zeros around it
# contribute nothing to the FFT's magnitude, so only these 400 samples are read per frame.
_WIN_OFFSET = (N_FFT - WIN_LENGTH) // 2  # 56
# One reflection must suffice to pad 256 samples, which needs at least 257 samples.
MIN_SAMPLES = _PAD + 1


def _ceil_div(a: int, b: int) -> int:
    return -(-a // b)


def spectrogram_shape(num_samples: int) -> tuple[int, int, int]:
    """Shape ``(65, T, 2)`` of :func:`binaural_spectrogram` for a clip of ``num_samples`` samples."""
    if isinstance(num_samples, bool) or not isinstance(num_samples, (int, np.integer)):
        raise ValueError(f"num_samples must be an int, got {num_samples!r}")
    if num_samples < MIN_SAMPLES:
        raise ValueError(f"num_samples must be >= {MIN_SAMPLES}, got {num_samples}")
    num_frames = 1 + int(num_samples) // HOP_LENGTH
    return (_ceil_div(_NUM_BINS, POOL), _ceil_div(num_frames, POOL), 2)


class _Plan:
    """Buffers and geometry that depend only on the clip length, reused across calls."""

    def __init__(self, num_samples: int) -> None:
        self.num_samples = num_samples
        self.num_frames = 1 + num_samples // HOP_LENGTH
        # Periodic ("fftbins") Hann, as librosa/scipy build analysis windows.
        self.window = scipy.signal.get_window("hann", WIN_LENGTH, fftbins=True).astype(np.float32)
        self.padded = np.empty((2, num_samples + 2 * _PAD), dtype=np.float32)
        # The windowed 400 samples go first in each 512-sample FFT frame and the rest stays
        # zero: a circular shift of the frame changes only the phase, never the magnitude, and
        # a pre-padded FFT input is several times faster than asking rfft for n=512.
        self.fft_in = np.zeros((2, self.num_frames, N_FFT), dtype=np.float32)
        # Pooling buffer (frames, bins) rounded up to whole 4 x 4 blocks; the region past the
        # real frames and bins is never written, so it stays zero as skimage's cval=0 pads.
        self.pool_frames = _ceil_div(self.num_frames, POOL) * POOL
        self.pool_bins = _ceil_div(_NUM_BINS, POOL) * POOL
        self.pool_buf = np.zeros((2, self.pool_frames, self.pool_bins), dtype=np.float32)

    def frames(self) -> np.ndarray:
        """Strided view ``(2, num_frames, 400)`` of the windowed part of every frame."""
        p = self.padded
        s0, s1 = p.strides
        return np.lib.stride_tricks.as_strided(
            p[:, _WIN_OFFSET:],
            shape=(2, self.num_frames, WIN_LENGTH),
            strides=(s0, HOP_LENGTH * s1, s1),
            writeable=False,
        )


# Plans hold scratch buffers, so each thread gets its own.
_plans = threading.local()


def _plan(num_samples: int) -> _Plan:
    cache = getattr(_plans, "by_length", None)
    if cache is None:
        cache = _plans.by_length = {}
    plan = cache.get(num_samples)
    if plan is None:
        if len(cache) >= 8:  # bound the memory when many lengths go through
            cache.pop(next(iter(cache)))
        plan = cache[num_samples] = _Plan(num_samples)
    return plan


def _pool(buf: np.ndarray) -> np.ndarray:
    """Mean of each 4 x 4 block of the last two axes of ``(2, F, B)`` (multiples of 4)."""
    # Strided adds beat reshape(...).mean(axis=(2, 4)) by about 8x on this size.
    f = buf[..., 0::4] + buf[..., 1::4]
    f += buf[..., 2::4]
    f += buf[..., 3::4]
    t = f[:, 0::4] + f[:, 1::4]
    t += f[:, 2::4]
    t += f[:, 3::4]
    t *= np.float32(1.0 / (POOL * POOL))
    return t


def _validate(audio: np.ndarray) -> np.ndarray:
    if not isinstance(audio, np.ndarray):
        raise ValueError(f"audio must be a numpy array of shape (2, n), got {type(audio).__name__}")
    if audio.ndim != 2 or audio.shape[0] != 2:
        raise ValueError(f"audio must have shape (2, n) (left, right channels), got {audio.shape}")
    if not (np.issubdtype(audio.dtype, np.floating) or np.issubdtype(audio.dtype, np.integer)):
        raise ValueError(f"audio must be a real float array, got dtype {audio.dtype}")
    if audio.shape[1] < MIN_SAMPLES:
        raise ValueError(
            f"audio must have at least {MIN_SAMPLES} samples per channel, got {audio.shape[1]}"
        )
    if not np.isfinite(audio).all():
        raise ValueError("audio must be finite, got NaN or infinite samples")
    return audio


def binaural_spectrogram(audio: np.ndarray) -> np.ndarray:
    """SoundSpaces' pooled log-magnitude spectrogram of a binaural clip.

    :param audio: ``(2, n)`` samples (channel 0 = left ear), any sample rate, ``n >= 257``.

    :return: ``float32`` array ``(65, T, 2)``, see :func:`spectrogram_shape`.
    """
    audio = _validate(audio)
    n = audio.shape[1]
    plan = _plan(n)
    padded = plan.padded
    # Centre frames: reflect about the first and last samples (edge sample not repeated),
    # written straight into the cached buffer instead of allocating through np.pad.
    padded[:, _PAD : _PAD + n] = audio
    padded[:, :_PAD] = audio[:, 1 : _PAD + 1][:, ::-1]
    padded[:, _PAD + n :] = audio[:, n - 1 - _PAD : n - 1][:, ::-1]

    np.multiply(plan.frames(), plan.window, out=plan.fft_in[:, :, :WIN_LENGTH])
    spectrum = fft.rfft(plan.fft_in, N_FFT)

    buf = plan.pool_buf
    np.abs(spectrum, out=buf[:, : plan.num_frames, :_NUM_BINS])
    pooled = _pool(buf)
    np.log1p(pooled, out=pooled)
    # (channel, time, freq) -> (freq, time, channel), contiguous for the network.
    return np.ascontiguousarray(pooled.transpose(2, 1, 0))
