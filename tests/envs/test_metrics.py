"""SPL, SNA, DSPL, DSNA and the episode recorder on hand-made trajectories."""

from __future__ import annotations

from collections.abc import Set
from fractions import Fraction

import numpy as np
import pytest

from sb3_davnav.envs.actions import MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT
from sb3_davnav.envs.metrics import (
    EpisodeRecorder,
    count_optimal_actions,
    dsna,
    dspl,
    dynamic_target,
    path_action_count,
    sna,
    spl,
)

GRID = 0.5


def grid_graph(nx: int, ny: int, blocked: Set[tuple[int, int]] = frozenset()):
    """Open nx x ny grid of 0.5 m cells: positions (N, 2), neighbours (N, 4) E/N/W/S,
    all-pairs hops by BFS, and node ids by (i, j)."""
    cells = [(i, j) for j in range(ny) for i in range(nx) if (i, j) not in blocked]
    index = {c: k for k, c in enumerate(cells)}
    positions = np.array([[(i + 0.5) * GRID, (j + 0.5) * GRID] for i, j in cells])
    neighbors = np.full((len(cells), 4), -1, dtype=np.int64)
    for k, (i, j) in enumerate(cells):
        for h, (di, dj) in enumerate(((1, 0), (0, 1), (-1, 0), (0, -1))):
            neighbors[k, h] = index.get((i + di, j + dj), -1)
    n = len(cells)
    hops = np.full((n, n), -1, dtype=np.int64)
    for s in range(n):
        hops[s, s] = 0
        frontier = [s]
        while frontier:
            nxt = []
            for u in frontier:
                for v in neighbors[u]:
                    if v >= 0 and hops[s, v] < 0:
                        hops[s, v] = hops[s, u] + 1
                        nxt.append(int(v))
            frontier = nxt
    return positions, neighbors, hops, index


def all_shortest_paths(neighbors, hops, a, b):
    if a == b:
        return [[a]]
    out = []
    for v in neighbors[a]:
        if v >= 0 and hops[v, b] == hops[a, b] - 1:
            out += [[a, *p] for p in all_shortest_paths(neighbors, hops, int(v), b)]
    return out


# ---------------------------------------------------------------- SPL / SNA
def test_spl_straight_detour_failure():
    assert spl(True, 2.0, 2.0) == 1.0
    assert Fraction(spl(True, 2.0, 3.0)).limit_denominator(100) == Fraction(2, 3)
    assert spl(True, 1.5, 2.5) == pytest.approx(0.6, abs=1e-15)
    assert spl(False, 2.0, 2.0) == 0.0
    # A path shorter than the geodesic cannot happen, but must not score above 1.
    assert spl(True, 2.0, 1.0) == 1.0


def test_spl_zero_geodesic_edge_cases():
    assert spl(True, 0.0, 0.0) == 1.0  # started on the source and stopped at once
    assert spl(True, 0.0, 1.0) == 0.0  # any walk was a detour
    assert spl(False, 0.0, 0.0) == 0.0


def test_sna_values():
    assert sna(True, 8, 5) == pytest.approx(5 / 8, abs=1e-15)
    assert sna(True, 5, 5) == 1.0
    assert sna(False, 5, 5) == 0.0
    assert sna(True, 0, 0) == 1.0


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda: spl(True, -1.0, 1.0), "geodesic_start"),
        (lambda: spl(True, 1.0, float("nan")), "path_length"),
        (lambda: spl(1, 1.0, 1.0), "success"),  # type: ignore[arg-type]  # the wrong type on purpose
        (lambda: sna(True, -2, 3), "num_actions"),
        (lambda: sna(True, 2, 3.5), "optimal_actions"),  # type: ignore[arg-type]  # the wrong type on purpose
        (lambda: dspl(True, -0.5, 1.0), "d_star"),
    ],
)
def test_bad_inputs_name_the_field(call, field):
    # A bad value is a ValueError, a value of the wrong type a TypeError.
    with pytest.raises((ValueError, TypeError), match=field):
        call()


def test_dynamic_metrics_are_the_static_ratios():
    assert dspl(True, 2.0, 2.5) == spl(True, 2.0, 2.5) == pytest.approx(0.8)
    assert dsna(True, 8, 5) == sna(True, 8, 5)
    assert dspl(False, 2.0, 2.0) == dsna(False, 3, 3) == 0.0


