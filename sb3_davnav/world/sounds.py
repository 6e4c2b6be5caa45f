"""SoundBank: the one-second source sounds, with heard / val / unheard splits.

The default bank is 102 procedurally synthesised sounds (17 classes x 6 variants, 44.1 kHz,
mono), named ``<class>_<NN>`` such as ``phone_ring_03``.
The synthesis (one generator per class) is in :mod:`sb3_davnav.world.sound_synthesis`. A
bank can also be read from any folder of ``.wav`` files (SoundSpaces' ``sounds/1s_all``,
for example) with :meth:`SoundBank.from_folder`.

How the bank is split into heard / val / unheard sounds (by class, by variant, by sound-class
fold, or from a split file) is :mod:`sb3_davnav.world.sound_splits`'s; its names are importable
from here too.

Levels: every clip is trimmed or zero-padded to one second at its own rate, then scaled to
an RMS of ``TARGET_RMS`` (0.1, i.e. -20 dBFS) so loudness is comparable across sounds
(``from_folder(..., normalize=False)`` keeps a folder's own levels). Impulsive sounds may then
peak above 1.0: the audio pipeline is floating point throughout, so nothing clips.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from fractions import Fraction
from functools import lru_cache, partial
from pathlib import Path

import numpy as np
import scipy.io.wavfile

from sb3_davnav.common.caching import LRUCache
from sb3_davnav.world.sound_families import (
    FAMILY_SEED,
    check_family_seed,
    check_sound_classes,
    diverse_splits,
    is_family_class,
    render_family_sound,
)
from sb3_davnav.world.sound_splits import (
    CLASSIC_FOLD,
    FOLD_SEED,
    NAMED_SPLIT_FILES,
    SOUND_FOLDS,
    SPLIT_PROPORTIONS,
    SPLIT_RULES,
    SPLITS,
    check_fold,
    fold_classes,
    fold_name,
    read_split_file,
    split_file_path,
    split_sounds,
)
from sb3_davnav.world.sound_synthesis import SOUND_CLASSES, SYNTH_RATE, VARIANTS_PER_CLASS, sound_class, synthesise

__all__ = [
    "CLASSIC_FOLD",
    "FOLD_SEED",
    "NAMED_SPLIT_FILES",
    "PITCH_FACTORS",
    "SOUND_CLASSES",
    "SOUND_FOLDS",
    "SPLITS",
    "SPLIT_PROPORTIONS",
    "SPLIT_RULES",
    "SYNTH_RATE",
    "TARGET_RMS",
    "SoundBank",
    "check_fold",
    "fold_classes",
    "fold_name",
    "split_file_path",
]

TARGET_RMS = 0.1
PITCH_FACTORS = (0.25, 4.0)  # the bounds of SoundBank.pitched's factor
_CACHE_ENTRIES = 1024  # resampled clips kept in memory (about 180 kB each at 44.1 kHz)
#: A bank's clips: name -> (a function giving the normalised one-second clip, its rate in Hz).
NativeClips = dict[str, tuple[Callable[[], np.ndarray], int]]


# --------------------------------------------------------------------------------------
# Loading and levels.


def _normalise(x: np.ndarray, what: str) -> np.ndarray:
    rms = float(np.sqrt(np.mean(np.square(x, dtype=np.float64))))
    if rms == 0.0:
        raise ValueError(f"{what} is silent (all samples are zero)")
    return x * (TARGET_RMS / rms)


def _fit_length(x: np.ndarray, length: int) -> np.ndarray:
    if len(x) >= length:
        return x[:length]
    return np.concatenate([x, np.zeros(length - len(x), dtype=x.dtype)])


# The most bytes of a wav file read whole: larger files are memory-mapped, and only the
# seconds a clip needs are read (a one-hour file for a one-second clip).
MAX_WAV_READ_BYTES = 64 * 1024**2


def _read_wav(path: Path, seconds: float | None = None) -> tuple[np.ndarray, int]:
    """Mono float64 samples in [-1, 1] and the rate (Hz) of a wav file; with ``seconds``,
    only its first ``seconds`` (the file memory-mapped: the rest is never read)."""
    try:
        rate, data = scipy.io.wavfile.read(path, mmap=True)
    except ValueError:  # formats scipy cannot map (24-bit samples...): read whole, if small
        try:
            size = Path(path).stat().st_size
        except OSError as error:
            raise ValueError(f"{path}: not a readable wav file ({error})") from error
        if size > MAX_WAV_READ_BYTES:
            raise ValueError(
                f"{path}: {size:,} bytes in a sample format that cannot be memory-mapped (at most "
                f"{MAX_WAV_READ_BYTES:,} bytes are read whole); convert it to 16-bit or float wav"
            ) from None
        try:
            rate, data = scipy.io.wavfile.read(path)
        except Exception as error:  # scipy raises ValueError, EOFError, struct.error...
            raise ValueError(f"{path}: not a readable wav file ({error})") from error
    except Exception as error:  # scipy raises EOFError, struct.error...
        raise ValueError(f"{path}: not a readable wav file ({error})") from error
    if seconds is not None and rate > 0:
        data = data[: max(1, int(round(rate * seconds)))]
    data = np.array(data)  # off the map: the file may be closed or replaced later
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


def _procedural_clip(name: str) -> np.ndarray:
    return _normalise(synthesise(name), name)


def _family_clip(name: str, seed: int) -> np.ndarray:
    return _normalise(render_family_sound(name, seed), name)


def _stored_clip(clip: np.ndarray) -> np.ndarray:
    return clip


class SoundBank:
    """Named one-second mono clips in three splits; see the module docstring.

    Build one with :meth:`default` or :meth:`from_folder` (:meth:`from_path` caches a
    folder's bank per process). Clips are rendered (or read) at their native rate once, and
    resampled clips are cached per ``(name, sample_rate)``. A bank pickles (for
    ``SubprocVecEnv`` workers and ``evaluate(workers=N)``): a folder's clips travel with
    it, its caches do not, and the default bank unpickles as the receiving process's own.
    """

    def __init__(
        self,
        native: NativeClips,
        splits: dict[str, list[str]],
        description: str,
    ) -> None:
        # native: name -> (a function giving the normalised 1 s clip, its rate in Hz)
        self._native = native
        self._rendered: dict[str, np.ndarray] = {}
        self._splits = {s: list(splits.get(s, [])) for s in SPLITS}
        self._cache = LRUCache(_CACHE_ENTRIES, group="clips")  # (name, rate) -> clip
        self.description = description
        self.fold: int | str = CLASSIC_FOLD  # the sound-class fold of the splits (see the module docstring)
        self._default_rule: str | None = None  # set on the shared default banks
        # Training classes of a diverse bank (None: the hand-made bank), and its families' seed.
        self.sound_classes: int | None = None
        self.family_seed: int = FAMILY_SEED

    def __reduce__(self) -> tuple:
        if self._default_rule is not None:  # the receiving process's own shared bank
            if self.sound_classes is not None:
                return (_default_bank, (self._default_rule, self.fold, self.sound_classes, self.family_seed))
            return (_default_bank, (self._default_rule, self.fold))
        return (_rebuild_bank, (self._native, self._splits, self.description, self.fold))

    def __repr__(self) -> str:
        sizes = ", ".join(f"{s} {len(self._splits[s])}" for s in SPLITS)
        return f"SoundBank({self.description}: {len(self._native)} sounds; {sizes})"

    def __len__(self) -> int:
        return len(self._native)

    def __contains__(self, name: object) -> bool:
        return name in self._native

    @classmethod
    def procedural(
        cls,
        split_rule: str = "classes",
        fold: int | str | None = None,
        sound_classes: int | None = None,
        family_seed: int = FAMILY_SEED,
    ) -> SoundBank:
        """A new bank of the 102 procedural sounds, each synthesised on first use, split by
        ``split_rule`` (``"classes"``: 12 / 2 / 3 whole classes; ``"variants"``: 73 / 11 / 18
        sounds, every class in every split) with seed 0, or by the sound-class ``fold``
        (0-4; None or ``"classic"``: the split of seed 0).

        ``sound_classes=N`` makes a *diverse* bank of ``N`` training classes
        (:func:`~sb3_davnav.world.sound_families.diverse_splits`): the fold's hand-made heard
        classes (a seeded subset of them when ``N`` is smaller) and generated families of
        ``family_seed`` (:mod:`~sb3_davnav.world.sound_families`) for the rest; val and unheard
        hold the fold's hand-made classes and a few generated families each, the same for
        every ``N``. None (the default) is the hand-made bank as it is."""
        fold = check_fold(fold)
        names = [f"{c}_{i:02d}" for c in SOUND_CLASSES for i in range(1, VARIANTS_PER_CLASS + 1)]
        if sound_classes is not None:
            return cls._diverse(names, split_rule, fold, sound_classes, family_seed)
        native: NativeClips = {name: (partial(_procedural_clip, name), SYNTH_RATE) for name in names}
        description = "procedural" if split_rule == "classes" else f"procedural, split by {split_rule}"
        if fold != CLASSIC_FOLD:
            description += f", {fold_name(fold)}"
        bank = cls(native, split_sounds(names, 0, split_rule, fold), description)
        bank.fold = fold
        return bank

    @classmethod
    def _diverse(cls, names: list[str], split_rule: str, fold: int | str, sound_classes: object,
                 family_seed: object) -> SoundBank:
        """:meth:`procedural`'s bank of ``sound_classes`` training classes."""
        count = check_sound_classes(sound_classes)
        seed = check_family_seed(family_seed)
        if split_rule != "classes":
            from sb3_davnav.common.errors import InputError

            raise InputError(f"sound_classes={count} splits by classes: split_rule must be 'classes', "
                             f"got {split_rule!r}")
        assert count is not None
        splits = diverse_splits(names, fold, count, seed)
        native: NativeClips = {}
        for name in sorted(n for part in splits.values() for n in part):
            clip = partial(_family_clip, name, seed) if is_family_class(sound_class(name)) \
                else partial(_procedural_clip, name)
            native[name] = (clip, SYNTH_RATE)
        description = f"procedural, {count} training classes (families of seed {seed})"
        if fold != CLASSIC_FOLD:
            description += f", {fold_name(fold)}"
        bank = cls(native, splits, description)
        bank.fold, bank.sound_classes, bank.family_seed = fold, count, seed
        return bank

    @staticmethod
    def default(
        split_rule: str = "classes",
        fold: int | str | None = None,
        sound_classes: int | None = None,
        family_seed: int = FAMILY_SEED,
    ) -> SoundBank:
        """The shared procedural bank: one instance per process (and split rule, fold,
        training classes and family seed), so its caches are reused. ``sound_classes`` and
        ``family_seed``: as :meth:`procedural` has them."""
        if split_rule not in SPLIT_RULES:
            raise ValueError(f"split_rule must be one of {list(SPLIT_RULES)}, got {split_rule!r}")
        count = check_sound_classes(sound_classes)
        if count is None:
            return _default_bank(split_rule, check_fold(fold))
        return _default_bank(split_rule, check_fold(fold), count, check_family_seed(family_seed))

    @classmethod
    def from_folder(
        cls,
        path: str | Path,
        split_file: str | Path | None = None,
        seed: int = 0,
        normalize: bool = True,
        split_rule: str = "classes",
        fold: int | str | None = None,
    ) -> SoundBank:
        """Every ``*.wav`` in ``path`` (not recursive), named by file stem.

        Mono or multichannel (averaged to mono), 8-bit unsigned, 16/24/32-bit integer or
        float files, at any rate. Clips are trimmed or zero-padded to one second and, with
        ``normalize``, scaled to RMS ``TARGET_RMS``. ``split_file``: JSON as in the module
        docstring; without it a seeded split by ``split_rule`` is made: ``"classes"`` (whole
        classes under the ``<class>_<NN>`` rule, so plain names are split by file) or
        ``"variants"`` (every class in every split); ``fold`` (0-4) splits by sound-class fold
        instead (not with a split file).
        Raises ValueError naming the file for unreadable, empty or silent files.
        """
        fold = check_fold(fold)
        if split_rule not in SPLIT_RULES:
            raise ValueError(f"split_rule must be one of {list(SPLIT_RULES)}, got {split_rule!r}")
        folder = Path(path)
        if not folder.is_dir():
            raise ValueError(f"path must be a folder of wav files, got {str(folder)!r}")
        files = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".wav" and p.is_file())
        if not files:
            raise ValueError(f"no .wav files in {folder}")
        stems = [p.stem for p in files]
        if len(set(stems)) != len(stems):
            raise ValueError(f"{folder}: two wav files share a name (differing only in suffix case)")
        if split_file is not None and fold != CLASSIC_FOLD:
            raise ValueError(f"sound_fold={fold!r} splits by class folds: it cannot be combined with a split file")
        if split_file is not None:
            splits = read_split_file(split_file_path(split_file), set(stems))
            kept = set().union(*map(set, splits.values()))
            files = [p for p in files if p.stem in kept]
        else:
            splits = split_sounds(stems, seed, split_rule, fold)

        native: NativeClips = {}
        for file in files:
            samples, rate = _read_wav(file, seconds=1.0)
            clip = _fit_length(samples, rate)  # one second at the file's own rate
            if normalize:
                clip = _normalise(clip, str(file))
            elif not clip.any():
                raise ValueError(f"{file} is silent (all samples are zero)")
            clip = clip.astype(np.float32)
            native[file.stem] = (partial(_stored_clip, clip), rate)
        bank = cls(native, splits, f"folder {folder}" + ("" if fold == CLASSIC_FOLD else f", {fold_name(fold)}"))
        bank.fold = fold
        return bank

    @staticmethod
    def from_path(
        path: str | os.PathLike,
        split_file: str | os.PathLike | None = None,
        split_rule: str = "classes",
        fold: int | str | None = None,
    ) -> SoundBank:
        """:meth:`from_folder`'s bank of ``path``, read once per process and folder (the
        env kwarg ``sounds=FOLDER`` uses it, so envs of one process share the clips)."""
        folder = Path(path).expanduser()
        if not folder.is_dir():
            raise ValueError(f"sounds: {str(path)!r} is not a folder of wav files (nor heard, val or unheard)")
        split = None if split_file is None else str(split_file_path(split_file).resolve())
        return _folder_bank(str(folder.resolve()), split, split_rule, check_fold(fold))

    def names(self, split: str | None = None) -> list[str]:
        """Sorted names in ``split`` (``heard``, ``val``, ``unheard``); every name in the bank
        when ``split`` is None."""
        if split is None:
            return sorted(self._native)
        return list(self._splits[self._split_key(split)])

    def classes(self, split: str | None = None) -> list[str]:
        """The sorted sound classes of ``split`` (every class when None): ``bell_03``'s class is
        ``bell`` (see :func:`~sb3_davnav.world.sound_synthesis.sound_class`)."""
        return sorted({sound_class(name) for name in self.names(split)})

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
            return clip
        native, rate = self._native_clip(name)
        if rate == sample_rate:
            clip = native.astype(np.float32)
        else:
            ratio = Fraction(int(sample_rate), rate)
            import scipy.signal  # on first resampling, not with the package

            resampled = scipy.signal.resample_poly(native.astype(np.float64), ratio.numerator, ratio.denominator)
            clip = _fit_length(resampled, int(sample_rate)).astype(np.float32)
        clip.setflags(write=False)
        self._cache.put(key, clip, clip.nbytes)
        return clip

    def pitched(self, name: str, sample_rate: int, factor: float) -> np.ndarray:
        """:meth:`get`'s clip played ``factor`` times faster: every frequency scaled by
        ``factor`` (and every duration by ``1 / factor``), a second at ``sample_rate`` Hz, the
        clip looped when it got shorter; when it got longer, the loudest second of it (as a
        loop: a slowed clip whose sound all lay late in it is never silent), at the RMS of
        the clip it comes from. ``factor`` is read to two decimals (0.25 to 4.0); 1.0 is
        :meth:`get`'s clip. A training augmentation: the env's ``pitch_range`` draws one
        factor per episode."""
        if isinstance(factor, bool) or not isinstance(factor, (int, float, np.integer, np.floating)) \
                or not PITCH_FACTORS[0] <= float(factor) <= PITCH_FACTORS[1]:
            raise ValueError(f"pitch factor must be a number from {PITCH_FACTORS[0]} to {PITCH_FACTORS[1]}, "
                             f"got {factor!r}")
        ratio = Fraction(round(float(factor) * 100), 100)
        clip = self.get(name, sample_rate)
        if ratio == 1:
            return clip
        key = (name, int(sample_rate), ratio)
        out = self._cache.get(key)
        if out is not None:
            return out
        # Resampled to 1 / factor of its samples, then read at the same rate: faster and higher.
        faster = scipy.signal.resample_poly(clip.astype(np.float64), ratio.denominator, ratio.numerator)
        n = len(clip)
        if len(faster) < n:
            faster = np.tile(faster, -(-n // len(faster)))[:n]
        elif len(faster) > n:  # the second of the loop with the most energy
            looped = np.concatenate([faster, faster[:n]])
            energy = np.concatenate([[0.0], np.cumsum(np.square(looped))])
            start = int(np.argmax(energy[n: n + len(faster)] - energy[: len(faster)]))
            faster = looped[start: start + n]
        rms = float(np.sqrt(np.mean(np.square(clip, dtype=np.float64))))
        out = _normalise(faster, f"{name} at pitch x{float(ratio):.2f}") * (rms / TARGET_RMS)
        out = out.astype(np.float32)
        out.setflags(write=False)
        self._cache.put(key, out, out.nbytes)
        return out

    def _native_clip(self, name: str) -> tuple[np.ndarray, int]:
        render, rate = self._native[name]
        clip = self._rendered.get(name)
        if clip is None:
            clip = self._rendered[name] = np.asarray(render(), dtype=np.float32)
        return clip, rate

    def _split_key(self, split: str) -> str:
        if split not in SPLITS:
            hint = {"train": " ('train' is a scene split: the training sounds are 'heard')",
                    "test": " ('test' is a scene split: the test sounds are 'unheard')"}.get(split, "")
            raise ValueError(f"sound split must be one of {', '.join(SPLITS)}, got {split!r}{hint}")
        return split

    def _check_name(self, name: str) -> None:
        if name not in self._native:
            known = sorted(self._native)
            # All names for a bank of ordinary size; a huge folder gets the first few.
            shown = ", ".join(known) if len(known) <= 200 else ", ".join(known[:20]) + ", ..."
            raise ValueError(f"unknown sound {name!r}; this bank has {len(known)} sounds: {shown}")


@lru_cache(maxsize=len(SPLIT_RULES) * (SOUND_FOLDS + 1) + 16)
def _default_bank(
    split_rule: str = "classes", fold: int | str = CLASSIC_FOLD, sound_classes: int | None = None,
    family_seed: int = FAMILY_SEED,
) -> SoundBank:
    bank = SoundBank.procedural(split_rule, fold, sound_classes, family_seed)
    bank._default_rule = split_rule
    return bank


@lru_cache(maxsize=8)
def _folder_bank(folder: str, split_file: str | None, split_rule: str, fold: int | str = CLASSIC_FOLD) -> SoundBank:
    return SoundBank.from_folder(folder, split_file=split_file, split_rule=split_rule, fold=fold)


def _rebuild_bank(
    native: NativeClips, splits: dict[str, list[str]], description: str, fold: int | str = CLASSIC_FOLD
) -> SoundBank:
    bank = SoundBank(native, splits, description)
    bank.fold = fold
    return bank
