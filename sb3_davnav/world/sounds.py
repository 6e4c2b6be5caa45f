"""SoundBank: the one-second source sounds, with heard / val / unheard splits.

The default bank is 102 procedurally synthesised sounds (17 classes x 6 variants, 44.1 kHz,
mono), named ``<class>_<NN>`` such as ``phone_ring_03``. Every sound is drawn from its own
fixed seed, so the bank is the same, bit for bit, on every run with the same numpy. Most of
each sound's energy lies below 7.5 kHz, so the bank is still audible at 16 kHz (MP3D's rate).

A bank can also be read from any folder of ``.wav`` files (SoundSpaces' ``sounds/1s_all``,
for example) with :meth:`SoundBank.from_folder`.

Splits follow SoundSpaces' proportions, 73 / 11 / 18 of 102:

* ``heard``: the training sounds (alias ``train``);
* ``val``: validation sounds never heard in training;
* ``unheard``: test sounds never heard in training (alias ``test``).

Without a split file, sounds are split by a seeded, class-stratified rule: the class of
``phone_ring_03`` is ``phone_ring`` (the name without a trailing number), and sounds are dealt
round-robin across classes, ``unheard`` first, then ``val``, so every split holds as many
different classes as its size allows. A split file is JSON::

    {"heard": ["dog", "phone_ring_01"], "val": ["bird_02"], "unheard": ["siren"]}

naming files by stem (``dog`` for ``dog.wav``; a ``.wav`` suffix is accepted too); every
listed name must have a file, no name may appear twice, and files it does not list are left
out of the bank. Missing keys mean empty splits.

Levels: every clip is trimmed or zero-padded to one second at its own rate, then scaled to
an RMS of ``TARGET_RMS`` (0.1, i.e. -20 dBFS) so loudness is comparable across sounds
(``from_folder(..., normalize=False)`` keeps a folder's own levels). Impulsive sounds may then
peak above 1.0: the audio pipeline is floating point throughout, so nothing clips.
"""

from __future__ import annotations

import json
import math
import re
import zlib
from collections import OrderedDict
from collections.abc import Callable
from fractions import Fraction
from functools import lru_cache
from pathlib import Path

import numpy as np
import scipy.io.wavfile
import scipy.signal

__all__ = [
    "SoundBank",
    "SPLITS",
    "SPLIT_ALIASES",
    "SPLIT_PROPORTIONS",
    "TARGET_RMS",
    "SYNTH_RATE",
    "SOUND_CLASSES",
]

SPLITS = ("heard", "val", "unheard")
SPLIT_ALIASES = {"train": "heard", "test": "unheard"}
SPLIT_PROPORTIONS = (73, 11, 18)  # heard, val, unheard, out of 102 (SoundSpaces)
TARGET_RMS = 0.1
SYNTH_RATE = 44100  # Hz, the default bank's native rate
VARIANTS_PER_CLASS = 6
_BAND_LIMIT = 7500.0  # Hz: partials above this are left out so 16 kHz keeps the sound
_CACHE_ENTRIES = 1024  # resampled clips kept in memory (about 180 kB each at 44.1 kHz)


# --------------------------------------------------------------------------------------
# Synthesis building blocks. Every function takes the rng it may draw from and returns
# float64 samples at SYNTH_RATE, one second long.

_N = SYNTH_RATE
_T = np.arange(_N) / SYNTH_RATE


def _phase(freq: np.ndarray | float) -> np.ndarray:
    """Instantaneous phase (radians) of a frequency track in Hz."""
    freq = np.broadcast_to(np.asarray(freq, dtype=np.float64), (_N,))
    return 2 * np.pi * np.cumsum(freq) / SYNTH_RATE


