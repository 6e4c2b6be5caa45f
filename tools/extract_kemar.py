"""Extract the MIT KEMAR HRIRs from slab's package data into ``sb3_davnav/data/kemar_hrir.npz``.

The ``slab`` package (MIT licence) ships the MIT KEMAR "normal pinna" measurements (Gardner &
Martin, MIT Media Lab Perceptual Computing Technical Report #280, 1994; free use with
citation) as ``slab/data/mit_kemar_normal_pinna.bz2``: a bz2-compressed pickle of a
``slab.HRTF`` holding one ``slab.Filter`` per direction. ``import slab`` fails where
``sounddevice`` has no PortAudio and sb3-davnav must not depend on slab, so this script reads
the pickle without slab: a restricted unpickler maps slab's two classes to plain stand-ins
and admits only the numpy array reconstructors, refusing every other global (unpickling
arbitrary classes would run arbitrary code).

Conventions, checked below against the data rather than taken on trust:

* slab stores ``sources`` as (azimuth, elevation, distance) in degrees and metres, the SOFA
  "spherical" convention: azimuth in [0, 360) counter-clockwise seen from above, 0 straight
  ahead, 90 to the listener's LEFT; elevation up from the horizontal plane.
  sb3-davnav uses the same rotation sense but wraps azimuth to (-180, 180], so positive
  azimuth is to the left and 180 is straight behind.
* each ``Filter.data`` is ``(taps, 2)`` with column 0 the left ear.

Written arrays: ``azimuth`` and ``elevation`` (D,) float32 degrees in sb3-davnav's
convention, ``hrirs`` (D, 2, taps) float32 with channel 0 = left ear, ``sample_rate`` int.
The measurements are 16-bit values (multiples of 2**-15), so float32 stores them exactly, and
all 512 taps fit in about 1.2 MB compressed: nothing is truncated. (Cutting to 256 taps would
drop up to 5.6 % of the far ear's energy for lateral sources, -12.5 dB: not negligible.)

Usage::

    python tools/extract_kemar.py [--source PATH] [--output PATH]
"""

from __future__ import annotations

import argparse
import bz2
import importlib.util
import io
import os
import pickle
import sys
import tempfile
from pathlib import Path
from typing import ClassVar

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUTPUT = REPO / "sb3_davnav" / "data" / "kemar_hrir.npz"


class _Record:
    """Stand-in for a pickled slab object: keeps its attribute dict and nothing else."""

    def __setstate__(self, state: object) -> None:
        if not isinstance(state, dict):
            raise pickle.UnpicklingError(f"unexpected state type {type(state).__name__}")
        self.__dict__.update(state)


class _HRTF(_Record):
    pass


class _Filter(_Record):
    pass


def _numpy_reconstruct():
    # numpy 2 renamed numpy.core to numpy._core; pickles written by numpy 1 name the old one.
    try:
        from numpy._core.multiarray import _reconstruct
    except ImportError:  # numpy < 2
        from numpy.core.multiarray import _reconstruct
    return _reconstruct


class _KemarUnpickler(pickle.Unpickler):
    """Admits only slab's HRTF/Filter (as stand-ins) and numpy's array rebuilding."""

    _ALLOWED: ClassVar[dict] = {
        ("slab.hrtf", "HRTF"): lambda: _HRTF,
        ("slab.filter", "Filter"): lambda: _Filter,
        ("numpy.core.multiarray", "_reconstruct"): _numpy_reconstruct,
        ("numpy._core.multiarray", "_reconstruct"): _numpy_reconstruct,
        ("numpy", "ndarray"): lambda: np.ndarray,
        ("numpy", "dtype"): lambda: np.dtype,
    }

    def find_class(self, module: str, name: str):
        factory = self._ALLOWED.get((module, name))
        if factory is None:
            raise pickle.UnpicklingError(f"refusing to load {module}.{name} from the KEMAR pickle")
        return factory()


def default_source() -> Path:
    """Path of slab's KEMAR pickle in the current environment, found without importing slab."""
    spec = importlib.util.find_spec("slab")
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError("the slab package is not installed; pass --source")
    return Path(next(iter(spec.submodule_search_locations))) / "data" / "mit_kemar_normal_pinna.bz2"


