"""Procedural sound families: as many sound classes as a bank needs, beyond the hand-made 17.

A *family* is a seeded recipe of a sound class; its six variants are six sounds of that class.
The recipe draws, from the family's own seed:

* the **tonal part**: a fundamental (80 Hz - 2.5 kHz, log-uniform), its partials (1-24,
  harmonic, odd-only, stretched or freely inharmonic as bells are), their spectral tilt,
  vibrato and a glide per event;
* the **noise part**: band-limited noise, its centre (150 Hz - 6 kHz) and width (0.3 - 3
  octaves);
* their **mix** (from pure tone to pure noise);
* the **envelope** of each event: attack (1 - 150 ms), decay (10 ms - 1 s), sustain level, and a
  tremolo;
* the **rhythm**: one continuous sound, a periodic train of events, groups of 2-4 events, or
  events at random times.

A variant keeps its family's recipe and draws its own small changes (its pitch, by about a
semitone, the tempo within 12 %, the phase of the rhythm, the noise's samples), so the
variants of a family sound alike and families differ. Every partial stays below the hand-made
bank's band limit (7.5 kHz, so 16 kHz still holds the sound) and a limiter keeps every clip's
crest factor at most :data:`MAX_CREST`, so after the bank's normalisation (RMS 0.1) no sample
reaches 1.0.

Family classes are named ``gen_<s><NNN>`` (``gen_h007``: the 8th training family,
``gen_v001`` and ``gen_u002`` held-out ones), their sounds ``gen_h007_03`` as the bank's
``<class>_<NN>`` rule has it. The three kinds come from seed streams of their own, so the
held-out families are drawn apart from the training ones, and the same for any number of
training families.

:func:`diverse_splits` builds the splits a bank with ``sound_classes=N`` training classes has;
:class:`~sb3_davnav.world.sounds.SoundBank` (``SoundBank.default(sound_classes=N)``) and the
env kwarg ``sound_classes`` use it.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

from sb3_davnav.world.sound_splits import fold_classes
from sb3_davnav.world.sound_synthesis import (
    _BAND_LIMIT,
    _N,
    _T,
    SYNTH_RATE,
    VARIANTS_PER_CLASS,
    _bandpass,
    sound_class,
)

__all__ = [
    "FAMILY_PREFIX",
    "FAMILY_SEED",
    "HELDOUT_FAMILIES",
    "MAX_CREST",
    "MAX_FAMILIES",
    "FamilyRecipe",
    "check_family_seed",
    "check_sound_classes",
    "diverse_splits",
    "family_class",
    "family_recipe",
    "is_family_class",
    "render_family_sound",
]

FAMILY_SEED = 0  # the default seed of the families
MAX_FAMILIES = 1000  # family indices run 000-999 per kind
MAX_CREST = 9.5  # peak / RMS of every family clip at most: 0.95 at the bank's RMS of 0.1
#: Generated held-out families a diverse bank adds beside the hand-made held-out classes.
HELDOUT_FAMILIES = {"val": 2, "unheard": 3}
FAMILY_PREFIX = "gen_"
_KIND_LETTERS = {"heard": "h", "val": "v", "unheard": "u"}
_KIND_OF_LETTER = {v: k for k, v in _KIND_LETTERS.items()}
_STREAM = 0x50FA3  # the families' seed stream, apart from the hand-made sounds' 0x5B3DA
RHYTHMS = ("continuous", "periodic", "groups", "random")


def check_sound_classes(value: object, name: str = "sound_classes") -> int | None:
    """None (the hand-made bank as it is) or a number of training classes, 1 to
    ``MAX_FAMILIES``; anything else is an :class:`~sb3_davnav.common.errors.InputError`
    naming ``name`` (a string of digits is read as one, as a command line gives it)."""
    from sb3_davnav.common.validation import check_int

    if value is None:
        return None
    if isinstance(value, str) and value.strip().isascii() and value.strip().isdigit():
        value = int(value.strip())
    return check_int(f"{name} (training sound classes; None: the hand-made bank)", value, 1, MAX_FAMILIES)


def check_family_seed(value: object, name: str = "sound_family_seed") -> int:
    """The families' seed: an integer 0 to 2**32 - 1."""
    from sb3_davnav.common.validation import check_int

    return check_int(name, value, 0, 2**32 - 1)


