"""The sound splits: heard / val / unheard, by class, by variant, by sound-class fold, or from a
split file.

The splits take SoundSpaces' names and sizes (its 102 sounds are split 73 / 11 / 18), not
its rule: SoundSpaces holds out sound *files*, and some of its categories sit on both sides
(``fan_4``, ``fan_6`` are val sounds and ``fan``, ``fan_7`` unheard ones; ``person_7``,
``person_8`` against ``person_9`` to ``person_11``; ``birds5`` against ``birds6``). This
package's default splits hold out whole *classes*, a stricter test of generalisation: an
``unheard`` sound is a sound of a kind never heard in training.

* ``heard``: the training sounds;
* ``val``: validation sounds never heard in training;
* ``unheard``: test sounds never heard in training.

SoundSpaces' own split ships as the named split file ``"soundspaces"``
(``sb3_davnav/data/soundspaces_sounds.json``, its 11 val and 18 unheard file names as the
DAV-Nav code lists them; the other files of the folder are heard):
``SoundBank.from_folder("sounds/1s_all", split_file="soundspaces")``, or the env kwargs
``sounds="sounds/1s_all", sound_split_file="soundspaces"``.

(``train`` and ``test`` name *scene* splits; a sound split is heard, val or unheard.)

Without a split file, the default rule (``split_rule="classes"``) splits by *class*: the class
of ``phone_ring_03`` is ``phone_ring`` (the name without a trailing number; a name without one
is its own class, so a folder of plain names is split by file), and whole classes are dealt,
in a seeded order, to ``unheard``, ``val`` and ``heard`` in the proportions 18 / 11 / 73 of
the number of classes (at least one class each when there are three or more). The splits share
no class. For the default bank (17 classes, seed 0) that is 12 / 2 / 3 classes, 72 / 12 / 18
sounds:

* ``heard``: beep, buzzer, cat, chirp, clock, dog, engine, phone_ring, piano, rain, speech, wind;
* ``val``: alarm, organ;
* ``unheard``: bell, bird, knock.

Sound-class folds (``fold``, the env kwarg ``sound_fold``) deal the classes another way, so
that a verdict does not rest on one draw of unheard classes: the sorted classes in a seeded
order (:data:`FOLD_SEED`) are cut into :data:`SOUND_FOLDS` (5) near-equal groups; fold ``k``'s
``unheard`` classes are group ``k``, its ``val`` classes the first ``round(11 / 102 * classes)``
(at least one) of group ``k + 1`` (cyclically), held out from training the same way, and
``heard`` the rest. Every class is unheard in exactly one fold. For the default bank that is
3-4 unheard, 2 val and 11-12 heard classes per fold (:func:`fold_classes` gives them;
docs/guide/folds.md has the table). ``fold="classic"`` (or None) is the split above.

``split_rule="variants"`` keeps the earlier within-class rule for a different question (unseen
*variants* of heard classes): sounds are split 73 / 11 / 18 by count and dealt round-robin
across classes, ``unheard`` first, then ``val``, so every split holds as many classes as its
size allows and ``heard`` holds every class.

A split file is JSON::

    {"heard": ["dog", "phone_ring_01"], "val": ["bird_02"], "unheard": ["siren"]}

naming files by stem (``dog`` for ``dog.wav``; a ``.wav`` suffix is accepted too); every
listed name must have a file, no name may appear twice, and files it does not list are left
out of the bank. Missing keys mean empty splits. One split may be ``"*"`` instead of a list:
every file the other splits do not list (``{"val": [...], "unheard": [...], "heard": "*"}``).
A named split file (:data:`NAMED_SPLIT_FILES`: ``"soundspaces"``) is one this package ships.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from sb3_davnav.world.sound_synthesis import sound_class

__all__ = [
    "CLASSIC_FOLD",
    "FOLD_SEED",
    "NAMED_SPLIT_FILES",
    "SOUND_FOLDS",
    "SPLITS",
    "SPLIT_PROPORTIONS",
    "SPLIT_RULES",
    "check_fold",
    "fold_classes",
    "fold_name",
    "read_split_file",
    "split_file_path",
    "split_sounds",
]

SPLITS = ("heard", "val", "unheard")  # the sound splits; the scene splits are train / val / test
SOUND_FOLDS = 5  # sound-class folds: fold k in 0..SOUND_FOLDS-1 (see the module docstring)
FOLD_SEED = 29  # the seed of the folds' class order
CLASSIC_FOLD = "classic"  # the split of seed 0 (12 / 2 / 3 classes), the benchmark's first one
SPLIT_PROPORTIONS = (73, 11, 18)  # heard, val, unheard, out of 102 (SoundSpaces)
SPLIT_RULES = ("classes", "variants")  # the default first; see the module docstring
#: Split files shipped with the package, by name: SoundSpaces' own split of its 1s_all sounds.
NAMED_SPLIT_FILES = {"soundspaces": "soundspaces_sounds.json"}
_DATA_DIR = Path(__file__).resolve().parents[1] / "data"
_REST = "*"  # a split file's "every other file" entry

def _variant_split(names: list[str], seed: int) -> dict[str, list[str]]:
    """Seeded 73/11/18-proportional split of sounds that spreads classes across the splits."""
    total = len(names)
    n_val = round(total * SPLIT_PROPORTIONS[1] / sum(SPLIT_PROPORTIONS))
    n_unheard = round(total * SPLIT_PROPORTIONS[2] / sum(SPLIT_PROPORTIONS))
    rng = np.random.default_rng(seed)
    classes = _classes(names)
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


def _class_split(names: list[str], seed: int) -> dict[str, list[str]]:
    """Seeded split of whole classes, 73/11/18 of the number of classes: no class is shared."""
    classes = _classes(names)
    order = _class_order(sorted(classes), seed)
    n_val, n_unheard = _class_counts(len(order))
    parts = {
        "unheard": order[:n_unheard],
        "val": order[n_unheard : n_unheard + n_val],
        "heard": order[n_unheard + n_val :],
    }
    return {split: sorted(n for c in cs for n in classes[c]) for split, cs in parts.items()}


def check_fold(value: object, name: str = "sound_fold") -> int | str:
    """A fold as the code keeps it: an int ``0 .. SOUND_FOLDS - 1`` (a string of digits is
    read as one, as a command line gives it), or ``"classic"`` for None or ``"classic"``;
    anything else is an :class:`~sb3_davnav.common.errors.InputError` naming ``name``."""
    from sb3_davnav.common.errors import InputError

    if value is None or value == CLASSIC_FOLD:
        return CLASSIC_FOLD
    if isinstance(value, str) and value.strip().isascii() and value.strip().isdigit():
        value = int(value.strip())
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool) and 0 <= value < SOUND_FOLDS:
        return int(value)
    raise InputError(f"{name} must be a sound fold 0-{SOUND_FOLDS - 1} or {CLASSIC_FOLD!r} (None: {CLASSIC_FOLD}), "
                     f"got {value!r}")


def fold_name(fold: int | str | None) -> str:
    """``fold3``, or ``classic``: how folders and tables name a fold."""
    fold = check_fold(fold)
    return fold if isinstance(fold, str) else f"fold{fold}"


def fold_classes(
    classes: list[str] | tuple[str, ...], fold: int | str | None, folds: int = SOUND_FOLDS, seed: int = FOLD_SEED
) -> dict[str, list[str]]:
    """The classes of each split (``heard``, ``val``, ``unheard``; each sorted) in ``fold``
    of ``classes``: see the module docstring. ``"classic"`` (or None) is the split of seed 0.
    Needs at least ``folds`` classes (each fold has an unheard one)."""
    order = sorted(set(classes))
    fold = check_fold(fold)
    if fold == CLASSIC_FOLD:
        picked = _class_order(order, 0)
        n_val, n_unheard = _class_counts(len(picked))
        return {"heard": sorted(picked[n_unheard + n_val:]), "val": sorted(picked[n_unheard: n_unheard + n_val]),
                "unheard": sorted(picked[:n_unheard])}
    assert isinstance(fold, int)
    if len(order) < max(folds, 2):
        raise ValueError(f"sound folds need at least {max(folds, 2)} classes, the bank has {len(order)}")
    shuffled = _class_order(order, seed)
    bounds = [round(i * len(shuffled) / folds) for i in range(folds + 1)]
    groups = [shuffled[bounds[i]: bounds[i + 1]] for i in range(folds)]
    unheard = groups[fold % folds]
    following = groups[(fold + 1) % folds]
    n_val = max(1, min(len(following), round(len(order) * SPLIT_PROPORTIONS[1] / sum(SPLIT_PROPORTIONS))))
    val = following[:n_val]
    heard = [c for c in order if c not in unheard and c not in val]
    return {"heard": sorted(heard), "val": sorted(val), "unheard": sorted(unheard)}


def _class_order(classes: list[str], seed: int) -> list[str]:
    """The sorted ``classes`` in the seeded order the splits deal them in."""
    return [classes[i] for i in np.random.default_rng(seed).permutation(len(classes))]


def _class_counts(total: int) -> tuple[int, int]:
    """(val, unheard) classes of the classic split of ``total`` classes: 11 / 102 and 18 / 102
    of them, at least one each when there are three or more."""
    n_val = round(total * SPLIT_PROPORTIONS[1] / sum(SPLIT_PROPORTIONS))
    n_unheard = round(total * SPLIT_PROPORTIONS[2] / sum(SPLIT_PROPORTIONS))
    if total >= 3:
        n_val, n_unheard = max(n_val, 1), max(n_unheard, 1)
    return n_val, n_unheard


def _fold_split(names: list[str], fold: int | str) -> dict[str, list[str]]:
    """The sounds of each split of ``fold``: those of the split's classes."""
    classes = _classes(names)
    parts = fold_classes(list(classes), fold)
    return {split: sorted(n for c in cs for n in classes[c]) for split, cs in parts.items()}


