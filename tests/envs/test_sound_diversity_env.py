"""The env side of issue 33: the number of training sound classes as an env kwarg, and the
training augmentations that keep the cues of direction and distance (level, tilt, noise)."""

import gymnasium as gym
import numpy as np
import pytest

import sb3_davnav  # noqa: F401  (registers the env ids)
from sb3_davnav.common.errors import InputError
from sb3_davnav.envs import MOVE_FORWARD, TURN_LEFT, AudioGoalEnv
from sb3_davnav.envs.kinds import Condition, EnvConfig
from sb3_davnav.world.sound_families import is_family_class

AUGMENTED = {"gain_range": (-8.0, 8.0), "tilt_range": (-3.0, 3.0), "noise_snr_range": (10.0, 20.0)}


def test_sound_classes_reaches_the_env_through_gym_make_and_evaluation_keeps_the_held_out_classes():
    env = gym.make("DynamicAudioGoal-v0", sound_classes=20)
    base = env.unwrapped
    assert isinstance(base, AudioGoalEnv)
    assert len(base.bank.classes("heard")) == 20 and base.bank.sound_classes == 20
    assert {n for n in base.sound_names} == set(base.bank.names("heard"))
    cfg = EnvConfig("DynamicAudioGoal-v0", {"sound_classes": 20})
    evaluated = cfg.for_condition(Condition("unheard", "clean", "val")).make().unwrapped
    assert isinstance(evaluated, AudioGoalEnv)
    assert evaluated.bank is base.bank and evaluated.sound_split == "val"
    assert any(is_family_class(c) for c in evaluated.bank.classes("val"))
    recorded = cfg.sound_classes()["classes"]
    assert recorded["heard"] == base.bank.classes("heard") and recorded["unheard"] == base.bank.classes("unheard")
    env.close()


@pytest.mark.parametrize(
    "kwargs, field",
    [({"sound_classes": 0}, "sound_classes"), ({"sound_classes": 2000}, "sound_classes"),
     ({"sound_classes": 12, "sounds": "/"}, "sound_classes"), ({"sound_family_seed": 4}, "sound_family_seed"),
     ({"gain_range": (3.0, -3.0)}, "gain_range"), ({"gain_range": (0.0, 90.0)}, "gain_range"),
     ({"gain_range": 6.0}, "gain_range"), ({"tilt_range": (-20.0, 0.0)}, "tilt_range"),
     ({"noise_snr_range": ("a", 3)}, "noise_snr_range"), ({"noise_ears": "left"}, "noise_ears")],
)
def test_bad_values_are_refused_in_one_line_naming_the_field(kwargs, field):
    with pytest.raises((InputError, TypeError, ValueError), match=field) as error:
        AudioGoalEnv("replica_like", **kwargs)
    assert "\n" not in str(error.value)


def test_the_augmentations_are_off_by_default():
    env = AudioGoalEnv("replica_like")
    env.reset(seed=0)
    assert env.augmentation is None and env.episode_audio is None
    assert AudioGoalEnv("replica_like", gain_range=(0.0, 0.0), tilt_range=(0, 0)).augmentation is None


def test_the_augmentations_draw_per_episode_from_its_seed_and_change_only_the_sound():
    plain = AudioGoalEnv("replica_like", dynamic=True, move_probability=1.0)
    augmented = AudioGoalEnv("replica_like", dynamic=True, move_probability=1.0, **AUGMENTED)
    again = AudioGoalEnv("replica_like", dynamic=True, move_probability=1.0, **AUGMENTED)
    only_tilt = AudioGoalEnv("replica_like", dynamic=True, move_probability=1.0, tilt_range=(-3.0, 3.0))
    gains = []
    for seed in range(4):
        obs_plain, _ = plain.reset(seed=seed)
        obs, _ = augmented.reset(seed=seed)
        obs_again, _ = again.reset(seed=seed)
        only_tilt.reset(seed=seed)
        assert augmented.episode == plain.episode
        draws = augmented.episode_audio
        assert draws is not None and only_tilt.episode_audio is not None
        assert -8 <= draws.gain_db <= 8 and -3 <= draws.tilt <= 3 and draws.snr_db is not None
        assert only_tilt.episode_audio.tilt == draws.tilt  # each augmentation on a stream of its own
        assert obs["spectrogram"].shape == obs_plain["spectrogram"].shape and obs["spectrogram"].dtype == np.float32
        assert augmented.observation_space["spectrogram"].contains(obs["spectrogram"])
        assert np.array_equal(obs["spectrogram"], obs_again["spectrogram"])
        assert np.array_equal(obs["depth"], obs_plain["depth"])
        assert not np.array_equal(obs["spectrogram"], obs_plain["spectrogram"])
        gains.append(draws.gain_db)
        for step in range(6):  # the source moves as it does without the augmentations
            action = MOVE_FORWARD if step % 2 else TURN_LEFT
            plain.primitive_step(action)
            augmented.primitive_step(action)
            assert augmented.source.node == plain.source.node
            assert np.isfinite(augmented.observation()["spectrogram"]).all()
    assert len(set(gains)) == 4