def family_class(split: str, index: int) -> str:
    """The class name of family ``index`` of ``split`` (``heard``, ``val``, ``unheard``)."""
    if split not in _KIND_LETTERS:
        raise ValueError(f"split must be one of {list(_KIND_LETTERS)}, got {split!r}")
    if not 0 <= index < MAX_FAMILIES:
        raise ValueError(f"family index must be in [0, {MAX_FAMILIES - 1}], got {index!r}")
    return f"{FAMILY_PREFIX}{_KIND_LETTERS[split]}{index:03d}"


def is_family_class(cls: str) -> bool:
    """Whether ``cls`` names a generated family (``gen_h007``)."""
    rest = cls[len(FAMILY_PREFIX):]
    return cls.startswith(FAMILY_PREFIX) and len(rest) == 4 and rest[0] in _KIND_OF_LETTER and rest[1:].isdigit()


@dataclass(frozen=True)
class FamilyRecipe:
    """What one family's sounds share (see the module docstring)."""

    f0: float  # Hz
    ratios: tuple[float, ...]  # partial frequencies / f0
    tilt: float  # partial k's amplitude is (k-th ratio) ** -tilt
    vibrato_rate: float  # Hz
    vibrato_depth: float  # relative
    glide: float  # octaves over each event
    noise_centre: float  # Hz
    noise_octaves: float
    tonal: float  # the tonal part's share of the mix, 0..1
    attack: float  # s
    decay: float  # s, time constant
    sustain: float  # level the decay settles at, 0..1
    tremolo_rate: float  # Hz
    tremolo_depth: float  # 0..1
    rhythm: str  # one of RHYTHMS
    period: float  # s between events (or groups)
    duration: float  # s of each event
    group: int  # events per group
    gap: float  # s between the events of a group


def _family_rng(split: str, index: int, seed: int, variant: int | None = None) -> np.random.Generator:
    kind = zlib.crc32(_KIND_LETTERS[split].encode())
    key = [_STREAM, seed, kind, index] + ([] if variant is None else [variant])
    return np.random.default_rng(key)


def family_recipe(cls: str, seed: int = FAMILY_SEED) -> FamilyRecipe:
    """The recipe of the family class ``cls`` (``gen_h007``) under ``seed``."""
    if not is_family_class(cls):
        raise ValueError(f"{cls!r} is not a generated family class (gen_h007, gen_v001, gen_u002...)")
    rng = _family_rng(_KIND_OF_LETTER[cls[len(FAMILY_PREFIX)]], int(cls[-3:]), seed)
    f0 = float(math.exp(rng.uniform(math.log(80.0), math.log(2500.0))))
    count = int(rng.integers(1, 25))
    structure = rng.choice(["harmonic", "odd", "stretched", "inharmonic"], p=[0.4, 0.15, 0.2, 0.25])
    k = np.arange(1, count + 1, dtype=np.float64)
    if structure == "odd":
        ratios = 2 * k - 1
    elif structure == "stretched":
        ratios = k ** (1 + rng.uniform(0.02, 0.12))
    elif structure == "inharmonic":
        ratios = np.sort(np.concatenate([[1.0], rng.uniform(1.1, 9.0, count - 1)]))
    else:
        ratios = k
    rhythm = str(rng.choice(RHYTHMS, p=[0.25, 0.3, 0.2, 0.25]))
    period = float(math.exp(rng.uniform(math.log(0.07), math.log(0.5))))
    # An event fills a share of its period (a continuous sound: the whole second).
    duration = 1.0 if rhythm == "continuous" else max(0.02, float(period * rng.uniform(0.15, 0.9)))
    group = int(rng.integers(2, 5))
    gap = float(rng.uniform(0.03, 0.09))
    if rhythm == "groups":
        duration = max(0.02, min(duration, gap * 0.8))
        period = max(period, group * gap + 0.1)
    tonal = float(rng.beta(0.6, 0.6))
    vibrato = rng.random() < 0.4
    tremolo = rng.random() < 0.3
    return FamilyRecipe(
        f0=f0,
        ratios=tuple(float(r) for r in ratios),
        tilt=float(rng.uniform(0.3, 2.5)),
        vibrato_rate=float(rng.uniform(3.0, 9.0)) if vibrato else 0.0,
        vibrato_depth=float(rng.uniform(0.003, 0.03)) if vibrato else 0.0,
        glide=float(rng.uniform(-1.5, 1.5)) if rng.random() < 0.4 else 0.0,
        noise_centre=float(math.exp(rng.uniform(math.log(150.0), math.log(6000.0)))),
        noise_octaves=float(rng.uniform(0.3, 3.0)),
        tonal=tonal,
        attack=float(math.exp(rng.uniform(math.log(0.001), math.log(0.15)))),
        decay=float(math.exp(rng.uniform(math.log(0.01), math.log(1.0)))),
        sustain=float(rng.uniform(0.0, 1.0)) if rng.random() < 0.5 else 0.0,
        tremolo_rate=float(rng.uniform(2.0, 30.0)) if tremolo else 0.0,
        tremolo_depth=float(rng.uniform(0.3, 1.0)) if tremolo else 0.0,
        rhythm=rhythm,
        period=period,
        duration=duration,
        group=group,
        gap=gap,
    )


