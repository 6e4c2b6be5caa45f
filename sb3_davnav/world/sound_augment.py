"""Training augmentations of what the agent hears that keep the cues of direction and distance.

Each changes both ears alike, so the interaural level and time differences (direction) and
the change of level with distance within an episode stay as the room made them:

* **level** (``gain_range``, dB): one gain per episode on everything the agent hears. On the
  spectrogram (``log1p`` of 4 x 4 mean magnitudes) it is exact: ``log1p(g * expm1(s))``, as
  if the clip had been played ``g`` times louder.
* **equalisation** (``tilt_range``, dB per octave): one smooth spectral tilt per episode,
  ``tilt * log2(f / 1 kHz)`` dB at each band's centre frequency ``f`` (held flat below
  125 Hz and above 8 kHz), both ears the same: a brighter or duller source or microphone.
* **background noise** (``noise_snr_range``, dB): diffuse pink noise of its own per episode,
  added to the binaural audio at a signal-to-noise ratio drawn per episode, relative to each
  step's received audio (both ears' RMS together), so the noise carries no cue of its own and
  the level still falls with distance. ``noise_ears="same"`` puts the same noise in both ears
  (a source straight ahead or behind); ``"independent"`` a noise of its own in each ear, at
  the same level (a diffuse field).

Every draw comes from the episode's seed on a stream of its own (one per augmentation), so an
episode replays exactly, and turning one augmentation on moves neither the others' draws nor
the episode's motion. They are training-only: the env kwargs are in
:data:`~sb3_davnav.envs.kinds.TRAINING_ONLY_KEYS`, which evaluation leaves out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_davnav.common.errors import InputError, InputTypeError
from sb3_davnav.common.validation import check_number

__all__ = [
    "AUGMENTATION_KWARGS",
    "GAIN_DB_BOUNDS",
    "NOISE_EARS",
    "SNR_DB_BOUNDS",
    "TILT_BOUNDS",
    "AudioAugmentation",
    "EpisodeAudio",
]

GAIN_DB_BOUNDS = (-30.0, 30.0)
TILT_BOUNDS = (-12.0, 12.0)  # dB per octave
SNR_DB_BOUNDS = (-10.0, 60.0)
NOISE_EARS = ("same", "independent")
TILT_BAND = (125.0, 8000.0)  # Hz: the tilt is flat outside
#: The env kwargs of the augmentations (all training-only).
AUGMENTATION_KWARGS = ("gain_range", "tilt_range", "noise_snr_range", "noise_ears")
_GAIN_STREAM = 0x4741494E  # "GAIN"
_TILT_STREAM = 0x54494C54  # "TILT"
_NOISE_STREAM = 0x4E4F4953  # "NOIS"


def _check_range(name: str, value: Any, bounds: tuple[float, float], unit: str) -> tuple[float, float] | None:
    """``(low, high)`` within ``bounds``, ``low <= high``; None (off) for None."""
    if value is None:
        return None
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise InputTypeError(f"{name} must be a pair (low, high) of {unit}, got {value!r}")
    low = check_number(f"{name} low ({unit})", value[0], *bounds)
    high = check_number(f"{name} high ({unit})", value[1], low, bounds[1])
    return low, high


@dataclass(frozen=True)
class AudioAugmentation:
    """The augmentation settings of an env (see the module docstring); :meth:`check` makes one."""

    gain_range: tuple[float, float] | None = None
    tilt_range: tuple[float, float] | None = None
    noise_snr_range: tuple[float, float] | None = None
    noise_ears: str = "same"

    @classmethod
    def check(
        cls,
        gain_range: Sequence[float] | None = None,
        tilt_range: Sequence[float] | None = None,
        noise_snr_range: Sequence[float] | None = None,
        noise_ears: str = "same",
    ) -> AudioAugmentation | None:
        """The settings of the env kwargs, checked (each bad value one :class:`InputError`
        naming its field); None when every augmentation is off (a range of ``(0, 0)`` gain or
        tilt is off too)."""
        gain = _check_range("gain_range", gain_range, GAIN_DB_BOUNDS, "dB")
        tilt = _check_range("tilt_range", tilt_range, TILT_BOUNDS, "dB per octave")
        snr = _check_range("noise_snr_range", noise_snr_range, SNR_DB_BOUNDS, "dB")
        if noise_ears not in NOISE_EARS:
            raise InputError(f"noise_ears must be one of {list(NOISE_EARS)}, got {noise_ears!r}")
        gain = None if gain == (0.0, 0.0) else gain
        tilt = None if tilt == (0.0, 0.0) else tilt
        if gain is None and tilt is None and snr is None:
            return None
        return cls(gain, tilt, snr, noise_ears)

    def draw(self, seed: int, sample_rate: int, num_samples: int) -> EpisodeAudio:
        """The episode's draws from its ``seed``: each augmentation on its own stream."""
        gain_db = tilt = 0.0
        snr_db: float | None = None
        noise: np.ndarray | None = None
        if self.gain_range is not None:
            gain_db = float(np.random.default_rng([seed, _GAIN_STREAM]).uniform(*self.gain_range))
        if self.tilt_range is not None:
            tilt = float(np.random.default_rng([seed, _TILT_STREAM]).uniform(*self.tilt_range))
        if self.noise_snr_range is not None:
            rng = np.random.default_rng([seed, _NOISE_STREAM])
            snr_db = float(rng.uniform(*self.noise_snr_range))
            first = _pink_noise(rng, num_samples)
            second = first if self.noise_ears == "same" else _pink_noise(rng, num_samples)
            noise = np.stack([first, second]).astype(np.float32)
        return EpisodeAudio(gain_db, tilt, snr_db, noise, sample_rate)


