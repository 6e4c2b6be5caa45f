"""Depth images of a :class:`~sb3_davnav.world.floorplan.FloorPlan` by vectorised ray casting.

The camera follows the SoundSpaces depth sensor: a pinhole camera with square pixels,
``resolution x resolution`` pixels, a horizontal field of view of ``hfov_deg`` (so the same
vertical field of view), ``sensor_height`` metres above the floor, its optical axis
horizontal along the agent's heading. Each pixel holds the perpendicular depth (the
distance along the optical axis, not along the ray) in metres, clipped to
``[0, max_depth]`` and divided by ``max_depth``. Row 0 is the top of the image, column 0
its left edge.

How a frame is computed (one ray per column, one per row, boxes as slab tests, culling) and
why it is fast: ``docs/design.md``, "Depth by ray casting".
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from sb3_davnav.common.validation import check_positive
from sb3_davnav.world.floorplan import FloorPlan

__all__ = ["DepthRenderer"]

# Tolerance on the segment parameter so a ray through the exact joint of two wall
# segments hits one of them instead of slipping between (plans meet on grid points).
_SEGMENT_EPS = 1e-7
# Hits closer than this (metres) are the camera standing on a surface, not a view of it.
_MIN_DEPTH = 1e-9
# Stands in for a zero ray direction component in the slab test (no division by zero).
_TINY = 1e-12


def _check_camera(
    floorplan: FloorPlan, resolution: int, hfov_deg: float, sensor_height: float, max_depth: float
) -> tuple[float, float, float]:
    """:class:`DepthRenderer`'s arguments checked: ``(hfov_deg, sensor_height, max_depth)`` as floats."""
    if not isinstance(floorplan, FloorPlan):
        raise ValueError(
            f"DepthRenderer.floorplan must be a FloorPlan, got {type(floorplan).__name__}"
        )
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) or resolution < 1:
        raise ValueError(f"DepthRenderer.resolution must be an integer >= 1, got {resolution!r}")
    hfov_deg = float(hfov_deg)
    if not (0.0 < hfov_deg < 180.0):
        raise ValueError(f"DepthRenderer.hfov_deg must be in (0, 180) degrees, got {hfov_deg!r}")
    sensor_height = check_positive("DepthRenderer.sensor_height", sensor_height)
    max_depth = check_positive("DepthRenderer.max_depth", max_depth)
    ceiling = float(floorplan.ceiling_height)
    if not sensor_height < ceiling:
        raise ValueError(
            f"DepthRenderer.sensor_height must be below the plan's ceiling_height "
            f"({ceiling} m), got {sensor_height}"
        )
    return hfov_deg, sensor_height, max_depth


