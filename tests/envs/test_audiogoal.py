"""The AudioGoal environments: spaces, conformance, dynamics, rewards, metrics, episodes
(the oracle is test_oracle.py's)."""

from __future__ import annotations

import itertools
import warnings

import gymnasium as gym
import numpy as np
import pytest

import sb3_davnav  # noqa: F401  (registers the ids)
from sb3_davnav.datasets.embedded import EmbeddedSceneSource
from sb3_davnav.datasets.episodes import load_episodes, make_episode_set, save_episodes
from sb3_davnav.envs import MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT, AudioGoalEnv
from sb3_davnav.envs.scenarios import ScenarioConfig, spec_augment


@pytest.mark.parametrize(
    "family, shape", [("replica_like", (65, 69, 2)), ("mp3d_like", (65, 26, 2))]
)
def test_observation_spaces_shapes_and_dtypes(family, shape):
    env = gym.make("AudioGoal-v0", scenes=family)
    obs, info = env.reset(seed=0)
    assert env.observation_space["depth"].shape == (128, 128, 1)
    assert env.observation_space["spectrogram"].shape == shape
    for key, space in env.observation_space.spaces.items():
        assert obs[key].dtype == np.float32 and obs[key].shape == space.shape
        assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
        assert space.contains(obs[key]), key
    assert env.action_space == gym.spaces.Discrete(4)
    assert set(info) >= {"agent_node", "agent_heading", "source_node", "collision"}


@pytest.mark.parametrize("env_id", ["AudioGoal-v0", "DynamicAudioGoal-v0"])
def test_gymnasium_and_sb3_env_checkers_pass(env_id):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make(env_id, complex_scenarios=True, max_episode_steps=30)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SB3 warns about float 3-D boxes: expected
        gym_check(env.unwrapped, skip_render_check=True)
        sb3_check(env.unwrapped, warn=False)


def test_same_seed_same_episode_observations_and_metrics():
    def rollout():
        env = gym.make("DynamicAudioGoal-v0", complex_scenarios=True, max_episode_steps=40)
        obs, _ = env.reset(seed=123)
        rng = np.random.default_rng(5)
        seen = [obs["spectrogram"].copy()]
        infos = []
        for _ in range(40):
            obs, r, term, trunc, info = env.step(int(rng.integers(4)))
            seen.append(obs["spectrogram"].copy())
            infos.append((info["agent_node"], info["source_node"], r))
            if term or trunc:
                break
        return seen, infos, info

    a, b = rollout(), rollout()
    assert len(a[0]) == len(b[0])
    assert all(np.array_equal(x, y) for x, y in zip(a[0], b[0]))
    assert a[1] == b[1]
    assert {k: a[2][k] for k in ("spl", "dspl")} == {k: b[2][k] for k in ("spl", "dspl")}


def test_actions_move_turn_and_collide_as_soundspaces():
    env = AudioGoalEnv("replica_like")
    env.reset(seed=1)
    scene = env.scene
    heading = env.agent_heading
    env.step(TURN_LEFT)
    assert env.agent_heading == (heading + 90) % 360
    env.step(TURN_RIGHT)
    env.step(TURN_RIGHT)
    assert env.agent_heading == (heading - 90) % 360
    # Walk forward until blocked: the last forward step is a collision and stays put.
    for _ in range(200):
        before = env.agent_node
        nb = scene.forward_neighbor(before, env.agent_heading)
        _, _, _term, _trunc, info = env.step(MOVE_FORWARD)
        if nb is None:
            assert info["collision"] and env.agent_node == before
            break
        assert env.agent_node == nb and not info["collision"]
    else:
        pytest.fail("never reached a wall")


def test_reward_is_slack_plus_scaled_progress_plus_success_bonus():
    env = AudioGoalEnv("replica_like")
    env.reset(seed=3)
    scene = env.scene
    while True:
        action = env.oracle_action()
        d_prev = scene.geodesic_distance(env.agent_node, env.source.node)
        _, reward, term, trunc, info = env.step(action)
        d_now = scene.geodesic_distance(env.agent_node, env.source.node)
        expected = -0.01 + (d_prev - d_now) + (10.0 if term and info["success"] else 0.0)
        assert reward == pytest.approx(expected)
        if term or trunc:
            break
    assert info["success"] == 1.0 and info["is_success"] is True


def test_moving_source_follows_graph_edges_one_node_at_a_time():
    env = AudioGoalEnv("replica_like", dynamic=True, dynamic_fraction=1.0, move_probability=1.0)
    env.reset(seed=0)
    scene = env.scene
    for _ in range(30):
        env.step(TURN_LEFT)
    traj = env.source.trajectory
    assert len(traj) == 31
    for a, b in itertools.pairwise(traj):
        assert scene.hops[a, b] == 1
    # STOP never moves the source.
    node = env.source.node
    env.step(STOP)
    assert env.source.node == node


