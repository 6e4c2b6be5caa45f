"""Top-down images of a floor plan, with optional grid nodes, paths and markers.

The image is north up: plan ``x`` (east) runs to the right, plan ``y`` (north) runs up,
so image rows grow towards the south. A margin of floor-free background surrounds the
plan so the outer walls are drawn whole. Colours: rooms white, corridors light grey,
walls dark (doorways are the gaps between wall pieces), furniture by height band (the
bands the geometric map uses: below 0.5 m, 0.5 to 2 m, above 2 m).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt
from PIL import Image, ImageDraw

from sb3_davnav.common.files import atomic_open
from sb3_davnav.common.validation import check_positive
from sb3_davnav.world.floorplan import FloorPlan

__all__ = [
    "BACKGROUND_COLOUR",
    "CORRIDOR_COLOUR",
    "FURNITURE_BAND_COLOURS",
    "NODE_COLOUR",
    "ROOM_COLOUR",
    "VIDEO_BLOCK",
    "WALL_COLOUR",
    "furniture_colour",
    "plan_to_pixel",
    "render_topdown",
    "save_png",
    "topdown_margin",
    "video_shape",
]

RGB = tuple[int, int, int]

BACKGROUND_COLOUR: RGB = (150, 150, 150)
ROOM_COLOUR: RGB = (255, 255, 255)
CORRIDOR_COLOUR: RGB = (232, 232, 232)
WALL_COLOUR: RGB = (35, 35, 35)
NODE_COLOUR: RGB = (120, 140, 175)
# (upper height bound in metres, colour): low tables, then beds/sofas/shelves, then cabinets.
FURNITURE_BAND_COLOURS: tuple[tuple[float, RGB], ...] = (
    (0.5, (222, 203, 150)),
    (2.0, (176, 112, 62)),
    (math.inf, (88, 70, 128)),
)

# Pixels per metre above which an image would exceed this many pixels: refuse, not swap.
_MAX_PIXELS = 50_000_000


def furniture_colour(height: float) -> RGB:
    """The colour of a furniture piece ``height`` metres tall (its height band's colour).

    Bands: below 0.5 m, from 0.5 m up to and including 2 m, above 2 m.
    """
    if height < FURNITURE_BAND_COLOURS[0][0]:
        return FURNITURE_BAND_COLOURS[0][1]
    if height <= FURNITURE_BAND_COLOURS[1][0]:
        return FURNITURE_BAND_COLOURS[1][1]
    return FURNITURE_BAND_COLOURS[2][1]


def topdown_margin(pixels_per_metre: float) -> int:
    """Background margin (pixels) around the plan: a quarter metre, at least 4 pixels."""
    return max(4, int(round(0.25 * pixels_per_metre)))


def plan_to_pixel(floorplan: FloorPlan, xy: npt.ArrayLike, pixels_per_metre: float = 40) -> np.ndarray:
    """Image coordinates ``(column, row)`` (float pixels) of plan points ``xy`` (metres).

    ``xy`` has shape (K, 2) or (2,); the result has the same shape. North is up.
    """
    ppm = check_positive("pixels_per_metre", pixels_per_metre)
    xy = np.asarray(xy, dtype=np.float64)
    if xy.shape[-1:] != (2,):
        raise ValueError(f"plan_to_pixel: xy must have shape (K, 2) or (2,), got {xy.shape}")
    m = topdown_margin(ppm)
    col = m + xy[..., 0] * ppm
    row = m + (floorplan.length - xy[..., 1]) * ppm
    return np.stack([col, row], axis=-1)


def topdown_shape(width: float, length: float, pixels_per_metre: float = 40) -> tuple[int, int]:
    """(rows, columns) of :func:`render_topdown`'s image of a ``width`` x ``length`` plan
    (metres)."""
    ppm = check_positive("pixels_per_metre", pixels_per_metre)
    m = topdown_margin(ppm)
    return int(math.ceil(length * ppm)) + 2 * m + 1, int(math.ceil(width * ppm)) + 2 * m + 1


VIDEO_BLOCK = 16  # video frames' sides are multiples of this (H.264's macroblock)


def video_shape(shape: tuple[int, int], multiple: int = VIDEO_BLOCK) -> tuple[int, int]:
    """``shape`` (rows, columns) rounded up to multiples of ``multiple`` pixels: encoders
    (H.264 in yuv420p, which browsers and QuickTime play) need even sides, and a multiple
    of 16 spares them any resizing."""
    rows, cols = int(shape[0]), int(shape[1])
    return -(-rows // multiple) * multiple, -(-cols // multiple) * multiple


def pad_image(image: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``image`` (H, W, 3) centred on a ``shape`` (rows, columns) canvas of the background
    colour; a ValueError when it is larger than that."""
    rows, cols = int(shape[0]), int(shape[1])
    h, w = image.shape[:2]
    if h > rows or w > cols:
        raise ValueError(f"pad_image: a {h}x{w} image does not fit a {rows}x{cols} canvas")
    canvas = np.empty((rows, cols, 3), dtype=np.uint8)
    canvas[:] = BACKGROUND_COLOUR
    top, left = (rows - h) // 2, (cols - w) // 2
    canvas[top:top + h, left:left + w] = image
    return canvas


def render_topdown(
    floorplan: FloorPlan,
    nodes_xy: np.ndarray | None = None,
    paths: Iterable[tuple[np.ndarray, Sequence[int]]] = (),
    markers: Iterable[tuple[float, float, Sequence[int], float]] = (),
    pixels_per_metre: float = 40,
) -> np.ndarray:
    """A north-up image of ``floorplan`` as uint8 RGB, shape (H, W, 3).

    :param floorplan: the plan to draw.
    :param nodes_xy: optional (K, 2) grid node positions in metres, drawn as small dots.
    :param paths: ``(xy, rgb)`` items: ``xy`` a (K, 2) array of metres drawn as a polyline
        (one point: a dot) in colour ``rgb``; later items are drawn over earlier ones.
    :param markers: ``(x, y, rgb, radius_px)`` items (the agent, the source) drawn last, as
        filled discs of ``radius_px`` pixels.
    :param pixels_per_metre: scale; the image is about ``(length, width) * pixels_per_metre``
        plus a margin of :func:`topdown_margin` pixels on every side.
    """
    ppm = check_positive("pixels_per_metre", pixels_per_metre)
    height_px, width_px = topdown_shape(floorplan.width, floorplan.length, ppm)
    if width_px * height_px > _MAX_PIXELS:
        raise ValueError(
            f"render_topdown: pixels_per_metre = {ppm} gives a {width_px}x{height_px} image, "
            f"more than {_MAX_PIXELS} pixels; use a smaller scale"
        )
    image = Image.new("RGB", (width_px, height_px), BACKGROUND_COLOUR)
    canvas = _Canvas(ImageDraw.Draw(image), floorplan, ppm)
    canvas.plan()
    if nodes_xy is not None:
        canvas.nodes(nodes_xy)
    for i, path in enumerate(paths):
        canvas.path(i, path)
    for i, marker in enumerate(markers):
        canvas.marker(i, marker)
    return np.asarray(image, dtype=np.uint8).copy()


class _Canvas:
    """What :func:`render_topdown` draws, layer by layer, in plan metres."""

    def __init__(self, draw: ImageDraw.ImageDraw, floorplan: FloorPlan, ppm: float) -> None:
        self.draw, self.floorplan, self.ppm = draw, floorplan, ppm

    def px(self, points: npt.ArrayLike) -> list[tuple[float, float]]:
        """Pixel (column, row) of each plan point."""
        pixels = plan_to_pixel(self.floorplan, np.asarray(points, dtype=np.float64).reshape(-1, 2), self.ppm)
        return [(float(c), float(r)) for c, r in pixels]

    def plan(self) -> None:
        """Rooms, furniture (shaded by height) and walls with square caps."""
        for room in self.floorplan.rooms:
            (c0, r0), (c1, r1) = self.px([[room.x0, room.y1], [room.x1, room.y0]])
            colour = CORRIDOR_COLOUR if room.kind == "corridor" else ROOM_COLOUR
            self.draw.rectangle([c0, r0, c1, r1], fill=colour)
        for piece in self.floorplan.furniture:
            (c0, r0), (c1, r1) = self.px([[piece.x0, piece.y1], [piece.x1, piece.y0]])
            self.draw.rectangle([c0, r0, c1, r1], fill=furniture_colour(piece.height))
        wall_px = max(2, int(round(0.1 * self.ppm)))  # 10 cm: thin enough to keep doorways open
        for x0, y0, x1, y1 in np.asarray(self.floorplan.walls, dtype=np.float64).reshape(-1, 4):
            ends = self.px([[x0, y0], [x1, y1]])
            self.draw.line(ends, fill=WALL_COLOUR, width=wall_px)
            # Square caps, so corners close without gaps (PIL lines have butt ends).
            h = wall_px / 2
            for c, r in ends:
                self.draw.rectangle([c - h, r - h, c + h - 1, r + h - 1], fill=WALL_COLOUR)

    def nodes(self, nodes_xy: npt.ArrayLike) -> None:
        nodes = np.asarray(nodes_xy, dtype=np.float64)
        if nodes.ndim != 2 or nodes.shape[1] != 2:
            raise ValueError(f"render_topdown: nodes_xy must have shape (K, 2), got {nodes.shape}")
        radius = max(1.0, self.ppm / 25.0)
        for c, r in self.px(nodes):
            self.draw.ellipse([c - radius, r - radius, c + radius, r + radius], fill=NODE_COLOUR)

    def path(self, i: int, item: tuple[np.ndarray, Sequence[int]]) -> None:
        try:
            xy_in, colour = item
        except (TypeError, ValueError):
            raise ValueError(f"render_topdown: paths[{i}] must be an (xy, rgb) pair, got {item!r}") from None
        xy = np.asarray(xy_in, dtype=np.float64)
        if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) == 0:
            raise ValueError(f"render_topdown: paths[{i}] xy must have shape (K>=1, 2), got {xy.shape}")
        rgb = _check_rgb(colour, f"paths[{i}] colour")
        line_px = max(2, int(round(self.ppm / 13.0)))
        points = self.px(xy)
        if len(points) > 1:
            self.draw.line(points, fill=rgb, width=line_px, joint="curve")
        h = line_px / 2
        for c, r in (points[0], points[-1]):  # round the ends; a single point is a dot
            self.draw.ellipse([c - h, r - h, c + h, r + h], fill=rgb)

    def marker(self, i: int, item: tuple[float, float, Sequence[int], float]) -> None:
        try:
            x, y, colour, radius_in = item
        except (TypeError, ValueError):
            raise ValueError(
                f"render_topdown: markers[{i}] must be (x, y, rgb, radius_px), got {item!r}"
            ) from None
        rgb = _check_rgb(colour, f"markers[{i}] colour")
        radius = float(radius_in)
        if not (math.isfinite(radius) and radius > 0):
            raise ValueError(f"render_topdown: markers[{i}] radius_px must be > 0, got {radius!r}")
        ((c, r),) = self.px([[x, y]])
        outline = (0, 0, 0) if radius >= 3 else None  # keeps a marker visible on its own colour
        self.draw.ellipse([c - radius, r - radius, c + radius, r + radius], fill=rgb, outline=outline)


def save_png(image: np.ndarray, path: str | os.PathLike) -> Path:
    """Write a uint8 (H, W, 3) image as PNG, atomically (temp file, then rename)."""
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(
            f"save_png: image must be uint8 with shape (H, W, 3), got {image.dtype} {image.shape}"
        )
    path = Path(path)
    with atomic_open(path) as f:
        Image.fromarray(image).save(f, format="PNG")
    return path


def _check_rgb(colour: Sequence[int], what: str) -> RGB:
    values = tuple(colour) if isinstance(colour, (tuple, list, np.ndarray)) else ()
    if len(values) != 3 or not all(float(v).is_integer() and 0 <= v <= 255 for v in values):
        raise ValueError(f"render_topdown: {what} must be 3 integers in [0, 255], got {colour!r}")
    return tuple(int(v) for v in values)  # type: ignore[return-value]
