"""The reward of the AudioGoal envs, its terms in one place.

Per primitive step (the thesis's, SoundSpaces' AudioGoal reward)::

    r = slack + scale * (d_prev - d_now) + [STOP] * (success if on the source else wrong_stop)

``d_prev`` and ``d_now`` are the geodesics (metres) from the agent's node before and after
its own move to the node the source stood on when the agent moved, so the agent is neither
rewarded nor punished for the source's own moves (they come after the agent's in each
step). The thesis's terms: ``slack = -0.01``, ``success = 10``, ``wrong_stop = 0``,
``scale`` 1.0 for raw actions and 0.25 for waypoints (:func:`default_reward_scale`; a
waypoint decision sums up to 10 primitive steps). Training recipes may change them
(``AudioGoalEnv(slack_reward=..., success_reward=..., wrong_stop_reward=..., reward_scale=...)``).
The reward never enters the metrics, so evaluation does not depend on it.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "RAW_REWARD_SCALE",
    "SLACK_REWARD",
    "SUCCESS_REWARD",
    "WAYPOINT_REWARD_SCALE",
    "WRONG_STOP_REWARD",
    "default_reward_scale",
    "progress_reward",
    "stop_reward",
]

SLACK_REWARD = -0.01  # every primitive step
SUCCESS_REWARD = 10.0  # a STOP on the source's node
WRONG_STOP_REWARD = 0.0  # a STOP off it
RAW_REWARD_SCALE = 1.0  # the weight of the geodesic progress, raw (and continuous) actions
WAYPOINT_REWARD_SCALE = 0.25  # ... and waypoint actions


def default_reward_scale(action_space: str) -> float:
    """The thesis's progress weight for ``action_space`` (``raw``, ``waypoints``, ``continuous``)."""
    return WAYPOINT_REWARD_SCALE if action_space == "waypoints" else RAW_REWARD_SCALE


def progress_reward(
    hops: np.ndarray, grid_size: float, agent_before: int, agent_after: int, source_node: int, *, slack: float,
    scale: float,
) -> float:
    """``slack + scale * (d_prev - d_now)``: the geodesics (``hops`` between nodes times
    ``grid_size`` metres) from the agent's node before and after its move to ``source_node``."""
    progress = float(hops[agent_before, source_node] - hops[agent_after, source_node]) * grid_size
    return slack + scale * progress


def stop_reward(success: bool, *, success_reward: float, wrong_stop_reward: float) -> float:
    """What a STOP adds: ``success_reward`` on the source's node, else ``wrong_stop_reward``."""
    return success_reward if success else wrong_stop_reward
