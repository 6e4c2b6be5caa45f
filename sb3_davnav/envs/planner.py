"""The agent's own geometric map and the lattice planner that walks on it.

:class:`AgentMap` keeps AV-WaN's occupancy map of the episode up to date through *every*
primitive step (a step hook on the bare :class:`~sb3_davnav.envs.audiogoal.AudioGoalEnv`),
from the depth image of each pose; :func:`geometric_mapper` gives the one map of an env, so
the map observation and the planners of one env share it.

:class:`LatticePlanner` drives the bare env to a cell of the scene's node lattice along a
shortest path *as the agent knows it*: an edge is open unless the agent's map shows an
obstacle on it or the agent collided there (unexplored space counts as free). The waypoint
and continuous-action wrappers (:mod:`sb3_davnav.envs.wrappers`) walk with it; it does not
read the true graph, so it plans only with what the agent has seen.
"""

from __future__ import annotations

import itertools
import math
from collections import deque

import gymnasium as gym
import numpy as np

from sb3_davnav.common.caching import LRUCache
from sb3_davnav.envs.actions import MOVE_FORWARD, first_action_toward
from sb3_davnav.envs.audiogoal import AudioGoalEnv, bare_env
from sb3_davnav.envs.mapping import GeometricMapper
from sb3_davnav.world.headings import GRID_STEPS, heading_index, step_index

__all__ = ["MAP_CELL", "AgentMap", "LatticePlanner", "geometric_mapper"]

MAP_CELL = 0.1  # metres per geometric-map cell (AV-WaN)
_MAP_MARGIN = 1.0  # metres of map beyond the plan on each side
# Ego maps (31 x 31 x 2 uint8, about 2 KiB) per (scene, node, heading), process-wide.
_EGO_MAPS = LRUCache(16384, group="ego_maps")


class AgentMap:
    """The agent's own geometric map, kept up to date through every primitive step."""

    def __init__(self, base: AudioGoalEnv) -> None:
        self.base = base
        self.mapper: GeometricMapper | None = None
        self.version = 0  # bumped whenever the map changes: planners cache per version
        self._scene_name: str | None = None
        self._poses: set[tuple[int, int]] = set()  # (node, heading) pasted into the map this episode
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
            self._poses.clear()
        elif env.num_steps == 0:  # a new episode in the same scene
            self.mapper.reset()
            self._poses.clear()
        # Cells only ever turn on, and a pose always pastes the same ego map: a pose already
        # seen this episode (a turn back, STOP, an idle step, a collision) changes nothing,
        # so the map, its version and what planners cached on it stay as they are.
        pose = (env.agent_node, env.agent_heading)
        if pose in self._poses:
            return
        self._poses.add(pose)
        x, y = scene.positions[env.agent_node]
        # The ego map depends on the pose only: project each (node, heading) once.
        key = (scene.name, env.agent_node, env.agent_heading)
        ego = _EGO_MAPS.get(key)
        if ego is None:
            ego = self.mapper.projector.ego_map(scene.depth(env.agent_node, env.agent_heading))
            ego = ego.astype(np.uint8)
            _EGO_MAPS.put(key, ego, ego.nbytes)
        self.mapper.update(None, (x, y), env.agent_heading, ego=ego)
        self.version += 1


def geometric_mapper(env: gym.Env) -> AgentMap:
    """The geometric map state of ``env``'s bare AudioGoalEnv (created on first use)."""
    base = bare_env(env)
    maps = getattr(base, "_episode_maps", None)
    if maps is None:
        maps = AgentMap(base)
        base._episode_maps = maps  # type: ignore[attr-defined]
    return maps


class LatticePlanner:
    """Shortest paths on the scene's node lattice, as the agent knows it: an edge is open
    unless the agent's geometric map shows an obstacle on it or the agent collided there
    (unexplored space counts as free)."""

    def __init__(self, base: AudioGoalEnv, maps: AgentMap, radius: int) -> None:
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
        di, dj = GRID_STEPS[h]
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

    def distances(
        self, ci: int, cj: int
    ) -> tuple[dict[tuple[int, int], int], dict[tuple[int, int], tuple[int, int]], tuple[int, int, int, int]]:
        """BFS over the window around cell (ci, cj): hop counts and parents (cached until
        the map changes or the agent collides)."""
        key = (ci, cj, self.maps.version, len(self.collisions), self.base.scene.name)
        if key == self._bfs_key and self._bfs is not None:
            return self._bfs
        i0, i1, j0, j1 = self._window(ci, cj)
        blocked_east, blocked_north = self._blocked(i0, i1, j0, j1)
        # Python lists: indexing them is several times cheaper than numpy scalars.
        east, north, collisions = blocked_east.tolist(), blocked_north.tolist(), self.collisions
        dist = {(ci, cj): 0}
        parent: dict[tuple[int, int], tuple[int, int]] = {}
        queue = deque([(ci, cj)])
        while queue:
            here = queue.popleft()
            i, j = here
            hops = dist[here] + 1
            for h, (di, dj) in enumerate(GRID_STEPS):
                ni, nj = i + di, j + dj
                if not (i0 <= ni <= i1 and j0 <= nj <= j1) or (ni, nj) in dist:
                    continue
                if (i, j, h) in collisions:
                    continue
                if h == 0:
                    closed = east[i - i0][j - j0]
                elif h == 2:
                    closed = east[ni - i0][nj - j0]
                elif h == 1:
                    closed = north[i - i0][j - j0]
                else:
                    closed = north[ni - i0][nj - j0]
                if closed:
                    continue
                dist[(ni, nj)] = hops
                parent[(ni, nj)] = here
                queue.append((ni, nj))
        self._bfs_key, self._bfs = key, (dist, parent, (i0, i1, j0, j1))
        return self._bfs

    def next_action(self, ci: int, cj: int, heading: int, target: tuple[int, int]) -> int | None:
        """The primitive action toward ``target`` from cell (ci, cj), None if unreachable.

        The path found is followed while its remaining edges stay open on the map; a new
        search runs only when one closes (an obstacle came into view, or a collision)."""
        path = self._path
        valid = bool(path) and path[0] == (ci, cj) and path[-1] == target
        if valid:
            for (a, b) in itertools.pairwise(path):
                if not self.edge_open(a[0], a[1], step_index(b[0] - a[0], b[1] - a[1])):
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
        action = first_action_toward(heading, step_index(node[0] - ci, node[1] - cj))
        if action == MOVE_FORWARD:
            self._path = path[1:]  # the forward move will put the agent on path[1]
        return action


    def walk_to(self, target: tuple[int, int], max_steps: int) -> tuple[int, float, bool, bool, dict]:
        """Drive the env toward lattice cell ``target`` for at most ``max_steps`` primitive
        steps; stops on arrival, when the target turns out unreachable, or when the episode
        ends. Returns ``(steps taken, summed reward, terminated, truncated, last info)``;
        a forward move that collides closes that edge for the rest of the episode."""
        base = self.base
        reward, terminated, truncated = 0.0, False, False
        info: dict = {}
        taken = 0
        for _ in range(max_steps):
            ci, cj = (int(v) for v in base.scene.cells[base.agent_node])
            if (ci, cj) == target:
                break
            heading = heading_index(base.agent_heading)
            primitive = self.next_action(ci, cj, heading, target)
            if primitive is None:
                break
            r, terminated, truncated, info = base.primitive_step(primitive)
            reward += r
            taken += 1
            if primitive == MOVE_FORWARD and info["collision"]:
                self.collisions.add((ci, cj, heading))
            if terminated or truncated:
                break
        return taken, reward, terminated, truncated, info