class DepthRenderer:
    """Renders SoundSpaces-style depth images of one floor plan.

    :param floorplan: the geometry to render (walls, ceiling, furniture boxes).
    :param resolution: image width and height in pixels.
    :param hfov_deg: horizontal (and vertical) field of view in degrees, in (0, 180).
    :param sensor_height: camera height above the floor in metres, below the ceiling.
    :param max_depth: depth clip in metres; the output is depth / max_depth in [0, 1].
    """

    def __init__(
        self,
        floorplan: FloorPlan,
        resolution: int = 128,
        hfov_deg: float = 90.0,
        sensor_height: float = 1.25,
        max_depth: float = 10.0,
    ) -> None:
        hfov_deg, sensor_height, max_depth = _check_camera(floorplan, resolution, hfov_deg, sensor_height, max_depth)
        self.floorplan = floorplan
        self.resolution = int(resolution)
        self.hfov_deg = hfov_deg
        self.sensor_height = sensor_height
        self.max_depth = max_depth

        n = self.resolution
        half_width = math.tan(math.radians(hfov_deg) / 2.0)
        centres = (np.arange(n, dtype=np.float64) + 0.5) / n  # pixel centres in (0, 1)
        # Per unit of forward depth: sideways offset of column c (to the right) and rise
        # of row r (upwards); square pixels give both the same focal length.
        self._u = (2.0 * centres - 1.0) * half_width
        self._s = (1.0 - 2.0 * centres) * half_width
        self._floor_ceiling = self._floor_ceiling_depth(float(floorplan.ceiling_height))
        self._set_walls(np.asarray(floorplan.walls, dtype=np.float64).reshape(-1, 4))
        self._set_furniture(floorplan.furniture_array().reshape(-1, 5))
        # The view wedge for culling: a hair wider than the outermost column rays.
        self._cull_slope = half_width * (1.0 + 1e-6)
        # Culling points, four per shape: walls (end points, repeated) then box corners.
        wall_points = np.stack([self._wall_a, self._wall_b, self._wall_b, self._wall_b], axis=1)
        self._cull_points = np.concatenate([wall_points, self._box_corners]).reshape(-1, 2)

    def _floor_ceiling_depth(self, ceiling: float) -> np.ndarray:
        """Per row, the forward depth at which its ray meets the floor or the ceiling, clipped."""
        sensor_height, max_depth = self.sensor_height, self.max_depth
        with np.errstate(divide="ignore", invalid="ignore"):
            s = self._s
            floor = np.where(s < 0, -sensor_height / s, np.inf)
            ceil = np.where(s > 0, (ceiling - sensor_height) / s, np.inf)
        # Per-pixel arrays are kept in output units (depth / max_depth, float32), so the
        # image needs no final rescaling; the clip is applied to the walls, floor and
        # ceiling, which bound every pixel from above.
        return (np.minimum(np.minimum(floor, ceil), max_depth) / max_depth).astype(np.float32)

    def _set_walls(self, walls: np.ndarray) -> None:
        """Walls (W, 4): end points (for culling) and direction vectors (for intersection)."""
        self._wall_a = walls[:, :2].copy()
        self._wall_b = walls[:, 2:].copy()
        self._wall_e = walls[:, 2:] - walls[:, :2]
        self._num_walls = len(walls)

    def _set_furniture(self, furniture: np.ndarray) -> None:
        """Furniture (F, 5): footprint bounds and corners (for culling), and per (box, row) the
        forward-depth interval in which the row's ray is at or below the box top (the floor
        bounds it from below anyway)."""
        self._box_lo_xy = furniture[:, 0:2].copy()
        self._box_hi_xy = furniture[:, 2:4].copy()
        x0, y0, x1, y1 = furniture[:, 0], furniture[:, 1], furniture[:, 2], furniture[:, 3]
        self._box_corners = np.stack(  # (F, 4, 2)
            [np.stack([x0, y0], -1), np.stack([x1, y0], -1), np.stack([x1, y1], -1), np.stack([x0, y1], -1)],
            axis=1,
        )
        heights = furniture[:, 4]
        rise = (heights - self.sensor_height)[:, None]  # (F, 1): top relative to the sensor
        s_row = self._s[None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            top_depth = rise / s_row  # forward depth at which the ray crosses the top plane
        lo = np.where((s_row < 0) & (rise < 0), top_depth, 0.0)
        hi = np.where(s_row > 0, np.where(rise >= 0, top_depth, -np.inf), np.inf)
        hi = np.where((s_row == 0) & (rise < 0), -np.inf, hi)  # a level ray over a low box
        # Rows stored (F, R) in float32: they are gathered per visible box in every frame.
        self._box_row_lo = (lo / self.max_depth).astype(np.float32)
        self._box_row_hi = (hi / self.max_depth).astype(np.float32)

    # ------------------------------------------------------------------------------------

    def render(self, x: float, y: float, heading_deg: float) -> np.ndarray:
        """Depth image from ``(x, y)`` metres facing ``heading_deg`` (CCW from east).

        :return: float32 array (resolution, resolution, 1): perpendicular depth / max_depth.
        """
        for name, value in (("x", x), ("y", y), ("heading_deg", heading_deg)):
            if not math.isfinite(value):
                raise ValueError(f"DepthRenderer.render: {name} must be finite, got {value!r}")
        out = np.empty((self.resolution, self.resolution, 1), dtype=np.float32)
        self._render_into(float(x), float(y), float(heading_deg), out[..., 0])
        return out

    def render_many(self, xs: npt.ArrayLike, ys: npt.ArrayLike, headings: npt.ArrayLike) -> np.ndarray:
        """Depth images for a batch of poses (metres, metres, degrees CCW from east).

        Each image is rendered on its own (after culling, one pose's work is small, and
        stacking poses measured slower); this saves only the per-call overhead.

        :return: float32 array (B, resolution, resolution, 1), each as :meth:`render` gives it.
        """
        xs = np.asarray(xs, dtype=np.float64).reshape(-1)
        ys = np.asarray(ys, dtype=np.float64).reshape(-1)
        hd = np.asarray(headings, dtype=np.float64).reshape(-1)
        if not (len(xs) == len(ys) == len(hd)):
            raise ValueError(
                f"DepthRenderer.render_many: xs, ys and headings must have the same length, "
                f"got {len(xs)}, {len(ys)}, {len(hd)}"
            )
        for name, arr in (("xs", xs), ("ys", ys), ("headings", hd)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(
                    f"DepthRenderer.render_many: {name} must be finite, got {arr[~np.isfinite(arr)][:3]}"
                )
        n = self.resolution
        out = np.empty((len(xs), n, n, 1), dtype=np.float32)
        for i, (x, y, h) in enumerate(zip(xs.tolist(), ys.tolist(), hd.tolist())):
            self._render_into(x, y, h, out[i, ..., 0])
        return out

    # ------------------------------------------------------------------------------------

    def _render_into(self, x: float, y: float, heading_deg: float, out: np.ndarray) -> None:
        """Write one image (R, C), in units of ``max_depth``, into ``out``."""
        n = self.resolution
        theta = math.radians(heading_deg)
        fx, fy = math.cos(theta), math.sin(theta)  # forward
        rx, ry = fy, -fx  # right = forward turned 90 degrees clockwise
        # Horizontal ray direction per column, forward component 1.
        dx = fx + self._u * rx  # (C,)
        dy = fy + self._u * ry

        walls, boxes = self._in_view(x, y, fx, fy, rx, ry)
        # Parallel rays and segments divide by zero; the results are masked out.
        with np.errstate(divide="ignore", invalid="ignore"):
            wall_depth = self._wall_depths(x, y, dx, dy, walls)  # (C,), inf where none in view
        wall_n = (np.minimum(wall_depth, self.max_depth) / self.max_depth).astype(np.float32)
        # Work in (column, row) order: one column's pixels are contiguous, which is how
        # furniture hits are gathered; the result is transposed once at the end.
        depth = np.empty((n, n), dtype=np.float32)
        np.minimum(wall_n[:, None], self._floor_ceiling[None, :], out=depth)
        if len(boxes):
            self._apply_furniture(x, y, dx, dy, wall_depth, boxes, depth)
        out[...] = depth.T

    def _in_view(
        self, x: float, y: float, fx: float, fy: float, rx: float, ry: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Indices of the walls and of the boxes that may meet a column ray in range.

        A shape is culled when all its points are behind the camera, all beyond
        ``max_depth`` ahead (anything there renders as ``max_depth`` anyway), or all beyond
        the same side of the view wedge. Exact: a convex shape wholly outside one of these
        half-planes meets no column ray before ``max_depth``.
        """
        if len(self._cull_points) == 0:
            return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
        frame = np.array([[fx, rx], [fy, ry]])
        cam = self._cull_points @ frame - (x * fx + y * fy, x * rx + y * ry)  # (4S, 2)
        fwd = cam[:, 0].reshape(-1, 4)
        lat = cam[:, 1].reshape(-1, 4)
        k_fwd = self._cull_slope * fwd
        outside = (
            (fwd < 0.0).all(axis=1)
            | (fwd > self.max_depth).all(axis=1)
            | (lat > k_fwd).all(axis=1)
            | (lat < -k_fwd).all(axis=1)
        )
        keep = np.flatnonzero(~outside)
        split = np.searchsorted(keep, self._num_walls)
        return keep[:split], keep[split:] - self._num_walls

    def _wall_depths(
        self, px: float, py: float, dx: np.ndarray, dy: np.ndarray, walls: np.ndarray
    ) -> np.ndarray:
        """Forward depth (metres) of the nearest of ``walls`` along each column ray, (C,)."""
        if len(walls) == 0:
            return np.full(dx.shape, np.inf)
        ex, ey = self._wall_e[walls, 0], self._wall_e[walls, 1]  # (W,)
        apx = self._wall_a[walls, 0] - px
        apy = self._wall_a[walls, 1] - py
        dxe = dx[:, None]  # (C, 1)
        dye = dy[:, None]
        # Solve camera + z * d = a + t * e by Cramer's rule (2-D cross products).
        denom = dxe * ey - dye * ex  # (C, W)
        z_num = apx * ey - apy * ex  # (W,)
        t_num = apx * dye - apy * dxe  # (C, W)
        inv = 1.0 / denom
        z = z_num * inv
        t = t_num * inv
        ok = (z > _MIN_DEPTH) & (t >= -_SEGMENT_EPS) & (t <= 1.0 + _SEGMENT_EPS)
        return np.where(ok, z, np.inf).min(axis=1)

    def _apply_furniture(
        self,
        px: float,
        py: float,
        dx: np.ndarray,
        dy: np.ndarray,
        wall_depth: np.ndarray,
        boxes: np.ndarray,
        depth: np.ndarray,
    ) -> None:
        """Lower ``depth`` (C, R), in units of ``max_depth``, to the nearest hit on ``boxes``."""
        # Slab test of each column ray against each footprint, in forward depth.
        inv_dx = (1.0 / np.where(np.abs(dx) < _TINY, _TINY, dx))[:, None]  # (C, 1)
        inv_dy = (1.0 / np.where(np.abs(dy) < _TINY, _TINY, dy))[:, None]
        lo, hi = self._box_lo_xy[boxes], self._box_hi_xy[boxes]  # (F, 2)
        tx0 = (lo[:, 0] - px) * inv_dx  # (C, F)
        tx1 = (hi[:, 0] - px) * inv_dx
        ty0 = (lo[:, 1] - py) * inv_dy
        ty1 = (hi[:, 1] - py) * inv_dy
        z_in = np.maximum(np.minimum(tx0, tx1), np.minimum(ty0, ty1))
        z_out = np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1))
        z_in = np.maximum(z_in, 0.0)  # a camera inside a footprint enters it at once
        visible = (z_in <= z_out) & (z_in < wall_depth[:, None])
        # Only the (column, box) pairs whose ray meets the box in front of the wall enter
        # the per-pixel work (a handful per column), listed in column order.
        c_idx, k_idx = np.nonzero(visible)
        if len(k_idx) == 0:
            return
        f_idx = boxes[k_idx]
        scale = 1.0 / self.max_depth  # to the output units of ``depth``
        zi = (z_in[c_idx, k_idx] * scale).astype(np.float32)[:, None]  # (K, 1)
        zo = (z_out[c_idx, k_idx] * scale).astype(np.float32)[:, None]
        # Per row: enter at max(z_in, lo_r), leave at min(z_out, hi_r); empty = miss.
        enter = np.maximum(zi, self._box_row_lo[f_idx])  # (K, R)
        leave = np.minimum(zo, self._box_row_hi[f_idx])
        enter[enter > leave] = np.inf
        starts = np.flatnonzero(np.concatenate(([True], c_idx[1:] != c_idx[:-1])))
        nearest = np.minimum.reduceat(enter, starts, axis=0)  # (G, R): per hit column
        cols = c_idx[starts]
        depth[cols] = np.minimum(depth[cols], nearest)