def test_episode_ends_on_stop_or_after_max_steps_with_metrics():
    env = gym.make("AudioGoal-v0", max_episode_steps=7)
    env.reset(seed=0)
    for _ in range(7):
        _, _, term, trunc, info = env.step(TURN_LEFT)
    assert trunc and not term
    for key in ("success", "spl", "sna", "dspl", "dsna", "num_actions", "path_length", "geodesic_start", "is_success"):
        assert key in info
    assert info["success"] == 0.0 and info["num_actions"] == 7 and info["path_length"] == 0.0
    env.reset(seed=0)
    _, _, term, trunc, info = env.step(STOP)
    assert term and info["num_actions"] == 1


def test_episode_sampling_respects_soundspaces_filters():
    env = AudioGoalEnv("replica_like")
    ratios = []
    for seed in range(30):
        env.reset(seed=seed)
        ep = env.episode
        scene = env.scene
        hops = scene.hops[ep.start_node, ep.source_node]
        assert hops >= 4
        ratios.append(hops * scene.grid_size / scene.euclidean_distance(ep.start_node, ep.source_node))
    assert np.mean(np.array(ratios) > 1.1) > 0.5


def test_fixed_evaluation_sets_are_reproducible_and_round_trip_as_json_gz(tmp_path, run_oracle):
    source = EmbeddedSceneSource("replica_like")
    from sb3_davnav.world.sounds import SoundBank

    sounds = SoundBank.default().names("unheard")
    a = make_episode_set(source, "val", sounds, dynamic=True, complex_scenarios=ScenarioConfig())
    b = make_episode_set(source, "val", sounds, dynamic=True, complex_scenarios=ScenarioConfig())
    assert len(a) == 500 and a == b
    assert len(make_episode_set(source, "test", sounds)) == 1000
    assert {ep.scene_index for ep in a} == set(range(4))
    path = tmp_path / "val.json.gz"
    save_episodes(a[:20], path, source)
    loaded = load_episodes(path, source)
    assert loaded == a[:20]
    # Replaying a loaded episode gives the same metrics as the original.
    env = AudioGoalEnv("replica_like", split="val", sounds="unheard", dynamic=True, complex_scenarios=True)
    m1 = run_oracle(env, options={"episode": a[3]})[3]
    m2 = run_oracle(env, options={"episode": loaded[3]})[3]
    assert m1 == m2


def test_bad_kwargs_name_the_field_and_the_allowed_values():
    with pytest.raises(ValueError, match="scenes must be one of"):
        AudioGoalEnv("habitat")
    with pytest.raises(ValueError, match="split must be one of"):
        AudioGoalEnv(split="dev")
    with pytest.raises(ValueError, match="sounds must be one of"):
        AudioGoalEnv(sounds="all")
    with pytest.raises(ValueError, match="move_probability"):
        AudioGoalEnv(dynamic=True, move_probability=1.5)
    with pytest.raises(ValueError, match="action_space must be one of"):
        gym.make("AudioGoal-v0", action_space="joystick")
    with pytest.raises(ValueError, match="maps must be a subset"):
        gym.make("AudioGoal-v0", maps=["semantic"])
    with pytest.raises(ValueError, match="render_mode"):
        AudioGoalEnv(render_mode="human")


def test_complex_scenarios_draw_second_sound_distractor_and_never_use_training_sounds():
    from sb3_davnav.world.sounds import SoundBank

    heard = set(SoundBank.default().names("heard"))
    env = AudioGoalEnv("replica_like", split="test", sounds="unheard", complex_scenarios=True)
    seconds = distractors = 0
    for seed in range(40):
        env.reset(seed=seed)
        sc = env.scenario
        used = {env.episode.sound, sc.second_sound, sc.distractor_sound} - {None}
        assert not used & heard
        seconds += sc.second_sound is not None
        if sc.distractor_node is not None:
            distractors += 1
            assert sc.distractor_node not in (env.agent_node, env.source.node)
            assert sc.distractor_sound not in (env.episode.sound, sc.second_sound)
    assert 8 <= seconds <= 32 and 8 <= distractors <= 32


def test_spec_augment_masks_with_the_mean():
    rng = np.random.default_rng(0)
    spec = rng.random((65, 69, 2)).astype(np.float32)
    modes = set()
    for _ in range(50):
        out, mode = spec_augment(spec, rng, 12, 32)
        modes.add(mode)
        changed = out != spec
        if mode == "none":
            assert not changed.any()
        else:
            assert np.allclose(out[changed], spec.mean())
        if mode == "frequency":
            assert not changed.all(axis=(0, 2)).any() or changed.any()
            rows = np.flatnonzero(changed.any(axis=(1, 2)))
            assert len(rows) <= 11
    assert modes == {"none", "frequency", "time", "both"}


