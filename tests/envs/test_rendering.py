"""render() keeps one frame size per env (the scene source's largest plan), so that video
recorders that span episodes, and so scenes, work: SB3's VecVideoRecorder and Gymnasium's
RecordVideo."""

from __future__ import annotations

import re
import subprocess

import gymnasium as gym
import numpy as np
import pytest

import sb3_davnav  # noqa: F401  (registers the env ids)
from sb3_davnav.datasets.embedded import FAMILIES
from sb3_davnav.world.floorplan import generate_floorplan, largest_plan_side
from sb3_davnav.world.topdown import BACKGROUND_COLOUR, pad_image, topdown_shape, video_shape


@pytest.mark.parametrize("family, seeds", [("replica_like", 40), ("mp3d_like", 6)])
def test_the_largest_plan_side_bounds_the_generated_plans(family, seeds):
    params = FAMILIES[family].params
    bound = largest_plan_side(params)
    sides = [max(p.width, p.length) for p in (generate_floorplan(params, seed) for seed in range(seeds))]
    assert max(sides) <= bound
    assert bound <= np.sqrt(2 * params.max_area) + 2 * params.grid_size  # not a loose bound


def test_pad_image_centres_an_image_and_refuses_a_larger_one():
    image = np.full((3, 4, 3), 7, dtype=np.uint8)
    padded = pad_image(image, (5, 8))
    assert padded.shape == (5, 8, 3) and (padded[1:4, 2:6] == 7).all()
    assert tuple(padded[0, 0]) == tuple(BACKGROUND_COLOUR)
    with pytest.raises(ValueError, match="a 3x4 image does not fit a 2x8 canvas"):
        pad_image(image, (2, 8))


def test_frames_keep_one_size_across_scenes():
    env = gym.make("AudioGoal-v0", render_mode="rgb_array", max_episode_steps=2)
    side = largest_plan_side(FAMILIES["replica_like"].params)
    expected = (*video_shape(topdown_shape(side, side)), 3)
    assert expected[0] % 16 == 0 and expected[1] % 16 == 0 and expected[0] >= topdown_shape(side, side)[0]
    plans, shapes = set(), set()
    for seed in range(6):
        env.reset(seed=seed)
        plans.add((env.unwrapped.scene.plan.width, env.unwrapped.scene.plan.length))
        shapes.add(env.render().shape)
        env.step(0)
        shapes.add(env.render().shape)
    env.close()
    assert len(plans) >= 3 and shapes == {expected}


def test_gymnasium_record_video_mp4_plays_in_browsers(tmp_path):
    """RecordVideo's mp4 has even sides and yuv420p (odd sides fall back to yuv444p, which
    browsers and QuickTime refuse)."""
    pytest.importorskip("moviepy")
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(gym.make("AudioGoal-v0", render_mode="rgb_array", max_episode_steps=3),
                      str(tmp_path / "videos"), episode_trigger=lambda episode: episode == 0, disable_logger=True)
    env.reset(seed=0)
    for _ in range(3):
        env.step(1)
    env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(video)],
                           capture_output=True, text=True).stderr
    stream = next(line for line in probe.splitlines() if "Video:" in line)
    width, height = map(int, re.search(r"(\d{2,5})x(\d{2,5})", stream).groups())
    assert width % 2 == 0 and height % 2 == 0 and "yuv420p" in stream, stream


@pytest.mark.slow
def test_sb3_and_gymnasium_video_recorders_record_across_scenes(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo
    from stable_baselines3.common.vec_env import DummyVecEnv, VecVideoRecorder

    def make() -> gym.Env:
        return gym.make("AudioGoal-v0", render_mode="rgb_array", max_episode_steps=2)

    # Nine steps of two-step episodes: five scenes in one video.
    venv = VecVideoRecorder(
        DummyVecEnv([make]), str(tmp_path / "sb3"), record_video_trigger=lambda step: step == 0, video_length=9
    )
    venv.seed(0)
    venv.reset()
    for _ in range(10):
        venv.step(np.array([1]))
    venv.close()
    (sb3_video,) = (tmp_path / "sb3").glob("*.mp4")
    assert sb3_video.stat().st_size > 0

    env = RecordVideo(make(), str(tmp_path / "gym"), step_trigger=lambda step: step == 0, video_length=9,
                      disable_logger=True)
    env.reset(seed=0)
    for _ in range(10):
        _, _, terminated, truncated, _ = env.step(1)
        if terminated or truncated:
            env.reset()
    env.close()
    (gym_video,) = (tmp_path / "gym").glob("*.mp4")
    assert gym_video.stat().st_size > 0
