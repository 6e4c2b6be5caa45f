"""Ego maps, the allocentric geometric map and the acoustic map, against analytic scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sb3_davnav.envs.mapping import (
    AcousticMapper,
    DepthProjector,
    GeometricMapper,
    audio_intensity,
    ego_map_from_depth,
)

RES = 128
TAN = math.tan(math.radians(45.0))
SENSOR = 1.25
CEILING = 2.6
MAX_DEPTH = 10.0


def row_rise() -> np.ndarray:
    """Rise per metre of depth through each pixel row's centre (the pinhole model)."""
    return (1.0 - 2.0 * (np.arange(RES) + 0.5) / RES) * TAN


def synthetic_depth(wall: float | None, boxes: tuple[tuple[float, float, float], ...] = ()) -> np.ndarray:
    """Normalised depth (RES, RES, 1) of an infinitely wide scene in front of the camera: a
    floor, a ceiling, a wall facing the camera ``wall`` metres ahead (None: no wall) and
    slabs ``(near, far, height)`` spanning the whole width between ``near`` and ``far``
    metres ahead. Everything depends on the row only, computed ray by ray."""
    depth = np.full(RES, np.inf)
    for r, s in enumerate(row_rise()):
        hits = []
        if s < 0:
            hits.append(-SENSOR / s)  # floor
        if s > 0:
            hits.append((CEILING - SENSOR) / s)
        if wall is not None:
            hits.append(wall)  # the wall spans floor to ceiling: every ray that gets there hits it
        for near, far, height in boxes:
            if 0.0 <= SENSOR + near * s <= height:
                hits.append(near)  # front face
            if s < 0:
                z_top = (height - SENSOR) / s
                if near <= z_top <= far:
                    hits.append(z_top)
        depth[r] = min(hits)
    depth = np.minimum(depth, MAX_DEPTH) / MAX_DEPTH
    return np.repeat(depth[:, None], RES, axis=1)[..., None].astype(np.float32)


def dilate(mask: np.ndarray) -> np.ndarray:
    """Grow a boolean mask (H, W, ...) by one cell in the 8 directions (no wrap-around)."""
    padded = np.pad(mask, ((1, 1), (1, 1)) + ((0, 0),) * (mask.ndim - 2))
    out = np.zeros_like(mask)
    h, w = mask.shape[:2]
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            out |= padded[dy : dy + h, dx : dx + w]
    return out


# ====================================================================== ego map
def test_wall_straight_ahead_projects_at_its_distance():
    ego = ego_map_from_depth(synthetic_depth(wall=2.0))
    assert ego.shape == (31, 31, 2) and ego.dtype == np.float32
    obstacle, explored = ego[..., 0], ego[..., 1]
    # 2.0 m ahead = 20 cells ahead of the agent's row 30: row 10, across the whole width
    # (at 2 m the 90 degree view spans +-2 m, wider than the map's +-1.5 m).
    expected = np.zeros((31, 31))
    expected[10, :] = 1.0
    np.testing.assert_array_equal(obstacle, expected)
    # Nothing is seen beyond the wall.
    assert explored[:10].sum() == 0
    # The floor is seen from 1.25 m (the lowest ray) to the wall, straight ahead.
    column = explored[:, 15]
    assert column[10:18].all()
    assert not column[19:].any()  # 1.2 m and closer: below the field of view


def test_floor_is_explored_not_obstacle():
    ego = ego_map_from_depth(synthetic_depth(wall=None))
    obstacle, explored = ego[..., 0], ego[..., 1]
    assert obstacle.sum() == 0
    # The floor is seen from ~1.25 m to the 3.1 m range (row 30 - 30 = 0 at 3.0 m ahead).
    assert explored[0:18, 15].all()
    # Far out to the side the floor is beyond the range and outside the field of view.
    assert explored[18:, 0].sum() == 0


def test_low_table_is_explored_not_obstacle_and_a_table_is_an_obstacle():
    low = ego_map_from_depth(synthetic_depth(wall=3.0, boxes=((1.5, 2.0, 0.4),)))
    # Only the wall at 3.0 m (row 0) is an obstacle; the low table's cells are explored.
    assert set(np.nonzero(low[..., 0])[0]) == {0}
    assert low[10:16, 15, 1].all()  # rows of 2.0..1.5 m ahead: the table's top and front
    table = ego_map_from_depth(synthetic_depth(wall=3.0, boxes=((1.5, 2.0, 0.75),)))
    # The table's front face at 1.5 m (row 15), its top towards 2.0 m (rows 14..10), and
    # the wall above it (row 0).
    rows = set(np.nonzero(table[..., 0])[0])
    assert {0, 11, 15} <= rows <= {0, 10, 11, 12, 13, 14, 15}
    assert table[15, :, 0].all()
    # The band's edges: a 0.55 m slab is an obstacle, a 0.45 m one is not.
    assert ego_map_from_depth(synthetic_depth(wall=None, boxes=((1.5, 2.0, 0.55),)))[..., 0].any()
    assert not ego_map_from_depth(synthetic_depth(wall=None, boxes=((1.5, 2.0, 0.45),)))[..., 0].any()


