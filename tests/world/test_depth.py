"""Depth images of hand-made floor plans against analytic depths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sb3_davnav.world.depth import DepthRenderer
from sb3_davnav.world.floorplan import FloorPlan, Furniture, Room

N = 128
CEILING = 2.5
SENSOR = 1.25


def _rect_walls(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    return [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]]


def _plan(walls, rooms, furniture=(), ceiling=CEILING) -> FloorPlan:
    walls = np.array(walls, dtype=np.float64).reshape(-1, 4)
    xs, ys = walls[:, [0, 2]], walls[:, [1, 3]]
    return FloorPlan(
        rooms=tuple(rooms),
        walls=walls,
        wall_rooms=np.full((len(walls), 2), -1, dtype=np.int64),
        doorways=(),
        furniture=tuple(furniture),
        ceiling_height=ceiling,
        width=float(xs.max()),
        length=float(ys.max()),
    )


def _room(x1: float, y1: float, furniture=()) -> FloorPlan:
    return _plan(_rect_walls(0, 0, x1, y1), [Room(0, 0, x1, y1)], furniture)


def _row_slope(r: int) -> float:
    """Rise per metre of forward depth of row r's ray (HFOV = VFOV = 90 degrees)."""
    return (1.0 - (2 * r + 1) / N) * math.tan(math.radians(45.0))