def test_render_draws_the_agent_source_and_optimal_paths():
    env = gym.make("DynamicAudioGoal-v0", render_mode="rgb_array", dynamic_fraction=1.0, move_probability=1.0)
    env.reset(seed=2)
    for _ in range(5):
        env.step(env.unwrapped.oracle_action())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    colours = {tuple(c) for c in frame.reshape(-1, 3)[::7]}
    assert (40, 80, 230) in colours and (220, 40, 40) in colours and (40, 170, 60) in colours


def test_episodes_record_to_video_with_gymnasium_record_video(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = gym.make("AudioGoal-v0", render_mode="rgb_array", max_episode_steps=6)
    env = RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda i: True, disable_logger=True)
    env.reset(seed=0)
    for _ in range(6):
        _, _, terminated, truncated, _ = env.step(TURN_LEFT)
        if terminated or truncated:
            break
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 0


def test_fixed_episode_set_prefixes_match_the_replayed_set():
    env = AudioGoalEnv("replica_like", split="val", sounds="val", dynamic=True)
    full = env.fixed_episode_set()
    assert len(full) == 500 and env.fixed_episode_set(12) == full[:12]
    replay = AudioGoalEnv("replica_like", split="val", sounds="val", dynamic=True, episodes="fixed")
    replay.reset(seed=0)
    assert replay.episode == full[0]
    replay.reset()
    assert replay.episode == full[1]


def test_stepping_before_reset_bad_actions_and_bad_reset_options_are_refused():
    from gymnasium.error import ResetNeeded

    from sb3_davnav.envs import make_audiogoal

    for env in (AudioGoalEnv(), make_audiogoal(action_space="waypoints", maps=["geometric"], map_size=32)):
        with pytest.raises(ResetNeeded, match="before step"):
            env.step(0)
        env.reset(seed=0)
        for action in (1.7, "1", True, np.float32(1.0), None, [1, 2]):
            with pytest.raises(TypeError, match="action must be an integer in"):
                env.step(action)
        for action in (-1, env.action_space.n):
            with pytest.raises(ValueError, match="action must be an integer in"):
                env.step(action)
        env.step(np.int64(1))  # numpy integers (as SB3 passes them) are actions
        env.step(np.array(1))
        for options, error, match in (
            ({"episode": "garbage"}, TypeError, "'episode' must be an Episode"),
            ({"episdoe": None}, ValueError, "unknown reset option"),
            ("episode", TypeError, "reset options must be a dict"),
        ):
            with pytest.raises(error, match=match):
                env.reset(options=options)
    env = make_audiogoal(action_space="continuous")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="as numbers"):
        env.step(["1", "0"])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"maps": ["geometric"], "map_size": 600}, r"map_size \(cells of 0\.1 m\) must be an integer in \[8, 512\]"),
        ({"maps": ["acoustic"], "acoustic_map_size": 10**5}, r"acoustic_map_size .* in \[1, 128\], got 100000"),
        ({"action_space": "waypoints", "waypoint_grid": 1001}, r"waypoint_grid must be an integer in \[3, 31\]"),
        ({"action_space": "waypoints", "waypoint_grid": 4}, r"waypoint_grid must be an odd integer in \[3, 31\]"),
        ({"max_episode_steps": 10**9}, r"max_episode_steps .* in \[1, 100000\], got 1000000000"),
        ({"map_size": 64.0, "maps": ["geometric"]}, r"map_size .* must be an integer"),
    ],
)
def test_size_kwargs_are_bounded_before_anything_is_allocated(kwargs, match):
    from sb3_davnav.envs import make_audiogoal

    with pytest.raises((ValueError, TypeError), match=match):  # a float size: a TypeError
        make_audiogoal(**kwargs)


def test_sounds_takes_a_folder_of_wav_files_with_an_optional_split_file(wav_folder, tmp_path):
    import json

    env = gym.make("AudioGoal-v0", sounds=str(wav_folder), sound_split="val")
    bank = env.unwrapped.bank
    assert env.unwrapped.sound_names == bank.names("val") and len(bank) == 9
    assert gym.make("AudioGoal-v0", sounds=wav_folder).unwrapped.bank is bank  # read once per process
    split_file = tmp_path / "splits.json"
    split_file.write_text(json.dumps({"heard": ["tone_01", "hum_01"], "unheard": ["whistle_02"]}))
    env = gym.make("AudioGoal-v0", sounds=str(wav_folder), sound_split_file=str(split_file))
    assert env.unwrapped.sound_names == ["hum_01", "tone_01"]
    with pytest.raises(ValueError, match="sound_split_file needs sounds=<a folder of wav files>"):
        AudioGoalEnv(sounds="heard", sound_split_file=str(split_file))
    variants = AudioGoalEnv(sounds="unheard", sound_split_rule="variants")
    assert len({n.rsplit("_", 1)[0] for n in variants.sound_names}) == 17  # unseen variants of every class