def test_range_limit_drops_far_points():
    # A wall at 3.2 m is beyond the 3.1 m range: no obstacle at all.
    ego = ego_map_from_depth(synthetic_depth(wall=3.2))
    assert ego[..., 0].sum() == 0
    # With a longer range and a bigger map, it appears 32 cells ahead.
    big = ego_map_from_depth(synthetic_depth(wall=3.2), map_size=41, max_range=4.0)
    assert set(np.nonzero(big[..., 0])[0]) == {40 - 32}


def test_zero_and_clipped_pixels_are_ignored():
    depth = np.zeros((RES, RES, 1), np.float32)
    assert ego_map_from_depth(depth).sum() == 0  # no returns at all
    assert ego_map_from_depth(np.ones((RES, RES, 1), np.float32)).sum() == 0  # all clipped
    # With a range beyond the clip, clipped pixels still do not become walls at 10 m.
    far = ego_map_from_depth(np.ones((RES, RES, 1), np.float32), map_size=201, max_range=12.0)
    assert far.sum() == 0


def test_lateral_position_of_a_point():
    # One pixel at column c, on the horizon row pair, 2.0 m deep: the point lies
    # 2.0 * u_c metres to the right, with u_c the column's ray slope.
    depth = np.zeros((RES, RES, 1), np.float32)
    c = 100
    depth[RES // 2, c, 0] = 0.2  # 2.0 m
    ego = ego_map_from_depth(depth)
    u = (2.0 * (c + 0.5) / RES - 1.0) * TAN
    m = math.floor(2.0 * u / 0.1 + 0.5)
    assert np.argwhere(ego[..., 0]).tolist() == [[10, 15 + m]]


@pytest.mark.parametrize(
    "depth, match",
    [
        (np.zeros((64, 64, 1), np.float32), "shape"),
        (np.full((RES, RES, 1), 1.5, np.float32), r"\[0, 1\]"),
        (np.full((RES, RES, 1), np.nan, np.float32), r"\[0, 1\]"),
        (np.zeros((RES, RES, 1), np.uint8), "float"),
    ],
)
def test_bad_depth_raises(depth, match):
    with pytest.raises(ValueError, match=match):
        DepthProjector().ego_map(depth)


# ====================================================================== geometric mapper
CENTRE = (5.05, 5.05)  # the centre of cell (50, 50) of a 100-cell map at the origin


def wall_cells(heading: float) -> set[tuple[int, int]]:
    mapper = GeometricMapper(100, 0.1)
    mapper.update(synthetic_depth(wall=2.0), CENTRE, heading)
    return {(int(i), int(j)) for i, j in np.argwhere(mapper.occupancy()).tolist()}


def test_wall_lands_in_the_right_allocentric_cells():
    span = range(35, 66)  # 31 cells, centred on the agent
    assert wall_cells(0.0) == {(iy, 70) for iy in span}  # east: 2 m to +x
    assert wall_cells(90.0) == {(70, ix) for ix in span}  # north: 2 m to +y
    assert wall_cells(180.0) == {(iy, 30) for iy in span}
    assert wall_cells(-90.0) == {(30, ix) for ix in span}
    assert wall_cells(450.0) == wall_cells(90.0)


@pytest.mark.parametrize("heading, expected", [(0.0, (50 - 11, 70)), (90.0, (70, 50 + 11)),
                                               (180.0, (50 + 11, 30)), (270.0, (30, 50 - 11)),
                                               (90.0 + 1e-4, (70, 50 + 11))])
def test_a_point_to_the_right_lands_to_the_right(heading, expected):
    # One pixel right of centre, 2.0 m deep: 2.0 * u = 1.14 m to the right = 11 cells
    # (u = 0.5703 for column 100); right of east is south, right of north is east.
    depth = np.zeros((RES, RES, 1), np.float32)
    depth[RES // 2, 100, 0] = 0.2
    mapper = GeometricMapper(100, 0.1)
    mapper.update(depth, CENTRE, heading)
    assert np.argwhere(mapper.occupancy()).tolist() == [list(expected)]
    crop = mapper.egocentric_crop(CENTRE, heading, size=80)[..., 0]
    assert np.argwhere(crop).tolist() == [[40 - 20, 40 + 11]]


def test_oblique_heading_puts_the_wall_on_its_line():
    heading = 30.0
    mapper = GeometricMapper(100, 0.1)
    mapper.update(synthetic_depth(wall=2.0), CENTRE, heading)
    cells = np.argwhere(mapper.occupancy())
    assert len(cells) > 20
    centres = mapper.cell_centre(cells[:, 0], cells[:, 1])
    f = np.array([math.cos(math.radians(heading)), math.sin(math.radians(heading))])
    ahead = (centres - np.array(CENTRE)) @ f
    # Every obstacle cell centre is within half a cell diagonal of the wall plane.
    assert np.all(np.abs(ahead - 2.0) <= 0.1 * math.sqrt(0.5) + 1e-9)


def test_general_path_matches_fast_path_near_a_right_angle():
    depth = synthetic_depth(wall=2.0, boxes=((1.5, 1.8, 0.8),))
    fast = GeometricMapper(100, 0.1)
    fast.update(depth, CENTRE, 90.0)
    slow = GeometricMapper(100, 0.1)
    slow.update(depth, CENTRE, 90.0 + 1e-4)  # not a multiple of 90: projects each point
    a, b = fast.grid.astype(int), slow.grid.astype(int)
    # Cell assignments may differ only where a point sits on a cell boundary.
    assert np.abs(a - b).sum() <= 0.02 * a.sum()
    assert (a[..., 0] & b[..., 0]).sum() >= 0.95 * a[..., 0].sum()


def test_map_accumulates_and_resets():
    mapper = GeometricMapper(100, 0.1)
    mapper.update(synthetic_depth(wall=2.0), CENTRE, 0.0)
    mapper.update(synthetic_depth(wall=2.0), CENTRE, 90.0)
    occ = mapper.occupancy()
    assert occ[50, 70] and occ[70, 50]  # both walls kept
    assert mapper.explored()[50, 65] and not occ[50, 65]
    assert mapper.is_free(np.array([6.55, 5.05])) is True  # floor cell in front of the east wall
    assert mapper.is_free((7.05, 5.05)) is False  # the east wall's cell
    assert mapper.is_free((1.0, 1.0)) is True  # unexplored counts as free
    assert mapper.is_free((-1.0, 5.0)) is False  # outside the map
    np.testing.assert_array_equal(mapper.is_free(np.array([[6.55, 5.05], [7.05, 5.05]])), [True, False])
    mapper.reset(origin_xy=(1.0, 1.0))
    assert mapper.grid.sum() == 0 and mapper.origin_xy == (1.0, 1.0)
    assert mapper.cell_of(np.array([1.05, 1.25])) == (2, 0)


def test_update_outside_the_map_raises():
    mapper = GeometricMapper(10, 0.1)
    with pytest.raises(ValueError, match="agent_xy"):
        mapper.update(synthetic_depth(wall=2.0), (5.0, 5.0), 0.0)


# ------------------------------------------------------------------ egocentric crops
@pytest.mark.parametrize("heading", [0.0, 90.0, 180.0, 270.0, 30.0])
def test_crop_shows_the_ego_map_ahead_of_the_centre(heading):
    depth = synthetic_depth(wall=2.0, boxes=((1.5, 1.8, 0.8),))
    ego = ego_map_from_depth(depth)
    mapper = GeometricMapper(100, 0.1)
    mapper.update(depth, CENTRE, heading)
    crop = mapper.egocentric_crop(CENTRE, heading, size=80)
    assert crop.shape == (80, 80, 2) and crop.dtype == np.float32
    # Crop cell (40 - k, 40 + m) is ego cell (30 - k, 15 + m): the agent at the centre.
    window = crop[40 - 30 : 41, 40 - 15 : 41 + 15]
    rest = crop.sum() - window.sum()
    if heading % 90 == 0:
        np.testing.assert_array_equal(window, ego)
        assert rest == 0
    else:  # resampled twice (into the map, back out of it): the same cells within one
        grown_ego = dilate(np.pad(ego > 0, ((0, 1), (1, 1), (0, 0))))[:-1, 1:-1]
        grown_window = dilate(window > 0)
        assert not ((window > 0) & ~grown_ego).any()
        assert not ((ego > 0) & ~grown_window).any()
        outside = crop.copy()
        outside[40 - 31 : 42, 40 - 16 : 42 + 15] = 0  # the ego window grown by one cell
        assert outside.sum() == 0


def test_crop_rotates_with_the_heading():
    mapper = GeometricMapper(100, 0.1)
    mapper.update(synthetic_depth(wall=2.0), CENTRE, 0.0)  # a wall 2 m east
    ctr = 40
    east_ahead = mapper.egocentric_crop(CENTRE, 0.0, size=80)[..., 0]
    assert set(np.nonzero(east_ahead)[0]) == {ctr - 20}  # ahead: 20 rows up
    east_right = mapper.egocentric_crop(CENTRE, 90.0, size=80)[..., 0]  # facing north
    assert set(np.nonzero(east_right)[1]) == {ctr + 20}  # to the right
    np.testing.assert_array_equal(np.nonzero(east_right)[0], np.arange(ctr - 15, ctr + 16))
    east_left = mapper.egocentric_crop(CENTRE, 270.0, size=80)[..., 0]  # facing south
    assert set(np.nonzero(east_left)[1]) == {ctr - 20}
    east_behind = mapper.egocentric_crop(CENTRE, 180.0, size=80)[..., 0]
    assert set(np.nonzero(east_behind)[0]) == {ctr + 20}


def test_crop_is_centred_on_the_agent_and_padded_outside():
    mapper = GeometricMapper(100, 0.1)
    mapper.update(synthetic_depth(wall=2.0), CENTRE, 0.0)
    # Standing 1 m west of the first pose: the wall is 30 cells ahead.
    crop = mapper.egocentric_crop((4.05, 5.05), 0.0, size=200)
    assert crop.shape == (200, 200, 2)
    assert set(np.nonzero(crop[..., 0])[0]) == {100 - 30}
    # Near the map's corner most of the crop lies outside the map: zeros, no error.
    corner = mapper.egocentric_crop((0.05, 0.05), 45.0, size=200)
    assert corner.shape == (200, 200, 2) and np.isfinite(corner).all()
    # The crop is a copy: writing to it leaves the map alone.
    before = mapper.grid.sum()
    crop[...] = 1.0
    assert mapper.grid.sum() == before


# ====================================================================== plan-based check
def test_explored_room_matches_the_floor_plan():
    """A single room with furniture, seen from many poses by the depth renderer: obstacle
    cells lie on the walls and on furniture between 0.5 and 2.0 m, within one cell, and every
    face of that geometry shows up; the low table is not an obstacle."""
    from sb3_davnav.world.depth import DepthRenderer
    from sb3_davnav.world.floorplan import FloorPlan, Furniture, Room

    width, length = 4.0, 3.0
    walls = np.array(
        [[0, 0, width, 0], [width, 0, width, length], [width, length, 0, length], [0, length, 0, 0]], float
    )
    furniture = (
        Furniture(1.0, 1.0, 1.6, 1.8, 0.75, "table"),
        Furniture(2.6, 2.0, 3.0, 2.4, 2.2, "tall_cabinet"),
        Furniture(2.5, 0.5, 3.3, 1.0, 0.4, "low_table"),
    )
    plan = FloorPlan(
        rooms=(Room(0, 0, width, length),), walls=walls, wall_rooms=np.array([[0, -1]] * 4),
        doorways=(), furniture=furniture, ceiling_height=CEILING, width=width, length=length,
    )
    renderer = DepthRenderer(plan)
    mapper = GeometricMapper(60, 0.1, origin_xy=(-1.0, -1.0))
    for x in np.arange(0.25, width, 0.5):
        for y in np.arange(0.25, length, 0.5):
            if any(f.x0 - 0.1 < x < f.x1 + 0.1 and f.y0 - 0.1 < y < f.y1 + 0.1 for f in furniture):
                continue
            for heading in (0.0, 90.0, 180.0, 270.0):
                mapper.update(renderer.render(x, y, heading), (x, y), heading)

    # The plan's obstacle geometry rasterised on the map's cells, by cell centre distance.
    iy, ix = np.mgrid[0:60, 0:60]
    centres = mapper.cell_centre(iy, ix)
    cx, cy = centres[..., 0], centres[..., 1]
    half = 0.05 + 1e-6  # cells whose closed square touches the geometry
    on_wall = (
        ((np.abs(cx) <= half) | (np.abs(cx - width) <= half)) & (cy >= -half) & (cy <= length + half)
    ) | (((np.abs(cy) <= half) | (np.abs(cy - length) <= half)) & (cx >= -half) & (cx <= width + half))
    in_obstacle = np.zeros_like(on_wall)
    on_face = np.zeros_like(on_wall)
    for f in furniture:
        if f.height < 0.5:
            continue
        inside = (cx >= f.x0 - half) & (cx <= f.x1 + half) & (cy >= f.y0 - half) & (cy <= f.y1 + half)
        core = (cx > f.x0 + half) & (cx < f.x1 - half) & (cy > f.y0 + half) & (cy < f.y1 - half)
        in_obstacle |= inside
        on_face |= inside & ~core
    truth = on_wall | in_obstacle

    occupied = mapper.occupancy()
    assert occupied.sum() > 100
    # Precision: every obstacle cell touches a wall or obstacle furniture (the poses stand
    # on cell centres, so not even the half-cell snap of the agent's position enters).
    assert not (occupied & ~truth).any()
    # Recall: every wall cell and every face cell of the obstacle furniture is seen.
    missed = (on_wall | on_face) & ~dilate(occupied)
    assert not missed.any(), np.argwhere(missed)
    # The low table is explored floor-level furniture, not an obstacle.
    low = furniture[2]
    low_core = (cx > low.x0 + 0.15) & (cx < low.x1 - 0.15) & (cy > low.y0 + 0.15) & (cy < low.y1 - 0.15)
    assert not (occupied & low_core).any()
    assert mapper.explored()[low_core].all()


# ====================================================================== acoustic map
def test_audio_intensity_hand_values():
    ch0 = np.concatenate([np.zeros(10), np.ones(200)])  # onset 10, 150 ones: 1.0
    ch1 = np.zeros(210)
    ch1[:5] = 0.05  # below 0.1 * peak: before the onset
    ch1[5:8] = -2.0  # peak magnitude 2 at sample 5: 3 samples of 4.0 in 150 -> 0.08
    assert audio_intensity(np.stack([ch0, ch1])) == pytest.approx((1.0 + 12.0 / 150) / 2)
    # The window shrinks where the signal ends: onset 2, samples [2, 5) of value 3.
    assert audio_intensity(np.array([[0.0, 0.0, 3.0, 3.0, 3.0]])) == pytest.approx(9.0)
    assert audio_intensity(np.zeros((2, 100))) == 0.0
    with pytest.raises(ValueError, match="audio"):
        audio_intensity(np.zeros(100))


def test_audio_intensity_ignores_quiet_lead_in():
    rng = np.random.default_rng(0)
    sig = rng.standard_normal(1000) * 0.5
    padded = np.concatenate([np.zeros(300), sig])
    assert audio_intensity(np.stack([padded, padded])) == pytest.approx(audio_intensity(sig[None]))


def test_acoustic_map_update_rule_exact():
    amap = AcousticMapper(10, 0.5)
    node = (1.25, 0.75)  # cell (iy, ix) = (1, 2)
    amap.update(node, 4.0)
    assert amap.grid[1, 2, 0] == 4.0  # first visit stores the intensity
    amap.update(node, 2.0)
    assert amap.grid[1, 2, 0] == 3.0  # 0.5 * 2 + 0.5 * 4
    amap.update(node, 1.0)
    assert amap.grid[1, 2, 0] == 2.0
    amap.update((1.75, 0.75), 8.0)  # the cell to the east
    assert amap.grid.sum() == pytest.approx(10.0)
    with pytest.raises(ValueError, match="intensity"):
        amap.update(node, -1.0)
    amap.reset()
    amap.update(node, 2.0)
    assert amap.grid[1, 2, 0] == 2.0  # a reset forgets the visits


def test_acoustic_crop_rotates_with_the_heading():
    amap = AcousticMapper(10, 0.5)
    amap.update((1.25, 0.75), 2.0)
    amap.update((1.75, 0.75), 8.0)  # one cell east of the agent
    crop = amap.egocentric_crop((1.25, 0.75), 0.0, 3)
    assert crop.shape == (3, 3, 1) and crop.dtype == np.float32
    assert crop[1, 1, 0] == 2.0 and crop[0, 1, 0] == 8.0  # facing east: ahead
    assert amap.egocentric_crop((1.25, 0.75), 90.0, 3)[1, 2, 0] == 8.0  # facing north: right
    assert amap.egocentric_crop((1.25, 0.75), 180.0, 3)[2, 1, 0] == 8.0  # behind
    assert amap.egocentric_crop((1.25, 0.75), 270.0, 3)[1, 0, 0] == 8.0  # left
