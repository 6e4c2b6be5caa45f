"""Navigation metrics: SPL, SNA and their dynamic versions DSPL and DSNA.

Definitions (``S`` = 1 for a successful episode, else 0):

* SPL  = S * d0 / max(p, d0): ``d0`` the geodesic distance from the agent's start to the
  source (metres), ``p`` the length of the agent's path (sum of its Euclidean moves, m).
* SNA  = S * n* / max(n*, n): ``n`` the number of actions the agent took (STOP included),
  ``n*`` the fewest primitive actions that reach the source and stop (turns + forwards +
  one STOP). On a dataset that states it (SoundSpaces' ``info.num_action``, counted along one
  shortest path, which may take a turn more than the fewest) ``n*`` is the episode's number
  instead: :attr:`~sb3_davnav.datasets.episodes.Episode.optimal_actions`, which the env gives
  its recorder.
* DSPL = S * d* / max(p, d*) and DSNA = S * n*_d / max(n*_d, n): the same ratios measured
  to the earliest point where the agent could have caught a moving source (see
  :func:`dynamic_target`); ``n*_d`` counts turns, forwards and STOP to that node.

Success means STOP called on the source's node; the actions are :mod:`.actions`' (turns
of exactly 90 degrees). All functions here are pure and use numpy only.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from sb3_davnav.common.errors import InputTypeError
from sb3_davnav.common.validation import check_int
from sb3_davnav.envs.actions import ACTIONS, STOP
from sb3_davnav.world.headings import heading_index, turns_between

__all__ = [
    "DynamicTarget",
    "EpisodeRecorder",
    "count_optimal_actions",
    "dsna",
    "dspl",
    "dynamic_target",
    "path_action_count",
    "sna",
    "spl",
]


# ------------------------------------------------------------------ input checks
def _check_success(success: bool, field: str = "success") -> bool:
    if not isinstance(success, (bool, np.bool_)):
        raise InputTypeError(f"{field} must be a bool, got {success!r} ({type(success).__name__})")
    return bool(success)


def _check_distance(value: float, field: str) -> float:
    value = float(value)
    if math.isnan(value) or value < 0:
        raise ValueError(f"{field} must be a distance >= 0 metres, got {value!r}")
    return value


# ------------------------------------------------------------------ static metrics
def spl(success: bool, geodesic_start: float, path_length: float) -> float:
    """Success weighted by path length: ``S * d0 / max(path_length, d0)``.

    :param success: whether the agent stopped on the source's node.
    :param geodesic_start: ``d0``, the shortest-path distance start -> source (metres, >= 0).
    :param path_length: the agent's path length (metres, >= 0).

    ``d0 = 0`` (the agent starts on the source) makes the ratio 0/0 when the agent also did
    not move; that case is the optimal behaviour and scores 1.0. With ``d0 = 0`` and a
    positive path the formula gives 0, as it should: any move was a detour. ``d0 = inf``
    (unreachable) cannot come with a success; it scores 0.
    """
    success = _check_success(success)
    d0 = _check_distance(geodesic_start, "geodesic_start")
    p = _check_distance(path_length, "path_length")
    if not success:
        return 0.0
    if math.isinf(d0):
        return 0.0
    denom = max(p, d0)
    if denom == 0.0:
        return 1.0
    return d0 / denom


def sna(success: bool, num_actions: int, optimal_actions: int) -> float:
    """Success weighted by number of actions: ``S * n* / max(n*, n)``.

    :param success: whether the agent stopped on the source's node.
    :param num_actions: ``n``, the actions the agent took, STOP included (>= 0).
    :param optimal_actions: ``n*``, the fewest actions to reach the source and stop, turns +
        forwards + STOP (>= 0; at least 1 in practice, the STOP).

    ``n = n* = 0`` scores 1.0 (nothing to do, nothing done), mirroring :func:`spl`.
    """
    success = _check_success(success)
    n = check_int("num_actions", num_actions, 0)
    optimal_actions = check_int("optimal_actions", optimal_actions, 0)
    if not success:
        return 0.0
    denom = max(n, optimal_actions)
    if denom == 0:
        return 1.0
    return optimal_actions / denom


def dspl(success: bool, d_star: float, path_length: float) -> float:
    """Dynamic SPL: ``S * d* / max(path_length, d*)``, with ``d*`` (metres) the geodesic from
    the agent's start to the earliest node where it could have caught the moving source
    (:func:`dynamic_target`). Edge cases as in :func:`spl`."""
    success = _check_success(success)
    _check_distance(d_star, "d_star")
    return spl(success, d_star, path_length)


def dsna(success: bool, num_actions: int, optimal_actions_to_dstar_node: int) -> float:
    """Dynamic SNA: ``S * n*_d / max(n*_d, n)``, ``n*_d`` the fewest primitive actions from the
    agent's start pose to the :func:`dynamic_target` node, turns + forwards + STOP.

    The thesis defines DSNA as the SNA ratio to the earliest catchable node. The official
    DAV-Nav code counts only graph hops for ``n*_d``, which is not what SNA counts (SNA
    includes turns and STOP) and makes DSNA of a static episode differ from its SNA. Here
    turns and STOP are counted exactly as in :func:`sna`, so a static episode has
    DSNA == SNA.
    """
    success = _check_success(success)
    return sna(success, num_actions, optimal_actions_to_dstar_node)


# ------------------------------------------------------------------ optimal action counts
def path_action_count(
    path_nodes: Sequence[int], start_heading_deg: float, positions: np.ndarray
) -> int:
    """Primitive actions needed to follow ``path_nodes`` on a 4-connected grid and stop (from node
    positions; :func:`~sb3_davnav.datasets.episodes.path_action_count` counts the same on a
    scene's neighbour table).

    Each move first turns to face the next node (one TURN per 90 degrees, so 180 degrees
    costs 2), then takes one MOVE_FORWARD; the final STOP adds 1. A one-node path costs 1.

    :param path_nodes: node indices from the start node to the goal node, both included.
    :param start_heading_deg: the agent's heading at the start, a multiple of 90 degrees.
    :param positions: (N, 2) node positions in metres (x east, y north).

    :raises ValueError: an empty path, a repeated node, or a step that is not along x or y.
    """
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(f"positions must have shape (N, 2), got {pos.shape}")
    nodes = [int(n) for n in path_nodes]
    if not nodes:
        raise ValueError("path_nodes must hold at least the start node, got an empty path")
    for n in nodes:
        if not 0 <= n < len(pos):
            raise ValueError(f"path_nodes entries must be in [0, {len(pos) - 1}], got {n}")
    q = heading_index(start_heading_deg, "start_heading_deg")
    actions = 1  # the final STOP
    for a, b in itertools.pairwise(nodes):
        dx, dy = pos[b] - pos[a]
        scale = max(abs(dx), abs(dy))
        if scale == 0.0:
            raise ValueError(f"path_nodes repeats a position: nodes {a} and {b} coincide")
        # A 4-connected step has one zero component; allow float noise on the other.
        if min(abs(dx), abs(dy)) > 1e-9 * scale:
            raise ValueError(
                f"path_nodes step {a} -> {b} is not along x or y (dx={dx}, dy={dy}): "
                "only 4-connected grid paths are allowed"
            )
        if abs(dx) >= abs(dy):
            q_move = 0 if dx > 0 else 2
        else:
            q_move = 1 if dy > 0 else 3
        actions += turns_between(q, q_move) + 1
        q = q_move
    return actions


def count_optimal_actions(
    neighbors: np.ndarray, start_node: int, start_heading_deg: float, goal_node: int
) -> int:
    """n* (``optimal_actions``): the fewest primitive actions (turns + forwards + STOP) from a
    start pose to stand on ``goal_node`` and stop, by breadth-first search over (node, heading)
    states.

    Unlike :func:`path_action_count` on one given shortest path, this minimises over all
    paths, so ties between shortest paths are broken by fewer turns.

    :param neighbors: (N, 4) int array, the neighbour of each node facing 0/90/180/270 degrees
        (east, north, west, south), -1 where blocked (the ``Scene.neighbors`` layout).
    :param start_node: the start node's index.
    :param goal_node: the goal node's index.
    :param start_heading_deg: a multiple of 90 degrees.

    :return: the action count, or -1 when the goal is unreachable.
    """
    nb = np.asarray(neighbors)
    if nb.ndim != 2 or nb.shape[1] != 4:
        raise ValueError(f"neighbors must have shape (N, 4), got {nb.shape}")
    n = len(nb)
    for field, node in (("start_node", start_node), ("goal_node", goal_node)):
        if not 0 <= int(node) < n:
            raise ValueError(f"{field} must be in [0, {n - 1}], got {node}")
    start, goal = int(start_node), int(goal_node)
    q0 = heading_index(start_heading_deg, "start_heading_deg")
    if start == goal:
        return 1
    table = nb.tolist()  # python ints: the search is a tight Python loop
    dist = [[-1] * 4 for _ in range(n)]
    dist[start][q0] = 0
    queue: deque[tuple[int, int]] = deque([(start, q0)])
    while queue:
        node, q = queue.popleft()
        d = dist[node][q] + 1
        ahead = table[node][q]
        for nxt, nq in ((ahead, q), (node, (q + 1) % 4), (node, (q - 1) % 4)):
            if nxt < 0 or dist[nxt][nq] >= 0:
                continue
            if nxt == goal:
                return d + 1  # + STOP
            dist[nxt][nq] = d
            queue.append((nxt, nq))
    return -1


# ------------------------------------------------------------------ dynamic target
class DynamicTarget(NamedTuple):
    """The earliest catchable source position (see :func:`dynamic_target`)."""

    step: int  # t*, the step index at which the condition first held
    node: int  # the source's node at step t*
    hops: float  # graph hops from the agent's start node to ``node`` (inf: unreachable)
    found: bool  # False when the condition never held and the last step was taken


def dynamic_target(
    source_nodes: Sequence[int],
    hops_from_start: Callable[[int], float] | np.ndarray,
) -> DynamicTarget:
    """DSPL's target: the first step ``t`` at which the agent, walking from its start node
    since step 0, could be standing on the source's current node.

    At step ``t = 0, 1, 2, ...`` (``source_nodes[t]`` is the source's node after ``t`` agent
    actions; index 0 is the episode's start) let ``h_t`` be the graph hops from the agent's
    START node to ``source_nodes[t]``; the first ``t`` with ``h_t <= t`` fixes the target:
    ``d* = h_t * grid_size`` metres. As in the thesis and the official code the test counts
    hops (forward moves), not turns.

    If the condition never holds within the recorded steps the last step is used
    (``found=False``). That only happens in failed episodes (a success implies the agent
    reached the source's node in at most ``t`` forward moves, so the test held by then),
    where the metric is 0 whatever ``d*`` is; the last step keeps ``d*`` finite and defined.

    :param source_nodes: the source's node per step, at least one entry.
    :param hops_from_start: hop counts from the agent's start node, either an array indexed by
        node (negative or inf = unreachable) or a callable ``node -> hops``.
    """
    nodes = [int(n) for n in source_nodes]
    if not nodes:
        raise ValueError("source_nodes must hold at least the source's start node, got none")
    if callable(hops_from_start):
        lookup = hops_from_start
    else:
        table = np.asarray(hops_from_start)
        if table.ndim != 1:
            raise ValueError(f"hops_from_start must be 1-D (indexed by node), got shape {table.shape}")

        def lookup(node: int) -> float:
            if not 0 <= node < len(table):
                raise ValueError(f"source node {node} is outside hops_from_start (length {len(table)})")
            return table[node]

    def hops_of(node: int) -> float:
        h = float(lookup(node))
        return math.inf if (h < 0 or math.isnan(h)) else h

    for t, node in enumerate(nodes):
        h = hops_of(node)
        if h <= t:
            return DynamicTarget(step=t, node=node, hops=h, found=True)
    t = len(nodes) - 1
    return DynamicTarget(step=t, node=nodes[t], hops=hops_of(nodes[t]), found=False)


# ------------------------------------------------------------------ per-episode recorder
class EpisodeRecorder:
    """Collects one episode's primitive steps and computes its navigation metrics.

    Feed :meth:`reset` with the start state, then :meth:`step` after every primitive action
    with the state that action produced; :meth:`summary` gives the metrics at any time.

    :param hops: ``hops(a, b)`` graph hops between nodes (negative = unreachable).
    :param positions: (N, 2) node positions in metres.
    :param grid_size: metres per hop.
    :param count_optimal_actions: ``count_optimal_actions(start_node, start_heading_deg,
        goal_node)``, n* (``optimal_actions``): the fewest primitive actions (turns + forwards +
        STOP); defaults to following ``shortest_path`` with :func:`path_action_count`.
    :param shortest_path: ``shortest_path(a, b) -> node list``; needed when
        ``count_optimal_actions`` is not given.

    For a static source DSPL == SPL and DSNA == SNA: the dynamic target of a fixed source
    is the source itself.
    """

    def __init__(
        self,
        hops: Callable[[int, int], int],
        positions: np.ndarray,
        grid_size: float,
        count_optimal_actions: Callable[[int, float, int], int] | None = None,
        shortest_path: Callable[[int, int], Sequence[int]] | None = None,
    ) -> None:
        pos = np.asarray(positions, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] != 2:
            raise ValueError(f"EpisodeRecorder.positions must have shape (N, 2), got {pos.shape}")
        grid = float(grid_size)
        if not math.isfinite(grid) or grid <= 0:
            raise ValueError(f"EpisodeRecorder.grid_size must be > 0 metres, got {grid_size!r}")
        if count_optimal_actions is None:
            if shortest_path is None:
                raise ValueError(
                    "EpisodeRecorder needs count_optimal_actions or shortest_path to count n*, got neither"
                )

            def via_shortest_path(start: int, heading: float, goal: int) -> int:
                path = list(shortest_path(start, goal))
                return path_action_count(path, heading, pos) if path else -1

            count_optimal_actions = via_shortest_path

        self._hops = hops
        self._positions = pos
        self._grid = grid
        self._count_optimal_actions = count_optimal_actions
        self._started = False

    @classmethod
    def for_scene(cls, scene) -> EpisodeRecorder:
        """A recorder for a :class:`~sb3_davnav.world.scene.Scene`: hops from its all-pairs
        table, n* by :func:`count_optimal_actions` on its neighbour table."""
        table = scene.hops
        neighbors = scene.neighbors
        return cls(
            hops=lambda a, b: int(table[a, b]),
            positions=scene.positions,
            grid_size=scene.grid_size,
            count_optimal_actions=lambda s, h, g: count_optimal_actions(neighbors, s, h, g),
        )

    def _check_node(self, node: int, field: str) -> int:
        return check_int(field, node, 0, len(self._positions) - 1)

    def reset(self, agent_node: int, heading_deg: float, source_node: int) -> None:
        """Start an episode: the agent's start node and heading, the source's start node."""
        self._start = self._check_node(agent_node, "agent_node")
        heading_index(heading_deg, "heading_deg")
        self._start_heading = float(heading_deg)
        self._source_start = self._check_node(source_node, "source_node")
        self._agent = self._start
        self._num_actions = 0
        self._path_length = 0.0
        self._stopped = False
        self._success = False
        self._step = 0
        self._target: DynamicTarget | None = None
        self._last_source = self._source_start
        self._started = True
        self._check_target(self._source_start)

    def step(self, action: int, agent_node: int, heading_deg: float, source_node: int) -> None:
        """Record one primitive action and the state after it (agent node and heading, and
        the source's node after its own move)."""
        if not self._started:
            raise RuntimeError("EpisodeRecorder.step called before reset")
        if self._stopped:
            raise RuntimeError("EpisodeRecorder.step called after STOP ended the episode")
        if int(action) not in ACTIONS:
            raise ValueError(f"action must be one of {ACTIONS} (STOP, FORWARD, LEFT, RIGHT), got {action!r}")
        agent = self._check_node(agent_node, "agent_node")
        heading_index(heading_deg, "heading_deg")
        source = self._check_node(source_node, "source_node")
        self._num_actions += 1
        self._step += 1
        self._path_length += float(np.hypot(*(self._positions[agent] - self._positions[self._agent])))
        self._agent = agent
        self._last_source = source
        if int(action) == STOP:
            self._stopped = True
            self._success = agent == source
        self._check_target(source)

    def _check_target(self, source: int) -> None:
        # Incremental form of dynamic_target: test the new step only until the target is found.
        if self._target is None:
            h = float(self._hops(self._start, source))
            h = math.inf if h < 0 else h
            if h <= self._step:
                self._target = DynamicTarget(self._step, source, h, True)

    @property
    def success(self) -> bool:
        """True once STOP was called on the source's node."""
        return self._started and self._success

    @property
    def done(self) -> bool:
        """True once STOP was called (successfully or not)."""
        return self._started and self._stopped

    def summary(self) -> dict[str, float]:
        """The episode's metrics: ``success`` (0/1), ``spl``, ``sna``, ``dspl``, ``dsna``,
        ``num_actions``, ``path_length`` (m), ``geodesic_start`` (m), ``d_star`` (m),
        ``optimal_actions`` (n* to the start source) and ``optimal_actions_dstar``."""
        if not self._started:
            raise RuntimeError("EpisodeRecorder.summary called before reset")
        target = self._target
        if target is None:
            h = float(self._hops(self._start, self._last_source))
            target = DynamicTarget(self._step, self._last_source, math.inf if h < 0 else h, False)
        h0 = float(self._hops(self._start, self._source_start))
        geodesic_start = math.inf if h0 < 0 else h0 * self._grid
        d_star = target.hops * self._grid
        optimal_actions = int(self._count_optimal_actions(self._start, self._start_heading, self._source_start))
        if target.node == self._source_start:
            optimal_actions_dstar = optimal_actions
        else:
            optimal_actions_dstar = int(self._count_optimal_actions(self._start, self._start_heading, target.node))
        success = self._success
        return {
            "success": float(success),
            "spl": spl(success, geodesic_start, self._path_length),
            # n* < 0 means unreachable, which cannot come with a success (score 0).
            "sna": sna(success, self._num_actions, optimal_actions) if optimal_actions >= 0 else 0.0,
            "dspl": dspl(success, d_star, self._path_length),
            "dsna": dsna(success, self._num_actions, optimal_actions_dstar) if optimal_actions_dstar >= 0 else 0.0,
            "num_actions": float(self._num_actions),
            "path_length": self._path_length,
            "geodesic_start": geodesic_start,
            "d_star": d_star,
            "optimal_actions": float(optimal_actions),
            "optimal_actions_dstar": float(optimal_actions_dstar),
        }
