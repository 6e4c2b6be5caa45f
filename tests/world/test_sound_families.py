"""Generated sound families: seeded, distinguishable, on the bank's conventions; the
hand-made bank as it was; the number of training classes as one knob."""

import pickle

import numpy as np
import pytest

from sb3_davnav.common.errors import InputError
from sb3_davnav.world.sound_families import (
    HELDOUT_FAMILIES,
    MAX_CREST,
    family_class,
    family_recipe,
    is_family_class,
    render_family_sound,
)
from sb3_davnav.world.sound_synthesis import SOUND_CLASSES, sound_class
from sb3_davnav.world.sounds import SPLITS, TARGET_RMS, SoundBank, fold_classes
from sb3_davnav.world.spectrogram import binaural_spectrogram


def test_the_hand_made_bank_is_as_it_was():
    default = SoundBank.default()
    assert default.sound_classes is None and not any(is_family_class(c) for c in default.classes())
    assert default.classes() == sorted(SOUND_CLASSES) and len(default) == 102
    diverse = SoundBank.default(sound_classes=14)
    # The hand-made sounds of a diverse bank are the hand-made bank's, sample for sample.
    for name in diverse.names("val") + diverse.names("unheard")[:6] + diverse.names("heard")[:6]:
        if not is_family_class(sound_class(name)):
            assert diverse.get(name, 44100).tobytes() == default.get(name, 44100).tobytes()


def test_a_family_sound_is_seeded_and_the_seed_matters():
    name = "gen_h003_02"
    first = render_family_sound(name)
    assert first.tobytes() == render_family_sound(name).tobytes()
    assert not np.array_equal(first, render_family_sound(name, seed=1))
    assert not np.array_equal(first, render_family_sound("gen_h003_03"))  # another variant
    assert family_recipe("gen_h003") == family_recipe("gen_h003")
    assert family_recipe("gen_h003") != family_recipe("gen_v003")  # held-out families are drawn apart


@pytest.mark.parametrize("count", [3, 12, 30])
def test_the_knob_sets_the_training_classes_and_keeps_the_held_out_ones(count):
    bank = SoundBank.default(sound_classes=count)
    hand = fold_classes(SOUND_CLASSES, "classic")
    heard, val, unheard = (bank.classes(s) for s in SPLITS)
    assert len(heard) == count
    assert not set(heard) & set(val) and not set(heard) & set(unheard) and not set(val) & set(unheard)
    # The held-out classes are the hand-made ones and the same generated families for every count.
    assert val == sorted(hand["val"] + [family_class("val", i) for i in range(HELDOUT_FAMILIES["val"])])
    assert unheard == sorted(hand["unheard"] + [family_class("unheard", i) for i in range(HELDOUT_FAMILIES["unheard"])])
    hand_heard = [c for c in heard if not is_family_class(c)]
    assert set(hand_heard) <= set(hand["heard"]) and len(hand_heard) == min(count, len(hand["heard"]))
    assert all(len(bank.names(s)) == 6 * len(bank.classes(s)) for s in SPLITS)


def test_a_fold_of_a_diverse_bank_holds_its_hand_made_classes_out():
    bank = SoundBank.default(fold=2, sound_classes=20)
    parts = fold_classes(SOUND_CLASSES, 2)
    assert set(parts["unheard"]) <= set(bank.classes("unheard")) and set(parts["val"]) <= set(bank.classes("val"))
    assert not set(parts["unheard"]) & set(bank.classes("heard")) and bank.fold == 2


def test_more_classes_add_families_and_change_none():
    small, large = SoundBank.default(sound_classes=14), SoundBank.default(sound_classes=20)
    assert set(small.classes("heard")) < set(large.classes("heard"))
    for name in ("gen_h001_04", "gen_u002_06"):
        assert small.get(name, 16000).tobytes() == large.get(name, 16000).tobytes()


