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
* :class:`ExpertActionInfo` puts the oracle's action for each new observation in
  ``info["expert_action"]``, for training recipes that imitate it (training only).
* :class:`ContinuousActions` takes (velocity, angular velocity) and discretises it to grid
  moves (thesis Algorithm 3), with an idle step when the move is below half a cell.

The maps follow the agent through *every* primitive step (a hook on the bare env), while
the observations are computed once per decision.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_davnav.envs.audiogoal import MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT, AudioGoalEnv
from sb3_davnav.envs.mapping import AcousticMapper, GeometricMapper, audio_intensity
from sb3_davnav.world.scene import LRUCache

__all__ = [
    "GeometricMapObservation",
    "AcousticMapObservation",
    "WaypointActions",
    "ContinuousActions",
    "ExpertActionInfo",
    "geometric_mapper",
    "ACOUSTIC_MAP_HIGH",
]

MAP_CELL = 0.1  # metres per geometric-map cell (AV-WaN)
_MAP_MARGIN = 1.0  # metres of map beyond the plan on each side
ACOUSTIC_MAP_HIGH = 100.0
# Unit lattice steps per heading index (east, north, west, south).
_DIRS = ((1, 0), (0, 1), (-1, 0), (0, -1))
# Ego maps (31 x 31 x 2 uint8, about 2 KiB) per (scene, node, heading), process-wide.
_EGO_MAPS = LRUCache(16384)


def _base(env: gym.Env) -> AudioGoalEnv:
    base = env.unwrapped
    if not isinstance(base, AudioGoalEnv):
        raise ValueError(f"these wrappers need an AudioGoalEnv inside, got {type(base).__name__}")
    return base


class _EpisodeMaps:
    """The agent's own geometric map, kept up to date through every primitive step."""

    def __init__(self, base: AudioGoalEnv) -> None:
        self.base = base
        self.mapper: GeometricMapper | None = None
        self.version = 0  # bumped on every map update: planners cache per version
        self._scene_name: str | None = None
        base.step_hooks.insert(0, self._on_step)

    def _origin(self, grid: float) -> float:
        # Put node centres (odd multiples of grid / 2) on map-cell centres.
        k = math.ceil((_MAP_MARGIN + grid / 2) / MAP_CELL - 0.5)
        return grid / 2 - MAP_CELL * (k + 0.5)

    def _on_step(self, env: AudioGoalEnv) -> None:
        scene = env.scene
        if self.mapper is None or self._scene_name != scene.name:
            ox = self._origin(scene.grid_size)
            side = max(scene.plan.width, scene.plan.length) - ox + _MAP_MARGIN
            self.mapper = GeometricMapper(int(math.ceil(side / MAP_CELL)) + 1, MAP_CELL, (ox, ox))
            self._scene_name = scene.name
        elif env.num_steps == 0:  # a new episode in the same scene
            self.mapper.reset()
        x, y = scene.positions[env.agent_node]
        # The ego map depends on the pose only: project each (node, heading) once.
        key = (scene.name, env.agent_node, env.agent_heading)
        ego = _EGO_MAPS.get(key)
        if ego is None:
            ego = self.mapper.projector.ego_map(scene.depth(env.agent_node, env.agent_heading))
            ego = ego.astype(np.uint8)
            _EGO_MAPS.put(key, ego)
        self.mapper.update(None, (x, y), env.agent_heading, ego=ego)
        self.version += 1


def geometric_mapper(env: gym.Env) -> _EpisodeMaps:
    """The geometric map state of ``env``'s bare AudioGoalEnv (created on first use)."""
    base = _base(env)
    maps = getattr(base, "_episode_maps", None)
    if maps is None:
        maps = _EpisodeMaps(base)
        base._episode_maps = maps  # type: ignore[attr-defined]
    return maps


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
        if not isinstance(map_size, int) or map_size < 8:
            raise ValueError(f"map_size must be an integer >= 8 (cells of 0.1 m), got {map_size!r}")
        self.map_size = map_size
        self._maps = geometric_mapper(env)
        self.observation_space = spaces.Dict(
            {**env.observation_space.spaces, self.key: spaces.Box(0.0, 1.0, (map_size, map_size, 2), np.float32)}
        )

    def _extra(self) -> np.ndarray:
        base = _base(self.env)
        xy = base.scene.positions[base.agent_node]
        assert self._maps.mapper is not None
        return self._maps.mapper.egocentric_crop(xy, base.agent_heading, self.map_size)


