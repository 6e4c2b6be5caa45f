"""The moving-source motion model (thesis section 5.2.1).

The source walks the navigation graph: it draws a goal node uniformly among the reachable
nodes other than the agent's, follows a shortest path one node at a time, advancing after
each non-STOP primitive step of the agent with probability ``move_probability``, and draws a
new goal when it arrives. (The thesis says 30 %; the official code's ``cum_weights=(30, 70)``
gives 3/7: the default follows the thesis and the parameter is exposed.)
"""

from __future__ import annotations

import numpy as np

from sb3_davnav.world.scene import Scene

__all__ = ["MovingSource"]


class MovingSource:
    """A sound source that moves along shortest paths between random goals.

    :param scene: where it moves.
    :param start_node: the source's first node.
    :param agent_node: the agent's start node (never drawn as the first goal).
    :param move_probability: chance of advancing one node after each non-STOP agent step.
    :param rng: the episode's generator (all draws come from it, so episodes replay exactly).
    :param static: a source that never moves (the static AudioGoal task).
    """

    def __init__(
        self,
        scene: Scene,
        start_node: int,
        agent_node: int,
        move_probability: float,
        rng: np.random.Generator,
        static: bool = False,
    ) -> None:
        if not 0.0 <= move_probability <= 1.0:
            raise ValueError(f"move_probability must be in [0, 1], got {move_probability}")
        self.scene = scene
        self.node = int(start_node)
        self.move_probability = float(move_probability)
        self.static = bool(static)
        self._rng = rng
        self.goal: int | None = None
        self._route: list[int] = []
        self.trajectory: list[int] = [self.node]
        if not self.static:
            self._new_goal(int(agent_node))

    def _new_goal(self, agent_node: int) -> None:
        candidates = np.flatnonzero(self.scene.hops[self.node] > 0)
        candidates = candidates[candidates != agent_node]
        if len(candidates) == 0:  # a one-node scene: nowhere to go
            self.goal, self._route = None, []
            return
        self.goal = int(candidates[self._rng.integers(len(candidates))])
        self._route = self.scene.shortest_path(self.node, self.goal)[1:]

    def step(self, agent_node: int) -> bool:
        """Called after each non-STOP primitive step of the agent; returns whether it moved."""
        if self.static:
            return False
        if self._rng.random() >= self.move_probability:
            return False
        if not self._route:
            return False
        self.node = self._route.pop(0)
        self.trajectory.append(self.node)
        if not self._route:  # arrived: on to a new goal
            self._new_goal(agent_node)
        return True
