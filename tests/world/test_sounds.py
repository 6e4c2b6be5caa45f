"""SoundBank: the procedural bank, its splits, wav folders and their errors."""

import functools
import hashlib
import json
import operator
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import scipy.io.wavfile

from sb3_davnav.world import sound_splits
from sb3_davnav.world.sounds import SOUND_CLASSES, TARGET_RMS, SoundBank


@pytest.fixture(scope="module")
def bank():
    return SoundBank.default()


@pytest.fixture(scope="module")
def clips(bank):
    names = bank.names()
    return names, np.stack([bank.get(n, 44100) for n in names]).astype(np.float64)


def class_of(name):
    return name.rsplit("_", 1)[0]


def test_default_bank_size_names_and_splits(bank):
    names = bank.names()
    assert len(names) == len(bank) == 102
    assert all(class_of(n) in SOUND_CLASSES and n[-2:].isdigit() for n in names)
    assert "phone_ring_03" in bank
    sizes = {s: len(bank.names(s)) for s in ("heard", "val", "unheard")}
    assert sizes == {"heard": 72, "val": 12, "unheard": 18}  # 12 / 2 / 3 classes of 6 variants
    splits = [set(bank.names(s)) for s in ("heard", "val", "unheard")]
    assert set.union(*splits) == set(names) and sum(map(len, splits)) == 102  # disjoint
    # train / test are scene splits: no alias among the sound splits, a one-line pointer instead.
    with pytest.raises(ValueError, match="'train' is a scene split: the training sounds are 'heard'"):
        bank.names("train")
    with pytest.raises(ValueError, match="'test' is a scene split: the test sounds are 'unheard'"):
        bank.names("test")
    assert bank.split_of(bank.names("val")[0]) == "val"


HEARD_CLASSES = {
    "beep", "buzzer", "cat", "chirp", "clock", "dog", "engine", "phone_ring", "piano", "rain", "speech", "wind"
}


def test_default_splits_share_no_class(bank):
    classes = {s: {class_of(n) for n in bank.names(s)} for s in ("heard", "val", "unheard")}
    assert classes == {"heard": HEARD_CLASSES, "val": {"alarm", "organ"}, "unheard": {"bell", "bird", "knock"}}
    assert set.union(*classes.values()) == set(SOUND_CLASSES)  # the splits module docstring's lists
    assert "bell, bird, knock" in (sound_splits.__doc__ or "")


def test_variant_split_is_a_named_option():
    variants = SoundBank.default("variants")
    assert variants is SoundBank.default("variants") and variants is not SoundBank.default()
    sizes = {s: len(variants.names(s)) for s in ("heard", "val", "unheard")}
    assert sizes == {"heard": 73, "val": 11, "unheard": 18}
    assert {class_of(n) for n in variants.names("heard")} == set(SOUND_CLASSES)
    assert len({class_of(n) for n in variants.names("val")}) == 11  # one per class
    assert len({class_of(n) for n in variants.names("unheard")}) == 17
    with pytest.raises(ValueError, match=r"split_rule must be one of \['classes', 'variants'\]"):
        SoundBank.default("by_class")


def test_split_is_stable(bank):
    assert SoundBank.procedural().names("unheard") == bank.names("unheard")
    assert SoundBank.procedural().names("val") == bank.names("val")
    assert SoundBank.default() is bank


def test_clips_are_one_second_float32_normalised_and_read_only(bank, clips):
    names, x = clips
    assert x.shape == (102, 44100)
    clip = bank.get(names[0], 44100)
    assert clip.dtype == np.float32 and not clip.flags.writeable
    assert bank.get(names[0], 44100) is clip  # cached
    np.testing.assert_allclose(np.sqrt(np.mean(x**2, axis=1)), TARGET_RMS, rtol=1e-4)
    assert np.isfinite(x).all()


def test_sounds_are_distinct(clips):
    names, x = clips
    centred = x - x.mean(axis=1, keepdims=True)
    unit = centred / np.linalg.norm(centred, axis=1, keepdims=True)
    corr = unit @ unit.T
    np.fill_diagonal(corr, 0.0)
    i, j = np.unravel_index(np.abs(corr).argmax(), corr.shape)
    assert abs(corr[i, j]) < 0.9, (names[i], names[j], corr[i, j])
    # Variants of a class differ in content, not only in phase: their magnitude spectra too.
    spectra = np.abs(np.fft.rfft(x, axis=1))
    for a in range(0, 102, 6):
        s = spectra[a : a + 6] / np.linalg.norm(spectra[a : a + 6], axis=1, keepdims=True)
        sim = s @ s.T
        np.fill_diagonal(sim, 0.0)
        assert sim.max() < 0.99, names[a]