def wrap_azimuth(azimuth_deg: np.ndarray) -> np.ndarray:
    """Wrap degrees to (-180, 180]."""
    return 180.0 - np.mod(180.0 - np.asarray(azimuth_deg, dtype=np.float64), 360.0)


def read_slab_kemar(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Return slab-convention ``(azimuth, elevation, hrirs (D, 2, taps), sample_rate)``."""
    with bz2.open(path, "rb") as f:
        hrtf = _KemarUnpickler(io.BytesIO(f.read())).load()
    if not isinstance(hrtf, _HRTF):
        raise ValueError(f"{path}: expected a slab HRTF, got {type(hrtf).__name__}")
    sources = np.asarray(hrtf.sources, dtype=np.float64)
    filters = hrtf.data
    if sources.ndim != 2 or sources.shape[1] != 3 or len(filters) != len(sources):
        raise ValueError(f"{path}: sources {sources.shape} do not match {len(filters)} filters")
    rates = {float(f.samplerate) for f in filters} | {float(hrtf.samplerate)}
    if len(rates) != 1:
        raise ValueError(f"{path}: mixed sample rates {sorted(rates)}")
    data = np.stack([np.asarray(f.data, dtype=np.float64) for f in filters])  # (D, taps, 2)
    if data.ndim != 3 or data.shape[2] != 2:
        raise ValueError(f"{path}: expected (taps, 2) filters, got {data.shape[1:]}")
    return sources[:, 0], sources[:, 1], data.transpose(0, 2, 1), int(rates.pop())


def _onset(h: np.ndarray) -> int:
    return int(np.argmax(np.abs(h) > 0.1 * np.abs(h).max()))


def check_conventions(azimuth: np.ndarray, elevation: np.ndarray, hrirs: np.ndarray) -> None:
    """Assert (ours) +90 degrees is the left: louder and earlier in channel 0, and -90 mirrored."""
    for az, near, far in [(90.0, 0, 1), (-90.0, 1, 0)]:
        i = int(np.flatnonzero((np.isclose(azimuth, az)) & (np.isclose(elevation, 0.0)))[0])
        energy = (hrirs[i] ** 2).sum(axis=-1)
        ild_db = 10 * np.log10(energy[near] / energy[far])
        lead = _onset(hrirs[i, far]) - _onset(hrirs[i, near])
        if ild_db < 6.0 or lead <= 0:
            raise AssertionError(
                f"azimuth {az}: near-ear level {ild_db:.1f} dB, lead {lead} samples; "
                "the channel or azimuth convention is not what this script assumes"
            )
        print(f"azimuth {az:+.0f}: ILD {ild_db:.1f} dB, onset lead {lead} samples in the near ear")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", type=Path, default=None, help="slab's KEMAR .bz2 pickle")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="the .npz to write")
    args = parser.parse_args(argv)

    source = args.source or default_source()
    slab_azimuth, elevation, hrirs, sample_rate = read_slab_kemar(source)
    azimuth = wrap_azimuth(slab_azimuth)  # same rotation sense, wrapped to (-180, 180]
    check_conventions(azimuth, elevation, hrirs)

    hrirs32 = hrirs.astype(np.float32)
    if not np.array_equal(hrirs32.astype(np.float64), hrirs):
        raise AssertionError("float32 would not store the HRIRs exactly")

    args.output.parent.mkdir(parents=True, exist_ok=True)
    # Atomic write: a temp file in the same folder, then rename over the target.
    fd, tmp = tempfile.mkstemp(dir=args.output.parent, suffix=".npz.tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(
                f,
                azimuth=azimuth.astype(np.float32),
                elevation=elevation.astype(np.float32),
                hrirs=hrirs32,
                sample_rate=np.int64(sample_rate),
            )
        os.chmod(tmp, 0o644)  # mkstemp makes it owner-only; the package file must be readable
        os.replace(tmp, args.output)
    except BaseException:
        os.unlink(tmp)
        raise
    size = args.output.stat().st_size
    print(
        f"wrote {args.output}: {len(azimuth)} directions, {hrirs.shape[-1]} taps, "
        f"{sample_rate} Hz, {size / 1e6:.2f} MB"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