def _onsets(recipe: FamilyRecipe, rng: np.random.Generator, tempo: float) -> np.ndarray:
    """The variant's event onsets in seconds: at least one, the first within 0.3 s."""
    period = recipe.period * tempo
    if recipe.rhythm == "continuous":
        return np.array([rng.uniform(0.0, 0.05)])
    if recipe.rhythm == "periodic":
        return np.arange(rng.uniform(0.0, min(period, 0.3)), 1.0, period)
    if recipe.rhythm == "groups":
        starts = np.arange(rng.uniform(0.0, min(period, 0.3)), 1.0, period)
        return np.sort(np.concatenate([starts + i * recipe.gap * tempo for i in range(recipe.group)]))
    count = max(3, int(rng.poisson(1.0 / period)))  # with events of 20 ms or more: 6 % of the second
    onsets = np.sort(rng.uniform(0.0, 0.95, count))
    onsets[0] = min(onsets[0], rng.uniform(0.0, 0.3))
    return onsets


def _event_envelope(
    recipe: FamilyRecipe, onsets: np.ndarray, decay: float, tempo: float
) -> tuple[np.ndarray, np.ndarray]:
    """The envelope (0..1) of the events, and each sample's time since its event's onset."""
    duration = recipe.duration * (1.0 if recipe.rhythm == "continuous" else tempo)
    env = np.zeros(_N)
    since = np.full(_N, -1.0)
    for start in onsets:
        # The event's samples only: its release ends it at its duration.
        first = max(0, int(math.ceil(start * SYNTH_RATE)))
        last = min(_N, int(math.ceil((start + duration) * SYNTH_RATE)))
        if last <= first:
            continue
        t = _T[first:last] - start
        shape = np.clip(t / recipe.attack, 0, 1) * (recipe.sustain + (1 - recipe.sustain) * np.exp(-t / decay))
        shape *= np.clip((duration - t) / 0.01, 0, 1)  # 10 ms release at the event's end
        np.maximum(env[first:last], shape, out=env[first:last])
        since[first:last] = t
    if recipe.tremolo_depth > 0:
        env = env * (1 - recipe.tremolo_depth * 0.5 * (1 + np.cos(2 * np.pi * recipe.tremolo_rate * _T)))
    return env, np.maximum(since, 0.0) / max(duration, 1e-3)


def _tonal(recipe: FamilyRecipe, rng: np.random.Generator, f0: float, progress: np.ndarray) -> np.ndarray:
    freq = f0 * 2.0 ** (recipe.glide * progress)
    if recipe.vibrato_depth > 0:
        freq = freq * (1 + recipe.vibrato_depth * np.sin(2 * np.pi * recipe.vibrato_rate * _T + rng.uniform(0, 6.3)))
    phase = 2 * np.pi * np.cumsum(freq) / SYNTH_RATE
    out = np.zeros(_N)
    for ratio in recipe.ratios:
        audible = ratio * freq < _BAND_LIMIT
        if not audible.any():
            continue
        out += audible * ratio ** -recipe.tilt * np.sin(ratio * phase + rng.uniform(0, 2 * np.pi))
    return out


def _noise(recipe: FamilyRecipe, rng: np.random.Generator, shift: float) -> np.ndarray:
    centre = recipe.noise_centre * shift
    low = max(40.0, centre * 2 ** (-recipe.noise_octaves / 2))
    high = min(_BAND_LIMIT, centre * 2 ** (recipe.noise_octaves / 2))
    if high <= low * 1.05:
        low = high / 1.5
    return _bandpass(rng.standard_normal(_N), low, high, order=2)


def _unit(x: np.ndarray) -> np.ndarray:
    rms = float(np.sqrt(np.mean(np.square(x))))
    return x / rms if rms > 1e-12 else np.zeros_like(x)


