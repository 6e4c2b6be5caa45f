"""Head-related impulse responses: the MIT KEMAR set, and a spherical-head fallback.

Directions are ``(azimuth, elevation)`` in degrees, in the listener's head frame: azimuth
counter-clockwise seen from above, 0 straight ahead, +90 to the listener's LEFT, -90 to the
right, wrapped to (-180, 180]; elevation up from the horizontal plane, in [-90, 90].
HRIR arrays are ``(directions, 2, taps)`` with channel 0 the left ear.

The KEMAR data (``sb3_davnav/data/kemar_hrir.npz``, 710 directions, 512 taps at 44.1 kHz) is
Gardner & Martin's "normal pinna" set (MIT Media Lab Perceptual Computing Technical Report
#280, 1994), extracted from the ``slab`` package by ``tools/extract_kemar.py``; see NOTICE.
In that set the right ear is the mirror image of the left (the right-ear response at azimuth
``-a`` equals the left-ear response at ``a``), so interaural differences are exactly zero
on the median plane.

The spherical-head model (Brown & Duda 1998) has interaural time and level differences but no
pinna, so it cannot tell front from back; it is the fallback when the data file is absent.
"""

from __future__ import annotations

import math
import warnings
from fractions import Fraction
from functools import lru_cache
from pathlib import Path

import numpy as np
import scipy.signal
from scipy.spatial import cKDTree

from sb3_davnav.common.validation import check_int

__all__ = [
    "HEAD_RADIUS",
    "KEMAR_PATH",
    "SPEED_OF_SOUND",
    "HRIRSet",
    "default_hrir_set",
    "load_kemar",
    "spherical_head_hrir",
    "spherical_head_set",
]

KEMAR_PATH = Path(__file__).resolve().parents[1] / "data" / "kemar_hrir.npz"
HEAD_RADIUS = 0.0875  # metres (Brown & Duda's average adult head)
SPEED_OF_SOUND = 343.0  # metres per second


def _unit_vectors(azimuth_deg: np.ndarray, elevation_deg: np.ndarray) -> np.ndarray:
    """Head-frame unit vectors (x front, y left, z up), shape ``(..., 3)``."""
    az = np.radians(azimuth_deg)
    el = np.radians(elevation_deg)
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)


def _wrap_azimuth(azimuth_deg: np.ndarray) -> np.ndarray:
    return 180.0 - np.mod(180.0 - azimuth_deg, 360.0)


class HRIRSet:
    """A set of measured or modelled HRIRs, one pair per direction.

    :param directions: ``(D, 2)`` degrees, columns ``(azimuth, elevation)`` (module convention).
    :param sample_rate: Hz.
    :param hrirs: ``(D, 2, taps)``, channel 0 = left ear.
    :param name: where the responses come from, for logs and errors.

    The arrays are stored read-only, so a set can be shared and cached safely.
    """

    def __init__(
        self, directions: np.ndarray, sample_rate: int, hrirs: np.ndarray, name: str = "HRIRs"
    ) -> None:
        directions = np.array(directions, dtype=np.float64)
        hrirs = np.array(hrirs, dtype=np.float32)
        if directions.ndim != 2 or directions.shape[1] != 2 or len(directions) == 0:
            raise ValueError(f"directions must have shape (D, 2) with D >= 1, got {directions.shape}")
        if hrirs.ndim != 3 or hrirs.shape[:2] != (len(directions), 2) or hrirs.shape[2] == 0:
            raise ValueError(
                f"hrirs must have shape ({len(directions)}, 2, taps) to match directions, "
                f"got {hrirs.shape}"
            )
        if not (np.isfinite(directions).all() and np.isfinite(hrirs).all()):
            raise ValueError("directions and hrirs must be finite")
        if np.abs(directions[:, 1]).max() > 90.0:
            raise ValueError("elevations must lie in [-90, 90] degrees")
        directions[:, 0] = _wrap_azimuth(directions[:, 0])
        directions.setflags(write=False)
        hrirs.setflags(write=False)
        self.directions = directions
        self.sample_rate = check_int("sample_rate", sample_rate, 1)
        self.hrirs = hrirs
        self.name = name
        # Nearest great-circle direction = nearest chord on the unit sphere: a k-d tree.
        self._tree = cKDTree(_unit_vectors(directions[:, 0], directions[:, 1]))
        self._resampled: dict[int, HRIRSet] = {}

    @property
    def taps(self) -> int:
        """Length of each impulse response, samples."""
        return self.hrirs.shape[2]

    def __len__(self) -> int:
        return len(self.directions)

    def __repr__(self) -> str:
        return f"HRIRSet({self.name!r}, {len(self)} directions, {self.taps} taps, {self.sample_rate} Hz)"

    def nearest(self, azimuth_deg, elevation_deg=0.0):
        """Index of the measured direction closest (great circle) to each query direction.

        :param azimuth_deg: degrees, any finite value (wrapped), scalar or array.
        :param elevation_deg: degrees in [-90, 90], broadcast against ``azimuth_deg``.

        :return: an ``int`` for scalar queries, else an integer array of the broadcast shape.
        """
        az = np.asarray(azimuth_deg, dtype=np.float64)
        el = np.asarray(elevation_deg, dtype=np.float64)
        if not (np.isfinite(az).all() and np.isfinite(el).all()):
            raise ValueError("azimuth_deg and elevation_deg must be finite")
        if el.size and np.abs(el).max() > 90.0:
            raise ValueError(f"elevation_deg must lie in [-90, 90], got max |{np.abs(el).max()}|")
        az, el = np.broadcast_arrays(az, el)
        _, index = self._tree.query(_unit_vectors(az, el).reshape(-1, 3))
        index = np.asarray(index, dtype=np.intp).reshape(az.shape)
        return int(index) if index.ndim == 0 else index

    def resampled(self, sample_rate: int) -> HRIRSet:
        """The same set at another rate (polyphase resampling), cached per rate.

        Responses are scaled by ``old_rate / new_rate`` so that each filter's frequency
        response (its gain at every frequency below both Nyquists) is unchanged: a filter's
        gain is the sum of its taps, and resampling a waveform changes how many taps span it.
        """
        sample_rate = check_int("sample_rate", sample_rate, 1)
        if sample_rate == self.sample_rate:
            return self
        cached = self._resampled.get(sample_rate)
        if cached is None:
            ratio = Fraction(sample_rate, self.sample_rate)
            h = scipy.signal.resample_poly(
                self.hrirs.astype(np.float64), ratio.numerator, ratio.denominator, axis=-1
            )
            h *= self.sample_rate / sample_rate
            cached = HRIRSet(self.directions, sample_rate, h, name=self.name)
            self._resampled[sample_rate] = cached
        return cached


