"""Sound-class folds: each class unheard in exactly one fold, disjoint splits, seeded, checked."""

import pickle

import pytest

from sb3_davnav.common.errors import InputError
from sb3_davnav.world.sound_synthesis import sound_class
from sb3_davnav.world.sounds import (
    CLASSIC_FOLD,
    SOUND_CLASSES,
    SOUND_FOLDS,
    SPLITS,
    SoundBank,
    check_fold,
    fold_classes,
    fold_name,
)

FOLDS = range(SOUND_FOLDS)


def test_every_class_is_unheard_in_exactly_one_fold():
    assert SOUND_FOLDS >= 5
    unheard = [c for fold in FOLDS for c in fold_classes(SOUND_CLASSES, fold)["unheard"]]
    assert sorted(unheard) == sorted(SOUND_CLASSES)  # each of the 17 once, none twice


@pytest.mark.parametrize("fold", [*FOLDS, CLASSIC_FOLD])
def test_a_folds_splits_are_disjoint_and_cover_the_classes(fold):
    parts = fold_classes(SOUND_CLASSES, fold)
    sets = [set(parts[s]) for s in SPLITS]
    assert all(sets) and sum(map(len, sets)) == len(set.union(*sets)) == len(SOUND_CLASSES)
    # The val classes are other classes than the unheard ones and held out from training too.
    assert not set(parts["val"]) & (set(parts["heard"]) | set(parts["unheard"]))
    assert 3 <= len(parts["unheard"]) <= 4 and len(parts["val"]) == 2


def test_the_folds_are_seeded():
    assert [fold_classes(SOUND_CLASSES, f) for f in FOLDS] == [fold_classes(SOUND_CLASSES, f) for f in FOLDS]
    assert [fold_classes(SOUND_CLASSES, f, seed=1) for f in FOLDS] != [fold_classes(SOUND_CLASSES, f) for f in FOLDS]
    # Another seed deals other groups, still each class unheard once.
    again = [c for f in FOLDS for c in fold_classes(SOUND_CLASSES, f, seed=1)["unheard"]]
    assert sorted(again) == sorted(SOUND_CLASSES)


def test_classic_is_todays_split():
    assert fold_classes(SOUND_CLASSES, CLASSIC_FOLD) == fold_classes(SOUND_CLASSES, None)
    assert fold_classes(SOUND_CLASSES, None)["unheard"] == ["bell", "bird", "knock"]
    assert fold_classes(SOUND_CLASSES, None)["val"] == ["alarm", "organ"]
    bank = SoundBank.default()
    assert bank.fold == CLASSIC_FOLD and bank.classes("unheard") == ["bell", "bird", "knock"]


@pytest.mark.parametrize("fold", [0, 3])
def test_a_fold_bank_holds_its_classes_sounds(fold):
    bank = SoundBank.default(fold=fold)
    parts = fold_classes(SOUND_CLASSES, fold)
    for split in SPLITS:
        assert bank.classes(split) == parts[split]
        assert {sound_class(n) for n in bank.names(split)} == set(parts[split])
    assert len(bank) == 102 and SoundBank.default(fold=fold) is bank  # one shared bank per fold
    assert pickle.loads(pickle.dumps(bank)) is bank  # a worker's own bank of the same fold
    assert fold_name(fold) == f"fold{fold}" and fold_name(None) == "classic"


def test_fold_values_are_checked_in_one_line():
    assert check_fold(2) == 2 and check_fold("4") == 4 and check_fold(None) == check_fold("classic") == "classic"
    for bad in (5, -1, True, 2.0, "two", "fold1", [1]):
        with pytest.raises(InputError) as error:
            check_fold(bad)
        text = str(error.value)
        assert text.startswith("sound_fold must be a sound fold 0-4 or 'classic'") and "\n" not in text
        assert repr(bad) in text


def test_a_fold_needs_the_class_rule():
    with pytest.raises(ValueError, match="split_rule must be 'classes'"):
        SoundBank.procedural("variants", fold=1)


def test_the_docs_table_of_the_folds_is_the_codes():
    from pathlib import Path

    page = (Path(__file__).parents[2] / "docs" / "guide" / "folds.md").read_text()
    for fold in [CLASSIC_FOLD, *FOLDS]:
        parts = fold_classes(SOUND_CLASSES, fold)
        row = (f"| `{fold}` | " + " | ".join(", ".join(parts[s]) for s in ("unheard", "val", "heard"))
               + f" | {len(parts['unheard'])} / {len(parts['val'])} / {len(parts['heard'])} |")
        assert row in page
