"""Maps and action spaces for AV-WaN and DAV-Nav, as wrappers of :class:`AudioGoalEnv`.

* :class:`GeometricMapObservation` adds ``geometric_map``: AV-WaN's occupancy map built
  from depth (obstacle between 0.5 and 2.0 m, explored below 2.0 m) on 0.1 m cells, given
  as an egocentric crop, float32 (M, M, 2), the agent at the centre facing up.
* :class:`AcousticMapObservation` adds ``acoustic_map``: the audio intensity heard on each
  cell of the scene grid (new = 0.5 new + 0.5 old), an egocentric crop (A, A, 1).
* :class:`WaypointActions` turns the action space into an S x S lattice of waypoints around
  the agent (``Discrete(S * S)``, see :meth:`WaypointActions.waypoint_offset`; the centre
  is STOP) with an ``action_mask``; a planner on the agent's own map drives up to 10
  primitive steps per decision.
* :class:`ContinuousActions` takes (velocity, angular velocity) and discretises it to grid
  moves (thesis Algorithm 3), with an idle step when the move is below half a cell.

The maps follow the agent through *every* primitive step (a hook on the bare env), while
the observations are computed once per decision.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_davnav.common.errors import InputError
from sb3_davnav.common.validation import check_action, check_int
from sb3_davnav.envs.actions import STOP
from sb3_davnav.envs.audiogoal import bare_env
from sb3_davnav.envs.mapping import AcousticMapper, audio_intensity
from sb3_davnav.envs.oracle import waypoint_oracle_action
from sb3_davnav.envs.planner import MAP_CELL, LatticePlanner, geometric_mapper
from sb3_davnav.world.headings import GRID_STEPS, heading_index

__all__ = [
    "ACOUSTIC_MAP_HIGH",
    "MAP_CELL",
    "AcousticMapObservation",
    "ContinuousActions",
    "GeometricMapObservation",
    "WaypointActions",
    "geometric_mapper",
]

ACOUSTIC_MAP_HIGH = 100.0

# Upper bounds of the size kwargs, so that a typo cannot allocate gigabytes (a map crop is
# map_size^2 cells per observation and per rollout step): 51.2 m of geometric map, 128
# acoustic cells, a 31 x 31 waypoint lattice.
MAX_MAP_SIZE = 512
MAX_ACOUSTIC_MAP_SIZE = 128
MAX_WAYPOINT_GRID = 31


def _dict_space(env: gym.Env) -> spaces.Dict:
    """``env``'s observation space, which these wrappers extend: a Dict."""
    space = env.observation_space
    if not isinstance(space, spaces.Dict):
        raise ValueError(f"these wrappers need a Dict observation space, got {space}")
    return space


class _ObservationAdder(gym.Wrapper):
    """A wrapper that adds one key to the Dict observation."""

    key: str

    def _extra(self) -> np.ndarray:
        raise NotImplementedError

    def full_observation(self) -> dict[str, np.ndarray]:
        obs = dict(self.env.get_wrapper_attr("full_observation")())
        obs[self.key] = self._extra()
        return obs

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        obs = dict(obs)
        obs[self.key] = self._extra()
        return obs, info

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        obs = dict(obs)
        obs[self.key] = self._extra()
        return obs, reward, terminated, truncated, info


class GeometricMapObservation(_ObservationAdder):
    """Adds ``geometric_map``: float32 (map_size, map_size, 2), channel 0 obstacle, 1
    explored, 0.1 m cells, the agent at cell (map_size // 2, map_size // 2) facing up."""

    key = "geometric_map"

    def __init__(self, env: gym.Env, map_size: int = 200) -> None:
        super().__init__(env)
        self.map_size = check_int("map_size (cells of 0.1 m)", map_size, 8, MAX_MAP_SIZE)
        self._maps = geometric_mapper(env)
        self.observation_space = spaces.Dict(
            {**_dict_space(env).spaces, self.key: spaces.Box(0.0, 1.0, (map_size, map_size, 2), np.float32)}
        )

    def _extra(self) -> np.ndarray:
        base = bare_env(self.env)
        xy = base.scene.positions[base.agent_node]
        assert self._maps.mapper is not None
        return self._maps.mapper.egocentric_crop(xy, base.agent_heading, self.map_size)


class AcousticMapObservation(_ObservationAdder):
    """Adds ``acoustic_map``: float32 (size, size, 1) audio intensities on the scene grid
    around the agent, updated with what it hears at each decision (AV-WaN's rule)."""

    key = "acoustic_map"

    def __init__(self, env: gym.Env, map_size: int = 20) -> None:
        super().__init__(env)
        self.map_size = check_int("acoustic_map_size (grid cells)", map_size, 1, MAX_ACOUSTIC_MAP_SIZE)
        self._mapper: AcousticMapper | None = None
        self._scene_name: str | None = None
        self.observation_space = spaces.Dict(
            {
                **_dict_space(env).spaces,
                self.key: spaces.Box(0.0, ACOUSTIC_MAP_HIGH, (map_size, map_size, 1), np.float32),
            }
        )

    def _extra(self) -> np.ndarray:
        base = bare_env(self.env)
        scene = base.scene
        if self._mapper is None or self._scene_name != scene.name or base.num_steps == 0:
            g = scene.grid_size
            side = int(math.ceil(max(scene.plan.width, scene.plan.length) / g))
            self._mapper = AcousticMapper(side, g, (0.0, 0.0))
            self._scene_name = scene.name
        xy = scene.positions[base.agent_node]
        intensity = min(audio_intensity(base.current_audio()), ACOUSTIC_MAP_HIGH)
        self._mapper.update(xy, intensity)
        return self._mapper.egocentric_crop(xy, base.agent_heading, self.map_size)