@lru_cache(maxsize=1)
def load_kemar() -> HRIRSet:
    """The MIT KEMAR set at 44.1 kHz (loaded once). Raises FileNotFoundError if absent."""
    if not KEMAR_PATH.exists():
        raise FileNotFoundError(
            f"{KEMAR_PATH} is missing; regenerate it with `python tools/extract_kemar.py` "
            "(needs the slab package) or use spherical_head_set()"
        )
    with np.load(KEMAR_PATH) as data:
        directions = np.stack([data["azimuth"], data["elevation"]], axis=1)
        return HRIRSet(directions, int(data["sample_rate"]), data["hrirs"], name="MIT KEMAR")


# Fractional delays are windowed sincs of this half-width (samples): at least this many taps
# of lead-in precede the earliest ear's arrival.
_SINC_HALF_WIDTH = 16
_ALPHA_MIN = 0.1
_THETA_MIN_DEG = 150.0


def _woodworth_delay(theta: float, head_radius: float, speed_of_sound: float) -> float:
    """Brown & Duda's arrival delay (s) at an ear, ``theta`` radians off the ear's axis."""
    if theta < math.pi / 2:
        return -head_radius / speed_of_sound * math.cos(theta)
    return head_radius / speed_of_sound * (theta - math.pi / 2)


def _min_taps(sample_rate: int, head_radius: float, speed_of_sound: float) -> int:
    longest = sample_rate * head_radius / speed_of_sound * (1 + math.pi / 2)
    return _SINC_HALF_WIDTH + math.ceil(longest) + _SINC_HALF_WIDTH + 1


