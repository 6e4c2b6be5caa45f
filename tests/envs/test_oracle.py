"""The shortest-path oracle (envs/oracle.py): raw and waypoint actions on shortest paths,
and its action in ``info`` for training (``oracle_actions=True``)."""

from __future__ import annotations

import gymnasium as gym
import pytest

import sb3_davnav  # noqa: F401  (registers the ids)


def test_oracle_succeeds_on_static_episodes_with_spl_one(run_oracle):
    env = gym.make("AudioGoal-v0", scenes="replica_like")
    for seed in range(5):
        _, _, steps, info = run_oracle(env, seed=seed)
        assert info["success"] == 1.0
        assert info["spl"] == pytest.approx(1.0)
        assert info["dspl"] == pytest.approx(info["spl"]) and info["dsna"] == pytest.approx(info["sna"])
        assert info["num_actions"] == steps
        assert info["geodesic_start"] >= 4 * 0.5
        assert 0.0 < info["sna"] <= 1.0


def test_oracle_catches_moving_sources_with_dspl_in_unit_interval(run_oracle):
    env = gym.make("DynamicAudioGoal-v0", scenes="replica_like", dynamic_fraction=1.0)
    moved = 0
    for seed in range(6):
        _, _, _steps, info = run_oracle(env, seed=seed)
        assert info["success"] == 1.0
        assert 0.0 < info["dspl"] <= 1.0 and 0.0 < info["dsna"] <= 1.0
        moved += len(env.unwrapped.source.trajectory) > 1
    assert moved > 0, "sources move with probability 0.3 per step"


@pytest.mark.parametrize("grid", [3, 9])
def test_waypoint_oracle_succeeds_with_near_optimal_spl(grid):
    env = gym.make("AudioGoal-v0", action_space="waypoints", waypoint_grid=grid, maps=["geometric"])
    spls = []
    for seed in range(6):
        env.reset(seed=seed)
        while True:
            action = env.get_wrapper_attr("oracle_action")()
            _obs, _reward, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        assert info["success"] == 1.0
        spls.append(info["spl"])
    assert min(spls) >= 0.95


def test_oracle_actions_are_the_oracles_and_only_where_asked():
    env = gym.make(
        "DynamicAudioGoal-v0", action_space="waypoints", maps=["geometric"], map_size=32, oracle_actions=True
    )
    _obs, info = env.reset(seed=0)
    for _ in range(30):
        expected = env.get_wrapper_attr("oracle_action")()
        assert info["oracle_action"] == expected
        _obs, _, terminated, truncated, info = env.step(expected)
        if terminated or truncated:
            assert info["success"]
            break
    plain = gym.make("AudioGoal-v0")
    assert "oracle_action" not in plain.reset(seed=0)[1]
    raw = gym.make("AudioGoal-v0", oracle_actions=True)
    _, info = raw.reset(seed=0)
    assert info["oracle_action"] == raw.unwrapped.oracle_action()
    with pytest.raises(ValueError, match="continuous"):
        gym.make("AudioGoal-v0", action_space="continuous", oracle_actions=True)
