"""Geometric (occupancy) and acoustic maps, as AV-WaN and DAV-Nav build them.

Frames and conventions
----------------------
* World: metres, x east, y north; headings in degrees counter-clockwise from +x.
* Ego map (:func:`ego_map_from_depth`): ``map_size x map_size`` cells of ``cell_size``
  metres. The agent stands in the bottom-centre cell ``(map_size - 1, map_size // 2)``
  looking "up" the array: row ``r`` is ``k = map_size - 1 - r`` cells ahead, column ``c`` is
  ``m = c - map_size // 2`` cells to the right. A point ``f`` metres ahead and ``s`` metres
  to the right falls in the cell ``k = floor(f / cell + 1/2)``, ``m = floor(s / cell + 1/2)``,
  i.e. cells are centred on whole multiples of ``cell_size`` from the agent.
* Allocentric maps (:class:`GeometricMapper`, :class:`AcousticMapper`): arrays indexed
  ``[iy, ix]`` (row = y, column = x, so north is increasing rows), cell ``(iy, ix)`` covering
  ``[ox + ix * cell, ox + (ix + 1) * cell) x [oy + iy * cell, oy + (iy + 1) * cell)`` with
  ``(ox, oy) = origin_xy``.
* Egocentric crops: ``size x size`` cells, the agent in cell ``(size // 2, size // 2)``,
  facing up (decreasing rows), its right along increasing columns: the ego map's frame
  with the agent moved to the centre. Cells outside the allocentric map read 0.

Geometric channels are ``0 = obstacle`` and ``1 = explored``, values 0/1.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from sb3_davnav.common.validation import check_int, check_point, check_positive
from sb3_davnav.world.headings import GRID_STEPS, heading_quarter

__all__ = [
    "AcousticMapper",
    "DepthProjector",
    "GeometricMapper",
    "audio_intensity",
    "ego_map_from_depth",
]

# Nudge (in cells) before flooring world coordinates, so a point that float arithmetic puts
# a hair below a cell boundary (e.g. 4.9999999 cells) lands deterministically in the cell
# above, as the exact value would.
_CELL_EPS = 1e-6


# ====================================================================== depth -> ego map
class DepthProjector:
    """Unprojects SoundSpaces depth images into the ego map (precomputed per camera).

    :param resolution: image (height, width) in pixels.
    :param hfov_deg: horizontal field of view (degrees); pixels are square.
    :param max_depth: the depth clip (metres); inputs are depth / max_depth in [0, 1].
    :param sensor_height: camera height above the floor (metres).
    :param cell_size: ego-map cell size (metres).
    :param map_size: ego-map side (cells).
    :param max_range: points farther than this on the ground plane are dropped (metres).
    :param obstacle_band: (low, high) metres: a point is an obstacle when its height above the
        floor is in ``[low, high]``, and marks its cell explored when its height is at
        most ``high`` (so obstacle cells are explored too; higher points are ignored).

    The depth is the perpendicular (optical-axis) depth. Pixel ``(row, col)`` is unprojected
    through its centre: ``right = z * (2 (col + 1/2) / W - 1) * tan(hfov / 2)``,
    ``up = z * (1 - 2 (row + 1/2) / H) * tan(vfov / 2)``, ``height = sensor_height + up``.
    Pixels reading 0 (no return) or 1 (at or beyond the clip: no surface measured) are
    ignored, as are points whose cell falls outside the ego map.
    """

    def __init__(
        self,
        resolution: tuple[int, int] = (128, 128),
        hfov_deg: float = 90.0,
        max_depth: float = 10.0,
        sensor_height: float = 1.25,
        cell_size: float = 0.1,
        map_size: int = 31,
        max_range: float = 3.1,
        obstacle_band: tuple[float, float] = (0.5, 2.0),
    ) -> None:
        if len(resolution) != 2:
            raise ValueError(f"resolution must be (height, width) pixels, got {resolution!r}")
        h_px = check_int("resolution[0]", resolution[0], 1)
        w_px = check_int("resolution[1]", resolution[1], 1)
        hfov_deg = float(hfov_deg)
        if not 0.0 < hfov_deg < 180.0:
            raise ValueError(f"hfov_deg must be in (0, 180) degrees, got {hfov_deg!r}")
        self.resolution = (h_px, w_px)
        self.hfov_deg = hfov_deg
        self.max_depth = check_positive("max_depth", max_depth)
        self.sensor_height = check_positive("sensor_height", sensor_height)
        self.cell_size = check_positive("cell_size", cell_size)
        self.map_size = check_int("map_size", map_size, 1)
        self.max_range = check_positive("max_range", max_range)
        low, high = (float(v) for v in obstacle_band)
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ValueError(f"obstacle_band must be (low, high) metres with low < high, got {obstacle_band!r}")
        self.obstacle_band = (low, high)

        tan_h = math.tan(math.radians(hfov_deg) / 2.0)
        tan_v = tan_h * h_px / w_px  # square pixels
        cols = (np.arange(w_px) + 0.5) / w_px
        rows = (np.arange(h_px) + 0.5) / h_px
        right = np.broadcast_to((2.0 * cols - 1.0) * tan_h, (h_px, w_px)).reshape(-1)
        up = np.broadcast_to(((1.0 - 2.0 * rows) * tan_v)[:, None], (h_px, w_px)).reshape(-1)
        # Everything below works in ego cells and float32 on whole images: masks over all
        # pixels are cheaper than gathering the kept ones first (measured 3x).
        self._depth_to_cells = np.float32(self.max_depth / self.cell_size)
        self._right = right.astype(np.float32)  # cells right per cell of depth
        self._up = up.astype(np.float32)  # cells up per cell of depth
        # A pixel's ground-plane range is z * sqrt(1 + right^2): the range limit becomes a
        # per-pixel limit on the normalised depth. Depth 1 (the clip) is never kept.
        limit = self.max_range / np.sqrt(1.0 + right**2) / self.max_depth
        limit = np.minimum(limit, np.nextafter(np.float32(1.0), np.float32(0.0)))
        self._limit = limit.astype(np.float32)
        self._agent_col = self.map_size // 2
        low, high = self.obstacle_band
        self._low_cells = np.float32((low - self.sensor_height) / self.cell_size)
        self._high_cells = np.float32((high - self.sensor_height) / self.cell_size)

    def _select(self, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Indices of the kept pixels (valid, in range, inside the ego map, at or below the
        band's top), with per-pixel depth, shifted column coordinate and height, in cells."""
        d = self._check_depth(depth)
        s = self.map_size
        z = d * self._depth_to_cells
        # Column coordinate shifted so that its floor is the ego-map column, >= 0 inside.
        col = z * self._right + np.float32(0.5 + self._agent_col)
        rise = z * self._up
        keep = (d > 0.0) & (d <= self._limit) & (z < np.float32(s - 0.5))
        keep &= (col >= 0.0) & (col < np.float32(s)) & (rise <= self._high_cells)
        return np.flatnonzero(keep), z, col, rise

    def cells(self, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ego cells of the points that mark their cell explored (every kept point does).

        :return: ``(ahead, col, obstacle)``: int64 cells ahead ``k`` (row ``map_size - 1 - k``),
            int64 ego-map columns, and a bool obstacle flag per point.
        """
        keep, z, col, rise = self._select(depth)
        # Truncation is floor here: both values are >= 0 on kept pixels.
        ahead = (z[keep] + np.float32(0.5)).astype(np.int64)
        cols = col[keep].astype(np.int64)
        obstacle = rise[keep] >= self._low_cells
        return ahead, cols, obstacle

    def points(self, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The same points as :meth:`cells`, in metres.

        :return: ``(ahead, right, obstacle)``: float64 metres ahead of and to the right of the
            sensor on the ground plane, and a bool obstacle flag per point.
        """
        keep, z, col, rise = self._select(depth)
        ahead = z[keep].astype(np.float64) * self.cell_size
        right = (col[keep].astype(np.float64) - (0.5 + self._agent_col)) * self.cell_size
        obstacle = rise[keep] >= self._low_cells
        return ahead, right, obstacle

    def ego_map(self, depth: np.ndarray) -> np.ndarray:
        """The ego map of one depth image: float32 (map_size, map_size, 2), 0/1 values."""
        ahead, cols, obstacle = self.cells(depth)
        s = self.map_size
        flat = (s - 1 - ahead) * s + cols
        out = np.zeros((s * s, 2), dtype=np.float32)
        out[flat, 1] = 1.0
        out[flat[obstacle], 0] = 1.0
        return out.reshape(s, s, 2)

    def _check_depth(self, depth: np.ndarray) -> np.ndarray:
        d = np.asarray(depth)
        h_px, w_px = self.resolution
        if d.shape not in ((h_px, w_px), (h_px, w_px, 1)):
            raise ValueError(f"depth must have shape ({h_px}, {w_px}, 1) or ({h_px}, {w_px}), got {d.shape}")
        if not np.issubdtype(d.dtype, np.floating):
            raise ValueError(f"depth must be a float array normalised to [0, 1], got dtype {d.dtype}")
        d = d.reshape(-1)
        if d.dtype != np.float32:
            d = d.astype(np.float32)
        lo, hi = float(d.min()), float(d.max())
        if not (lo >= 0.0 and hi <= 1.0):  # also rejects NaN
            raise ValueError(f"depth must be normalised to [0, 1], got values in [{lo}, {hi}]")
        return d


@lru_cache(maxsize=16)
def _projector(*key) -> DepthProjector:
    return DepthProjector(*key)


def ego_map_from_depth(
    depth: np.ndarray,
    hfov_deg: float = 90.0,
    max_depth: float = 10.0,
    sensor_height: float = 1.25,
    cell_size: float = 0.1,
    map_size: int = 31,
    max_range: float = 3.1,
    obstacle_band: tuple[float, float] = (0.5, 2.0),
) -> np.ndarray:
    """AV-WaN's ego map of a normalised depth image (H, W, 1): float32 (map_size, map_size, 2),
    channel 0 obstacle, channel 1 explored; see :class:`DepthProjector` for the geometry and
    the module docstring for the frame (agent bottom-centre, facing up)."""
    shape = np.shape(depth)
    if len(shape) not in (2, 3):
        raise ValueError(f"depth must have shape (H, W, 1), got {shape}")
    key = ((int(shape[0]), int(shape[1])), float(hfov_deg), float(max_depth), float(sensor_height),
           float(cell_size), int(map_size), float(max_range), tuple(float(v) for v in obstacle_band))
    return _projector(*key).ego_map(depth)


# ====================================================================== allocentric grids
class _AllocentricMap:
    """An allocentric square map of ``channels`` values per cell: world coordinates <->
    cell indices, the array itself, clearing and egocentric crops."""

    def __init__(
        self, map_size_cells: int, cell_size: float, origin_xy: Sequence[float], channels: int, dtype: type
    ) -> None:
        self._name = type(self).__name__
        self.map_size = check_int(f"{self._name}.map_size_cells", map_size_cells, 1)
        self.cell_size = check_positive(f"{self._name}.cell_size", cell_size)
        self.origin_xy = check_point(f"{self._name}.origin_xy", origin_xy)
        self._map: np.ndarray = np.zeros((self.map_size, self.map_size, channels), dtype=dtype)

    @property
    def grid(self) -> np.ndarray:
        """The map itself, (map_size, map_size, channels) indexed ``[iy, ix, channel]``
        (a read-only view)."""
        view = self._map.view()
        view.setflags(write=False)
        return view

    def reset(self, origin_xy: Sequence[float] | None = None) -> None:
        """Clear the map; optionally move its lower-left corner to ``origin_xy`` (m)."""
        if origin_xy is not None:
            self.origin_xy = check_point(f"{self._name}.origin_xy", origin_xy)
        self._map.fill(0)

    def egocentric_crop(self, agent_xy: Sequence[float], heading_deg: float, size: int) -> np.ndarray:
        """The map around the agent, turned so it faces up: float32 (size, size, channels),
        the agent in cell (size // 2, size // 2), zeros outside the map."""
        iy, ix = self._agent_cell(agent_xy)
        return _rotated_crop(self._map, iy, ix, heading_deg, size)

    def cell_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices ``(iy, ix)`` (int64, possibly outside the map) of points (..., 2) (m)."""
        p = np.asarray(xy, dtype=np.float64)
        if p.shape[-1:] != (2,):
            raise ValueError(f"xy must have shape (..., 2) metres, got {p.shape}")
        ix = np.floor((p[..., 0] - self.origin_xy[0]) / self.cell_size + _CELL_EPS).astype(np.int64)
        iy = np.floor((p[..., 1] - self.origin_xy[1]) / self.cell_size + _CELL_EPS).astype(np.int64)
        return iy, ix

    def cell_centre(self, iy: np.ndarray, ix: np.ndarray) -> np.ndarray:
        """World coordinates (..., 2) metres of the centres of cells ``(iy, ix)``."""
        x = self.origin_xy[0] + (np.asarray(ix, dtype=np.float64) + 0.5) * self.cell_size
        y = self.origin_xy[1] + (np.asarray(iy, dtype=np.float64) + 0.5) * self.cell_size
        return np.stack([x, y], axis=-1)

    def _agent_cell(self, agent_xy: Sequence[float]) -> tuple[int, int]:
        x, y = check_point("agent_xy", agent_xy)
        cell_y, cell_x = self.cell_of(np.array([x, y]))
        iy, ix = int(cell_y), int(cell_x)
        if not (0 <= iy < self.map_size and 0 <= ix < self.map_size):
            lo = self.origin_xy
            hi = (lo[0] + self.map_size * self.cell_size, lo[1] + self.map_size * self.cell_size)
            raise ValueError(
                f"agent_xy {(x, y)} is outside the {self._name} map [{lo[0]}, {hi[0]}) x [{lo[1]}, {hi[1]}) m"
            )
        return iy, ix


def _crop_window(grid: np.ndarray, iy0: int, ix0: int, size: int) -> np.ndarray:
    """``grid[iy0:iy0+size, ix0:ix0+size]``, zero-padded where it leaves the map."""
    m = grid.shape[0]
    if 0 <= iy0 and iy0 + size <= m and 0 <= ix0 and ix0 + size <= m:
        return grid[iy0 : iy0 + size, ix0 : ix0 + size]
    out = np.zeros((size, size, *grid.shape[2:]), dtype=grid.dtype)
    y0, y1 = max(iy0, 0), min(iy0 + size, m)
    x0, x1 = max(ix0, 0), min(ix0 + size, m)
    if y0 < y1 and x0 < x1:
        out[y0 - iy0 : y1 - iy0, x0 - ix0 : x1 - ix0] = grid[y0:y1, x0:x1]
    return out


_WIDE = {1: np.uint8, 2: np.uint16, 4: np.uint32, 8: np.uint64}


def _cells_view(grid: np.ndarray) -> np.ndarray:
    """(M, M, C) as (M, M) with one wide unsigned element per cell (all channels' bytes),
    so transposes and gathers move whole cells rather than (.., C) rows (docs/design.md)."""
    wide = _WIDE.get(grid.dtype.itemsize * grid.shape[2])
    if wide is None or not grid.flags.c_contiguous:
        raise ValueError(f"map layout {grid.shape} {grid.dtype} cannot be viewed per cell")
    return grid.view(wide)[..., 0]


def _rotated_crop(grid: np.ndarray, iy: int, ix: int, heading_deg: float, size: int) -> np.ndarray:
    """Egocentric ``size x size`` crop of ``grid`` (M, M, C) around cell ``(iy, ix)``, float32.

    Crop cell ``(r, c)`` is ``k = size//2 - r`` cells ahead and ``m = c - size//2`` to the
    right, i.e. world cell ``(iy + k fy - m fx, ix + k fx + m fy)`` for the forward unit
    vector ``(fx, fy)``. For multiples of 90 degrees that is a slice turned by a transpose
    and flips (no per-cell index arithmetic); other headings sample the nearest cell.
    """
    size = check_int("size", size, 1)
    ctr = size // 2
    q = heading_quarter(heading_deg, "heading_deg")
    cells = _cells_view(grid)
    if q == 0:  # crop[r, c] = grid[iy + ctr - c, ix + ctr - r]
        w = _crop_window(cells, iy + ctr - size + 1, ix + ctr - size + 1, size)[::-1, ::-1].T
    elif q == 1:  # crop[r, c] = grid[iy + ctr - r, ix - ctr + c]
        w = _crop_window(cells, iy + ctr - size + 1, ix - ctr, size)[::-1]
    elif q == 2:  # crop[r, c] = grid[iy - ctr + c, ix - ctr + r]
        w = _crop_window(cells, iy - ctr, ix - ctr, size).T
    elif q == 3:  # crop[r, c] = grid[iy - ctr + r, ix + ctr - c]
        w = _crop_window(cells, iy - ctr, ix + ctr - size + 1, size)[:, ::-1]
    else:
        theta = math.radians(float(heading_deg))
        fx, fy = math.cos(theta), math.sin(theta)
        k = ctr - np.arange(size, dtype=np.float64)
        m = np.arange(size, dtype=np.float64) - ctr
        # Offsets from the agent's cell centre, rounded down to the cell they fall in.
        sy = np.floor((iy + 0.5 + k * fy)[:, None] - (m * fx)[None, :]).astype(np.int64)
        sx = np.floor((ix + 0.5 + k * fx)[:, None] + (m * fy)[None, :]).astype(np.int64)
        n = grid.shape[0]
        inside = (sy >= 0) & (sy < n) & (sx >= 0) & (sx < n)
        w = np.zeros((size, size), dtype=cells.dtype)
        w[inside] = cells[sy[inside], sx[inside]]
    w = np.ascontiguousarray(w)
    # astype copies: the crop never aliases the map, even when the window needed no copy.
    return w.view(grid.dtype).reshape(size, size, grid.shape[2]).astype(np.float32)


# ====================================================================== geometric map
class GeometricMapper(_AllocentricMap):
    """AV-WaN's allocentric occupancy map built from depth images.

    :param map_size_cells: side of the square map in cells (500 for Replica, 1200 for MP3D at
        0.1 m).
    :param cell_size: metres per cell; the ego map uses the same cells.
    :param origin_xy: world coordinates (m) of the map's lower-left corner (cell (0, 0)).
    :param ego_kwargs: passed to :class:`DepthProjector` (hfov_deg, max_depth, sensor_height,
        map_size, max_range, obstacle_band, resolution).

    Channels: ``0 = obstacle``, ``1 = explored``; cells only ever turn on (a cell once seen
    as obstacle stays one), as in AV-WaN. For a heading that is a multiple of 90 degrees the
    ego map is pasted with its agent cell on the agent's map cell (the agent's position is
    snapped to its cell); other headings project each depth point into the map directly.
    """

    def __init__(
        self,
        map_size_cells: int,
        cell_size: float = 0.1,
        origin_xy: Sequence[float] = (0.0, 0.0),
        **ego_kwargs,
    ) -> None:
        super().__init__(map_size_cells, cell_size, origin_xy, channels=2, dtype=np.uint8)
        self.projector = DepthProjector(cell_size=self.cell_size, **ego_kwargs)
        # Per heading quarter: map-cell offsets (d_iy, d_ix) of every ego cell, flattened in
        # the ego map's row-major order, so pasting is one gather/scatter.
        s = self.projector.map_size
        k = (s - 1 - np.arange(s))[:, None]
        m = (np.arange(s) - s // 2)[None, :]
        self._ego_offsets = []
        for fx, fy in GRID_STEPS:
            d_iy = np.broadcast_to(k * fy - m * fx, (s, s)).reshape(-1)
            d_ix = np.broadcast_to(k * fx + m * fy, (s, s)).reshape(-1)
            self._ego_offsets.append((d_iy.astype(np.int64), d_ix.astype(np.int64)))

    def update(
        self,
        depth: np.ndarray | None,
        agent_xy: Sequence[float],
        heading_deg: float,
        ego: np.ndarray | None = None,
    ) -> None:
        """Register one depth image (H, W, 1), normalised to [0, 1], taken at ``agent_xy``
        (m) facing ``heading_deg`` (degrees CCW from east).

        ``ego`` may pass the depth's ego map (``self.projector.ego_map(depth)``) when the
        caller keeps it, e.g. cached per pose; it is used for headings that are multiples of
        90 degrees, and ``depth`` may then be None."""
        iy, ix = self._agent_cell(agent_xy)
        q = heading_quarter(heading_deg, "heading_deg")
        n = self.map_size
        flat_map = self._map.reshape(-1, 2)
        if ego is None and depth is None:
            raise ValueError("GeometricMapper.update needs depth or ego, got neither")
        if q is None and depth is None:
            raise ValueError(f"GeometricMapper.update needs depth for heading {heading_deg} (not a multiple of 90)")
        if q is not None:
            # Collapse the points onto the (small) ego map first, then paste its cells.
            if ego is None:
                assert depth is not None  # checked above
                ego = self.projector.ego_map(depth)
            ego = ego.reshape(-1, 2)
            cells = np.flatnonzero(ego[:, 1])
            obstacle = ego[cells, 0] > 0
            d_iy, d_ix = self._ego_offsets[q]
            ty = iy + d_iy[cells]
            tx = ix + d_ix[cells]
        else:
            assert depth is not None  # checked above
            ahead_m, right_m, obstacle = self.projector.points(depth)
            theta = math.radians(float(heading_deg))
            fx, fy = math.cos(theta), math.sin(theta)
            x, y = check_point("agent_xy", agent_xy)
            wx = x + ahead_m * fx + right_m * fy  # right = (fy, -fx)
            wy = y + ahead_m * fy - right_m * fx
            ty, tx = self.cell_of(np.stack([wx, wy], axis=-1))
        inside = (ty >= 0) & (ty < n) & (tx >= 0) & (tx < n)
        target = ty * n + tx
        target = target[inside]
        flat_map[target, 1] = 1  # every kept point marks its cell explored
        flat_map[target[obstacle[inside]], 0] = 1

    def egocentric_crop(self, agent_xy: Sequence[float], heading_deg: float, size: int = 200) -> np.ndarray:
        """The map around the agent, turned so it faces up: float32 (size, size, 2), agent
        in cell (size // 2, size // 2), 0/1 values, zeros outside the map."""
        return super().egocentric_crop(agent_xy, heading_deg, size)

    def occupancy(self) -> np.ndarray:
        """Obstacle cells, bool (map_size, map_size) indexed ``[iy, ix]`` (a copy)."""
        return self._map[:, :, 0].astype(bool)

    def explored(self) -> np.ndarray:
        """Explored cells, bool (map_size, map_size) indexed ``[iy, ix]`` (a copy)."""
        return self._map[:, :, 1].astype(bool)

    def is_free(self, xy: np.ndarray) -> np.ndarray | bool:
        """Whether the cell containing each point (..., 2) metres is free for planning: not an
        obstacle (unexplored counts as free); points outside the map are not free."""
        iy, ix = self.cell_of(xy)
        n = self.map_size
        inside = (iy >= 0) & (iy < n) & (ix >= 0) & (ix < n)
        free = np.zeros(np.shape(iy), dtype=bool)
        free[inside] = self._map[iy[inside], ix[inside], 0] == 0
        return bool(free) if free.ndim == 0 else free

    def is_free_point(self, x: float, y: float) -> bool:
        """:meth:`is_free` of the one point ``(x, y)`` metres, in plain floats: the same
        arithmetic as :meth:`cell_of` (IEEE doubles), without its arrays."""
        ix = math.floor((x - self.origin_xy[0]) / self.cell_size + _CELL_EPS)
        iy = math.floor((y - self.origin_xy[1]) / self.cell_size + _CELL_EPS)
        n = self.map_size
        return 0 <= iy < n and 0 <= ix < n and not self._map[iy, ix, 0]


# ====================================================================== acoustic map
def audio_intensity(audio: np.ndarray, window: int = 150, threshold: float = 0.1) -> float:
    """AV-WaN's audio intensity of a multichannel waveform (C, n samples).

    Per channel: the onset is the first sample whose magnitude exceeds ``threshold`` times
    the channel's peak magnitude; the intensity is the mean of x^2 over the ``window``
    samples from the onset (fewer where the signal ends first). A silent channel scores 0.
    The result is the mean over channels.
    """
    x = np.asarray(audio, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] < 1 or x.shape[1] < 1:
        raise ValueError(f"audio must have shape (channels, samples) with both >= 1, got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("audio must be finite, got NaN or inf samples")
    window = check_int("window", window, 1)
    threshold = float(threshold)
    if not 0.0 <= threshold < 1.0:
        raise ValueError(f"threshold must be in [0, 1) of the peak, got {threshold!r}")
    magnitude = np.abs(x)
    peaks = magnitude.max(axis=1)
    values = []
    for ch, peak in zip(x, peaks):
        if peak == 0.0:
            values.append(0.0)
            continue
        onset = int(np.argmax(np.abs(ch) > threshold * peak))
        seg = ch[onset : onset + window]
        values.append(float(np.mean(seg * seg)))
    return float(np.mean(values))


class AcousticMapper(_AllocentricMap):
    """AV-WaN's acoustic map: the audio intensity heard on each cell of the waypoint grid.

    :param map_size_cells: side of the square map in cells.
    :param cell_size: metres per cell, the scene's grid size (0.5 Replica, 1.0 MP3D).
    :param origin_xy: world coordinates (m) of the lower-left corner; choose it so grid nodes
        fall on cell centres (nodes half a cell from the origin's multiples).

    The first visit to a cell stores the intensity heard there; each later visit stores
    ``0.5 * new + 0.5 * old``.
    """

    def __init__(self, map_size_cells: int, cell_size: float, origin_xy: Sequence[float] = (0.0, 0.0)) -> None:
        super().__init__(map_size_cells, cell_size, origin_xy, channels=1, dtype=np.float32)
        self._visited = np.zeros((self.map_size, self.map_size), dtype=bool)

    def reset(self, origin_xy: Sequence[float] | None = None) -> None:
        """Clear the map; optionally move its lower-left corner to ``origin_xy`` (m)."""
        super().reset(origin_xy)
        self._visited.fill(False)

    def update(self, agent_xy: Sequence[float], intensity: float) -> None:
        """Record the intensity heard at ``agent_xy`` (m) on the agent's cell."""
        value = float(intensity)
        if not math.isfinite(value) or value < 0:
            raise ValueError(f"intensity must be a finite number >= 0, got {intensity!r}")
        iy, ix = self._agent_cell(agent_xy)
        if self._visited[iy, ix]:
            value = 0.5 * value + 0.5 * float(self._map[iy, ix, 0])
        self._map[iy, ix, 0] = value
        self._visited[iy, ix] = True