# ---------------------------------------------------------------- action counts
def test_path_action_count_straight_and_turns():
    positions, _, _, idx = grid_graph(4, 3)
    straight = [idx[(0, 0)], idx[(1, 0)], idx[(2, 0)], idx[(3, 0)]]
    assert path_action_count(straight, 0.0, positions) == 4  # 3 forwards + STOP
    assert path_action_count(straight, 90.0, positions) == 5  # + 1 turn right
    assert path_action_count(straight, -90.0, positions) == 5  # south: + 1 turn left
    assert path_action_count(straight, 180.0, positions) == 6  # facing away: 2 turns
    assert path_action_count(straight, 540.0, positions) == 6
    ell = [idx[(0, 0)], idx[(1, 0)], idx[(2, 0)], idx[(2, 1)], idx[(2, 2)]]
    assert path_action_count(ell, 0.0, positions) == 2 + 1 + 2 + 1
    zigzag = [idx[(0, 0)], idx[(1, 0)], idx[(1, 1)], idx[(2, 1)], idx[(2, 2)]]
    assert path_action_count(zigzag, 0.0, positions) == 4 + 3 + 1
    assert path_action_count([idx[(1, 1)]], 90.0, positions) == 1  # only STOP


def test_path_action_count_rejects_bad_paths():
    positions, _, _, idx = grid_graph(3, 3)
    with pytest.raises(ValueError, match="not along x or y"):
        path_action_count([idx[(0, 0)], idx[(1, 1)]], 0.0, positions)
    with pytest.raises(ValueError, match="empty"):
        path_action_count([], 0.0, positions)
    with pytest.raises(ValueError, match="multiple of 90"):
        path_action_count([idx[(0, 0)]], 45.0, positions)


def test_count_optimal_actions_minimises_over_shortest_paths():
    positions, neighbors, hops, _idx = grid_graph(4, 4, blocked={(1, 1), (2, 2)})
    rng = np.random.default_rng(0)
    n = len(positions)
    for _ in range(30):
        a, b = (int(v) for v in rng.integers(0, n, size=2))
        heading = float(rng.integers(0, 4) * 90)
        brute = min(
            path_action_count(p, heading, positions) for p in all_shortest_paths(neighbors, hops, a, b)
        )
        least = count_optimal_actions(neighbors, a, heading, b)
        # Optimal over all paths: never worse than the best shortest path, and at least
        # the forwards any path needs plus STOP.
        assert hops[a, b] + 1 <= least <= brute
    # Open 3x3 grid: a corner to the opposite corner facing east: F F L F F STOP.
    _, nb3, _, i3 = grid_graph(3, 3)
    assert count_optimal_actions(nb3, i3[(0, 0)], 0.0, i3[(2, 2)]) == 6
    assert count_optimal_actions(nb3, i3[(0, 0)], 180.0, i3[(2, 2)]) == 7  # one more turn
    assert count_optimal_actions(nb3, i3[(1, 1)], 0.0, i3[(1, 1)]) == 1


def test_count_optimal_actions_unreachable():
    _, neighbors, _, idx = grid_graph(3, 3, blocked={(1, 0), (1, 1), (1, 2)})
    assert count_optimal_actions(neighbors, idx[(0, 0)], 0.0, idx[(2, 2)]) == -1


# ---------------------------------------------------------------- dynamic target
def test_dynamic_target_on_a_line():
    # Line 0-1-2-3-4-5 from the agent's start node 0: hops = node index.
    hops_from_start = np.arange(6)
    # t: 0  1  2  3  4 ; hops <= t first holds at t = 4 (node 3: 3 <= 4).
    target = dynamic_target([5, 5, 4, 4, 3, 3], hops_from_start)
    assert (target.step, target.node, target.hops, target.found) == (4, 3, 3.0, True)
    # The callable form gives the same.
    assert dynamic_target([5, 5, 4, 4, 3, 3], lambda n: int(n)) == target
    # A static source at hop distance 3 is caught at t = 3, on its node.
    assert dynamic_target([3] * 6, hops_from_start)[:3] == (3, 3, 3.0)
    # A source that stays out of reach: the last step, flagged not found.
    assert dynamic_target([5, 5, 5], hops_from_start) == (2, 5, 5.0, False)
    # The agent starting on the source: caught at t = 0.
    assert dynamic_target([0, 1], hops_from_start)[:3] == (0, 0, 0.0)


def test_dynamic_target_unreachable_nodes_never_qualify():
    target = dynamic_target([1, 1, 2], np.array([0, -1, 2]))
    assert (target.step, target.node, target.hops) == (2, 2, 2.0)
    with pytest.raises(ValueError, match="source_nodes"):
        dynamic_target([], np.arange(3))


