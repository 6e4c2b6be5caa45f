"""The real FFT of the spectrogram's frames, on the faster of two backends.

Every uncached env step transforms 2 x 276 frames of 512 samples (one second at 44.1 kHz).
PyTorch's FFT (Intel MKL in its x86 builds) runs this batch 1.5x (AMD EPYC) to 3.7x (Intel
Xeon) faster than scipy's pocketfft, so it goes through PyTorch when its build has MKL and
through scipy otherwise; the two agree to float32 rounding. ``SB3_DAVNAV_FFT=scipy`` (or
``torch``) in the environment forces one.

The long convolution FFTs (2 x 32768 points and the like) stay with pocketfft: there MKL
was faster on one of the two CPUs and slower on the other, and a deterministic choice is
worth more than a machine-dependent one.

The transform runs on the calling thread only: an env step belongs to one core, and env
workers must not compete with each other or with the learner for PyTorch's thread pool.
"""

from __future__ import annotations

import os

import numpy as np
import scipy.fft

__all__ = ["BACKEND", "BACKENDS", "rfft"]

BACKENDS = ("torch", "scipy")


def _choose_backend() -> str:
    forced = os.environ.get("SB3_DAVNAV_FFT", "").strip().lower()
    if forced:
        if forced not in BACKENDS:
            raise ValueError(f"SB3_DAVNAV_FFT={forced!r} is not a backend; allowed: {', '.join(BACKENDS)}")
        return forced
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        return "scipy"
    return "torch" if torch.backends.mkl.is_available() else "scipy"


BACKEND = _choose_backend()


def rfft(x: np.ndarray, n: int) -> np.ndarray:
    """``rfft`` of float32 ``x`` along its last axis at ``n`` points (zero-padded or cut):
    complex64 ``(..., n // 2 + 1)``."""
    x = np.ascontiguousarray(x, dtype=np.float32)
    if BACKEND == "torch":
        return _torch_rfft(x, n)
    return scipy.fft.rfft(x, n, axis=-1, workers=1)


def _torch_rfft(x: np.ndarray, n: int) -> np.ndarray:
    import torch

    threads = torch.get_num_threads()
    if threads > 1:  # about 1 us each way, only paid in multi-threaded processes
        torch.set_num_threads(1)
    try:
        with torch.inference_mode():
            return torch.fft.rfft(torch.from_numpy(x), n, dim=-1).numpy()
    finally:
        if threads > 1:
            torch.set_num_threads(threads)