class AcousticMapObservation(_ObservationAdder):
    """Adds ``acoustic_map``: float32 (size, size, 1) audio intensities on the scene grid
    around the agent, updated with what it hears at each decision (AV-WaN's rule)."""

    key = "acoustic_map"

    def __init__(self, env: gym.Env, map_size: int = 20) -> None:
        super().__init__(env)
        if not isinstance(map_size, int) or map_size < 1:
            raise ValueError(f"map_size must be an integer >= 1 (grid cells), got {map_size!r}")
        self.map_size = map_size
        self._mapper: AcousticMapper | None = None
        self._scene_name: str | None = None
        self.observation_space = spaces.Dict(
            {
                **env.observation_space.spaces,
                self.key: spaces.Box(0.0, ACOUSTIC_MAP_HIGH, (map_size, map_size, 1), np.float32),
            }
        )

    def _extra(self) -> np.ndarray:
        base = _base(self.env)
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


class _LatticePlanner:
    """Shortest paths on the scene's node lattice, as the agent knows it: an edge is open
    unless the agent's geometric map shows an obstacle on it or the agent collided there
    (unexplored space counts as free)."""

    def __init__(self, base: AudioGoalEnv, maps: _EpisodeMaps, radius: int) -> None:
        self.base = base
        self.maps = maps
        self.radius = radius
        self.collisions: set[tuple[int, int, int]] = set()  # (i, j, heading index)
        self._bfs_key: tuple | None = None
        self._bfs: tuple | None = None
        self._path: list[tuple[int, int]] = []

    def reset(self) -> None:
        self.collisions.clear()
        self._bfs_key, self._bfs, self._path = None, None, []

    def edge_open(self, i: int, j: int, h: int) -> bool:
        """Whether the agent's map and its collisions leave the move from cell (i, j) along
        heading index ``h`` open (the same test as the BFS, for one edge)."""
        if (i, j, h) in self.collisions:
            return False
        di, dj = _DIRS[h]
        a, b = (i, j), (i + di, j + dj)
        lo, hi = (a, b) if h in (0, 1) else (b, a)
        mapper = self.maps.mapper
        assert mapper is not None
        g = self.base.scene.grid_size
        (iy0, ix0), (iy1, ix1) = (
            tuple(int(v) for v in mapper.cell_of(np.array([(c[0] + 0.5) * g, (c[1] + 0.5) * g])))
            for c in (lo, hi)
        )
        occ = mapper.grid[:, :, 0]
        if iy0 < 0 or ix0 < 0 or iy1 >= occ.shape[0] or ix1 >= occ.shape[1]:
            return False
        return not occ[iy0 : iy1 + 1, ix0 : ix1 + 1].any()

    def _window(self, ci: int, cj: int) -> tuple[int, int, int, int]:
        scene = self.base.scene
        nx = int(round(scene.plan.width / scene.grid_size))
        ny = int(round(scene.plan.length / scene.grid_size))
        r = self.radius
        return max(ci - r, 0), min(ci + r, nx - 1), max(cj - r, 0), min(cj + r, ny - 1)

    def _blocked(self, i0: int, i1: int, j0: int, j1: int) -> tuple[np.ndarray, np.ndarray]:
        """Edges (east, north) of the window blocked on the map: bool (ni, nj) each."""
        scene = self.base.scene
        mapper = self.maps.mapper
        assert mapper is not None
        g = scene.grid_size
        occ = mapper.grid[:, :, 0]
        xs = (np.arange(i0, i1 + 1) + 0.5) * g
        ys = (np.arange(j0, j1 + 1) + 0.5) * g
        iy, _ = mapper.cell_of(np.stack([np.full_like(ys, xs[0]), ys], axis=1))
        _, ix = mapper.cell_of(np.stack([xs, np.full_like(xs, ys[0])], axis=1))
        step = int(round(g / MAP_CELL))
        # East edge (i, j) -> (i + 1, j): the map row of y_j from column ix_i to ix_{i+1}.
        rows = occ[iy][:, ix[0] : ix[-1] + 1].astype(np.int32)  # (nj, ncols)
        csum = np.concatenate([np.zeros((len(iy), 1), np.int32), np.cumsum(rows, axis=1)], axis=1)
        starts = ix - ix[0]
        east = (csum[:, np.minimum(starts + step + 1, csum.shape[1] - 1)] - csum[:, starts]) > 0
        cols = occ[iy[0] : iy[-1] + 1][:, ix].astype(np.int32)  # (nrows, ni)
        csum = np.concatenate([np.zeros((1, len(ix)), np.int32), np.cumsum(cols, axis=0)], axis=0)
        starts = iy - iy[0]
        north = (csum[np.minimum(starts + step + 1, csum.shape[0] - 1), :] - csum[starts, :]) > 0
        return east.T, north.T  # (ni, nj)

    def distances(self, ci: int, cj: int) -> tuple[dict[tuple[int, int], int], dict[tuple[int, int], tuple[int, int]], tuple[int, int, int, int]]:
        """BFS over the window around cell (ci, cj): hop counts and parents (cached until
        the map changes or the agent collides)."""
        key = (ci, cj, self.maps.version, len(self.collisions), self.base.scene.name)
        if key == self._bfs_key and self._bfs is not None:
            return self._bfs
        i0, i1, j0, j1 = self._window(ci, cj)
        east, north = self._blocked(i0, i1, j0, j1)
        dist = {(ci, cj): 0}
        parent: dict[tuple[int, int], tuple[int, int]] = {}
        queue = deque([(ci, cj)])
        while queue:
            i, j = queue.popleft()
            for h, (di, dj) in enumerate(_DIRS):
                ni, nj = i + di, j + dj
                if not (i0 <= ni <= i1 and j0 <= nj <= j1) or (ni, nj) in dist:
                    continue
                if (i, j, h) in self.collisions:
                    continue
                if h == 0 and east[i - i0, j - j0]:
                    continue
                if h == 2 and east[ni - i0, nj - j0]:
                    continue
                if h == 1 and north[i - i0, j - j0]:
                    continue
                if h == 3 and north[ni - i0, nj - j0]:
                    continue
                dist[(ni, nj)] = dist[(i, j)] + 1
                parent[(ni, nj)] = (i, j)
                queue.append((ni, nj))
        self._bfs_key, self._bfs = key, (dist, parent, (i0, i1, j0, j1))
        return self._bfs

    def next_action(self, ci: int, cj: int, heading_index: int, target: tuple[int, int]) -> int | None:
        """The primitive action toward ``target`` from cell (ci, cj), None if unreachable.

        The path found is followed while its remaining edges stay open on the map; a new
        search runs only when one closes (an obstacle came into view, or a collision)."""
        path = self._path
        valid = bool(path) and path[0] == (ci, cj) and path[-1] == target
        if valid:
            for (a, b) in zip(path, path[1:]):
                if not self.edge_open(a[0], a[1], _DIRS.index((b[0] - a[0], b[1] - a[1]))):
                    valid = False
                    break
        if not valid:
            dist, parent, _ = self.distances(ci, cj)
            if target not in dist:
                self._path = []
                return None
            path = [target]
            while path[-1] != (ci, cj):
                path.append(parent[path[-1]])
            path.reverse()
            self._path = path
        if len(path) < 2:
            return None
        node = path[1]
        want = _DIRS.index((node[0] - ci, node[1] - cj))
        diff = (want - heading_index) % 4
        if diff == 0:
            self._path = path[1:]  # the forward move will put the agent on path[1]
        return {0: MOVE_FORWARD, 1: TURN_LEFT, 2: TURN_LEFT, 3: TURN_RIGHT}[diff]


    def walk_to(self, target: tuple[int, int], max_steps: int) -> tuple[int, float, bool, bool, dict]:
        """Drive the env toward lattice cell ``target`` for at most ``max_steps`` primitive
        steps; stops on arrival, when the target turns out unreachable, or when the episode
        ends. Returns ``(steps taken, summed reward, terminated, truncated, last info)``;
        a forward move that collides closes that edge for the rest of the episode."""
        base = self.base
        reward, terminated, truncated, info = 0.0, False, False, {}
        taken = 0
        for _ in range(max_steps):
            ci, cj = (int(v) for v in base.scene.cells[base.agent_node])
            if (ci, cj) == target:
                break
            heading_index = base.agent_heading // 90
            primitive = self.next_action(ci, cj, heading_index, target)
            if primitive is None:
                break
            r, terminated, truncated, info = base.primitive_step(primitive)
            reward += r
            taken += 1
            if primitive == MOVE_FORWARD and info["collision"]:
                self.collisions.add((ci, cj, heading_index))
            if terminated or truncated:
                break
        return taken, reward, terminated, truncated, info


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
        if not isinstance(grid, int) or grid < 3 or grid % 2 == 0:
            raise ValueError(f"grid must be an odd integer >= 3, got {grid!r}")
        if max_primitive_steps < 1:
            raise ValueError(f"max_primitive_steps must be >= 1, got {max_primitive_steps!r}")
        self.grid = grid
        self.max_primitive_steps = int(max_primitive_steps)
        self.stop_index = grid * grid // 2
        self._maps = geometric_mapper(env)
        self._base_env = _base(env)
        self._planner = _LatticePlanner(self._base_env, self._maps, radius=grid // 2 + 4)
        self.action_space = spaces.Discrete(grid * grid)
        self.observation_space = spaces.Dict(
            {**env.observation_space.spaces, "action_mask": spaces.Box(0.0, 1.0, (grid * grid,), np.float32)}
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
        fx, fy = _DIRS[self._base_env.agent_heading // 90]
        ci, cj = self._cell()
        # The agent's right is the forward direction turned clockwise: (fy, -fx).
        return ci + ahead * fx + right * fy, cj + ahead * fy - right * fx

    def action_mask(self) -> np.ndarray:
        """1.0 for the waypoints the agent may choose now, 0.0 for the others."""
        ci, cj = self._cell()
        dist, _, _ = self._planner.distances(ci, cj)
        mapper = self._maps.mapper
        assert mapper is not None
        g = self._base_env.scene.grid_size
        mask = np.zeros(self.grid * self.grid, dtype=np.float32)
        for a in range(self.grid * self.grid):
            cell = self.waypoint_cell(a)
            if cell not in dist:
                continue
            centre = np.array([(cell[0] + 0.5) * g, (cell[1] + 0.5) * g])
            if a == self.stop_index or mapper.is_free(centre):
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
        action = int(action)
        if not 0 <= action < self.grid * self.grid:
            raise ValueError(f"action must be in [0, {self.grid * self.grid - 1}], got {action}")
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
        """The waypoint on a shortest path to the source's current node (STOP on it).

        Among the unmasked waypoints it takes the one that gains the most geodesic distance
        with a straight, obstacle-free run along the true graph, so the planner walks an
        optimal path; ties prefer waypoints straight ahead.
        """
        base = self._base_env
        scene = base.scene
        if base.agent_node == base.source.node:
            return self.stop_index
        mask = self.action_mask()
        to_goal = scene.hops[base.source.node]
        here = to_goal[base.agent_node]
        best, best_key = None, None
        for a in np.flatnonzero(mask):
            a = int(a)
            if a == self.stop_index:
                continue
            ahead, right = self.waypoint_offset(a)
            if ahead != 0 and right != 0:
                continue  # diagonal runs have two orders: not always optimal
            heading = base.agent_heading
            if right > 0:
                heading = (heading - 90) % 360
            elif right < 0:
                heading = (heading + 90) % 360
            elif ahead < 0:
                heading = (heading + 180) % 360
            node, ok = base.agent_node, True
            for _ in range(abs(ahead) + abs(right)):
                nb = scene.forward_neighbor(node, heading)
                if nb is None or to_goal[nb] != to_goal[node] - 1:
                    ok = False
                    break
                node = nb
            if not ok:
                continue
            turns = 0 if (ahead > 0) else (2 if ahead < 0 else 1)
            key = (here - to_goal[node], -turns)
            if best_key is None or key > best_key:
                best, best_key = a, key
        if best is not None:
            return best
        # No clean straight run is open: take the unmasked waypoint nearest the source.
        candidates = [int(a) for a in np.flatnonzero(mask) if a != self.stop_index]
        def remaining(a: int) -> int:
            node = scene.node_at(*((np.array(self.waypoint_cell(a)) + 0.5) * scene.grid_size))
            return int(to_goal[node]) if node is not None else 10**6
        return min(candidates, key=remaining) if candidates else self.stop_index


class ContinuousActions(gym.Wrapper):
    """Continuous actions (thesis Algorithm 3): ``[velocity, angular_velocity]`` with
    velocity in [0, 1] metres and angular velocity in [-90, 90] degrees relative to the
    agent's heading.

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
        self._base_env = _base(env)
        self._maps = geometric_mapper(env)
        self._planner = _LatticePlanner(self._base_env, self._maps, radius=8)
        self.action_space = spaces.Box(
            np.array([0.0, -90.0], np.float32), np.array([1.0, 90.0], np.float32), dtype=np.float32
        )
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

    def step(self, action: Any):
        base = self._base_env
        scene = base.scene
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be [velocity, angular_velocity], got {action!r}")
        v = float(np.clip(a[0], 0.0, 1.0))
        w = float(np.clip(a[1], -90.0, 90.0))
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


class ExpertActionInfo(gym.Wrapper):
    """Adds ``info["expert_action"]``: the shortest-path oracle's action (``oracle_action``
    of the env's action space, raw or waypoints) for the observation just returned, at reset
    and after every step that does not end the episode.

    It reads the true source position, so it is privileged information: a training signal
    (``DAVNavPPO(imitation_coef=...)``), never an input of the policy, and evaluation envs
    are made without it.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        if isinstance(env.action_space, spaces.Box):
            raise ValueError("expert actions need a discrete action space (raw or waypoints), not continuous")
        self._oracle = env.get_wrapper_attr("oracle_action")

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        return obs, {**info, "expert_action": int(self._oracle())}

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if not (terminated or truncated):
            info = {**info, "expert_action": int(self._oracle())}
        return obs, reward, terminated, truncated, info
