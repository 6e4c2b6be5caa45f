"""Depth images of a :class:`~sb3_davnav.world.floorplan.FloorPlan` by vectorised ray casting.

The camera follows the SoundSpaces depth sensor: a pinhole camera with square pixels,
``resolution x resolution`` pixels, a horizontal field of view of ``hfov_deg`` (so the same
vertical field of view), ``sensor_height`` metres above the floor, its optical axis
horizontal along the agent's heading. Each pixel holds the perpendicular depth (the
distance along the optical axis, not along the ray) in metres, clipped to
``[0, max_depth]`` and divided by ``max_depth``. Row 0 is the top of the image, column 0
its left edge.

How a frame is computed, and why it is fast
-------------------------------------------
Every pixel ray is parametrised by its forward depth ``z``: the ray through column ``c``
and row ``r`` is ``camera + z * (forward + u_c * right) + z * s_r * up``. With that
parametrisation the depth of a hit *is* the parameter, and two facts make the image cheap:

* The horizontal part of the ray depends on the column only, so walls (floor-to-ceiling
  segments) and the footprints of furniture boxes are intersected once per column
  (``resolution`` 2-D rays against all segments and boxes at once).
* The vertical part depends on the row only: the floor is hit at ``z = -h_s / s_r``, the
  ceiling at ``z = (H - h_s) / s_r`` and the top of a box of height ``h`` at
  ``z = (h - h_s) / s_r``, whatever the column (``h_s`` the sensor height).

A box is then a slab test in (column, row): the ray is inside the box's footprint for
``z`` in ``[z_in, z_out]`` (per column) and below its top for ``z`` in ``[lo_r, hi_r]``
(per row, precomputed per plan); it hits the box at ``max(z_in, lo_r)`` when that interval
is not empty, on the side face or on the top face. The pixel's depth is the minimum over
the nearest wall of its column, the floor or ceiling of its row, and the boxes its column
ray crosses in front of that wall; only those boxes (a handful) enter the per-pixel work.
"""

from __future__ import annotations

import math

import numpy as np

from sb3_davnav.world.floorplan import FloorPlan

__all__ = ["DepthRenderer"]

# Tolerance on the segment parameter so a ray through the exact joint of two wall
# segments hits one of them instead of slipping between (plans meet on grid points).
_SEGMENT_EPS = 1e-7
# Hits closer than this (metres) are the camera standing on a surface, not a view of it.
_MIN_DEPTH = 1e-9
# Stands in for a zero ray direction component in the slab test (no division by zero).
_TINY = 1e-12


def _positive_finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"DepthRenderer.{name} must be a finite number > 0, got {value!r}")
    return value