def _pink_noise(rng: np.random.Generator, n: int) -> np.ndarray:
    """Pink (1/f power) noise of unit RMS, ``n`` samples."""
    spectrum = rng.standard_normal(n // 2 + 1) + 1j * rng.standard_normal(n // 2 + 1)
    k = np.arange(n // 2 + 1, dtype=np.float64)
    spectrum[1:] /= np.sqrt(k[1:])
    spectrum[0] = 0.0
    x = np.fft.irfft(spectrum, n)
    return x / float(np.sqrt(np.mean(np.square(x))))


def _band_centres(num_bands: int, sample_rate: int) -> np.ndarray:
    """The centre frequency (Hz) of each pooled band of the spectrogram (4 FFT bins each)."""
    from sb3_davnav.world.spectrogram import N_FFT, POOL

    bins = np.arange(num_bands) * POOL + (POOL - 1) / 2
    return np.minimum(bins, N_FFT // 2) * sample_rate / N_FFT


@dataclass(frozen=True)
class EpisodeAudio:
    """One episode's augmentation draws: gain (dB), tilt (dB per octave), SNR (dB) and the
    noise (float32 (2, n)), or None where that augmentation is off."""

    gain_db: float
    tilt: float
    snr_db: float | None
    noise: np.ndarray | None
    sample_rate: int

    @property
    def changes_spectrogram(self) -> bool:
        return self.gain_db != 0.0 or self.tilt != 0.0

    def band_gains(self, num_bands: int) -> np.ndarray:
        """The amplitude gain of each spectrogram band (float64 (num_bands,))."""
        centres = np.clip(_band_centres(num_bands, self.sample_rate), *TILT_BAND)
        db = self.gain_db + self.tilt * np.log2(centres / 1000.0)
        return np.power(10.0, db / 20.0)

    def add_noise(self, audio: np.ndarray) -> np.ndarray:
        """``audio`` (2, n) with the episode's noise at its SNR relative to ``audio``'s RMS
        (both ears together); ``audio`` itself when the noise is off or ``audio`` is silent."""
        if self.noise is None or self.snr_db is None:
            return audio
        rms = float(np.sqrt(np.mean(np.square(audio, dtype=np.float64))))
        if rms == 0.0 or not math.isfinite(rms):
            return audio
        n = audio.shape[1]
        noise = self.noise[:, :n] if self.noise.shape[1] >= n else np.resize(self.noise, (2, n))
        return (audio + noise * np.float32(rms / 10 ** (self.snr_db / 20.0))).astype(np.float32)

    def apply_to_spectrogram(self, spec: np.ndarray) -> np.ndarray:
        """The level and tilt on a spectrogram (F, T, 2) of ``log1p`` magnitudes: every
        band's magnitudes times its gain, both ears alike."""
        if not self.changes_spectrogram:
            return spec
        gains = self.band_gains(spec.shape[0]).astype(np.float32)[:, None, None]
        return np.log1p(np.expm1(spec.astype(np.float32)) * gains).astype(np.float32)
