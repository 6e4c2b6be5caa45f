"""Top-down plan images: geometry, colours, overlays, atomic PNG writing."""

from __future__ import annotations

import os

import numpy as np
import pytest
from PIL import Image

from sb3_davnav.world.floorplan import Doorway, FloorPlan, Furniture, Room
from sb3_davnav.world.topdown import (
    BACKGROUND_COLOUR,
    CORRIDOR_COLOUR,
    FURNITURE_BAND_COLOURS,
    NODE_COLOUR,
    ROOM_COLOUR,
    WALL_COLOUR,
    furniture_colour,
    plan_to_pixel,
    render_topdown,
    save_png,
    topdown_margin,
)

PPM = 40


def _two_rooms() -> FloorPlan:
    """Rooms [0, 4] x [0, 3] and a corridor [4, 6] x [0, 3], a doorway y in [1, 2] at x = 4."""
    walls = np.array(
        [
            [0, 0, 6, 0], [6, 0, 6, 3], [6, 3, 0, 3], [0, 3, 0, 0],
            [4, 0, 4, 1], [4, 2, 4, 3],
        ],
        dtype=np.float64,
    )
    furniture = (
        Furniture(0.5, 0.5, 1.5, 1.0, 0.4, "low_table"),
        Furniture(2.0, 2.0, 3.0, 2.8, 0.85, "sofa"),
        Furniture(5.0, 2.2, 5.8, 2.8, 2.2, "tall_cabinet"),
    )
    return FloorPlan(
        rooms=(Room(0, 0, 4, 3), Room(4, 0, 6, 3, kind="corridor")),
        walls=walls,
        wall_rooms=np.full((len(walls), 2), -1, dtype=np.int64),
        doorways=(Doorway(4, 1, 4, 2, rooms=(0, 1)),),
        furniture=furniture,
        ceiling_height=2.5,
        width=6.0,
        length=3.0,
    )


def _pixel(image: np.ndarray, plan: FloorPlan, x: float, y: float) -> tuple[int, int, int]:
    col, row = np.round(plan_to_pixel(plan, [x, y], PPM)).astype(int)
    red, green, blue = (int(v) for v in image[row, col][:3])
    return red, green, blue


def test_shape_dtype_and_north_up_orientation() -> None:
    plan = _two_rooms()
    image = render_topdown(plan, pixels_per_metre=PPM)
    m = topdown_margin(PPM)
    assert image.dtype == np.uint8
    assert image.shape == (3 * PPM + 2 * m + 1, 6 * PPM + 2 * m + 1, 3)
    # The plan's north-west corner is the top-left of the drawing, south-east bottom-right.
    np.testing.assert_allclose(plan_to_pixel(plan, [0.0, 3.0], PPM), [m, m])
    height, width = image.shape[:2]
    np.testing.assert_allclose(plan_to_pixel(plan, [6.0, 0.0], PPM), [width - 1 - m, height - 1 - m])
    assert tuple(image[0, 0]) == BACKGROUND_COLOUR
    # Twice the scale: twice the plan in pixels.
    big = render_topdown(plan, pixels_per_metre=2 * PPM)
    assert big.shape[1] - 2 * topdown_margin(2 * PPM) - 1 == 2 * (image.shape[1] - 2 * m - 1)


def test_floor_walls_and_doorway_colours() -> None:
    plan = _two_rooms()
    image = render_topdown(plan, pixels_per_metre=PPM)
    assert _pixel(image, plan, 3.0, 1.2) == ROOM_COLOUR
    assert _pixel(image, plan, 5.0, 1.5) == CORRIDOR_COLOUR
    assert _pixel(image, plan, 4.0, 0.5) == WALL_COLOUR  # the partition below the doorway
    assert _pixel(image, plan, 2.0, 0.0) == WALL_COLOUR  # the outer south wall
    assert _pixel(image, plan, 0.0, 3.0) == WALL_COLOUR  # a corner is closed
    # The doorway is a gap: floor on the wall line between y = 1 and y = 2.
    assert _pixel(image, plan, 4.0, 1.5) in (ROOM_COLOUR, CORRIDOR_COLOUR)


def test_furniture_is_coloured_by_height_band() -> None:
    plan = _two_rooms()
    image = render_topdown(plan, pixels_per_metre=PPM)
    low, mid, tall = (colour for _, colour in FURNITURE_BAND_COLOURS)
    assert len({low, mid, tall, ROOM_COLOUR, WALL_COLOUR}) == 5
    assert _pixel(image, plan, 1.0, 0.75) == low
    assert _pixel(image, plan, 2.5, 2.4) == mid
    assert _pixel(image, plan, 5.4, 2.5) == tall
    assert furniture_colour(0.49) == low and furniture_colour(0.5) == mid
    assert furniture_colour(2.0) == mid and furniture_colour(2.01) == tall


def test_nodes_paths_and_markers_are_drawn_in_their_colours() -> None:
    plan = _two_rooms()
    red, blue, green = (255, 0, 0), (0, 0, 255), (0, 160, 0)
    image = render_topdown(
        plan,
        nodes_xy=np.array([[0.25, 2.75], [3.25, 0.25]]),
        paths=[
            (np.array([[0.5, 1.5], [3.5, 1.5], [5.0, 1.5]]), blue),
            (np.array([[2.0, 0.25], [2.0, 1.2]]), red),
        ],
        markers=[(5.0, 0.8, green, 6)],
        pixels_per_metre=PPM,
    )
    assert _pixel(image, plan, 0.25, 2.75) == NODE_COLOUR
    assert _pixel(image, plan, 3.25, 0.25) == NODE_COLOUR
    assert _pixel(image, plan, 2.5, 1.5) == blue  # on the first polyline
    assert _pixel(image, plan, 4.0, 1.5) == blue  # through the doorway
    assert _pixel(image, plan, 2.0, 0.7) == red
    assert _pixel(image, plan, 5.0, 0.8) == green
    assert _pixel(image, plan, 2.5, 1.0) == ROOM_COLOUR  # paths are thin lines
    # Without overlays the same pixels are floor.
    bare = render_topdown(plan, pixels_per_metre=PPM)
    assert _pixel(bare, plan, 2.5, 1.5) == ROOM_COLOUR


def test_save_png_round_trips_and_leaves_no_temporary_file(tmp_path) -> None:
    plan = _two_rooms()
    image = render_topdown(plan, paths=[(np.array([[1.0, 1.0], [3.0, 2.0]]), (0, 0, 255))])
    path = save_png(image, tmp_path / "plan.png")
    assert os.listdir(tmp_path) == ["plan.png"]
    np.testing.assert_array_equal(np.asarray(Image.open(path).convert("RGB")), image)
    save_png(np.zeros_like(image), path)  # an overwrite replaces the file whole
    assert np.asarray(Image.open(path)).max() == 0
    with pytest.raises(ValueError, match="uint8"):
        save_png(image.astype(np.float32), tmp_path / "bad.png")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"pixels_per_metre": 0}, "pixels_per_metre"),
        ({"paths": [(np.zeros((2, 3)), (0, 0, 0))]}, "paths\\[0\\]"),
        ({"paths": [(np.zeros((2, 2)), (0, 0, 300))]}, "colour"),
        ({"markers": [(1.0, 1.0, (0, 0, 0), 0)]}, "radius_px"),
        ({"nodes_xy": np.zeros(4)}, "nodes_xy"),
    ],
)
def test_bad_arguments_raise_value_error(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        render_topdown(_two_rooms(), **kwargs)