class WaypointActions(gym.Wrapper):
    """Waypoint actions on an S x S lattice around the agent, with an action mask.

    Action ``a`` is the waypoint ``(row, col) = divmod(a, S)``: ``S // 2 - row`` cells ahead
    and ``col - S // 2`` cells to the right of the agent (row 0 is the farthest ahead, as in
    the egocentric map); the centre ``S * S // 2`` is STOP. A waypoint is masked out when it
    lies outside the map, on an obstacle, or is unreachable on the agent's own map. A
    lattice planner on that map drives at most ``max_primitive_steps`` primitive steps toward
    the waypoint, re-planning after each one; it stops early on arrival, when the waypoint
    turns out unreachable, or when the episode ends. Rewards of the primitive steps are
    summed; metrics count primitive actions and distances.
    """

    def __init__(self, env: gym.Env, grid: int = 3, max_primitive_steps: int = 10) -> None:
        super().__init__(env)
        check_int("waypoint_grid", grid, 3, MAX_WAYPOINT_GRID)
        if grid % 2 == 0:
            raise InputError(f"waypoint_grid must be an odd integer in [3, {MAX_WAYPOINT_GRID}], got {grid!r}")
        if max_primitive_steps < 1:
            raise ValueError(f"max_primitive_steps must be >= 1, got {max_primitive_steps!r}")
        self.grid = grid
        self.max_primitive_steps = int(max_primitive_steps)
        self.stop_index = grid * grid // 2
        self._maps = geometric_mapper(env)
        self._base_env = bare_env(env)
        self._planner = LatticePlanner(self._base_env, self._maps, radius=grid // 2 + 4)
        self._mask_key: tuple | None = None
        self._mask = np.zeros(grid * grid, dtype=np.float32)
        self.action_space = spaces.Discrete(grid * grid)
        self.observation_space = spaces.Dict(
            {**_dict_space(env).spaces, "action_mask": spaces.Box(0.0, 1.0, (grid * grid,), np.float32)}
        )

    # ------------------------------------------------------------- geometry
    def waypoint_offset(self, action: int) -> tuple[int, int]:
        """(cells ahead, cells to the right) of waypoint ``action``."""
        row, col = divmod(int(action), self.grid)
        return self.grid // 2 - row, col - self.grid // 2

    def _cell(self) -> tuple[int, int]:
        base = self._base_env
        return tuple(int(v) for v in base.scene.cells[base.agent_node])  # type: ignore[return-value]

    def waypoint_cell(self, action: int) -> tuple[int, int]:
        """The lattice cell of waypoint ``action`` from the agent's current pose."""
        ahead, right = self.waypoint_offset(action)
        fx, fy = GRID_STEPS[heading_index(self._base_env.agent_heading)]
        ci, cj = self._cell()
        # The agent's right is the forward direction turned clockwise: (fy, -fx).
        return ci + ahead * fx + right * fy, cj + ahead * fy - right * fx

    def action_mask(self) -> np.ndarray:
        """1.0 for the waypoints the agent may choose now, 0.0 for the others (computed once
        per pose and map state: the observation and the oracle both ask for it)."""
        base = self._base_env
        ci, cj = self._cell()
        heading = heading_index(base.agent_heading)
        key = (ci, cj, heading, self._maps.version, len(self._planner.collisions), base.scene.name)
        if key != self._mask_key:
            self._mask, self._mask_key = self._compute_mask(ci, cj, heading), key
        return self._mask.copy()

    def _compute_mask(self, ci: int, cj: int, heading: int) -> np.ndarray:
        dist, _, _ = self._planner.distances(ci, cj)
        mapper = self._maps.mapper
        assert mapper is not None
        g = self._base_env.scene.grid_size
        fx, fy = GRID_STEPS[heading]
        half = self.grid // 2
        mask = np.zeros(self.grid * self.grid, dtype=np.float32)
        for a in range(self.grid * self.grid):
            row, col = divmod(a, self.grid)
            ahead, right = half - row, col - half  # waypoint_cell, inlined
            cell = (ci + ahead * fx + right * fy, cj + ahead * fy - right * fx)
            if cell not in dist:
                continue
            if a == self.stop_index or mapper.is_free_point((cell[0] + 0.5) * g, (cell[1] + 0.5) * g):
                mask[a] = 1.0
        mask[self.stop_index] = 1.0
        return mask

    # ------------------------------------------------------------- gym API
    def full_observation(self) -> dict[str, np.ndarray]:
        obs = dict(self.env.get_wrapper_attr("full_observation")())
        obs["action_mask"] = self.action_mask()
        return obs

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._planner.reset()
        obs = dict(obs)
        obs["action_mask"] = self.action_mask()
        return obs, info

    def step(self, action: Any):
        base = self._base_env
        base.check_can_step()
        action = check_action(action, self.grid * self.grid)
        if action == self.stop_index:
            reward, terminated, truncated, info = base.primitive_step(STOP)
        else:
            taken, reward, terminated, truncated, info = self._planner.walk_to(
                self.waypoint_cell(action), self.max_primitive_steps
            )
            if taken == 0:
                # An unreachable or degenerate choice still costs a step of time.
                reward, terminated, truncated, info = base.idle_step()
        return self.full_observation(), reward, terminated, truncated, dict(info)

    def oracle_action(self) -> int:
        """The shortest-path oracle's waypoint (:func:`~.oracle.waypoint_oracle_action`)."""
        return waypoint_oracle_action(self, self._base_env)


class ContinuousActions(gym.Wrapper):
    """Continuous actions (thesis Algorithm 3): ``[velocity, angular_velocity]``, each in
    [-1, 1] as SB3 expects of a Box (its Gaussian policies start with a standard deviation of
    1 in action units; over the thesis's raw [-90, 90] degrees that explored about one
    degree): velocity ``(a0 + 1) / 2`` in [0, 1] metres, angular velocity ``90 * a1`` in
    [-90, 90] degrees relative to the agent's heading (:meth:`thesis_units`).

    Each action adds ``v * (cos, sin)(heading + w)`` to an accumulated position that starts
    at the agent's node; per axis, the whole grid steps of the difference, plus one more
    when the remainder exceeds half the grid size, give the target node, which the lattice
    planner walks to. When the target is the current node the step is *idle* (time passes,
    the agent stays). With ``auto_stop`` (the thesis's evaluation), STOP is called when the
    agent stands on the source's node.
    """

    def __init__(self, env: gym.Env, auto_stop: bool = True, max_primitive_steps: int = 10) -> None:
        super().__init__(env)
        self.auto_stop = bool(auto_stop)
        self.max_primitive_steps = int(max_primitive_steps)
        self._base_env = bare_env(env)
        self._maps = geometric_mapper(env)
        self._planner = LatticePlanner(self._base_env, self._maps, radius=8)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self._accumulated = np.zeros(2)
        self._discretised = np.zeros(2)

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._planner.reset()
        xy = self._base_env.scene.positions[self._base_env.agent_node]
        self._accumulated, self._discretised = xy.copy(), xy.copy()
        return obs, info

    @staticmethod
    def discretise(current: float, accumulated: float, grid: float) -> float:
        """One axis of Algorithm 3: whole grid steps, plus one past half a cell."""
        delta = accumulated - current
        steps, remainder = divmod(abs(delta), grid)
        sign = 1.0 if delta >= 0 else -1.0
        return current + sign * (steps + (1 if remainder > grid / 2 else 0)) * grid

    @staticmethod
    def thesis_units(action: Any) -> tuple[float, float]:
        """(velocity in metres, angular velocity in degrees) of an action in [-1, 1]^2
        (clipped to it first)."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        return float((a[0] + 1.0) / 2.0), float(90.0 * a[1])

    def step(self, action: Any):
        base = self._base_env
        base.check_can_step()
        scene = base.scene
        a = np.asarray(action)
        if a.dtype.kind not in "iuf":  # strings, bools and objects are no velocities
            raise ValueError(f"action must be [velocity, angular_velocity] as numbers, got {action!r}")
        a = a.astype(np.float64).reshape(-1)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be [velocity, angular_velocity] in [-1, 1], got {action!r}")
        v, w = self.thesis_units(a)
        current = scene.positions[base.agent_node]
        if not np.allclose(current, self._discretised):
            self._accumulated, self._discretised = current.copy(), current.copy()
        angle = math.radians(base.agent_heading + w)
        self._accumulated = self._accumulated + v * np.array([math.cos(angle), math.sin(angle)])
        g = scene.grid_size
        target_xy = np.array(
            [self.discretise(current[k], self._accumulated[k], g) for k in range(2)]
        )
        self._discretised = target_xy
        target = (int(math.floor(target_xy[0] / g)), int(math.floor(target_xy[1] / g)))
        taken, reward, terminated, truncated, info = self._planner.walk_to(target, self.max_primitive_steps)
        if taken == 0:
            reward, terminated, truncated, info = base.idle_step()
        if self.auto_stop and not (terminated or truncated) and base.agent_node == base.source.node:
            r, terminated, truncated, info = base.primitive_step(STOP)
            reward += r
        obs = self.env.get_wrapper_attr("full_observation")()
        return obs, reward, terminated, truncated, dict(info)
