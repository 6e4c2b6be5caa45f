"""The raw actions of the AudioGoal envs and their names (as Minigrid's ``core/actions.py``).

SoundSpaces' primitive actions: ``STOP=0, MOVE_FORWARD=1, TURN_LEFT=2, TURN_RIGHT=3``.
MOVE_FORWARD moves one grid cell along the heading (or collides and stays), the turns are
exactly 90 degrees (headings are degrees counter-clockwise from +x), STOP ends the episode.
Waypoint and continuous actions are wrappers' (:mod:`sb3_davnav.envs.wrappers`), which drive
these primitive ones.

    from sb3_davnav.envs.actions import ACTION_NAMES, STOP
    ACTION_NAMES[STOP]  # "STOP"
"""

from __future__ import annotations

__all__ = ["ACTIONS", "ACTION_NAMES", "MOVE_FORWARD", "STOP", "TURN_LEFT", "TURN_RIGHT", "first_action_toward"]

STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2, 3
ACTIONS = (STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT)
ACTION_NAMES = ("STOP", "MOVE_FORWARD", "TURN_LEFT", "TURN_RIGHT")


def first_action_toward(heading_now: int, heading_goal: int) -> int:
    """The first primitive action from heading index ``heading_now`` toward ``heading_goal``:
    MOVE_FORWARD when they agree, TURN_RIGHT for a clockwise quarter, else TURN_LEFT (a half
    turn starts to the left)."""
    return {0: MOVE_FORWARD, 1: TURN_LEFT, 2: TURN_LEFT, 3: TURN_RIGHT}[(heading_goal - heading_now) % 4]