def test_spectral_content_matches_class(bank):
    def peak_hz(name):
        spectrum = np.abs(np.fft.rfft(bank.get(name, 44100)))
        return np.argmax(spectrum)  # 1 Hz bins for a 1 s clip

    assert peak_hz("engine_01") < 600
    assert peak_hz("bird_01") > 1500
    for name in ("knock_01", "clock_01"):  # impulsive: a high crest factor
        x = bank.get(name, 44100)
        assert np.abs(x).max() / TARGET_RMS > 5


def test_synthesis_is_deterministic_bit_for_bit(clips):
    names, x = clips
    fresh = SoundBank.procedural()
    for i in range(0, 102, 7):
        assert np.array_equal(fresh.get(names[i], 44100), x[i].astype(np.float32))
    # Another process with another hash seed renders the same bits.
    chosen = names[::17]
    code = (
        "import hashlib, sys\n"
        "from sb3_davnav.world.sounds import SoundBank\n"
        "b = SoundBank.procedural()\n"
        "for n in sys.argv[1:]: print(hashlib.sha256(b.get(n, 44100).tobytes()).hexdigest())\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, *chosen],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "PYTHONHASHSEED": "123"},
        cwd=Path(__file__).resolve().parents[2],
    ).stdout.split()
    here = [hashlib.sha256(x[names.index(n)].astype(np.float32).tobytes()).hexdigest() for n in chosen]
    assert out == here


def test_resampled_to_16k(bank):
    quiet = []
    for name in bank.names()[::5]:
        clip = bank.get(name, 16000)
        assert clip.shape == (16000,) and clip.dtype == np.float32
        # Sound content lies mostly below 7.5 kHz: 16 kHz keeps nearly all the level.
        rms = np.sqrt(np.mean(clip.astype(np.float64) ** 2))
        if rms < 0.8 * TARGET_RMS:
            quiet.append((name, rms))
    assert not quiet
    tone = bank.get("beep_01", 16000)
    assert bank.get("beep_01", 16000) is tone


def test_unknown_split_and_name(bank):
    with pytest.raises(ValueError, match=r"sound split must be one of heard, val, unheard, got 'training'$"):
        bank.names("training")
    with pytest.raises(ValueError, match=r"unknown sound 'telephone'.*phone_ring_01"):
        bank.get("telephone", 16000)
    with pytest.raises(ValueError, match="sample_rate"):
        bank.get("beep_01", 0)


# ---------------------------------------------------------------------------------------
# Folders of wav files.


def tone(rate, seconds, freq=440.0):
    t = np.arange(int(rate * seconds)) / rate
    return 0.5 * np.sin(2 * np.pi * freq * t)


def test_from_folder_reads_formats_rates_and_channels(tmp_path):
    x16 = tone(16000, 1.0)
    scipy.io.wavfile.write(tmp_path / "mono_int16.wav", 16000, (x16 * 32767).astype(np.int16))
    x22 = tone(22050, 1.0, 300.0)
    stereo = np.stack([x22, 0.5 * x22], axis=1)  # mean of channels = 0.75 * x22
    scipy.io.wavfile.write(tmp_path / "stereo_int32.wav", 22050, (stereo * 2**31 * 0.99).astype(np.int32))
    x8 = tone(8000, 0.5, 200.0)  # half a second: padded to one
    scipy.io.wavfile.write(tmp_path / "short_uint8.wav", 8000, np.round(x8 * 127 + 128).astype(np.uint8))
    x48 = tone(48000, 2.0, 1000.0)  # two seconds: trimmed to one
    scipy.io.wavfile.write(tmp_path / "long_float32.wav", 48000, x48.astype(np.float32))
    (tmp_path / "notes.txt").write_text("not a sound")

    bank = SoundBank.from_folder(tmp_path)
    assert bank.names() == ["long_float32", "mono_int16", "short_uint8", "stereo_int32"]

    clip = bank.get("mono_int16", 16000)
    expected = x16 * TARGET_RMS / np.sqrt(np.mean(x16**2))
    np.testing.assert_allclose(clip, expected, atol=1e-4)

    clip = bank.get("stereo_int32", 22050)
    expected = x22 * TARGET_RMS / np.sqrt(np.mean(x22**2))  # the 0.75 cancels in the RMS
    np.testing.assert_allclose(clip, expected, atol=1e-4)

    short = bank.get("short_uint8", 8000)
    assert short.shape == (8000,) and not short[4000:].any()

    long = bank.get("long_float32", 16000)
    assert long.shape == (16000,)
    assert np.argmax(np.abs(np.fft.rfft(long))) == 1000  # still a 1 kHz tone after resampling

    raw = SoundBank.from_folder(tmp_path, normalize=False)
    np.testing.assert_allclose(raw.get("stereo_int32", 22050), 0.75 * 0.99 * x22, atol=1e-4)


