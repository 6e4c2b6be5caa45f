"""Headings on the grid: degrees counter-clockwise from +x (0 = east, 90 = north).

Agents face one of four headings; their *index* ``0..3`` (east, north, west, south) orders
every per-heading table of the package: ``Scene.neighbors`` columns, depth and spectrogram
cache keys, the map crops' rotations and the planners' moves. :data:`GRID_STEPS` holds the
unit grid step ``(di, dj)`` (cells along x, y) of each index.
"""

from __future__ import annotations

import math

from sb3_davnav.common.errors import InputError

__all__ = ["GRID_STEPS", "HEADINGS", "heading_index", "heading_quarter", "step_index", "turns_between"]

HEADINGS: tuple[int, ...] = (0, 90, 180, 270)
# Unit grid steps (di, dj) per heading index: east, north, west, south.
GRID_STEPS: tuple[tuple[int, int], ...] = ((1, 0), (0, 1), (-1, 0), (0, -1))
# Degrees within which a heading counts as a multiple of 90.
_TOLERANCE = 1e-6


def heading_quarter(heading: float, name: str = "heading") -> int | None:
    """The index 0..3 of a heading that is a multiple of 90 degrees (any turn, mod 360),
    None for any other finite heading; ``name`` is the field named when it is not finite."""
    h = float(heading)
    if not math.isfinite(h):
        raise InputError(f"{name} must be a finite number of degrees, got {heading!r}")
    h %= 360.0
    q = round(h / 90.0)
    return int(q) % 4 if abs(h - 90.0 * q) <= _TOLERANCE else None


def heading_index(heading: float, name: str = "heading") -> int:
    """The index 0..3 of a heading of 0/90/180/270 degrees (any multiple of 90 is accepted);
    other headings raise, naming ``name``."""
    q = heading_quarter(heading, name)
    if q is None:
        raise InputError(f"{name} must be a multiple of 90 degrees, got {heading!r}")
    return q


def step_index(di: int, dj: int) -> int:
    """The heading index of the unit grid step ``(di, dj)``."""
    return GRID_STEPS.index((di, dj))


def turns_between(q_from: int, q_to: int) -> int:
    """The fewest 90-degree turns from heading index ``q_from`` to ``q_to``: 0, 1 or 2."""
    d = (q_to - q_from) % 4
    return 2 if d == 2 else (0 if d == 0 else 1)