def _classes(names: list[str]) -> dict[str, list[str]]:
    classes: dict[str, list[str]] = {}
    for name in sorted(names):
        classes.setdefault(sound_class(name), []).append(name)
    return classes


def split_sounds(names: list[str], seed: int, split_rule: str, fold: int | str = CLASSIC_FOLD) -> dict[str, list[str]]:
    if fold != CLASSIC_FOLD:
        if split_rule != "classes":
            raise ValueError(f"sound folds split by classes: split_rule must be 'classes' with fold {fold!r}, "
                             f"got {split_rule!r}")
        return _fold_split(names, fold)
    if split_rule == "classes":
        return _class_split(names, seed)
    if split_rule == "variants":
        return _variant_split(names, seed)
    raise ValueError(f"split_rule must be one of {list(SPLIT_RULES)}, got {split_rule!r}")


def split_file_path(split_file: str | os.PathLike) -> Path:
    """The path of a split file: a name of :data:`NAMED_SPLIT_FILES` (``"soundspaces"``) is the
    file this package ships; anything else is a path."""
    if isinstance(split_file, str) and split_file in NAMED_SPLIT_FILES:
        return _DATA_DIR / NAMED_SPLIT_FILES[split_file]
    return Path(split_file).expanduser()


def read_split_file(path: Path, available: set[str]) -> dict[str, list[str]]:
    try:
        spec = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"split_file {path}: cannot read JSON ({error})") from error
    if not isinstance(spec, dict) or set(spec) - set(SPLITS):
        keys = sorted(spec) if isinstance(spec, dict) else type(spec).__name__
        raise ValueError(f"split_file {path}: expected an object with keys among {SPLITS}, got {keys}")
    rest = [split for split in SPLITS if spec.get(split) == _REST]
    if len(rest) > 1:
        raise ValueError(f"split_file {path}: only one split may be {_REST!r} (every other file), got {rest}")
    splits: dict[str, list[str]] = {}
    seen: dict[str, str] = {}
    for split in SPLITS:
        entries = spec.get(split, [])
        if entries == _REST:
            continue
        if not isinstance(entries, list) or not all(isinstance(e, str) for e in entries):
            raise ValueError(f"split_file {path}: '{split}' must be a list of names or {_REST!r}")
        names = [e[:-4] if e.lower().endswith(".wav") else e for e in entries]
        for name in names:
            if name in seen:
                raise ValueError(f"split_file {path}: {name!r} is in both '{seen[name]}' and '{split}'")
            seen[name] = split
        missing = sorted(set(names) - available)
        if missing:
            raise ValueError(f"split_file {path}: no wav file for {missing} in '{split}'")
        splits[split] = sorted(names)
    if rest:
        splits[rest[0]] = sorted(available - set(seen))
    return {split: splits[split] for split in SPLITS}
