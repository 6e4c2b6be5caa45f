"""Maps and action spaces: conformance, the planner, continuous actions (the waypoint oracle: test_oracle.py)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import sb3_davnav  # noqa: F401
from sb3_davnav.envs import AudioGoalEnv
from sb3_davnav.envs.wrappers import (
    ContinuousActions,
    GeometricMapObservation,
    WaypointActions,
    geometric_mapper,
)


@pytest.mark.parametrize("family", ["replica_like", "mp3d_like"])
@pytest.mark.parametrize(
    "kwargs",
    [
        {"action_space": "raw", "maps": ["geometric"]},
        {"action_space": "waypoints", "maps": ["geometric"]},
        {"action_space": "waypoints", "waypoint_grid": 9, "maps": ["geometric", "acoustic"]},
    ],
)
def test_check_env_passes_for_raw_and_waypoint_forms(family, kwargs):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make("DynamicAudioGoal-v0", scenes=family, map_size=64, max_episode_steps=20, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gym_check(env, skip_render_check=True)
        sb3_check(env, warn=False)
    obs, _ = env.reset(seed=0)
    assert obs["geometric_map"].shape == (64, 64, 2)
    if kwargs["action_space"] == "waypoints":
        k = kwargs.get("waypoint_grid", 3) ** 2
        assert env.action_space == gym.spaces.Discrete(k)
        assert obs["action_mask"].shape == (k,) and obs["action_mask"][k // 2] == 1.0
    if "acoustic" in kwargs["maps"]:
        assert obs["acoustic_map"].shape == (20, 20, 1)
        assert obs["acoustic_map"][10, 10, 0] > 0, "the agent's own cell holds what it hears"


def test_waypoint_step_sums_primitive_rewards_and_counts_primitive_actions():
    env = AudioGoalEnv("replica_like", reward_scale=0.25)
    wrapped = WaypointActions(GeometricMapObservation(env, map_size=32), grid=3)
    obs, _ = wrapped.reset(seed=4)
    # Waypoint 1 is straight ahead, 3 to the left, 5 to the right, 7 behind.
    before = env.num_steps
    start = env.agent_node
    scene = env.scene
    ahead_open = scene.forward_neighbor(start, env.agent_heading) is not None and obs["action_mask"][1] == 1
    obs, reward, term, _trunc, info = wrapped.step(1 if ahead_open else 7)
    primitive = env.num_steps - before
    assert 1 <= primitive <= 10
    assert info["num_actions"] == primitive
    # Rewards: slack per primitive step plus 0.25 x progress over the whole waypoint.
    d0 = scene.geodesic_distance(start, env.source.node)
    d1 = scene.geodesic_distance(env.agent_node, env.source.node)
    assert reward == pytest.approx(-0.01 * primitive + 0.25 * (d0 - d1))
    # The centre waypoint is STOP.
    _, _, term, _, info = wrapped.step(4)
    assert term and info["num_actions"] == primitive + 1


def test_waypoint_geometry_follows_the_agent_heading():
    env = AudioGoalEnv("replica_like")
    wrapped = WaypointActions(env, grid=3)
    wrapped.reset(seed=0)
    ci, cj = env.scene.cells[env.agent_node]
    env.agent_heading = 90  # facing north: ahead is +y, right is +x
    assert wrapped.waypoint_cell(1) == (ci, cj + 1)
    assert wrapped.waypoint_cell(5) == (ci + 1, cj)
    assert wrapped.waypoint_cell(3) == (ci - 1, cj)
    assert wrapped.waypoint_cell(7) == (ci, cj - 1)
    assert wrapped.waypoint_cell(0) == (ci - 1, cj + 1)
    env.agent_heading = 0  # facing east: ahead is +x, right is -y
    assert wrapped.waypoint_cell(1) == (ci + 1, cj)
    assert wrapped.waypoint_cell(5) == (ci, cj - 1)


def test_mask_hides_waypoints_the_agent_knows_to_be_blocked():
    env = gym.make("AudioGoal-v0", action_space="waypoints", waypoint_grid=9, maps=["geometric"])
    rng = np.random.default_rng(0)
    masked_seen = False
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for _ in range(15):
            mask = obs["action_mask"]
            masked_seen |= (mask == 0).any()
            obs, _, term, trunc, _ = env.step(int(rng.choice(np.flatnonzero(mask))))
            if term or trunc:
                break
    assert masked_seen


def test_explored_geometric_map_matches_the_floor_plan_within_one_cell():
    env = AudioGoalEnv("replica_like", split="train")
    wrapped = GeometricMapObservation(env, map_size=64)
    wrapped.reset(seed=0)
    scene = env.scene
    maps = geometric_mapper(wrapped)
    hook = maps._on_step
    env.num_steps = 1  # mid-episode: the hook keeps the map (it clears it on step 0)
    # Look around from every node: the map then holds everything the depth camera can see.
    for node in range(scene.num_nodes):
        env.agent_node = node
        for heading in (0, 90, 180, 270):
            env.agent_heading = heading
            hook(env)
    occ = maps.mapper.occupancy()
    cell = maps.mapper.cell_size
    iy, ix = np.nonzero(occ)
    centres = maps.mapper.cell_centre(iy, ix)
    plan = scene.plan

    def dist_to_obstacles(xy: np.ndarray) -> np.ndarray:
        best = np.full(len(xy), np.inf)
        for x0, y0, x1, y1 in plan.walls:
            px = np.clip(xy[:, 0], min(x0, x1), max(x0, x1))
            py = np.clip(xy[:, 1], min(y0, y1), max(y0, y1))
            best = np.minimum(best, np.hypot(xy[:, 0] - px, xy[:, 1] - py))
        for f in plan.furniture:
            if not 0.5 <= f.height:
                continue
            dx = np.maximum(np.maximum(f.x0 - xy[:, 0], xy[:, 0] - f.x1), 0)
            dy = np.maximum(np.maximum(f.y0 - xy[:, 1], xy[:, 1] - f.y1), 0)
            best = np.minimum(best, np.hypot(dx, dy))
        return best

    # Every obstacle cell lies on a wall or a piece of furniture 0.5 m or taller.
    assert len(centres) > 100
    assert dist_to_obstacles(centres).max() <= 1.5 * cell
    # Every piece of furniture between 0.5 and 2 m that is visible shows up.
    for f in plan.furniture:
        if 0.5 <= f.height <= 2.0:
            near = (
                (centres[:, 0] > f.x0 - cell)
                & (centres[:, 0] < f.x1 + cell)
                & (centres[:, 1] > f.y0 - cell)
                & (centres[:, 1] < f.y1 + cell)
            )
            assert near.any(), f
    # Low furniture (below 0.5 m) is no obstacle: its interior stays free.
    for f in plan.furniture:
        if f.height < 0.5:
            inner = maps.mapper.is_free(np.array([[(f.x0 + f.x1) / 2, (f.y0 + f.y1) / 2]]))
            assert inner.all()


def test_continuous_actions_discretise_as_algorithm_3():
    d = ContinuousActions.discretise
    assert d(1.25, 1.25 + 0.2, 0.5) == 1.25  # below half a cell: stay
    assert d(1.25, 1.25 + 0.3, 0.5) == 1.75  # past half a cell: one step
    assert d(1.25, 1.25 + 0.7, 0.5) == 1.75  # one whole step, remainder 0.2 < 0.25
    assert d(1.25, 1.25 + 0.8, 0.5) == 2.25  # one whole step, remainder 0.3 > 0.25
    assert d(1.25, 1.25 + 1.3, 0.5) == 2.75
    assert d(1.25, 1.25 - 0.3, 0.5) == 0.75
    env = gym.make("AudioGoal-v0", action_space="continuous", maps=["geometric"], map_size=32)
    # SB3's normalised box; the thesis's units through (a0 + 1) / 2 metres and 90 * a1 degrees.
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    units = ContinuousActions.thesis_units
    assert units([-1.0, -1.0]) == (0.0, -90.0) and units([1.0, 0.5]) == (1.0, 45.0) and units([3, 0]) == (1.0, 0.0)
    env.reset(seed=2)
    base = env.unwrapped
    steps = base.num_steps
    # A tiny velocity (0.1 m) is an idle step: time passes, the agent stays.
    node = base.agent_node
    _, reward, _, _, _info = env.step(np.array([-0.8, 0.0], np.float32))
    assert base.agent_node == node and base.num_steps == steps + 1 and reward == pytest.approx(-0.01)
    # Walking straight ahead at full speed moves forward when the way is open.
    ahead = base.scene.forward_neighbor(base.agent_node, base.agent_heading)
    env.step(np.array([1.0, 0.0], np.float32))
    if ahead is not None:
        assert base.agent_node != node