def _harmonics(freq: np.ndarray | float, amplitudes: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Sum of harmonics ``k * freq`` (k = 1..len(amplitudes)) below the band limit."""
    freq = np.broadcast_to(np.asarray(freq, dtype=np.float64), (_N,))
    base = np.exp(1j * _phase(freq))
    # Powers of the fundamental's phasor give every harmonic's phase for one complex
    # multiply each, several times cheaper than a sine per harmonic.
    power = np.ones(_N, dtype=np.complex128)
    out = np.zeros(_N)
    for k, amp in enumerate(amplitudes, start=1):
        power *= base
        audible = k * freq < _BAND_LIMIT
        if not audible.any():
            break
        offset = np.exp(1j * rng.uniform(0, 2 * np.pi))
        out += (amp * audible) * (power.imag * offset.real + power.real * offset.imag)
    return out


def _envelope(onsets: np.ndarray, durations: np.ndarray, attack: float, release: float) -> np.ndarray:
    """Gate of bursts (seconds) with linear attack and release ramps, 0..1."""
    env = np.zeros(_N)
    for start, length in zip(onsets, durations):
        ramp_in = np.clip((_T - start) / attack, 0, 1)
        ramp_out = np.clip((start + length - _T) / release, 0, 1)
        env = np.maximum(env, np.minimum(ramp_in, ramp_out))
    return env


def _decay(onsets: np.ndarray, tau: float) -> np.ndarray:
    """Sum of exponential decays (time constant ``tau`` seconds) started at ``onsets``."""
    impulses = np.zeros(_N)
    np.add.at(impulses, np.clip(np.round(np.asarray(onsets) * SYNTH_RATE).astype(int), 0, _N - 1), 1.0)
    # A one-pole filter rings down as exp(-t / tau) after each impulse.
    return scipy.signal.lfilter([1.0], [1.0, -math.exp(-1.0 / (tau * SYNTH_RATE))], impulses)


def _bandpass(x: np.ndarray, low: float, high: float, order: int = 2) -> np.ndarray:
    sos = scipy.signal.butter(order, [low, min(high, 0.45 * SYNTH_RATE)], "bandpass", fs=SYNTH_RATE, output="sos")
    return scipy.signal.sosfilt(sos, x)


def _lowpass(x: np.ndarray, cutoff: float, order: int = 2) -> np.ndarray:
    sos = scipy.signal.butter(order, cutoff, "lowpass", fs=SYNTH_RATE, output="sos")
    return scipy.signal.sosfilt(sos, x)


def _formants(x: np.ndarray, freqs: list[float], q: float = 6.0) -> np.ndarray:
    """Parallel resonators at ``freqs`` Hz, higher formants a little weaker."""
    out = np.zeros_like(x)
    for i, f in enumerate(freqs):
        b, a = scipy.signal.iirpeak(f, q, fs=SYNTH_RATE)
        out += scipy.signal.lfilter(b, a, x) / (1 + i)
    return out


def _pulse_train(freq: np.ndarray) -> np.ndarray:
    """One unit impulse per period of a frequency track (a glottal-like source)."""
    cycles = np.cumsum(freq) / SYNTH_RATE
    return np.diff(np.floor(cycles), prepend=0.0)


def _random_walk(rng: np.random.Generator, points: int, spread: float) -> np.ndarray:
    """Smooth random contour around 1.0 (relative), interpolated over the second."""
    knots = 1.0 + spread * rng.uniform(-1, 1, points)
    return np.interp(_T, np.linspace(0, 1, points), knots)


# --------------------------------------------------------------------------------------
# The 17 classes.


def _phone_ring(rng: np.random.Generator) -> np.ndarray:
    f1 = rng.uniform(350, 1100)
    f2 = f1 * rng.uniform(1.12, 1.5)
    warble = 0.5 + 0.5 * np.sign(np.sin(_phase(rng.uniform(14, 26))))
    tone = np.tanh(2.5 * (np.sin(_phase(f1)) + np.sin(_phase(f2))))  # soft clip: harmonics
    tone = _lowpass(tone, _BAND_LIMIT, order=4)
    on, off = rng.uniform(0.25, 0.45), rng.uniform(0.1, 0.25)
    onsets = np.arange(rng.uniform(0, 0.1), 1.0, on + off)
    return tone * (0.3 + 0.7 * warble) * _envelope(onsets, np.full(len(onsets), on), 0.005, 0.01)


def _alarm(rng: np.random.Generator) -> np.ndarray:
    centre, depth = rng.uniform(600, 1300), rng.uniform(150, 500)
    rate = rng.uniform(0.8, 5.0)
    sweep = np.sin(_phase(rate)) if rng.random() < 0.5 else 2 * np.abs(2 * ((_T * rate) % 1) - 1) - 1
    odd = np.zeros(15)
    odd[::2] = 1.0 / np.arange(1, 16, 2)  # square-like: odd harmonics only
    return _harmonics(centre + depth * sweep, odd, rng)


def _beep(rng: np.random.Generator) -> np.ndarray:
    pitches = rng.uniform(800, 3200, size=2 if rng.random() < 0.5 else 1)
    length, period = rng.uniform(0.05, 0.18), rng.uniform(0.2, 0.45)
    onsets = np.arange(rng.uniform(0, 0.08), 1.0, period)
    out = np.zeros(_N)
    for i, start in enumerate(onsets):
        gate = _envelope(np.array([start]), np.array([length]), 0.003, 0.003)
        out += gate * np.sin(_phase(pitches[i % len(pitches)]))
    return out


_VOWELS = [  # (F1, F2, F3) Hz of a few vowels
    (730, 1090, 2440), (270, 2290, 3010), (300, 870, 2240), (530, 1840, 2480),
    (660, 1720, 2410), (570, 840, 2410), (440, 1020, 2240), (390, 1990, 2550),
]


def _speech(rng: np.random.Generator) -> np.ndarray:
    f0 = rng.uniform(90, 230) * _random_walk(rng, 6, 0.15)
    source = _lowpass(_pulse_train(f0), 4000.0)
    syllable = rng.uniform(0.14, 0.26)
    starts = np.arange(0.0, 1.0, syllable)
    out = np.zeros(_N)
    for start in starts:
        vowel = _VOWELS[rng.integers(len(_VOWELS))]
        # Each syllable: a vowel with a smooth rise and fall, sometimes led by a fricative.
        window = np.clip(1 - np.abs((_T - start - syllable / 2) / (syllable / 1.6)), 0, 1) ** 1.5
        segment = slice(int(max(start - syllable, 0) * _N), int(min(start + 2 * syllable, 1) * _N))
        voiced = np.zeros(_N)
        voiced[segment] = _formants(source[segment], list(vowel))
        out += window * voiced * rng.uniform(0.5, 1.0)
        if rng.random() < 0.4:
            hiss = _envelope(np.array([start]), np.array([0.05]), 0.01, 0.03)
            out += 0.02 * hiss * _bandpass(rng.standard_normal(_N), 3000, 7000)
    return out


def _piano(rng: np.random.Generator) -> np.ndarray:
    out = np.zeros(_N)
    notes = rng.integers(40, 80, size=rng.integers(1, 3))
    starts = np.sort(rng.uniform(0, 0.45, size=len(notes)))
    starts[0] = 0.0
    stiffness = rng.uniform(1e-4, 6e-4)  # inharmonicity: partials stretch sharp
    for note, start in zip(notes, starts):
        f0 = 440.0 * 2 ** ((note - 69) / 12)
        after = _T >= start
        t = _T[after] - start
        for k in range(1, 30):
            fk = k * f0 * math.sqrt(1 + stiffness * k * k)
            if fk > _BAND_LIMIT:
                break
            amp = k ** -1.3 * np.exp(-t * (1.5 + 0.6 * k))
            out[after] += amp * np.sin(2 * np.pi * fk * t + rng.uniform(0, 2 * np.pi))
    return out


def _organ(rng: np.random.Generator) -> np.ndarray:
    root = rng.integers(45, 70)
    chord = root + np.array([0, rng.choice([3, 4]), 7])[: rng.integers(1, 4)]
    vibrato = 1 + rng.uniform(0.002, 0.008) * np.sin(_phase(rng.uniform(4.5, 6.5)))
    tilt = rng.uniform(0.6, 1.6)  # brighter or mellower registration
    amps = np.arange(1, 25, dtype=np.float64) ** -tilt
    out = sum(_harmonics(440.0 * 2 ** ((n - 69) / 12) * vibrato, amps, rng) for n in chord)
    return out * np.clip(_T / rng.uniform(0.03, 0.15), 0, 1)


_BELL_RATIOS = np.array([0.5, 1.0, 1.183, 1.506, 2.0, 2.514, 2.662, 3.011, 4.166])


def _bell(rng: np.random.Generator) -> np.ndarray:
    f0 = rng.uniform(300, 1400)
    strikes = np.array([0.0]) if rng.random() < 0.5 else np.array([0.0, rng.uniform(0.35, 0.6)])
    out = np.zeros(_N)
    for i, ratio in enumerate(_BELL_RATIOS):
        f = f0 * ratio * rng.uniform(0.995, 1.005)
        if f > _BAND_LIMIT:
            continue
        tau = rng.uniform(0.3, 0.9) / (1 + 0.4 * i)
        out += _decay(strikes, tau) * np.sin(_phase(f)) / (1 + 0.3 * i)
    return out


def _bird(rng: np.random.Generator) -> np.ndarray:
    out = np.zeros(_N)
    start = rng.uniform(0, 0.1)
    while start < 0.95:
        length = rng.uniform(0.03, 0.12)
        f_a, f_b = rng.uniform(2000, 6000, size=2)
        t = np.clip((_T - start) / length, 0, 1)
        freq = f_a + (f_b - f_a) * t + rng.uniform(100, 600) * np.sin(2 * np.pi * rng.uniform(1, 4) * t)
        gate = _envelope(np.array([start]), np.array([length]), 0.005, 0.01)
        phase = _phase(freq)
        out += gate * (np.sin(phase) + 0.15 * (2 * freq < _BAND_LIMIT) * np.sin(2 * phase))
        start += length + rng.uniform(0.02, 0.2)
    return out


def _dog(rng: np.random.Generator) -> np.ndarray:
    out = np.zeros(_N)
    barks = np.sort(rng.uniform(0, 0.8, size=rng.integers(2, 5)))
    pitch = rng.uniform(250, 600)
    formant = [rng.uniform(450, 800), rng.uniform(1200, 1900), rng.uniform(2400, 3200)]
    for start in barks:
        length = rng.uniform(0.08, 0.18)
        t = np.clip((_T - start) / length, 0, 1)
        gate = _envelope(np.array([start]), np.array([length]), 0.004, 0.05)
        voice = _pulse_train(pitch * (1.1 - 0.35 * t)) + 0.15 * rng.standard_normal(_N)
        out += gate * _formants(voice, formant, q=4.0)
    return out


def _cat(rng: np.random.Generator) -> np.ndarray:
    start, length = rng.uniform(0, 0.2), rng.uniform(0.45, 0.75)
    t = np.clip((_T - start) / length, 0, 1)
    peak = rng.uniform(550, 900)
    f0 = rng.uniform(350, 500) + (peak - 400) * np.sin(np.pi * t) ** 2
    source = _lowpass(_pulse_train(f0), 5000.0)
    # "mi-a-ow": the first formants open then close across the call.
    size = rng.uniform(0.85, 1.2)  # a smaller or larger cat: formants scale together
    opened = _formants(source, [900 * size, 1700 * size, 3000 * size])
    closed = _formants(source, [400 * size, 2200 * size, 3300 * size])
    openness = np.sin(np.pi * t) ** 1.5
    gate = _envelope(np.array([start]), np.array([length]), 0.03, 0.12)
    return gate * (openness * opened + (1 - openness) * closed)


def _wind(rng: np.random.Generator) -> np.ndarray:
    noise = rng.standard_normal(_N)
    gust = _random_walk(rng, 5, 0.6)
    body = _lowpass(noise, rng.uniform(300, 900), order=2) * gust
    whistle_freq = rng.uniform(500, 1500)
    whistle = _bandpass(noise, whistle_freq * 0.93, whistle_freq * 1.07, order=2)
    return body + rng.uniform(0.5, 2.0) * whistle * gust**2


def _rain(rng: np.random.Generator) -> np.ndarray:
    rate = rng.uniform(150, 700)  # drops per second
    drops = np.zeros(_N)
    positions = rng.integers(0, _N, size=rng.poisson(rate))
    np.add.at(drops, positions, rng.uniform(0.2, 1.0, size=len(positions)))
    centre = rng.uniform(1500, 4000)
    b, a = scipy.signal.iirpeak(centre, 3.0, fs=SYNTH_RATE)
    patter = scipy.signal.lfilter(b, a, drops)
    hiss = _bandpass(rng.standard_normal(_N), 400, 6000)
    return patter + rng.uniform(0.02, 0.08) * hiss


def _knock(rng: np.random.Generator) -> np.ndarray:
    count = rng.integers(2, 6)
    spacing = rng.uniform(0.1, 0.22)
    onsets = rng.uniform(0, 0.1) + spacing * np.arange(count) + rng.uniform(0, 0.02, count)
    modes = rng.uniform(120, 1500, size=rng.integers(3, 6))
    taus = rng.uniform(0.008, 0.05, size=len(modes))
    out = np.zeros(_N)
    for f, tau in zip(modes, taus):
        out += _decay(onsets, tau) * np.sin(_phase(f))
    click = _decay(onsets, 0.002) * _bandpass(rng.standard_normal(_N), 1000, 6000)
    return out + 0.3 * click


def _chirp(rng: np.random.Generator) -> np.ndarray:
    repeats = rng.integers(1, 5)
    low, high = rng.uniform(150, 500), rng.uniform(2000, 6500)
    up = rng.random() < 0.6
    position = (_T * repeats) % 1
    if rng.random() < 0.5:
        freq = low * (high / low) ** position  # logarithmic sweep
    else:
        freq = low + (high - low) * position  # linear sweep
    if not up:
        freq = freq[::-1]
    # Each repeat restarts the sweep; taper the seams so they do not click.
    taper = np.clip(np.minimum(position, 1 - position) / 0.01, 0, 1)
    return taper * np.sin(_phase(freq))


def _engine(rng: np.random.Generator) -> np.ndarray:
    firing = rng.uniform(18, 60) * _random_walk(rng, 4, 0.12)
    amps = np.arange(1, 60, dtype=np.float64) ** -rng.uniform(0.6, 1.1)
    hum = _harmonics(firing, amps, rng)
    pulses = 0.5 + 0.5 * np.cos(_phase(firing))
    rumble = _lowpass(rng.standard_normal(_N), rng.uniform(800, 2500)) * pulses**4
    return _lowpass(hum, rng.uniform(1500, 4000)) + rng.uniform(0.5, 2.0) * rumble


def _clock(rng: np.random.Generator) -> np.ndarray:
    period = rng.uniform(0.2, 0.5)
    onsets = np.arange(rng.uniform(0, 0.1), 1.0, period)
    tick, tock = rng.uniform(2000, 4500), rng.uniform(1200, 2800)
    out = np.zeros(_N)
    for i, start in enumerate(onsets):
        env = _decay(np.array([start]), rng.uniform(0.004, 0.012))
        out += env * np.sin(_phase(tick if i % 2 == 0 else tock))
    return out


def _buzzer(rng: np.random.Generator) -> np.ndarray:
    base = rng.choice([50.0, 60.0, 100.0, 120.0]) * rng.uniform(1, 3)
    amps = np.arange(1, 80, dtype=np.float64) ** -rng.uniform(0.4, 1.0)
    tone = _formants(_harmonics(base, amps, rng), [rng.uniform(300, 900), rng.uniform(1500, 3000)], q=3.0)
    if rng.random() < 0.5:  # intermittent buzz
        on = rng.uniform(0.15, 0.35)
        onsets = np.arange(0, 1.0, on + rng.uniform(0.08, 0.2))
        tone *= _envelope(onsets, np.full(len(onsets), on), 0.01, 0.01)
    return tone


_SYNTHS: dict[str, Callable[[np.random.Generator], np.ndarray]] = {
    "phone_ring": _phone_ring,
    "alarm": _alarm,
    "beep": _beep,
    "speech": _speech,
    "piano": _piano,
    "organ": _organ,
    "bell": _bell,
    "bird": _bird,
    "dog": _dog,
    "cat": _cat,
    "wind": _wind,
    "rain": _rain,
    "knock": _knock,
    "chirp": _chirp,
    "engine": _engine,
    "clock": _clock,
    "buzzer": _buzzer,
}
SOUND_CLASSES = tuple(_SYNTHS)


def _synthesise(name: str) -> np.ndarray:
    """Render one default sound from its name, with a seed fixed by the name."""
    cls = _class_of(name)
    rng = np.random.default_rng([0x5B3DA, zlib.crc32(name.encode())])
    x = _SYNTHS[cls](rng)
    fade = np.clip(np.minimum(_T, 1.0 - _T) / 0.003, 0, 1)  # no clicks at the clip's edges
    return x * fade


# --------------------------------------------------------------------------------------
# Loading, levels and splits.


def _class_of(name: str) -> str:
    """``phone_ring_03`` -> ``phone_ring``; a name with no trailing number is its own class."""
    stripped = re.sub(r"[ _\-.]*\d+$", "", name)
    return stripped or name


def _normalise(x: np.ndarray, what: str) -> np.ndarray:
    rms = float(np.sqrt(np.mean(np.square(x, dtype=np.float64))))
    if rms == 0.0:
        raise ValueError(f"{what} is silent (all samples are zero)")
    return x * (TARGET_RMS / rms)


def _fit_length(x: np.ndarray, length: int) -> np.ndarray:
    if len(x) >= length:
        return x[:length]
    return np.concatenate([x, np.zeros(length - len(x), dtype=x.dtype)])


def _read_wav(path: Path) -> tuple[np.ndarray, int]:
    """Mono float64 samples in [-1, 1] and the rate (Hz) of a wav file."""
    try:
        rate, data = scipy.io.wavfile.read(path)
    except Exception as error:  # scipy raises ValueError, EOFError, struct.error...
        raise ValueError(f"{path}: not a readable wav file ({error})") from error
    if data.dtype == np.uint8:
        samples = (data.astype(np.float64) - 128.0) / 128.0
    elif data.dtype == np.int16:
        samples = data.astype(np.float64) / 2**15
    elif data.dtype == np.int32:  # also 24-bit files, which scipy left-justifies in int32
        samples = data.astype(np.float64) / 2**31
    elif data.dtype in (np.float32, np.float64):
        samples = data.astype(np.float64)
    else:
        raise ValueError(f"{path}: unsupported sample type {data.dtype}")
    if samples.ndim == 2:
        samples = samples.mean(axis=1)  # stereo (or more) -> mono
    if samples.size == 0:
        raise ValueError(f"{path}: the file holds no samples")
    if not np.isfinite(samples).all():
        raise ValueError(f"{path}: the file holds NaN or infinite samples")
    if rate <= 0:
        raise ValueError(f"{path}: invalid sample rate {rate}")
    return samples, int(rate)


def _stratified_split(names: list[str], seed: int) -> dict[str, list[str]]:
    """Seeded 73/11/18-proportional split that spreads classes across the splits."""
    total = len(names)
    n_val = round(total * SPLIT_PROPORTIONS[1] / sum(SPLIT_PROPORTIONS))
    n_unheard = round(total * SPLIT_PROPORTIONS[2] / sum(SPLIT_PROPORTIONS))
    rng = np.random.default_rng(seed)
    classes: dict[str, list[str]] = {}
    for name in sorted(names):
        classes.setdefault(_class_of(name), []).append(name)
    groups = [classes[c] for c in sorted(classes)]
    groups = [[g[i] for i in rng.permutation(len(g))] for g in groups]
    order = [groups[i] for i in rng.permutation(len(groups))]
    # Deal round-robin: first one sound of every class, then a second of every class...
    dealt = [g[rank] for rank in range(max(map(len, order))) for g in order if rank < len(g)]
    return {
        "unheard": sorted(dealt[:n_unheard]),
        "val": sorted(dealt[n_unheard : n_unheard + n_val]),
        "heard": sorted(dealt[n_unheard + n_val :]),
    }


def _read_split_file(path: Path, available: set[str]) -> dict[str, list[str]]:
    try:
        spec = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"split_file {path}: cannot read JSON ({error})") from error
    if not isinstance(spec, dict) or set(spec) - set(SPLITS):
        keys = sorted(spec) if isinstance(spec, dict) else type(spec).__name__
        raise ValueError(f"split_file {path}: expected an object with keys among {SPLITS}, got {keys}")
    splits: dict[str, list[str]] = {}
    seen: dict[str, str] = {}
    for split in SPLITS:
        entries = spec.get(split, [])
        if not isinstance(entries, list) or not all(isinstance(e, str) for e in entries):
            raise ValueError(f"split_file {path}: '{split}' must be a list of names")
        names = [e[:-4] if e.lower().endswith(".wav") else e for e in entries]
        for name in names:
            if name in seen:
                raise ValueError(f"split_file {path}: {name!r} is in both '{seen[name]}' and '{split}'")
            seen[name] = split
        missing = sorted(set(names) - available)
        if missing:
            raise ValueError(f"split_file {path}: no wav file for {missing} in '{split}'")
        splits[split] = sorted(names)
    return splits


class SoundBank:
    """Named one-second mono clips in three splits; see the module docstring.

    Build one with :meth:`default` or :meth:`from_folder`. Clips are rendered (or read) at
    their native rate once, and resampled clips are cached per ``(name, sample_rate)``.
    """

    def __init__(
        self,
        native: dict[str, tuple[Callable[[], np.ndarray], int]],
        splits: dict[str, list[str]],
        description: str,
    ) -> None:
        # native: name -> (a function giving the normalised 1 s clip, its rate in Hz)
        self._native = native
        self._rendered: dict[str, np.ndarray] = {}
        self._splits = {s: list(splits.get(s, [])) for s in SPLITS}
        self._cache: OrderedDict[tuple[str, int], np.ndarray] = OrderedDict()
        self.description = description

    def __repr__(self) -> str:
        sizes = ", ".join(f"{s} {len(self._splits[s])}" for s in SPLITS)
        return f"SoundBank({self.description}: {len(self._native)} sounds; {sizes})"

    def __len__(self) -> int:
        return len(self._native)

    def __contains__(self, name: object) -> bool:
        return name in self._native

    @classmethod
    def procedural(cls) -> SoundBank:
        """A new bank of the 102 procedural sounds, each synthesised on first use."""
        names = [f"{c}_{i:02d}" for c in _SYNTHS for i in range(1, VARIANTS_PER_CLASS + 1)]
        native = {name: (lambda n=name: _normalise(_synthesise(n), n), SYNTH_RATE) for name in names}
        return cls(native, _stratified_split(names, seed=0), "procedural")

    @staticmethod
    def default() -> SoundBank:
        """The shared procedural bank: one instance per process, so its caches are reused."""
        return _default_bank()

    @classmethod
    def from_folder(
        cls,
        path: str | Path,
        split_file: str | Path | None = None,
        seed: int = 0,
        normalize: bool = True,
    ) -> SoundBank:
        """Every ``*.wav`` in ``path`` (not recursive), named by file stem.

        Mono or multichannel (averaged to mono), 8-bit unsigned, 16/24/32-bit integer or
        float files, at any rate. Clips are trimmed or zero-padded to one second and, with
        ``normalize``, scaled to RMS ``TARGET_RMS``. ``split_file``: JSON as in the module
        docstring; without it a seeded stratified 73/11/18 split is made.
        Raises ValueError naming the file for unreadable, empty or silent files.
        """
        folder = Path(path)
        if not folder.is_dir():
            raise ValueError(f"path must be a folder of wav files, got {str(folder)!r}")
        files = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".wav" and p.is_file())
        if not files:
            raise ValueError(f"no .wav files in {folder}")
        stems = [p.stem for p in files]
        if len(set(stems)) != len(stems):
            raise ValueError(f"{folder}: two wav files share a name (differing only in suffix case)")
        if split_file is not None:
            splits = _read_split_file(Path(split_file), set(stems))
            kept = set().union(*map(set, splits.values()))
            files = [p for p in files if p.stem in kept]
        else:
            splits = _stratified_split(stems, seed)

        native = {}
        for file in files:
            samples, rate = _read_wav(file)
            clip = _fit_length(samples, rate)  # one second at the file's own rate
            if normalize:
                clip = _normalise(clip, str(file))
            elif not clip.any():
                raise ValueError(f"{file} is silent (all samples are zero)")
            clip = clip.astype(np.float32)
            native[file.stem] = (lambda c=clip: c, rate)
        return cls(native, splits, f"folder {folder}")

    def names(self, split: str | None = None) -> list[str]:
        """Sorted names in ``split`` (``heard``, ``val``, ``unheard``, or the aliases
        ``train`` and ``test``); every name in the bank when ``split`` is None."""
        if split is None:
            return sorted(self._native)
        return list(self._splits[self._split_key(split)])

    def split_of(self, name: str) -> str:
        """Which split holds ``name`` (``heard``, ``val`` or ``unheard``)."""
        self._check_name(name)
        for split, names in self._splits.items():
            if name in names:
                return split
        raise AssertionError(f"{name} is in no split")  # every bank name is in exactly one

    def get(self, name: str, sample_rate: int) -> np.ndarray:
        """One second of ``name`` at ``sample_rate`` Hz: read-only float32 ``(sample_rate,)``."""
        self._check_name(name)
        if isinstance(sample_rate, bool) or not isinstance(sample_rate, (int, np.integer)) or sample_rate <= 0:
            raise ValueError(f"sample_rate must be a positive int (Hz), got {sample_rate!r}")
        key = (name, int(sample_rate))
        clip = self._cache.get(key)
        if clip is not None:
            self._cache.move_to_end(key)
            return clip
        native, rate = self._native_clip(name)
        if rate == sample_rate:
            clip = native.astype(np.float32)
        else:
            ratio = Fraction(int(sample_rate), rate)
            resampled = scipy.signal.resample_poly(native.astype(np.float64), ratio.numerator, ratio.denominator)
            clip = _fit_length(resampled, int(sample_rate)).astype(np.float32)
        clip.setflags(write=False)
        self._cache[key] = clip
        if len(self._cache) > _CACHE_ENTRIES:
            self._cache.popitem(last=False)
        return clip

    def _native_clip(self, name: str) -> tuple[np.ndarray, int]:
        render, rate = self._native[name]
        clip = self._rendered.get(name)
        if clip is None:
            clip = self._rendered[name] = np.asarray(render(), dtype=np.float32)
        return clip, rate

    def _split_key(self, split: str) -> str:
        key = SPLIT_ALIASES.get(split, split)
        if key not in SPLITS:
            allowed = list(SPLITS) + list(SPLIT_ALIASES)
            raise ValueError(f"split must be one of {allowed}, got {split!r}")
        return key

    def _check_name(self, name: str) -> None:
        if name not in self._native:
            known = sorted(self._native)
            # All names for a bank of ordinary size; a huge folder gets the first few.
            shown = ", ".join(known) if len(known) <= 200 else ", ".join(known[:20]) + ", ..."
            raise ValueError(f"unknown sound {name!r}; this bank has {len(known)} sounds: {shown}")


@lru_cache(maxsize=1)
def _default_bank() -> SoundBank:
    return SoundBank.procedural()
