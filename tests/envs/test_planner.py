"""The agent's map and what is computed once from it: a pose already pasted this episode
leaves the map as it is (the map equals one updated at every primitive step), the waypoint
mask served from its cache is the mask computed afresh, the one-point free test is the array
one, and the modules SubprocVecEnv's workers are preloaded with exist."""

from __future__ import annotations

import importlib

import gymnasium as gym
import numpy as np

import sb3_davnav  # noqa: F401
from sb3_davnav.envs.audiogoal import bare_env
from sb3_davnav.envs.kinds import WORKER_MODULES
from sb3_davnav.envs.mapping import GeometricMapper
from sb3_davnav.envs.planner import MAP_CELL
from sb3_davnav.envs.wrappers import WaypointActions, geometric_mapper


def _waypoint_env(seed: int = 0):
    env = gym.make("DynamicAudioGoal-v0", action_space="waypoints", maps=["geometric"], map_size=32,
                   max_episode_steps=60)
    env.reset(seed=seed)
    return env


def test_the_map_that_skips_seen_poses_is_the_map_updated_at_every_step():
    env = _waypoint_env(3)
    base, maps = bare_env(env), geometric_mapper(env)
    shadow: dict = {}

    def every_step(e) -> None:  # a second map, updated at every primitive step
        if e.num_steps == 0 or "map" not in shadow:
            m = maps.mapper
            shadow["map"] = GeometricMapper(m.map_size, MAP_CELL, m.origin_xy)
        ego = maps.mapper.projector.ego_map(e.scene.depth(e.agent_node, e.agent_heading)).astype(np.uint8)
        shadow["map"].update(None, tuple(e.scene.positions[e.agent_node]), e.agent_heading, ego=ego)

    base.step_hooks.append(every_step)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    versions, skipped = [], 0
    for _ in range(120):
        before = maps.version
        action = int(rng.choice(np.flatnonzero(obs["action_mask"])))
        obs, _, terminated, truncated, _ = env.step(action)
        np.testing.assert_array_equal(maps.mapper.grid, shadow["map"].grid)
        skipped += maps.version == before
        versions.append(maps.version)
        if terminated or truncated:
            obs, _ = env.reset(seed=int(rng.integers(1000)))
    assert skipped > 0  # STOPs, idle steps and turns back leave the version as it was
    assert versions == sorted(versions)


def test_the_cached_waypoint_mask_is_the_mask_computed_afresh():
    env = _waypoint_env(1)
    wrapper = env.get_wrapper_attr("action_mask").__self__
    assert isinstance(wrapper, WaypointActions)
    base = bare_env(env)
    rng = np.random.default_rng(1)
    obs, _ = env.reset(seed=1)
    for _ in range(80):
        served = wrapper.action_mask()
        ci, cj = (int(v) for v in base.scene.cells[base.agent_node])
        fresh = wrapper._compute_mask(ci, cj, base.agent_heading // 90 % 4)
        np.testing.assert_array_equal(served, fresh)
        np.testing.assert_array_equal(obs["action_mask"], fresh)
        served[:] = 0  # a caller writing into the mask it got does not change the next one
        assert wrapper.action_mask().sum() >= 1
        obs, _, terminated, truncated, _ = env.step(int(rng.choice(np.flatnonzero(obs["action_mask"]))))
        if terminated or truncated:
            obs, _ = env.reset(seed=int(rng.integers(1000)))


def test_the_one_point_free_test_is_the_array_one():
    env = _waypoint_env(2)
    rng = np.random.default_rng(2)
    for _ in range(30):  # walk (never STOP, the centre) to see some obstacles
        _, _, terminated, truncated, _ = env.step(int(rng.choice([0, 1, 2, 3, 5, 6, 7, 8])))
        if terminated or truncated:
            break
    mapper = geometric_mapper(env).mapper
    side = mapper.map_size * mapper.cell_size
    points = rng.uniform(-1.0, side + 1.0, size=(2000, 2))
    # Cell borders too, where the floor's rounding decides.
    points[:200] = mapper.origin_xy + np.round(points[:200] / mapper.cell_size) * mapper.cell_size
    array = mapper.is_free(points)
    assert array.any() and not array.all()
    assert [mapper.is_free_point(float(x), float(y)) for x, y in points] == list(array)


def test_the_worker_modules_exist():
    for name in WORKER_MODULES:
        importlib.import_module(name)