# ---------------------------------------------------------------- recorder
def line_recorder():
    positions, neighbors, hops, _ = grid_graph(6, 1)
    rec = EpisodeRecorder(
        hops=lambda a, b: int(hops[a, b]),
        positions=positions,
        grid_size=GRID,
        count_optimal_actions=lambda s, h, g: count_optimal_actions(neighbors, s, h, g),
    )
    return rec, hops


def test_recorder_moving_source_by_hand():
    rec, hops = line_recorder()
    # Agent at node 0 facing east; the source starts at node 5 and walks west.
    # The agent overshoots to node 4, turns around and catches the source on node 3.
    actions = [MOVE_FORWARD] * 4 + [TURN_LEFT, TURN_LEFT, MOVE_FORWARD, STOP]
    agent = [1, 2, 3, 4, 4, 4, 3, 3]
    heading = [0, 0, 0, 0, 90, 180, 180, 180]
    source = [5, 5, 4, 4, 4, 3, 3, 3]  # after each action; the start is 5
    rec.reset(0, 0.0, 5)
    for a, n, h, s in zip(actions, agent, heading, source):
        rec.step(a, n, h, s)
    out = rec.summary()
    # d*: t=0 h5, t=1 h5, t=2 h5, t=3 h4, t=4 h4 <= 4 -> node 4, d* = 4 hops = 2.0 m.
    assert out["success"] == 1.0
    assert out["num_actions"] == 8
    assert out["path_length"] == pytest.approx(5 * GRID)
    assert out["geodesic_start"] == pytest.approx(2.5)
    assert out["d_star"] == pytest.approx(2.0)
    assert out["dspl"] == pytest.approx(2.0 / 2.5)
    assert out["optimal_actions_dstar"] == 5  # 4 forwards + STOP
    assert out["dsna"] == pytest.approx(5 / 8)
    assert out["spl"] == pytest.approx(1.0)  # 2.5 m to the source's start, walked 2.5 m
    assert out["optimal_actions"] == 6
    assert out["sna"] == pytest.approx(6 / 8)
    # The incremental recorder agrees with the pure function.
    target = dynamic_target([5, *source], hops[0])
    assert target.hops * GRID == out["d_star"]


def test_recorder_static_episode_dynamic_equals_static():
    positions, neighbors, hops, idx = grid_graph(3, 3)
    paths = {}
    rec = EpisodeRecorder(
        hops=lambda a, b: int(hops[a, b]),
        positions=positions,
        grid_size=GRID,
        shortest_path=lambda a, b: paths.setdefault((a, b), all_shortest_paths(neighbors, hops, a, b)[-1]),
    )
    start, goal = idx[(0, 0)], idx[(2, 1)]
    # Facing north, the agent turns right first: R F F L F STOP (6 actions).
    steps = [
        (TURN_RIGHT, start, 0),
        (MOVE_FORWARD, idx[(1, 0)], 0),
        (MOVE_FORWARD, idx[(2, 0)], 0),
        (TURN_LEFT, idx[(2, 0)], 90),
        (MOVE_FORWARD, goal, 90),
        (STOP, goal, 90),
    ]
    rec.reset(start, 90.0, goal)
    for a, n, h in steps:
        rec.step(a, n, h, goal)
    out = rec.summary()
    assert out["success"] == 1.0 and out["num_actions"] == 6
    assert out["spl"] == pytest.approx(1.0)
    assert out["dspl"] == out["spl"]
    assert out["dsna"] == out["sna"]
    # n* follows the path the callable gives (north first: F R F F STOP = 5).
    path = all_shortest_paths(neighbors, hops, start, goal)[-1]
    assert out["optimal_actions"] == path_action_count(path, 90.0, positions) == 5
    assert out["sna"] == pytest.approx(5 / 6)


def test_recorder_failures_score_zero():
    rec, _ = line_recorder()
    rec.reset(0, 0.0, 3)
    for n in (1, 2):
        rec.step(MOVE_FORWARD, n, 0.0, 3)
    rec.step(STOP, 2, 0.0, 3)  # stopped one node short
    out = rec.summary()
    assert out["success"] == 0.0
    assert out["spl"] == out["sna"] == out["dspl"] == out["dsna"] == 0.0
    assert out["path_length"] == pytest.approx(1.0)
    with pytest.raises(RuntimeError, match="after STOP"):
        rec.step(MOVE_FORWARD, 3, 0.0, 3)
    # An episode cut by the step limit (no STOP) is a failure too.
    rec.reset(0, 0.0, 3)
    rec.step(MOVE_FORWARD, 1, 0.0, 3)
    assert rec.summary()["success"] == 0.0 and not rec.done


