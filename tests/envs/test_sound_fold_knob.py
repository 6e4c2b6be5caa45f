"""One knob, sound_fold, picks the sound split's fold from every entry point: the env, gym.make,
train_config, rl-zoo files, `train --sound-fold` and `evaluate --sound-fold`."""

import gymnasium as gym
import pytest

from sb3_davnav.common.errors import InputError
from sb3_davnav.envs import register_envs
from sb3_davnav.envs.audiogoal import AudioGoalEnv
from sb3_davnav.envs.kinds import Condition, env_config_for
from sb3_davnav.world.sound_synthesis import SOUND_CLASSES, sound_class
from sb3_davnav.world.sounds import SoundBank, fold_classes


def classes_of(env) -> set[str]:
    return {sound_class(n) for n in env.unwrapped.sound_names}


@pytest.mark.parametrize("sounds", ["heard", "val", "unheard"])
def test_the_env_kwarg_picks_the_folds_classes(sounds):
    env = AudioGoalEnv("replica_like", split="val", sounds=sounds, sound_fold=3)
    assert env.sound_fold == 3 and classes_of(env) == set(fold_classes(SOUND_CLASSES, 3)[sounds])
    classic = AudioGoalEnv("replica_like", split="val", sounds=sounds)
    assert classic.sound_fold == "classic" and classes_of(classic) == set(fold_classes(SOUND_CLASSES, None)[sounds])
    assert AudioGoalEnv("replica_like", sounds=sounds, sound_fold="classic").sound_names == classic.sound_names


def test_gym_make_and_the_fixed_episodes_follow_the_fold():
    register_envs()
    env = gym.make("DynamicAudioGoal-v0", split="test", sounds="unheard", sound_fold=1, episodes="fixed")
    assert classes_of(env) == set(fold_classes(SOUND_CLASSES, 1)["unheard"])
    episodes = env.unwrapped.fixed_episode_set(20)
    assert {sound_class(e.sound) for e in episodes} <= set(fold_classes(SOUND_CLASSES, 1)["unheard"])
    # The same fold's fixed episodes are the same for every model (they depend on the sounds alone).
    again = gym.make("DAVNav-Small-Dynamic-v0", split="test", sounds="unheard", sound_fold=1)
    assert [e.sound for e in again.unwrapped.fixed_episode_set(20)] == [e.sound for e in episodes]


@pytest.mark.parametrize("bad", [5, -1, "x", True, 1.5])
def test_a_bad_fold_is_refused_in_one_line_naming_the_field(bad):
    with pytest.raises(InputError) as error:
        AudioGoalEnv("replica_like", sounds="heard", sound_fold=bad)
    assert "sound_fold must be a sound fold 0-4 or 'classic'" in str(error.value)
    assert "\n" not in str(error.value)


def test_a_bank_keeps_its_own_fold_and_sound_splits_have_no_scene_names():
    bank = SoundBank.default(fold=2)
    assert AudioGoalEnv("replica_like", sounds=bank, sound_split="unheard").sound_fold == 2
    with pytest.raises(InputError, match="a SoundBank has its own fold"):
        AudioGoalEnv("replica_like", sounds=bank, sound_fold=4)
    with pytest.raises(ValueError, match="'train' is a scene split: the training sounds are 'heard'"):
        AudioGoalEnv("replica_like", sounds="train")


def test_evaluation_conditions_keep_the_models_fold_and_the_config_records_its_classes():
    config = env_config_for("davnav", sound_fold=4)
    unheard = config.for_condition(Condition("unheard", "clean", "test"))
    val = config.for_condition(Condition("unheard", "clean", "val"))
    assert unheard.kwargs["sound_fold"] == val.kwargs["sound_fold"] == 4
    assert (unheard.kwargs["sounds"], val.kwargs["sounds"]) == ("unheard", "val")
    record = config.sound_classes()
    assert record == {"fold": 4, "classes": fold_classes(SOUND_CLASSES, 4)}
    assert env_config_for("davnav").sound_classes()["classes"]["unheard"] == ["bell", "bird", "knock"]


def test_train_config_and_its_files_record_the_fold():
    from sb3_davnav.training.config import train_config

    cfg = train_config("davnav", sound_fold=2, timesteps=0)
    assert cfg.env.kwargs["sound_fold"] == 2
    data = cfg.to_json()
    assert data["sounds"] == {"fold": 2, "classes": fold_classes(SOUND_CLASSES, 2)}
    assert cfg.metadata()["sounds"]["classes"]["unheard"] == fold_classes(SOUND_CLASSES, 2)["unheard"]
    assert "sound_fold" not in train_config("davnav", timesteps=0).env.kwargs  # classic: today's kwargs
    with pytest.raises(InputError, match="sound_fold must be a sound fold"):
        train_config("davnav", sound_fold=9)


def test_the_command_line_and_zoo_files_reach_the_env(tmp_path):
    from sb3_davnav.cli import _agent_specs, _train_config_from_args, build_parser

    parser = build_parser()
    cfg = _train_config_from_args(parser.parse_args(["train", "--sound-fold", "3", "--timesteps", "0"]))
    assert cfg.env.kwargs["sound_fold"] == 3
    cfg = _train_config_from_args(parser.parse_args(
        ["train", "--config", "zoo_configs/davnav_small.yml", "--sound-fold", "1", "--timesteps", "0"]))
    assert cfg.env.kwargs["sound_fold"] == 1
    zoo = tmp_path / "fold.yml"
    text = open("zoo_configs/davnav_small.yml").read().replace("    scenes: replica_like\n",
                                                                "    scenes: replica_like\n    sound_fold: 4\n", 1)
    zoo.write_text(text)
    cfg = _train_config_from_args(parser.parse_args(["train", "--config", str(zoo), "--timesteps", "0"]))
    assert cfg.env.kwargs["sound_fold"] == 4 and cfg.env.make().unwrapped.sound_fold == 4
    zoo.write_text(text.replace("sound_fold: 4", "sound_fold: 7"))
    with pytest.raises(InputError, match="env_kwargs: sound_fold must be a sound fold 0-4"):
        _train_config_from_args(parser.parse_args(["train", "--config", str(zoo), "--timesteps", "0"])).check_env()
    (spec,) = _agent_specs(["random"], parser.parse_args(["evaluate", "random", "--sound-fold", "2"]))
    assert spec.env.kwargs["sound_fold"] == 2
    with pytest.raises(InputError, match="--sound-fold must be a sound fold 0-4"):
        _agent_specs(["random"], parser.parse_args(["evaluate", "random", "--sound-fold", "six"]))
