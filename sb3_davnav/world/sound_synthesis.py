"""The procedural sounds of the default :class:`~sb3_davnav.world.sounds.SoundBank`.

17 classes (phone ring, alarm, beep, speech, piano, organ, bell, bird, dog, cat, wind, rain,
knock, chirp, engine, clock, buzzer), one generator each; :func:`synthesise` renders the
variant ``<class>_<NN>`` as one second at 44.1 kHz, mono. Every sound is drawn from its own
fixed seed, so the bank is the same, bit for bit, on every run with the same numpy. Most of
each sound's energy lies below 7.5 kHz, so the bank is still audible at 16 kHz (MP3D's rate).
"""

from __future__ import annotations

import math
import re
import zlib
from collections.abc import Callable
from types import ModuleType

import numpy as np

__all__ = ["SOUND_CLASSES", "SYNTH_RATE", "VARIANTS_PER_CLASS", "sound_class", "synthesise"]

SYNTH_RATE = 44100  # Hz, the default bank's native rate
VARIANTS_PER_CLASS = 6
_BAND_LIMIT = 7500.0  # Hz: partials above this are left out so 16 kHz keeps the sound


# --------------------------------------------------------------------------------------
# Synthesis building blocks. Every function takes the rng it may draw from and returns
# float64 samples at SYNTH_RATE, one second long.

_N = SYNTH_RATE
_T = np.arange(_N) / SYNTH_RATE


def _signal() -> ModuleType:
    """scipy.signal, imported when a sound is first made (about 0.2 s), not with the package."""
    import scipy.signal

    return scipy.signal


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
    return _signal().lfilter([1.0], [1.0, -math.exp(-1.0 / (tau * SYNTH_RATE))], impulses)


def _bandpass(x: np.ndarray, low: float, high: float, order: int = 2) -> np.ndarray:
    sos = _signal().butter(order, [low, min(high, 0.45 * SYNTH_RATE)], "bandpass", fs=SYNTH_RATE, output="sos")
    return _signal().sosfilt(sos, x)


def _lowpass(x: np.ndarray, cutoff: float, order: int = 2) -> np.ndarray:
    sos = _signal().butter(order, cutoff, "lowpass", fs=SYNTH_RATE, output="sos")
    return _signal().sosfilt(sos, x)


def _formants(x: np.ndarray, freqs: list[float], q: float = 6.0) -> np.ndarray:
    """Parallel resonators at ``freqs`` Hz, higher formants a little weaker."""
    out = np.zeros_like(x)
    for i, f in enumerate(freqs):
        b, a = _signal().iirpeak(f, q, fs=SYNTH_RATE)
        out += _signal().lfilter(b, a, x) / (1 + i)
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
    b, a = _signal().iirpeak(centre, 3.0, fs=SYNTH_RATE)
    patter = _signal().lfilter(b, a, drops)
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


def sound_class(name: str) -> str:
    """``phone_ring_03`` -> ``phone_ring``; a name with no trailing number is its own class."""
    stripped = re.sub(r"[ _\-.]*\d+$", "", name)
    return stripped or name


def synthesise(name: str) -> np.ndarray:
    """Render the default sound ``<class>_<NN>`` (one second at :data:`SYNTH_RATE`, not yet
    normalised), with a seed fixed by the name."""
    cls = sound_class(name)
    rng = np.random.default_rng([0x5B3DA, zlib.crc32(name.encode())])
    x = _SYNTHS[cls](rng)
    fade = np.clip(np.minimum(_T, 1.0 - _T) / 0.003, 0, 1)  # no clicks at the clip's edges
    return x * fade