def test_recorder_collision_adds_no_length():
    rec, _ = line_recorder()
    rec.reset(5, 0.0, 5)  # facing the east end of the line: forward is blocked
    rec.step(MOVE_FORWARD, 5, 0.0, 5)
    rec.step(STOP, 5, 0.0, 5)
    out = rec.summary()
    assert out["path_length"] == 0.0 and out["success"] == 1.0
    assert out["spl"] == 1.0  # d0 = 0, path = 0
    assert out["sna"] == pytest.approx(1 / 2)


def test_recorder_for_scene_one_room():
    from sb3_davnav.world.floorplan import FloorPlan, Room
    from sb3_davnav.world.scene import Scene

    walls = np.array([[0, 0, 2, 0], [2, 0, 2, 1.5], [2, 1.5, 0, 1.5], [0, 1.5, 0, 0]], float)
    plan = FloorPlan(
        rooms=(Room(0, 0, 2, 1.5),), walls=walls, wall_rooms=np.array([[0, -1]] * 4),
        doorways=(), furniture=(), ceiling_height=2.5, width=2.0, length=1.5,
    )
    scene = Scene(plan, grid_size=0.5, sample_rate=16000)
    a = scene.node_at(0.25, 0.25)
    b = scene.node_at(1.75, 1.25)
    rec = EpisodeRecorder.for_scene(scene)
    rec.reset(a, 0.0, b)
    node, heading = a, 0.0
    for action in [MOVE_FORWARD] * 3 + [TURN_LEFT] + [MOVE_FORWARD] * 2 + [STOP]:
        if action == MOVE_FORWARD:
            node = scene.forward_neighbor(node, heading)
        elif action == TURN_LEFT:
            heading += 90.0
        rec.step(action, node, heading, b)
    out = rec.summary()
    assert node == b and out["success"] == 1.0
    assert out["geodesic_start"] == pytest.approx(2.5)
    assert out["spl"] == pytest.approx(1.0) and out["sna"] == pytest.approx(1.0)
    assert out["dspl"] == out["spl"] and out["dsna"] == out["sna"]


@pytest.mark.parametrize("heading", [0.0, 90.0, 180.0, 270.0])
def test_recorder_static_identity_random_walks(heading):
    positions, neighbors, hops, _ = grid_graph(4, 3)
    rng = np.random.default_rng(int(heading))
    rec = EpisodeRecorder(
        hops=lambda a, b: int(hops[a, b]), positions=positions, grid_size=GRID,
        count_optimal_actions=lambda s, h, g: count_optimal_actions(neighbors, s, h, g),
    )
    for _ in range(10):
        start, goal = (int(v) for v in rng.integers(0, len(positions), size=2))
        rec.reset(start, heading, goal)
        node, q = start, int(heading // 90)
        for _ in range(40):
            action = int(rng.choice([MOVE_FORWARD, TURN_LEFT, TURN_RIGHT]))
            if node == goal and rng.random() < 0.5:
                action = STOP
            if action == MOVE_FORWARD and neighbors[node, q] >= 0:
                node = int(neighbors[node, q])
            elif action == TURN_LEFT:
                q = (q + 1) % 4
            elif action == TURN_RIGHT:
                q = (q - 1) % 4
            rec.step(action, node, q * 90.0, goal)
            if action == STOP:
                break
        out = rec.summary()
        assert out["dspl"] == out["spl"] and out["dsna"] == out["sna"]
        assert out["d_star"] == out["geodesic_start"]
        assert 0.0 <= out["spl"] <= 1.0 and 0.0 <= out["sna"] <= 1.0


def test_recorder_rejects_bad_input():
    rec, _ = line_recorder()
    with pytest.raises(RuntimeError, match="before reset"):
        rec.summary()
    rec.reset(0, 0.0, 3)
    with pytest.raises(ValueError, match="action"):
        rec.step(7, 1, 0.0, 3)
    with pytest.raises(ValueError, match="agent_node"):
        rec.step(MOVE_FORWARD, 99, 0.0, 3)
    with pytest.raises(ValueError, match="multiple of 90"):
        rec.step(MOVE_FORWARD, 1, 30.0, 3)
    with pytest.raises(ValueError, match="grid_size"):
        EpisodeRecorder(hops=lambda a, b: 0, positions=np.zeros((2, 2)), grid_size=0.0,
                        shortest_path=lambda a, b: [a])