def test_family_clips_keep_the_banks_conventions():
    bank = SoundBank.default(sound_classes=40)  # 28 families of training
    names = [f"{family_class('heard', i)}_{1 + i % 6:02d}" for i in range(28)]
    names += [n for n in bank.names("unheard") if is_family_class(sound_class(n))][:6]
    for name in names:
        clip = bank.get(name, 44100)
        assert clip.shape == (44100,) and clip.dtype == np.float32 and np.isfinite(clip).all()
        assert np.sqrt(np.mean(np.square(clip, dtype=np.float64))) == pytest.approx(TARGET_RMS, rel=1e-4)
        assert np.abs(clip).max() < 1.0 and np.abs(clip).max() <= MAX_CREST * TARGET_RMS * 1.001
    assert bank.get(names[0], 16000).shape == (16000,)


def _features(clip: np.ndarray) -> np.ndarray:
    """Log-spectrogram statistics: each band's mean, spread and frame-to-frame change."""
    log = np.log(np.expm1(binaural_spectrogram(np.stack([clip, clip]))[..., 0]) + 1e-4)
    return np.concatenate([log.mean(1), log.std(1), np.abs(np.diff(log, axis=1)).mean(1)])


def _nearest_centroid_accuracy(bank: SoundBank, classes: list[str], rng: np.random.Generator | None = None) -> float:
    """Trained on variants 1-4 of each class, tested on 5-6; ``rng`` shuffles the training
    labels (the control: chance)."""
    feats = {c: [_features(bank.get(f"{c}_{v:02d}", 44100)) for v in range(1, 7)] for c in classes}
    train = np.array([f for c in classes for f in feats[c][:4]])
    mean, scale = train.mean(0), train.std(0) + 1e-6
    labels = np.repeat(np.arange(len(classes)), 4)
    if rng is not None:
        labels = rng.permutation(labels)
    z = (train - mean) / scale
    centroids = np.array([z[labels == k].mean(0) for k in range(len(classes))])
    hits = [int(np.argmin(((centroids - (f - mean) / scale) ** 2).sum(1)) == k)
            for k, c in enumerate(classes) for f in feats[c][4:]]
    return float(np.mean(hits))


@pytest.mark.slow
def test_generated_classes_are_told_apart_as_well_as_the_hand_made_ones():
    bank = SoundBank.default(sound_classes=28)
    families = [family_class("heard", i) for i in range(16)]
    generated = _nearest_centroid_accuracy(bank, families)
    hand = _nearest_centroid_accuracy(SoundBank.default(), sorted(SOUND_CLASSES))
    shuffled = _nearest_centroid_accuracy(bank, families, np.random.default_rng(0))
    chance = 1 / len(families)
    # The floor is measured here: the hand-made classes' accuracy with the same classifier,
    # less a margin, and well above the shuffled-label control and chance.
    assert generated >= hand - 0.15, (generated, hand)
    assert generated >= shuffled + 0.4 and generated >= 5 * chance, (generated, shuffled)


@pytest.mark.parametrize(
    "kwargs, field",
    [({"sound_classes": 0}, "sound_classes"), ({"sound_classes": 1001}, "sound_classes"),
     ({"sound_classes": True}, "sound_classes"), ({"sound_classes": 3.5}, "sound_classes"),
     ({"sound_classes": 12, "family_seed": -1}, "sound_family_seed"),
     ({"sound_classes": 12, "split_rule": "variants"}, "split_rule")],
)
def test_bad_values_are_refused_naming_the_field(kwargs, field):
    with pytest.raises((InputError, TypeError, ValueError), match=field) as error:
        SoundBank.default(**kwargs)
    assert "\n" not in str(error.value)


def test_a_diverse_bank_pickles_as_the_receiving_processes_own():
    shared = SoundBank.default(sound_classes=15, family_seed=3)
    assert pickle.loads(pickle.dumps(shared)) is shared
    own = SoundBank.procedural(sound_classes=15, family_seed=3)
    again = pickle.loads(pickle.dumps(own))
    assert again.names("heard") == own.names("heard") and again.description == own.description
    assert "seed 3" in own.description
    assert own.get("gen_h002_01", 16000).tobytes() == shared.get("gen_h002_01", 16000).tobytes()