class DepthRenderer:
    """Renders SoundSpaces-style depth images of one floor plan.

    Args:
        floorplan: the geometry to render (walls, ceiling, furniture boxes).
        resolution: image width and height in pixels.
        hfov_deg: horizontal (and vertical) field of view in degrees, in (0, 180).
        sensor_height: camera height above the floor in metres, below the ceiling.
        max_depth: depth clip in metres; the output is depth / max_depth in [0, 1].
    """

    def __init__(
        self,
        floorplan: FloorPlan,
        resolution: int = 128,
        hfov_deg: float = 90.0,
        sensor_height: float = 1.25,
        max_depth: float = 10.0,
    ) -> None:
        if not isinstance(floorplan, FloorPlan):
            raise ValueError(
                f"DepthRenderer.floorplan must be a FloorPlan, got {type(floorplan).__name__}"
            )
        if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) or resolution < 1:
            raise ValueError(f"DepthRenderer.resolution must be an integer >= 1, got {resolution!r}")
        hfov_deg = float(hfov_deg)
        if not (0.0 < hfov_deg < 180.0):
            raise ValueError(f"DepthRenderer.hfov_deg must be in (0, 180) degrees, got {hfov_deg!r}")
        sensor_height = _positive_finite("sensor_height", sensor_height)
        max_depth = _positive_finite("max_depth", max_depth)
        ceiling = float(floorplan.ceiling_height)
        if not sensor_height < ceiling:
            raise ValueError(
                f"DepthRenderer.sensor_height must be below the plan's ceiling_height "
                f"({ceiling} m), got {sensor_height}"
            )
        walls = np.asarray(floorplan.walls, dtype=np.float64).reshape(-1, 4)
        furniture = floorplan.furniture_array().reshape(-1, 5)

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

        with np.errstate(divide="ignore", invalid="ignore"):
            s = self._s
            floor = np.where(s < 0, -sensor_height / s, np.inf)
            ceil = np.where(s > 0, (ceiling - sensor_height) / s, np.inf)
        self._floor_ceiling = np.minimum(floor, ceil).astype(np.float32)  # (R,)

        # Walls: start points and direction vectors.
        self._wall_a = walls[:, :2].copy()
        self._wall_e = walls[:, 2:] - walls[:, :2]

        # Furniture: footprint bounds, and per (box, row) the forward-depth interval in which
        # the row's ray is at or below the box top (the floor bounds it from below anyway).
        self._box_lo_xy = furniture[:, 0:2].copy()
        self._box_hi_xy = furniture[:, 2:4].copy()
        heights = furniture[:, 4]
        rise = (heights - sensor_height)[:, None]  # (F, 1): top relative to the sensor
        s_row = s[None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            top_depth = rise / s_row  # forward depth at which the ray crosses the top plane
        lo = np.where((s_row < 0) & (rise < 0), top_depth, 0.0)
        hi = np.where(s_row > 0, np.where(rise >= 0, top_depth, -np.inf), np.inf)
        hi = np.where((s_row == 0) & (rise < 0), -np.inf, hi)  # a level ray over a low box
        # Rows stored (F, R) in float32: they are gathered per visible box in every frame.
        self._box_row_lo = lo.astype(np.float32)
        self._box_row_hi = hi.astype(np.float32)

    # ------------------------------------------------------------------------------------

    def render(self, x: float, y: float, heading_deg: float) -> np.ndarray:
        """Depth image from ``(x, y)`` metres facing ``heading_deg`` (CCW from east).

        Returns:
            float32 array (resolution, resolution, 1): perpendicular depth / max_depth.
        """
        return self.render_many([x], [y], [heading_deg])[0]

    def render_many(self, xs: np.ndarray, ys: np.ndarray, headings: np.ndarray) -> np.ndarray:
        """Depth images for a batch of poses (metres, metres, degrees CCW from east).

        Returns:
            float32 array (B, resolution, resolution, 1), each as :meth:`render` gives it.
        """
        xs = np.asarray(xs, dtype=np.float64).reshape(-1)
        ys = np.asarray(ys, dtype=np.float64).reshape(-1)
        hd = np.asarray(headings, dtype=np.float64).reshape(-1)
        if not (len(xs) == len(ys) == len(hd)):
            raise ValueError(
                f"DepthRenderer.render_many: xs, ys and headings must have the same length, "
                f"got {len(xs)}, {len(ys)}, {len(hd)}"
            )
        for name, arr in (("x", xs), ("y", ys), ("heading_deg", hd)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"DepthRenderer: {name} must be finite, got {arr[~np.isfinite(arr)][:3]}")
        n = self.resolution
        batch = len(xs)
        if batch == 0:
            return np.zeros((0, n, n, 1), dtype=np.float32)

        theta = np.radians(hd)
        fx, fy = np.cos(theta), np.sin(theta)  # forward
        rx, ry = fy, -fx  # right = forward turned 90 degrees clockwise
        u = self._u
        # Horizontal ray direction per (pose, column), forward component 1.
        dx = fx[:, None] + u[None, :] * rx[:, None]  # (B, C)
        dy = fy[:, None] + u[None, :] * ry[:, None]

        wall_depth = self._wall_depths(xs, ys, dx, dy)  # (B, C), inf where no wall
        img = np.minimum(self._floor_ceiling[None, :, None], wall_depth[:, None, :].astype(np.float32))
        if len(self._box_lo_xy):
            furniture = self._furniture_depths(xs, ys, dx, dy, wall_depth)  # (B, R, C) or None
            if furniture is not None:
                np.minimum(img, furniture, out=img)
        np.minimum(img, np.float32(self.max_depth), out=img)
        img /= np.float32(self.max_depth)
        return img[..., None]

    # ------------------------------------------------------------------------------------

    def _wall_depths(self, px: np.ndarray, py: np.ndarray, dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
        """Forward depth (metres) of the nearest wall along each column ray, (B, C)."""
        if len(self._wall_a) == 0:
            return np.full(dx.shape, np.inf)
        ex, ey = self._wall_e[:, 0], self._wall_e[:, 1]  # (W,)
        apx = self._wall_a[None, :, 0] - px[:, None]  # (B, W)
        apy = self._wall_a[None, :, 1] - py[:, None]
        dxe = dx[:, :, None]  # (B, C, 1)
        dye = dy[:, :, None]
        # Solve camera + z * d = a + t * e by Cramer's rule (2-D cross products).
        denom = dxe * ey - dye * ex  # (B, C, W)
        z_num = (apx * ey - apy * ex)[:, None, :]  # (B, 1, W)
        t_num = apx[:, None, :] * dye - apy[:, None, :] * dxe
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / denom
            z = z_num * inv
            t = t_num * inv
        ok = (z > _MIN_DEPTH) & (t >= -_SEGMENT_EPS) & (t <= 1.0 + _SEGMENT_EPS)
        return np.where(ok, z, np.inf).min(axis=2)

    def _furniture_depths(
        self,
        px: np.ndarray,
        py: np.ndarray,
        dx: np.ndarray,
        dy: np.ndarray,
        wall_depth: np.ndarray,
    ) -> np.ndarray | None:
        """Forward depth (metres) of the nearest furniture hit per pixel, (B, R, C) float32,
        or None when no column ray meets a box in front of its wall."""
        # Slab test of each column ray against each footprint, in forward depth.
        with np.errstate(divide="ignore"):
            inv_dx = 1.0 / np.where(np.abs(dx) < _TINY, _TINY, dx)  # (B, C)
            inv_dy = 1.0 / np.where(np.abs(dy) < _TINY, _TINY, dy)
        lo, hi = self._box_lo_xy, self._box_hi_xy  # (F, 2)
        tx0 = (lo[None, None, :, 0] - px[:, None, None]) * inv_dx[:, :, None]  # (B, C, F)
        tx1 = (hi[None, None, :, 0] - px[:, None, None]) * inv_dx[:, :, None]
        ty0 = (lo[None, None, :, 1] - py[:, None, None]) * inv_dy[:, :, None]
        ty1 = (hi[None, None, :, 1] - py[:, None, None]) * inv_dy[:, :, None]
        z_in = np.maximum(np.minimum(tx0, tx1), np.minimum(ty0, ty1))
        z_out = np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1))
        z_in = np.maximum(z_in, 0.0)  # a camera inside a footprint enters it at once
        visible = (z_in <= z_out) & (z_in < wall_depth[:, :, None])
        per_column = visible.sum(axis=2)
        m = int(per_column.max())
        if m == 0:
            return None
        # Keep, per column, only the m boxes its ray crosses (padding with misses):
        # the per-pixel work then scales with what is in view, not with the plan.
        order = np.argsort(~visible, axis=2, kind="stable")[:, :, :m]  # (B, C, M)
        keep = np.take_along_axis(visible, order, axis=2)
        zi = np.where(keep, np.take_along_axis(z_in, order, axis=2), np.inf).astype(np.float32)
        zo = np.take_along_axis(z_out, order, axis=2).astype(np.float32)
        # Per (pose, box slot, row, column): enter at max(z_in, lo_r), leave at min(z_out, hi_r).
        row_lo = self._box_row_lo[order.transpose(0, 2, 1)]  # (B, M, C, R)
        row_hi = self._box_row_hi[order.transpose(0, 2, 1)]
        zi_t = zi.transpose(0, 2, 1)[..., None]  # (B, M, C, 1)
        zo_t = zo.transpose(0, 2, 1)[..., None]
        enter = np.maximum(zi_t, row_lo)
        leave = np.minimum(zo_t, row_hi)
        enter[enter > leave] = np.inf
        return enter.min(axis=1).transpose(0, 2, 1)  # (B, R, C)
