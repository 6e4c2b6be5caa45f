"""Image-source geometry of :class:`~sb3_davnav.world.acoustics.BinauralRIRModel` (see its
module docstring for the model).

A room is an axis-aligned box from the floor to the ceiling, so its images are the shoebox
lattice: :func:`room_images` gives the transforms ``image = signs * point + offsets`` of
every image up to ``max_order`` reflections, with the product of the reflection
coefficients met on the way. :class:`DoorPaths` holds every path through one or two
doorways between two rooms as flat arrays, so a pair's door arrivals are a few whole-array
operations. :func:`side_coverage` is the share of a room side that is wall (the rest is
doorway), which sets that side's reflection coefficient.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DoorPaths", "RoomImages", "axis_images", "room_images", "side_coverage"]


@dataclass(frozen=True)
class RoomImages:
    """Shoebox image templates of one room: image = signs * point + offsets (metres)."""

    signs: np.ndarray  # (M, 3) +-1
    offsets: np.ndarray  # (M, 3)
    gains: np.ndarray  # (M,) product of the reflection coefficients met
    orders: np.ndarray  # (M,) number of reflections; row 0 is the identity


def axis_images(lo: float, size: float, max_order: int) -> list[tuple[float, float, int, int]]:
    """Images along one axis of ``[lo, lo + size]``: (sign, offset, hits on lo, hits on hi).

    The image of ``x`` is ``sign * x + offset``: ``x + 2 n size`` (``|n|`` reflections on
    each wall) or ``2 lo - x + 2 n size`` (odd: one more on the ``lo`` wall for ``n <= 0``,
    on the ``hi`` wall for ``n >= 1``).
    """
    out = []
    for n in range(-max_order, max_order + 1):
        if 2 * abs(n) <= max_order:
            out.append((1.0, 2 * n * size, abs(n), abs(n)))
        hits = (n - 1, n) if n >= 1 else (1 - n, -n)
        if sum(hits) <= max_order:
            out.append((-1.0, 2 * lo + 2 * n * size, hits[0], hits[1]))
    return out


def room_images(box: tuple[float, float, float, float, float], betas: np.ndarray, max_order: int) -> RoomImages:
    """Templates for the box ``x0, y0, x1, y1, height`` with pressure reflection coefficients
    ``betas`` = (x0 side, x1 side, y0 side, y1 side, floor, ceiling)."""
    x0, y0, x1, y1, h = box
    axes = [axis_images(x0, x1 - x0, max_order), axis_images(y0, y1 - y0, max_order), axis_images(0.0, h, max_order)]
    rows = []
    for ax in axes[0]:
        for ay in axes[1]:
            if ax[2] + ax[3] + ay[2] + ay[3] > max_order:
                continue
            for az in axes[2]:
                hits = np.array([ax[2], ax[3], ay[2], ay[3], az[2], az[3]])
                order = int(hits.sum())
                if order > max_order:
                    continue
                gain = float(np.prod(betas**hits))
                rows.append((order, (ax[0], ay[0], az[0]), (ax[1], ay[1], az[1]), gain))
    rows.sort(key=lambda r: r[0])  # stable: the identity (order 0) comes first
    return RoomImages(
        signs=np.array([r[1] for r in rows], dtype=np.float64),
        offsets=np.array([r[2] for r in rows], dtype=np.float64),
        gains=np.array([r[3] for r in rows], dtype=np.float64),
        orders=np.array([r[0] for r in rows], dtype=np.int64),
    )


@dataclass(frozen=True)
class DoorPaths:
    """Every path through doorways from one room to another, as flat combination arrays
    (one row per pair of images: source image in the first room x door image in the last)."""

    first_sign: np.ndarray  # (C, 3) the source image transform in the source's room:
    first_offset: np.ndarray  # (C, 3)   image = first_sign * source + first_offset
    door1: np.ndarray  # (C, 3) first door centre
    normal1: np.ndarray  # (C, 3) unit normal pointing out of the source's room at door 1
    door_image: np.ndarray  # (C, 3) image of the last door centre in the receiver's room
    door_sign: np.ndarray  # (C, 3) linear part of that image transform
    normal2: np.ndarray  # (C, 3) unit normal pointing into the receiver's room at the last door
    middle_length: np.ndarray  # (C,) metres between the doors (0 for one door)
    middle_dir: np.ndarray  # (C, 3) unit direction door 1 -> door 2 (0 for one door)
    one_door: np.ndarray  # (C,) 1.0 for one-door paths, 0.0 for two
    gain: np.ndarray  # (C,) reflection coefficients of both legs
    unreflected: np.ndarray  # (C,) bool: both legs are the identity
    doors: np.ndarray  # (C, 2) door indices; a one-door path repeats its door


def side_coverage(walls: np.ndarray, axis: int, line: float, lo: float, hi: float) -> float:
    """Fraction of ``[lo, hi]`` on the line ``coordinate[axis] == line`` covered by ``walls``
    (all parallel to that line)."""
    if len(walls) == 0:
        return 0.0
    on_line = np.abs(walls[:, axis] - line) < 1e-6
    w = walls[on_line]
    a = np.minimum(w[:, 1 - axis], w[:, 3 - axis])
    b = np.maximum(w[:, 1 - axis], w[:, 3 - axis])
    # Wall pieces never overlap each other in a valid plan; clip to the side and sum.
    covered = np.clip(np.minimum(b, hi) - np.maximum(a, lo), 0.0, None).sum()
    return float(min(1.0, covered / (hi - lo)))