def test_from_folder_round_trip_of_default_sounds(tmp_path, bank):
    names = bank.names()[::20]
    for name in names:
        scipy.io.wavfile.write(tmp_path / f"{name}.wav", 44100, bank.get(name, 44100))
    loaded = SoundBank.from_folder(tmp_path)
    for name in names:
        np.testing.assert_allclose(loaded.get(name, 44100), bank.get(name, 44100), rtol=0, atol=1e-6)
        np.testing.assert_allclose(loaded.get(name, 16000), bank.get(name, 16000), rtol=0, atol=1e-6)


def write_tones(folder, names, rate=8000):
    for i, name in enumerate(names):
        scipy.io.wavfile.write(folder / f"{name}.wav", rate, tone(rate, 0.1, 100.0 + 37 * i).astype(np.float32))


def test_from_folder_splits_by_class(tmp_path):
    classes = [f"c{k}" for k in range(11)]
    names = [f"{c}_{i:02d}" for c in classes for i in range(1, 4)]
    write_tones(tmp_path, names)
    bank = SoundBank.from_folder(tmp_path, seed=3)
    of = {s: {class_of(n) for n in bank.names(s)} for s in ("heard", "val", "unheard")}
    assert {s: len(c) for s, c in of.items()} == {"heard": 8, "val": 1, "unheard": 2}  # 11 * (73, 11, 18) / 102
    assert not (of["heard"] & of["val"] or of["heard"] & of["unheard"] or of["val"] & of["unheard"])
    assert all(len(bank.names(s)) == 3 * len(of[s]) for s in of)  # whole classes
    assert SoundBank.from_folder(tmp_path, seed=3).names("val") == bank.names("val")  # deterministic
    others = {tuple(SoundBank.from_folder(tmp_path, seed=s).names("unheard")) for s in range(4, 10)}
    assert len(others) > 1  # the seed matters


def test_from_folder_plain_names_split_by_file(tmp_path):
    names = [f"sound{chr(97 + i)}" for i in range(20)]  # no trailing number: one class each
    write_tones(tmp_path, names)
    bank = SoundBank.from_folder(tmp_path, seed=3)
    sizes = {s: len(bank.names(s)) for s in ("heard", "val", "unheard")}
    assert sizes == {"heard": 14, "val": 2, "unheard": 4}  # 20 * (73, 11, 18) / 102
    assert sorted(functools.reduce(operator.iadd, (bank.names(s) for s in sizes), [])) == sorted(names)


def test_from_folder_small_folder_gets_every_split(tmp_path):
    write_tones(tmp_path, ["dog_1", "dog_2", "bell_1", "siren_1"])
    bank = SoundBank.from_folder(tmp_path)
    of = {s: {class_of(n) for n in bank.names(s)} for s in ("heard", "val", "unheard")}
    assert sorted(len(c) for c in of.values()) == [1, 1, 1]  # three classes: one each
    assert bank.split_of("dog_1") == bank.split_of("dog_2")


def test_from_folder_variant_split(tmp_path):
    names = [f"{c}_{i}" for c in ("dog", "bell", "siren", "rain") for i in range(5)]
    write_tones(tmp_path, names)
    bank = SoundBank.from_folder(tmp_path, seed=3, split_rule="variants")
    sizes = {s: len(bank.names(s)) for s in ("heard", "val", "unheard")}
    assert sizes == {"heard": 14, "val": 2, "unheard": 4}  # 20 * (73, 11, 18) / 102
    assert Counter(n.split("_")[0] for n in bank.names("unheard")) == Counter(
        {"dog": 1, "bell": 1, "siren": 1, "rain": 1}
    )
    with pytest.raises(ValueError, match="split_rule must be one of"):
        SoundBank.from_folder(tmp_path, split_rule="class")


def test_from_folder_split_file(tmp_path):
    folder = tmp_path / "sounds"
    folder.mkdir()
    write_tones(folder, ["a", "b", "c", "d", "extra"])
    split_file = tmp_path / "splits.json"
    split_file.write_text(json.dumps({"heard": ["a", "b.wav"], "val": ["c"], "unheard": ["d"]}))
    bank = SoundBank.from_folder(folder, split_file=split_file)
    assert bank.names("heard") == ["a", "b"] and bank.names("val") == ["c"]
    assert bank.names("unheard") == ["d"] and "extra" not in bank

    split_file.write_text(json.dumps({"heard": ["a", "zz"]}))
    with pytest.raises(ValueError, match=r"no wav file for \['zz'\]"):
        SoundBank.from_folder(folder, split_file=split_file)
    split_file.write_text(json.dumps({"heard": ["a"], "unheard": ["a"]}))
    with pytest.raises(ValueError, match="'a' is in both"):
        SoundBank.from_folder(folder, split_file=split_file)
    split_file.write_text(json.dumps({"training": ["a"]}))
    with pytest.raises(ValueError, match="keys among"):
        SoundBank.from_folder(folder, split_file=split_file)
    split_file.write_text("{not json")
    with pytest.raises(ValueError, match="cannot read JSON"):
        SoundBank.from_folder(folder, split_file=split_file)