HORIZON_ROWS = (N // 2 - 1, N // 2)
CENTRE_COLS = (N // 2 - 1, N // 2)


def test_shape_dtype_range_and_determinism() -> None:
    plan = _room(6, 5, [Furniture(3, 2, 4, 3, 0.8, "table")])
    renderer = DepthRenderer(plan)
    img = renderer.render(1.0, 1.5, 30.0)
    assert img.shape == (N, N, 1)
    assert img.dtype == np.float32
    assert img.min() >= 0.0 and img.max() <= 1.0
    np.testing.assert_array_equal(img, renderer.render(1.0, 1.5, 30.0))
    np.testing.assert_array_equal(img, DepthRenderer(plan).render(1.0, 1.5, 30.0))
    assert DepthRenderer(plan, resolution=32).render(1.0, 1.5, 30.0).shape == (32, 32, 1)


def test_wall_ahead_gives_perpendicular_depth_in_every_column() -> None:
    # Facing east 2 m from the east wall: every horizon pixel sees that wall at forward
    # depth 2 m (perpendicular depth, not the longer slant distance of side columns).
    renderer = DepthRenderer(_room(8, 4))
    img = renderer.render(6.0, 2.0, 0.0)[..., 0]
    for r in HORIZON_ROWS:
        np.testing.assert_allclose(img[r, :], 0.2, atol=1e-6)
    # Facing west the same pose is 6 m from the west wall.
    img = renderer.render(6.0, 2.0, 180.0)[..., 0]
    for r in HORIZON_ROWS:
        for c in CENTRE_COLS:
            assert img[r, c] == pytest.approx(0.6, abs=1e-6)


def test_heading_is_counter_clockwise_from_east() -> None:
    renderer = DepthRenderer(_room(8, 4))
    # (2, 1) is 3 m below the north wall, 1 m above the south one, 2 m from the west one.
    for heading, distance in ((90.0, 3.0), (270.0, 1.0), (180.0, 2.0), (0.0, 6.0)):
        img = renderer.render(2.0, 1.0, heading)[..., 0]
        assert img[HORIZON_ROWS[0], CENTRE_COLS[0]] == pytest.approx(distance / 10, abs=1e-6)


def test_floor_and_ceiling_at_analytic_depths() -> None:
    # Centre column facing a wall 6 m away: each row shows the floor (lower half), the
    # ceiling (upper half) or the wall, whichever its ray meets first.
    renderer = DepthRenderer(_room(8, 4))
    column = renderer.render(1.0, 2.0, 0.0)[:, CENTRE_COLS[1], 0]
    expected = []
    for r in range(N):
        s = _row_slope(r)
        plane = (CEILING - SENSOR) / s if s > 0 else -SENSOR / s
        expected.append(min(plane, 7.0) / 10.0)
    np.testing.assert_allclose(column, expected, rtol=1e-5)
    # The bottom row sees the floor at 1.25 / 0.9921875 m, the top row the ceiling.
    assert column[-1] == pytest.approx(SENSOR / (127 / 128) / 10, rel=1e-5)
    assert column[0] == pytest.approx((CEILING - SENSOR) / (127 / 128) / 10, rel=1e-5)


def test_depth_is_clipped_at_max_depth() -> None:
    img = DepthRenderer(_room(30, 4)).render(1.0, 2.0, 0.0)[..., 0]
    assert img[HORIZON_ROWS[0], CENTRE_COLS[0]] == 1.0  # the wall is 29 m away
    shallow = DepthRenderer(_room(30, 4), max_depth=2.0).render(1.0, 2.0, 0.0)[..., 0]
    assert shallow[-1, CENTRE_COLS[0]] == pytest.approx(SENSOR / (127 / 128) / 2.0, rel=1e-5)


def test_low_table_shows_in_lower_half_only_with_front_and_top_faces() -> None:
    empty = _room(8, 4)
    table = Furniture(3.0, 1.5, 4.0, 2.5, 0.45, "low_table")
    pose = (1.0, 2.0, 0.0)
    with_table = DepthRenderer(_room(8, 4, [table])).render(*pose)[..., 0]
    without = DepthRenderer(empty).render(*pose)[..., 0]
    changed = np.argwhere(np.abs(with_table - without) > 1e-6)
    assert len(changed) > 0
    assert changed[:, 0].min() >= N // 2  # rows of the lower half only
    col = with_table[:, CENTRE_COLS[0]]
    for r in range(N // 2, N):
        s = _row_slope(r)
        if -SENSOR <= s * 2.0 <= 0.45 - SENSOR:  # the front face at x = 3, 2 m ahead
            assert col[r] == pytest.approx(0.2, rel=1e-5), r
        elif 2.0 <= (0.45 - SENSOR) / s <= 3.0:  # the top face, seen from above
            assert col[r] == pytest.approx((0.45 - SENSOR) / s / 10, rel=1e-5), r


def test_tall_cabinet_shows_in_both_halves() -> None:
    cabinet = Furniture(3.0, 1.5, 3.5, 2.5, 2.1, "tall_cabinet")
    pose = (1.0, 2.0, 0.0)
    with_cabinet = DepthRenderer(_room(8, 4, [cabinet])).render(*pose)[..., 0]
    without = DepthRenderer(_room(8, 4)).render(*pose)[..., 0]
    changed = np.argwhere(np.abs(with_cabinet - without) > 1e-6)
    assert changed[:, 0].min() < N // 2 <= changed[:, 0].max()
    col = with_cabinet[:, CENTRE_COLS[0]]
    for r in range(N):
        if -SENSOR <= _row_slope(r) * 2.0 <= 2.1 - SENSOR:
            assert col[r] == pytest.approx(0.2, rel=1e-5), r


def test_furniture_on_the_left_appears_in_the_left_columns() -> None:
    # Facing east, north is to the left: a cabinet against the north wall.
    cabinet = Furniture(4.0, 3.0, 5.0, 3.8, 2.1, "tall_cabinet")
    pose = (2.0, 2.0, 0.0)
    with_cabinet = DepthRenderer(_room(8, 4, [cabinet])).render(*pose)[..., 0]
    without = DepthRenderer(_room(8, 4)).render(*pose)[..., 0]
    changed = np.argwhere(np.abs(with_cabinet - without) > 1e-6)
    assert len(changed) > 0 and changed[:, 1].max() < N // 2


def test_furniture_behind_a_wall_is_hidden() -> None:
    walls = [*_rect_walls(0, 0, 8, 4), [4, 0, 4, 4]]
    rooms = [Room(0, 0, 4, 4), Room(4, 0, 8, 4)]
    hidden = Furniture(5.0, 1.0, 6.0, 3.0, 2.1, "tall_cabinet")
    a = DepthRenderer(_plan(walls, rooms)).render(2.0, 2.0, 0.0)
    b = DepthRenderer(_plan(walls, rooms, [hidden])).render(2.0, 2.0, 0.0)
    np.testing.assert_array_equal(a, b)


def test_doorway_shows_the_room_beyond() -> None:
    # Two 4 m rooms side by side, a 1 m doorway in the middle of the wall at x = 4.
    walls = [*_rect_walls(0, 0, 8, 4), [4, 0, 4, 1.5], [4, 2.5, 4, 4]]
    renderer = DepthRenderer(_plan(walls, [Room(0, 0, 4, 4), Room(4, 0, 8, 4)]))
    img = renderer.render(2.0, 2.0, 0.0)[..., 0]
    row = HORIZON_ROWS[0]
    for c in CENTRE_COLS:
        assert img[row, c] == pytest.approx(0.6, abs=1e-6)  # the far wall at x = 8
    assert img[row, 0] == pytest.approx(0.2, abs=1e-6)  # the wall beside the doorway
    assert img[row, N - 1] == pytest.approx(0.2, abs=1e-6)
    # The doorway spans |y - 2| <= 0.5 at x = 4, i.e. |u| <= 0.25 for forward depth 2.
    through = np.isclose(img[row], 0.6, atol=1e-6)
    u = (2 * (np.arange(N) + 0.5) / N - 1)
    np.testing.assert_array_equal(through, np.abs(u) < 0.25)


def test_quarter_turn_in_a_symmetric_room_gives_the_same_image() -> None:
    # A square room with a four-fold symmetric set of boxes around its centre (3, 3).
    boxes = [
        Furniture(4.5, 2.5, 5.5, 3.5, 0.45, "low_table"),  # east
        Furniture(2.5, 4.5, 3.5, 5.5, 0.45, "low_table"),  # north
        Furniture(0.5, 2.5, 1.5, 3.5, 0.45, "low_table"),  # west
        Furniture(2.5, 0.5, 3.5, 1.5, 0.45, "low_table"),  # south
        Furniture(4.8, 0.2, 5.8, 1.2, 2.1, "tall_cabinet"),  # south-east, and its turns
        Furniture(4.8, 4.8, 5.8, 5.8, 2.1, "tall_cabinet"),
        Furniture(0.2, 4.8, 1.2, 5.8, 2.1, "tall_cabinet"),
        Furniture(0.2, 0.2, 1.2, 1.2, 2.1, "tall_cabinet"),
    ]
    renderer = DepthRenderer(_room(6, 6, boxes))
    images = renderer.render_many([3.0] * 4, [3.0] * 4, [0.0, 90.0, 180.0, 270.0])
    for img in images[1:]:
        np.testing.assert_allclose(img, images[0], atol=1e-6)
    # Not trivially so: an off-axis heading sees something else.
    assert np.abs(renderer.render(3.0, 3.0, 30.0) - images[0]).max() > 0.01


def test_render_many_matches_render() -> None:
    plan = _room(6, 5, [Furniture(3, 2, 4, 3, 0.8, "table"), Furniture(0.2, 4, 1, 4.8, 2.2, "tall_cabinet")])
    renderer = DepthRenderer(plan)
    xs, ys, hs = [1.0, 2.5, 5.0], [1.0, 4.5, 2.5], [10.0, 225.0, 180.0]
    batch = renderer.render_many(xs, ys, hs)
    assert batch.shape == (3, N, N, 1)
    for i in range(3):
        np.testing.assert_array_equal(batch[i], renderer.render(xs[i], ys[i], hs[i]))


def test_a_ray_through_a_wall_joint_does_not_leak() -> None:
    # The north wall split at x = 4 into two pieces; from (3, 3) the joint (4, 4) lies at
    # 45 degrees. Aim each column's ray in turn exactly at it: none may see past the plan.
    walls = [[0, 0, 8, 0], [8, 0, 8, 4], [8, 4, 4, 4], [4, 4, 0, 4], [0, 4, 0, 0]]
    renderer = DepthRenderer(_plan(walls, [Room(0, 0, 8, 4)]))
    u = 2 * (np.arange(N) + 0.5) / N - 1  # column offsets per unit forward depth
    headings = 45.0 + np.degrees(np.arctan(u))  # column c's ray then points at 45 degrees
    images = renderer.render_many(np.full(N, 3.0), np.full(N, 3.0), headings)[..., 0]
    seen = images[np.arange(N), HORIZON_ROWS[0], np.arange(N)]
    assert seen.max() < 1.0
    np.testing.assert_allclose(seen, math.sqrt(2) * np.cos(np.arctan(u)) / 10, rtol=1e-4)


def _brute_force_depth(plan: FloorPlan, pose, n: int, max_depth: float = 10.0) -> np.ndarray:
    """Independent reference: every pixel's 3-D ray against every surface as a 3-D box
    (walls as zero-thickness boxes, floor and ceiling as slabs), by the slab method."""
    x, y, heading = pose
    boxes = [[-1e3, -1e3, -1.0, 1e3, 1e3, 0.0], [-1e3, -1e3, plan.ceiling_height, 1e3, 1e3, 1e3]]
    for x0, y0, x1, y1 in plan.walls:  # axis-aligned walls in these plans
        boxes.append([min(x0, x1), min(y0, y1), 0.0, max(x0, x1), max(y0, y1), plan.ceiling_height])
    for f in plan.furniture:
        boxes.append([f.x0, f.y0, 0.0, f.x1, f.y1, f.height])
    lo, hi = np.array(boxes)[:, :3], np.array(boxes)[:, 3:]
    t = math.radians(heading)
    forward, right = np.array([math.cos(t), math.sin(t), 0.0]), np.array([math.sin(t), -math.cos(t), 0.0])
    origin = np.array([x, y, SENSOR])
    out = np.empty((n, n))
    for r in range(n):
        for c in range(n):
            u, s = (2 * (c + 0.5) / n - 1), (1 - 2 * (r + 0.5) / n)
            d = forward + u * right + np.array([0.0, 0.0, s])  # forward component 1: t = depth
            with np.errstate(divide="ignore", invalid="ignore"):
                t0, t1 = (lo - origin) / d, (hi - origin) / d
            t_in = np.nanmax(np.minimum(t0, t1), axis=1)
            t_out = np.nanmin(np.maximum(t0, t1), axis=1)
            hit = (t_in <= t_out) & (t_in > 0)
            out[r, c] = min(t_in[hit].min(), max_depth) / max_depth
    return out


def test_matches_an_independent_brute_force_ray_caster() -> None:
    walls = [*_rect_walls(0, 0, 9, 5), [5, 0, 5, 2], [5, 3, 5, 5]]
    boxes = [
        Furniture(1.0, 3.8, 2.6, 4.8, 0.55, "bed"),
        Furniture(2.2, 1.0, 3.0, 1.6, 0.4, "low_table"),
        Furniture(4.4, 0.2, 4.9, 1.3, 2.2, "tall_cabinet"),
        Furniture(6.5, 2.0, 7.4, 3.0, 0.75, "table"),
        Furniture(8.5, 3.5, 8.9, 4.8, 1.8, "shelf"),
    ]
    plan = _plan(walls, [Room(0, 0, 5, 5), Room(5, 0, 9, 5)], boxes)
    n = 24
    renderer = DepthRenderer(plan, resolution=n)
    rng = np.random.default_rng(7)
    for pose in [(1.3, 2.2, 13.0), (3.7, 3.1, 251.0)] + [
        (rng.uniform(0.3, 8.7), rng.uniform(0.3, 0.9), rng.uniform(0, 360)) for _ in range(2)
    ]:
        np.testing.assert_allclose(
            renderer.render(*pose)[..., 0], _brute_force_depth(plan, pose, n), rtol=1e-5, atol=1e-6
        )


def test_culling_of_far_and_off_view_geometry_is_exact() -> None:
    # A 30 m hall with cross walls and boxes all along it, a 4 m depth clip: most of the
    # geometry is behind, beside or beyond the view and skipped, without changing a pixel.
    walls = _rect_walls(0, 0, 30, 4)
    walls += [[x, 0.0, x, 1.5] for x in range(3, 30, 3)] + [[x, 2.5, x, 4.0] for x in range(3, 30, 3)]
    boxes = [Furniture(x + 0.5, 0.2, x + 1.2, 1.0, 0.3 + 0.2 * (x % 9), "shelf") for x in range(0, 29, 2)]
    plan = _plan(walls, [Room(0, 0, 30, 4)], boxes)
    n = 16
    renderer = DepthRenderer(plan, resolution=n, max_depth=4.0)
    for pose in [(14.2, 2.0, 0.0), (14.2, 2.0, 180.0), (7.7, 3.1, 300.0), (20.5, 1.2, 70.0)]:
        np.testing.assert_allclose(
            renderer.render(*pose)[..., 0],
            _brute_force_depth(plan, pose, n, max_depth=4.0),
            rtol=1e-5,
            atol=1e-6,
        )


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"resolution": 0}, "resolution"),
        ({"hfov_deg": 180.0}, "hfov_deg"),
        ({"sensor_height": 3.0}, "sensor_height"),
        ({"max_depth": -1.0}, "max_depth"),
    ],
)
def test_bad_settings_raise_value_error_naming_the_field(kwargs, field) -> None:
    with pytest.raises(ValueError, match=field):
        DepthRenderer(_room(4, 4), **kwargs)


def test_bad_pose_raises_value_error() -> None:
    renderer = DepthRenderer(_room(4, 4))
    with pytest.raises(ValueError, match="x"):
        renderer.render(float("nan"), 1.0, 0.0)
    with pytest.raises(ValueError, match="same length"):
        renderer.render_many([1.0, 2.0], [1.0], [0.0])
