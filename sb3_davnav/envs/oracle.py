"""The shortest-path oracle: the action that follows a shortest path to the source.

It reads the true source position, so it is privileged: a training signal (behaviour
cloning, DAVNavPPO's cloning term) and the ``oracle`` baseline of the evaluation tables,
never an input of a policy.

* :func:`raw_oracle_action`: the next raw action (:mod:`.actions`) of an AudioGoalEnv;
* :func:`waypoint_oracle_action`: the waypoint of a :class:`~.wrappers.WaypointActions`;
* :class:`OracleActionInfo` puts the oracle's action of the env's action space in
  ``info["oracle_action"]`` (``make_audiogoal(oracle_actions=True)``, training envs only).

Each env's ``oracle_action()`` method calls the function of its action space.
"""

from __future__ import annotations

from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_davnav.envs.actions import STOP, first_action_toward
from sb3_davnav.world.headings import heading_index, turns_between
from sb3_davnav.world.scene import Scene

__all__ = ["ORACLE_KEY", "OracleActionInfo", "raw_oracle_action", "waypoint_oracle_action"]

ORACLE_KEY = "oracle_action"  # the info key of OracleActionInfo


class _Source(Protocol):
    @property
    def node(self) -> int: ...


class NavigationState(Protocol):
    """What the oracle reads of an AudioGoalEnv."""

    @property
    def scene(self) -> Scene: ...

    @property
    def agent_node(self) -> int: ...

    @property
    def agent_heading(self) -> int: ...

    @property
    def source(self) -> _Source: ...


class WaypointLattice(Protocol):
    """What the waypoint oracle reads of a WaypointActions wrapper."""

    @property
    def stop_index(self) -> int: ...

    def waypoint_offset(self, action: int) -> tuple[int, int]: ...

    def waypoint_cell(self, action: int) -> tuple[int, int]: ...

    def action_mask(self) -> np.ndarray: ...


def raw_oracle_action(env: NavigationState) -> int:
    """The next raw action on a shortest path to the source's current node (STOP on it).

    Among equally short next nodes it prefers the one needing the fewest turns.
    """
    scene = env.scene
    if env.agent_node == env.source.node:
        return STOP
    to_goal = scene.hops[env.source.node]
    here = to_goal[env.agent_node]
    best_action, best_turns = STOP, 9
    h_now = heading_index(env.agent_heading)
    for h, nb in enumerate(scene.neighbors[env.agent_node]):
        if nb < 0 or to_goal[nb] != here - 1:
            continue
        turns = turns_between(h_now, h)
        if turns < best_turns:
            best_turns = turns
            best_action = first_action_toward(h_now, h)
    return best_action


def waypoint_oracle_action(lattice: WaypointLattice, env: NavigationState) -> int:
    """The waypoint on a shortest path to the source's current node (STOP on it).

    Among the unmasked waypoints it takes the one that gains the most geodesic distance
    with a straight, obstacle-free run along the true graph, so the planner walks an
    optimal path; ties prefer waypoints straight ahead.
    """
    scene = env.scene
    if env.agent_node == env.source.node:
        return lattice.stop_index
    mask = lattice.action_mask()
    to_goal = scene.hops[env.source.node]
    here = to_goal[env.agent_node]
    best: int | None = None
    best_key = None
    for index in np.flatnonzero(mask):
        a = int(index)
        if a == lattice.stop_index:
            continue
        ahead, right = lattice.waypoint_offset(a)
        if ahead != 0 and right != 0:
            continue  # diagonal runs have two orders: not always optimal
        heading = env.agent_heading
        if right > 0:
            heading = (heading - 90) % 360
        elif right < 0:
            heading = (heading + 90) % 360
        elif ahead < 0:
            heading = (heading + 180) % 360
        node, ok = env.agent_node, True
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
    candidates = [int(a) for a in np.flatnonzero(mask) if int(a) != lattice.stop_index]

    def remaining(a: int) -> int:
        node = scene.node_at(*((np.array(lattice.waypoint_cell(a)) + 0.5) * scene.grid_size))
        return int(to_goal[node]) if node is not None else 10**6

    return min(candidates, key=remaining) if candidates else lattice.stop_index


class OracleActionInfo(gym.Wrapper):
    """Adds ``info["oracle_action"]``: the shortest-path oracle's action (``oracle_action``
    of the env's action space, raw or waypoints) for the observation just returned, at reset
    and after every step that does not end the episode.

    It reads the true source position, so it is privileged information: a training signal
    (``DAVNavPPO(cloning_coef=...)``), never an input of the policy, and evaluation envs
    are made without it.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        if isinstance(env.action_space, spaces.Box):
            raise ValueError("oracle actions need a discrete action space (raw or waypoints), not continuous")
        self._oracle = env.get_wrapper_attr("oracle_action")

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        return obs, {**info, ORACLE_KEY: int(self._oracle())}

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if not (terminated or truncated):
            info = {**info, ORACLE_KEY: int(self._oracle())}
        return obs, reward, terminated, truncated, info