@pytest.mark.parametrize("problem", ["unreadable", "empty", "silent"])
def test_from_folder_bad_file_is_named(tmp_path, problem):
    write_tones(tmp_path, ["fine"])
    bad = tmp_path / f"{problem}.wav"
    if problem == "unreadable":
        bad.write_bytes(b"RIFF\x00\x00 definitely not a wave file")
    elif problem == "empty":
        scipy.io.wavfile.write(bad, 8000, np.zeros(0, dtype=np.int16))
    else:
        scipy.io.wavfile.write(bad, 8000, np.zeros(8000, dtype=np.int16))
    with pytest.raises(ValueError, match=f"{problem}.wav"):
        SoundBank.from_folder(tmp_path)


def test_from_folder_rejects_missing_or_empty_folders(tmp_path):
    with pytest.raises(ValueError, match="folder of wav files"):
        SoundBank.from_folder(tmp_path / "nowhere")
    with pytest.raises(ValueError, match=r"no .wav files"):
        SoundBank.from_folder(tmp_path)


def test_banks_pickle_and_the_default_bank_unpickles_as_the_process_s_own(bank, wav_folder):
    import pickle

    assert pickle.loads(pickle.dumps(bank)) is bank
    assert pickle.loads(pickle.dumps(SoundBank.default("variants"))) is SoundBank.default("variants")
    folder_bank = SoundBank.from_folder(wav_folder)
    folder_bank.get("tone_01", 16000)  # caches stay behind
    copy = pickle.loads(pickle.dumps(folder_bank))
    assert all(copy.names(s) == folder_bank.names(s) for s in ("heard", "val", "unheard"))
    np.testing.assert_array_equal(copy.get("hum_02", 44100), folder_bank.get("hum_02", 44100))
    procedural = pickle.loads(pickle.dumps(SoundBank.procedural()))
    np.testing.assert_array_equal(procedural.get("bell_01", 16000), bank.get("bell_01", 16000))


def test_from_path_reads_a_folder_once_per_process(wav_folder):
    a = SoundBank.from_path(wav_folder)
    assert SoundBank.from_path(str(wav_folder)) is a and len(a) == 9
    with pytest.raises(ValueError, match="is not a folder of wav files"):
        SoundBank.from_path(wav_folder / "missing")


def test_a_pitched_clip_scales_every_frequency_and_keeps_length_and_level():
    bank = SoundBank.default()
    clip = bank.get("piano_01", 16000)
    spectrum_peak = lambda x: np.argmax(np.abs(np.fft.rfft(x)))  # noqa: E731 (bins of 1 Hz)
    for factor in (0.5, 1.5, 2.0):
        pitched = bank.pitched("piano_01", 16000, factor)
        assert pitched.shape == clip.shape and pitched.dtype == np.float32 and not pitched.flags.writeable
        assert np.sqrt(np.mean(np.square(pitched))) == pytest.approx(np.sqrt(np.mean(np.square(clip))), rel=1e-3)
        assert spectrum_peak(pitched) == pytest.approx(factor * spectrum_peak(clip), abs=2)
    assert bank.pitched("piano_01", 16000, 1.0) is clip
    assert bank.pitched("piano_01", 16000, 1.499) is bank.pitched("piano_01", 16000, 1.5)  # two decimals
    for bad in (0.1, 5.0, True, "2"):
        with pytest.raises(ValueError, match="pitch factor"):
            bank.pitched("piano_01", 16000, bad)


def test_a_slowed_clip_whose_sound_lies_late_is_its_loudest_second_not_silence(tmp_path):
    rate = 16000
    late = np.zeros(rate)
    late[-rate // 5:] = np.sin(2 * np.pi * 440 * np.arange(rate // 5) / rate)  # sound in the last 0.2 s only
    scipy.io.wavfile.write(tmp_path / "late.wav", rate, late.astype(np.float32))
    bank = SoundBank.from_folder(tmp_path, split_file=None)
    slowed = bank.pitched("late", rate, 0.5)  # two seconds long: its first second would be silent
    assert np.sqrt(np.mean(np.square(slowed))) == pytest.approx(TARGET_RMS, rel=1e-3)
    assert np.count_nonzero(np.abs(slowed) > 0.01) > rate // 4  # the slowed tone, 0.4 s of it