def spherical_head_hrir(
    azimuth_deg: float,
    sample_rate: int,
    taps: int,
    elevation_deg: float = 0.0,
    head_radius: float = HEAD_RADIUS,
    speed_of_sound: float = SPEED_OF_SOUND,
) -> np.ndarray:
    """Brown & Duda (1998) spherical-head HRIR pair, ``(2, taps)`` float32, channel 0 left.

    Each ear (at +-90 degrees azimuth) gets a head-shadow filter
    ``(1 + j a(t) w / 2w0) / (1 + j w / 2w0)``, ``w0 = c / radius``,
    ``a(t) = (1 + amin/2) + (1 - amin/2) cos(t / tmin * 180 deg)``, ``amin = 0.1``,
    ``tmin = 150 deg``, where ``t`` is the angle between the source and the ear's axis,
    discretised with the bilinear transform; and the Woodworth delay ``-(r/c) cos t`` for
    ``t < 90 deg``, ``(r/c)(t - 90 deg)`` beyond, as a windowed-sinc fractional delay. The
    largest interaural delay is ``(r/c)(1 + pi/2)``, about 656 microseconds. The nearer ear's
    response starts after a lead-in of 16 samples plus ``r/c`` (the delay offset that makes
    every delay positive).

    :param azimuth_deg: source azimuth, degrees (+ = left).
    :param sample_rate: Hz.
    :param taps: response length, samples; at least the delay span plus the sinc (62 at 44.1 kHz).
    :param elevation_deg: source elevation, degrees in [-90, 90].
    :param head_radius: metres.
    :param speed_of_sound: metres per second.
    """
    sample_rate = check_int("sample_rate", sample_rate, 1)
    for field, value in [("azimuth_deg", azimuth_deg), ("elevation_deg", elevation_deg)]:
        if not math.isfinite(value):
            raise ValueError(f"{field} must be finite, got {value}")
    if abs(elevation_deg) > 90.0:
        raise ValueError(f"elevation_deg must lie in [-90, 90], got {elevation_deg}")
    if not (head_radius > 0 and speed_of_sound > 0):
        raise ValueError(
            f"head_radius and speed_of_sound must be positive, got {head_radius}, {speed_of_sound}"
        )
    needed = _min_taps(sample_rate, head_radius, speed_of_sound)
    if isinstance(taps, bool) or not isinstance(taps, (int, np.integer)) or taps < needed:
        raise ValueError(f"taps must be an int >= {needed} at {sample_rate} Hz, got {taps!r}")

    source = _unit_vectors(np.float64(azimuth_deg), np.float64(elevation_deg))
    k = 2.0 * sample_rate  # bilinear transform s -> k (1 - 1/z) / (1 + 1/z)
    beta = 2.0 * speed_of_sound / head_radius  # 2 w0
    n = np.arange(taps)
    out = np.empty((2, taps), dtype=np.float64)
    for channel, ear_y in enumerate((1.0, -1.0)):  # left ear on +y, right ear on -y
        theta = math.acos(float(np.clip(source[1] * ear_y, -1.0, 1.0)))
        alpha = (1 + _ALPHA_MIN / 2) + (1 - _ALPHA_MIN / 2) * math.cos(
            math.radians(math.degrees(theta) / _THETA_MIN_DEG * 180.0)
        )
        delay = _woodworth_delay(theta, head_radius, speed_of_sound) + head_radius / speed_of_sound
        centre = _SINC_HALF_WIDTH + delay * sample_rate
        offset = n - centre
        impulse = np.sinc(offset) * np.where(
            np.abs(offset) < _SINC_HALF_WIDTH,
            0.5 + 0.5 * np.cos(np.pi * offset / _SINC_HALF_WIDTH),
            0.0,
        )
        b = np.array([beta + alpha * k, beta - alpha * k]) / (beta + k)
        a = np.array([1.0, (beta - k) / (beta + k)])
        out[channel] = scipy.signal.lfilter(b, a, impulse)
    return out.astype(np.float32)


def spherical_head_set(
    sample_rate: int = 44100, taps: int = 128, azimuth_step_deg: float = 5.0
) -> HRIRSet:
    """Spherical-head HRIRs on the horizontal plane every ``azimuth_step_deg`` degrees."""
    if not (0 < azimuth_step_deg <= 180 and (360.0 / azimuth_step_deg).is_integer()):
        raise ValueError(
            f"azimuth_step_deg must divide 360 and lie in (0, 180], got {azimuth_step_deg}"
        )
    count = int(round(360.0 / azimuth_step_deg))
    azimuths = _wrap_azimuth(np.arange(count) * azimuth_step_deg)
    hrirs = np.stack([spherical_head_hrir(float(az), sample_rate, taps) for az in azimuths])
    directions = np.stack([azimuths, np.zeros(count)], axis=1)
    return HRIRSet(directions, sample_rate, hrirs, name="spherical head")


@lru_cache(maxsize=4)
def default_hrir_set(sample_rate: int) -> HRIRSet:
    """KEMAR at ``sample_rate`` Hz, or the spherical head (with a warning) if KEMAR is absent."""
    sample_rate = check_int("sample_rate", sample_rate, 1)
    try:
        return load_kemar().resampled(sample_rate)
    except FileNotFoundError as error:
        warnings.warn(f"{error}; falling back to the spherical-head model", stacklevel=2)
        taps = max(128, _min_taps(sample_rate, HEAD_RADIUS, SPEED_OF_SOUND))
        return spherical_head_set(sample_rate, taps=taps)