def _louder_left_episode(env: AudioGoalEnv) -> tuple[int, np.ndarray]:
    """A seed whose first observation hears the source clearly louder in the left ear."""
    for seed in range(60):
        spec = env.reset(seed=seed)[0]["spectrogram"]
        left, right = np.expm1(spec[..., 0]).sum(), np.expm1(spec[..., 1]).sum()
        if left > 1.5 * right:
            return seed, spec
    raise AssertionError("no episode starts with the source on the left")


@pytest.mark.parametrize("kwargs", [{"gain_range": (-10.0, 10.0)}, {"tilt_range": (-4.0, 4.0)},
                                    {"noise_snr_range": (5.0, 10.0)},
                                    {"noise_snr_range": (5.0, 10.0), "noise_ears": "independent"}])
def test_a_source_on_the_left_stays_louder_in_the_left_ear(kwargs):
    seed, plain = _louder_left_episode(AudioGoalEnv("replica_like"))
    env = AudioGoalEnv("replica_like", **kwargs)
    spec = env.reset(seed=seed)[0]["spectrogram"]
    left, right = np.expm1(spec[..., 0]), np.expm1(spec[..., 1])
    # Noise the same in both ears narrows the difference (it is a source straight ahead), but
    # the left ear stays the louder one.
    assert left.sum() > 1.05 * right.sum()
    if "noise_snr_range" not in kwargs:  # level and tilt: every band's interaural ratio exactly as it was
        heard = np.expm1(plain[..., 1]) > 1e-3
        ratio = left[heard] / right[heard]
        np.testing.assert_allclose(ratio, np.expm1(plain[..., 0])[heard] / np.expm1(plain[..., 1])[heard], rtol=2e-3)


def test_evaluation_leaves_the_augmentations_out():
    cfg = EnvConfig("DynamicAudioGoal-v0", {**AUGMENTED, "noise_ears": "independent", "reward_scale": 1.0})
    evaluated = cfg.for_condition(Condition("unheard", "clean", "test"))
    assert not set(AUGMENTED) & set(evaluated.kwargs) and "noise_ears" not in evaluated.kwargs
    env = evaluated.make().unwrapped
    plain = EnvConfig("DynamicAudioGoal-v0", {}).for_condition(Condition("unheard", "clean", "test")).make().unwrapped
    assert isinstance(env, AudioGoalEnv) and isinstance(plain, AudioGoalEnv) and env.augmentation is None
    assert np.array_equal(env.reset(seed=5)[0]["spectrogram"], plain.reset(seed=5)[0]["spectrogram"])


@pytest.mark.parametrize("ears", ["same", "independent"])
def test_the_noise_sits_at_the_drawn_snr_and_the_tilt_is_6_db_an_octave_about_1_khz(ears):
    from sb3_davnav.world.sound_augment import AudioAugmentation

    draws = AudioAugmentation.check(tilt_range=(6.0, 6.0), noise_snr_range=(12.0, 12.0), noise_ears=ears)
    assert draws is not None
    episode = draws.draw(seed=7, sample_rate=44100, num_samples=44100)
    rng = np.random.default_rng(0)
    audio = (rng.standard_normal((2, 44100)) * [[0.3], [0.1]]).astype(np.float32)
    noise = episode.add_noise(audio) - audio
    snr = 10 * np.log10(np.mean(np.square(audio, dtype=np.float64)) / np.mean(np.square(noise, dtype=np.float64)))
    assert snr == pytest.approx(12.0, abs=0.01)
    assert episode.noise is not None and np.array_equal(episode.noise[0], episode.noise[1]) == (ears == "same")
    assert np.allclose(noise[0], noise[1], atol=1e-6) == (ears == "same")
    centres = np.arange(65) * 4 + 1.5
    gains_db = 20 * np.log10(episode.band_gains(65))
    hz = np.clip(centres * 44100 / 512, 125.0, 8000.0)
    np.testing.assert_allclose(gains_db, 6.0 * np.log2(hz / 1000.0), atol=1e-9)  # 0 dB at 1 kHz, +18 at 8
    assert np.all(np.diff(gains_db) >= 0)  # a smooth rise: brighter


def test_the_guide_pages_python_blocks_run():
    import re
    from pathlib import Path

    page = Path(__file__).resolve().parents[2] / "docs" / "guide" / "sound-diversity.md"
    blocks = re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)
    assert len(blocks) == 2
    for block in blocks:
        exec(compile(block, str(page), "exec"), {})
