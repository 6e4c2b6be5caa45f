"""What a listener hears in the embedded simulator: clips convolved with the binaural room
impulse responses of :class:`~sb3_davnav.world.acoustics.BinauralRIRModel`, and their
spectrograms.

Hearing
-------
:class:`BinauralHearing` convolves a clip with the RIR (FFT convolution, the first
``len(clip)`` samples kept, as SoundSpaces does) with bounded LRU caches: image lists per
pair (in the model), RIR spectra per (pair, heading), clip spectra per sound key, and
spectrograms per (sound key, pair, heading).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Iterable, Sequence
from typing import Any

import numpy as np
import scipy.fft

from sb3_davnav.common.caching import LRUCache
from sb3_davnav.common.validation import check_int, check_number, check_point
from sb3_davnav.world.acoustics import BinauralRIRModel

__all__ = ["BinauralHearing", "convolve_binaural"]


def convolve_binaural(sound: np.ndarray, rir: np.ndarray) -> np.ndarray:
    """``sound`` (n,) convolved with a binaural ``rir`` (2, m), the first n samples kept (as
    SoundSpaces does): float32 (2, n). One uncached FFT convolution, for RIRs from elsewhere
    (a SoundSpaces wav, for example); :class:`BinauralHearing` caches the spectra."""
    sound = BinauralHearing._check_sound(sound)
    if not isinstance(rir, np.ndarray) or rir.ndim != 2 or rir.shape[0] != 2 or rir.shape[1] == 0:
        raise ValueError(f"rir must be a numpy array of shape (2, m), got {getattr(rir, 'shape', rir)!r}")
    n = len(sound)
    n_fft = scipy.fft.next_fast_len(n + rir.shape[1] - 1, real=True)
    spectrum = scipy.fft.rfft(sound.astype(np.float32, copy=False), n_fft, workers=1) * scipy.fft.rfft(
        rir.astype(np.float32, copy=False), n_fft, axis=-1, workers=1
    )
    return np.ascontiguousarray(scipy.fft.irfft(spectrum, n_fft, axis=-1, workers=1)[:, :n], dtype=np.float32)


class BinauralHearing:
    """What a listener hears: clips convolved with the model's RIRs, and their spectrograms.

    Caches (all bounded LRU): RIR spectra per (pair, heading, FFT length), clip spectra per
    ``(sound_key, length, FFT length)``, spectrograms per ``(sound_key, pair, heading)``. A
    ``sound_key`` must identify the clip's samples (e.g. its name); ``None`` disables the clip
    and spectrogram caches for that call. Returned spectrograms are read-only (shared with
    the cache): copy before changing them. An RIR spectrum takes about 0.45 MiB at 44.1 kHz
    (0.17 MiB at 16 kHz), a spectrogram 36 KiB (13 KiB).

    :param model: the RIR model.
    :param rir_cache_mb: memory for RIR spectra, MiB.
    :param spectrogram_cache_mb: memory for spectrograms, MiB.
    :param clip_cache_size: clip spectra kept.
    """

    def __init__(
        self,
        model: BinauralRIRModel,
        *,
        rir_cache_mb: float = 128.0,
        spectrogram_cache_mb: float = 64.0,
        clip_cache_size: int = 64,
    ) -> None:
        if not isinstance(model, BinauralRIRModel):
            raise ValueError(f"model must be a BinauralRIRModel, got {type(model).__name__}")
        rir_mb = check_number("rir_cache_mb", rir_cache_mb, 0.0, 1e6, low_open=True)
        spec_mb = check_number("spectrogram_cache_mb", spectrogram_cache_mb, 0.0, 1e6, low_open=True)
        self.model = model
        self.sample_rate = model.sample_rate
        # Bounded each, and by the process's cache budget together with every other scene's.
        self._rir_spectra = LRUCache(1 << 30, int(rir_mb * 2**20), group="rir_spectra")
        self._clips = LRUCache(check_int("clip_cache_size", clip_cache_size, 1), group="clips")
        self._spectrograms = LRUCache(1 << 30, int(spec_mb * 2**20), group="spectrograms")
        self._plans: dict[tuple[int, int], tuple[int, int, int]] = {}

    def block_plan(self, num_samples: int, rir_length: int) -> tuple[int, int, int]:
        """``(fft_size, block, blocks)`` of the overlap-add convolution of a clip of
        ``num_samples`` with an RIR of up to ``rir_length`` samples.

        The clip is cut into ``blocks`` blocks of ``block`` samples, each convolved at
        ``fft_size = block + L - 1`` points (``L`` the RIR length rounded up to an eighth of
        the model's longest RIR, so a clip keeps at most a few cached block spectra). The
        plan minimises the FFT work, counting non-power-of-two sizes at 1.8 times their
        nominal cost (measured with scipy's pocketfft): for 1 s at 44.1 kHz and a 0.35 s
        RIR, three blocks at 32768 points take half the time of one 60750-point FFT.
        """
        key = (num_samples, rir_length)
        plan = self._plans.get(key)
        if plan is None:
            step = max(1, math.ceil(self.model.max_length / 8))
            length = min(math.ceil(rir_length / step) * step, self.model.max_length)
            single = scipy.fft.next_fast_len(num_samples + length - 1, real=True)
            candidates = {single}
            m = 1 << max(1, math.ceil(math.log2(length + 1)))
            while m < single:
                candidates.add(m)
                m *= 2
            best = None
            for size in sorted(candidates):
                block = min(size - length + 1, num_samples)
                blocks = math.ceil(num_samples / block)
                weight = 1.0 if size & (size - 1) == 0 else 1.8
                cost = (2 + 2 * blocks) * size * math.log2(size) * weight
                if best is None or cost < best[0]:
                    best = (cost, size, block, blocks)
            assert best is not None
            plan = best[1:]
            self._plans[key] = plan
        return plan

    def _clip_spectrum(
        self, sound: np.ndarray, sound_key: Hashable, plan: tuple[int, int, int]
    ) -> np.ndarray:
        """rfft of each block of the clip, complex64 (blocks, fft_size // 2 + 1), cached."""
        size, block, blocks = plan
        key = None if sound_key is None else (sound_key, len(sound), plan)
        if key is not None:
            found = self._clips.get(key)
            if found is not None:
                return found
        padded = np.zeros(blocks * block, dtype=np.float32)
        padded[: len(sound)] = sound
        spectrum = scipy.fft.rfft(padded.reshape(blocks, block), size, axis=-1, workers=1)
        if key is not None:
            self._clips.put(key, spectrum, spectrum.nbytes)
        return spectrum

    def rir_spectrum(
        self, source_xy: Sequence[float], receiver_xy: Sequence[float], heading_deg: float, n_fft: int
    ) -> np.ndarray:
        """``rfft`` of the RIR at ``n_fft`` points, complex64 (2, n_fft // 2 + 1), cached."""
        sx, sy = check_point("source_xy", source_xy)
        rx, ry = check_point("receiver_xy", receiver_xy)
        key = (sx, sy, rx, ry, float(heading_deg), n_fft)
        found = self._rir_spectra.get(key)
        if found is None:
            rir = self.model.rir((sx, sy), (rx, ry), heading_deg)
            found = scipy.fft.rfft(rir, n_fft, axis=-1, workers=1)
            self._rir_spectra.put(key, found, found.nbytes)
        return found

    @staticmethod
    def _check_sound(sound: Any, field: str = "sound") -> np.ndarray:
        if not isinstance(sound, np.ndarray) or sound.ndim != 1 or len(sound) == 0:
            shape = getattr(sound, "shape", None)
            raise ValueError(f"{field} must be a 1-D numpy array of samples, got shape {shape}")
        if not np.issubdtype(sound.dtype, np.floating):
            raise ValueError(f"{field} must be a float array, got dtype {sound.dtype}")
        return sound

    def hear(
        self,
        sound: np.ndarray,
        source_xy: Sequence[float],
        receiver_xy: Sequence[float],
        heading_deg: float,
        sound_key: Hashable = None,
    ) -> np.ndarray:
        """``sound`` (n,) at the model's rate, played at ``source_xy``, heard at
        ``receiver_xy`` facing ``heading_deg``: float32 (2, n), channel 0 = left ear."""
        return self.hear_many([(sound, sound_key, source_xy)], receiver_xy, heading_deg)

    def hear_many(
        self,
        sources: Iterable[tuple[np.ndarray, Hashable, Sequence[float]]],
        receiver_xy: Sequence[float],
        heading_deg: float,
    ) -> np.ndarray:
        """The sum of several sources ``(sound, sound_key, source_xy)`` heard together:
        float32 (2, n), ``n`` the longest clip (shorter clips are silent after their end).

        The spectra add before one inverse FFT, so a second sound costs one product."""
        sources = list(sources)
        if not sources:
            raise ValueError("sources must hold at least one (sound, sound_key, source_xy)")
        sounds = [self._check_sound(s[0], f"sources[{i}] sound") for i, s in enumerate(sources)]
        n = max(len(s) for s in sounds)
        rir_length = max(self.model.arrivals(s[2], receiver_xy).length for s in sources)
        plan = self.block_plan(n, rir_length)
        size, block, blocks = plan
        total = None
        for sound, (_, key, source_xy) in zip(sounds, sources):
            if len(sound) < n:
                sound = np.concatenate([sound, np.zeros(n - len(sound), dtype=sound.dtype)])
            # (2, 1, F) x (1, blocks, F): every block of the clip through both ears.
            product = self._clip_spectrum(sound, key, plan)[None] * self.rir_spectrum(
                source_xy, receiver_xy, heading_deg, size
            )[:, None]
            total = product if total is None else total + product
        pieces = scipy.fft.irfft(total, size, axis=-1, workers=1)  # (2, blocks, size)
        if blocks == 1:
            return np.ascontiguousarray(pieces[:, 0, :n], dtype=np.float32)
        # Overlap-add: block k starts at k * block; only the first n samples are kept.
        out = np.zeros((2, n), dtype=np.float32)
        for k in range(blocks):
            start = k * block
            stop = min(start + size, n)
            out[:, start:stop] += pieces[:, k, : stop - start]
        return out

    def spectrogram(
        self,
        sound: np.ndarray,
        source_xy: Sequence[float],
        receiver_xy: Sequence[float],
        heading_deg: float,
        sound_key: Hashable = None,
    ) -> np.ndarray:
        """The binaural spectrogram of :meth:`hear`, float32 (65, T, 2), read-only, cached
        per ``(sound_key, source, receiver, heading)`` when ``sound_key`` is not None."""
        key = None
        if sound_key is not None:
            sx, sy = source_xy
            rx, ry = receiver_xy
            key = (sound_key, sx, sy, rx, ry, heading_deg)
            found = self._spectrograms.get(key)
            if found is not None:
                return found
        from sb3_davnav.world.spectrogram import binaural_spectrogram

        spec = binaural_spectrogram(self.hear(sound, source_xy, receiver_xy, heading_deg, sound_key))
        spec.setflags(write=False)
        if key is not None:
            self._spectrograms.put(key, spec, spec.nbytes)
        return spec

    def spectrogram_many(
        self,
        sources: Iterable[tuple[np.ndarray, Hashable, Sequence[float]]],
        receiver_xy: Sequence[float],
        heading_deg: float,
    ) -> np.ndarray:
        """The binaural spectrogram of :meth:`hear_many` (not cached: mixtures vary)."""
        from sb3_davnav.world.spectrogram import binaural_spectrogram

        return binaural_spectrogram(self.hear_many(sources, receiver_xy, heading_deg))

    def clear(self) -> None:
        """Forget every cached spectrum and spectrogram (the model's image lists too)."""
        self._rir_spectra.clear()
        self._clips.clear()
        self._spectrograms.clear()
        self.model.clear_cache()