def _crest(x: np.ndarray) -> float:
    return float(np.max(np.abs(x))) / float(np.sqrt(np.mean(np.square(x))))


def _limit(x: np.ndarray) -> np.ndarray:
    """A soft limiter: ``x``, or ``c * tanh(x / c)`` with the largest ``c`` (found by
    bisection) whose crest factor (peak / RMS) is at most :data:`MAX_CREST`. Every clip's
    events fill at least 2 % of its second (see :func:`_onsets`), so a ``c`` that does exists."""
    if _crest(x) <= MAX_CREST * 0.999:
        return x
    peak = float(np.max(np.abs(x)))
    low, high = peak * 1e-6, peak
    for _ in range(40):  # the crest grows with c: keep the largest c under the bound
        c = math.sqrt(low * high)
        if _crest(c * np.tanh(x / c)) <= MAX_CREST * 0.999:
            low = c
        else:
            high = c
    return low * np.tanh(x / low)


def render_family_sound(name: str, seed: int = FAMILY_SEED) -> np.ndarray:
    """One second of the family sound ``name`` (``gen_h007_03``) at :data:`SYNTH_RATE`, not
    yet normalised, drawn from ``seed`` (the family's) and the variant's number."""
    cls = sound_class(name)
    variant_text = name[len(cls):].lstrip(" _-.")
    if not is_family_class(cls) or not variant_text.isdigit():
        raise ValueError(f"{name!r} is not a generated family sound (gen_h007_03, ...)")
    recipe = family_recipe(cls, seed)
    rng = _family_rng(_KIND_OF_LETTER[cls[len(FAMILY_PREFIX)]], int(cls[-3:]), seed, int(variant_text))
    shift = float(math.exp(rng.normal(0.0, 0.07)))  # about a semitone (sd)
    tempo = float(rng.uniform(0.88, 1.12))
    onsets = _onsets(recipe, rng, tempo)
    env, progress = _event_envelope(recipe, onsets, recipe.decay * float(rng.uniform(0.85, 1.15)), tempo)
    tone = _unit(_tonal(recipe, rng, recipe.f0 * shift, progress))
    noise = _unit(_noise(recipe, rng, shift))
    if not tone.any():  # every partial above the band limit: the noise alone
        mix = noise
    else:
        mix = math.sqrt(recipe.tonal) * tone + math.sqrt(1 - recipe.tonal) * noise
    x = mix * env
    if not np.abs(x).max() > 0:  # a defensive floor: never a silent clip
        x = noise * 0.5
    fade = np.clip(np.minimum(_T, 1.0 - _T) / 0.003, 0, 1)  # no clicks at the clip's edges
    return _limit(x * fade)


def diverse_splits(
    hand_names: list[str], fold: int | str, sound_classes: int, seed: int = FAMILY_SEED
) -> dict[str, list[str]]:
    """The sounds of each split of a bank of ``sound_classes`` training classes.

    The hand-made classes are split by ``fold`` as ever; ``heard`` then holds
    ``sound_classes`` classes: when that is no more than the fold's hand-made heard classes,
    that many of them in a seeded order (a subset), else all of them and as many training
    families as are missing. ``val`` and ``unheard`` hold the fold's hand-made classes and
    :data:`HELDOUT_FAMILIES` generated families each, whatever ``sound_classes`` is: the
    held-out classes a curve over the number of training classes is measured on stay the same.
    """
    classes: dict[str, list[str]] = {}
    for name in sorted(hand_names):
        classes.setdefault(sound_class(name), []).append(name)
    parts = fold_classes(list(classes), fold)
    hand_heard = [parts["heard"][i] for i in np.random.default_rng([_STREAM, seed]).permutation(len(parts["heard"]))]
    heard = hand_heard[:sound_classes]
    heard += [family_class("heard", i) for i in range(max(0, sound_classes - len(hand_heard)))]
    chosen = {
        "heard": heard,
        "val": parts["val"] + [family_class("val", i) for i in range(HELDOUT_FAMILIES["val"])],
        "unheard": parts["unheard"] + [family_class("unheard", i) for i in range(HELDOUT_FAMILIES["unheard"])],
    }

    def sounds(cls: str) -> list[str]:
        if is_family_class(cls):
            return [f"{cls}_{i:02d}" for i in range(1, VARIANTS_PER_CLASS + 1)]
        return classes[cls]

    return {split: sorted(n for c in cs for n in sounds(c)) for split, cs in chosen.items()}
