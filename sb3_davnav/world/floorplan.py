"""Procedural floor plans of indoor homes: rooms, walls with doorways, furniture.

A :class:`FloorPlan` is pure geometry, in metres, in the plan's frame: x to the east, y to
the north, z up from the floor. Everything else in the simulator (the navigation graph, depth
images, room acoustics) is computed from it.

Conventions
-----------
* Rooms are axis-aligned rectangles that tile the plan without overlap; corridors are rooms
  too (``kind == "corridor"``). Room boundaries lie on multiples of the family's grid size,
  so grid nodes (cell centres) are half a cell away from every wall.
* Walls are zero-thickness vertical segments from the floor to the ceiling. A wall between
  two rooms is split where a doorway opens; ``walls`` holds only the solid pieces.
* A doorway is a gap in the wall between two rooms, full height (doors stand open).
* Furniture pieces are boxes standing on the floor, ``height`` metres tall.

The generator is deterministic: the same ``(family parameters, seed)`` gives the same plan,
bit for bit, on every machine (it uses only ``numpy.random.Generator`` draws and exact
arithmetic on multiples of the grid).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.cluster.hierarchy import DisjointSet

__all__ = [
    "FURNITURE_KINDS",
    "Doorway",
    "FloorPlan",
    "Furniture",
    "PlanParameters",
    "Room",
    "generate_floorplan",
    "largest_plan_side",
]


@dataclass(frozen=True)
class Room:
    """An axis-aligned rectangular room ``[x0, x1] x [y0, y1]`` (metres)."""

    x0: float
    y0: float
    x1: float
    y1: float
    kind: str = "room"  # "room" or "corridor"

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    def contains(self, x: np.ndarray, y: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Boolean mask of the points strictly inside the room shrunk by ``margin``."""
        return (
            (x > self.x0 + margin)
            & (x < self.x1 - margin)
            & (y > self.y0 + margin)
            & (y < self.y1 - margin)
        )


@dataclass(frozen=True)
class Doorway:
    """An opening from ``(x0, y0)`` to ``(x1, y1)`` in the wall between rooms ``rooms``."""

    x0: float
    y0: float
    x1: float
    y1: float
    rooms: tuple[int, int]

    @property
    def width(self) -> float:
        return float(np.hypot(self.x1 - self.x0, self.y1 - self.y0))

    @property
    def centre(self) -> tuple[float, float]:
        return (0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1))


# kind -> (height range in metres, footprint width range, footprint depth range)
FURNITURE_KINDS: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    "low_table": ((0.35, 0.48), (0.6, 1.2), (0.5, 0.8)),  # below 0.5 m: not an obstacle on the map
    "bed": ((0.5, 0.65), (1.4, 2.0), (1.9, 2.1)),
    "sofa": ((0.75, 0.95), (1.6, 2.4), (0.8, 1.0)),
    "table": ((0.72, 0.8), (0.9, 1.6), (0.8, 1.0)),
    "shelf": ((1.6, 1.9), (0.8, 1.4), (0.3, 0.45)),
    "tall_cabinet": ((2.05, 2.3), (0.6, 1.2), (0.4, 0.6)),  # above 2 m
}


@dataclass(frozen=True)
class Furniture:
    """A box ``[x0, x1] x [y0, y1] x [0, height]`` (metres) standing on the floor."""

    x0: float
    y0: float
    x1: float
    y1: float
    height: float
    kind: str


@dataclass(frozen=True)
class FloorPlan:
    """The geometry of one home. See the module docstring for the conventions.

    :ivar rooms: the rooms and corridors, tiling ``[0, width] x [0, length]``.
    :ivar walls: solid wall segments, float64 array (W, 4) of ``x0, y0, x1, y1`` (metres).
    :ivar wall_rooms: int array (W, 2): the rooms on either side of each wall segment, -1 for
        the outside.
    :ivar doorways: the openings between rooms.
    :ivar furniture: boxes standing on the floor.
    :ivar ceiling_height: metres above the floor.
    :ivar width: the plan's extent along x (metres).
    :ivar length: the plan's extent along y (metres).
    """

    rooms: tuple[Room, ...]
    walls: np.ndarray
    wall_rooms: np.ndarray
    doorways: tuple[Doorway, ...]
    furniture: tuple[Furniture, ...]
    ceiling_height: float
    width: float
    length: float
    seed: int = 0
    meta: dict = field(default_factory=dict, compare=False)

    @property
    def area(self) -> float:
        """Floor area of all rooms (m^2)."""
        return float(sum(r.area for r in self.rooms))

    def room_of(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Index of the room containing each point, -1 outside every room (vectorised)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        out = np.full(np.broadcast(x, y).shape, -1, dtype=np.int64)
        for i, r in enumerate(self.rooms):
            inside = (x >= r.x0) & (x < r.x1) & (y >= r.y0) & (y < r.y1)
            out[inside] = i
        return out

    def furniture_array(self) -> np.ndarray:
        """Furniture as a float64 array (F, 5) of ``x0, y0, x1, y1, height``."""
        if not self.furniture:
            return np.zeros((0, 5))
        return np.array([[f.x0, f.y0, f.x1, f.y1, f.height] for f in self.furniture])

    def doorway_array(self) -> np.ndarray:
        """Doorways as a float64 array (D, 4) of ``x0, y0, x1, y1``."""
        if not self.doorways:
            return np.zeros((0, 4))
        return np.array([[d.x0, d.y0, d.x1, d.y1] for d in self.doorways])


# --------------------------------------------------------------------------------------
# The procedural generator
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlanParameters:
    """What a family of homes looks like (all lengths in metres, areas in m^2).

    Room boundaries are snapped to multiples of ``grid_size``; ``door_width`` and
    ``corridor_width`` must be multiples of it too.
    """

    grid_size: float
    min_area: float
    max_area: float
    max_room_area: float
    min_room_side: float
    door_width: float
    corridor_width: float
    corridor_min_area: float  # plans at least this large get a corridor
    ceiling_range: tuple[float, float] = (2.5, 2.9)
    extra_door_probability: float = 0.3
    furniture_per_10m2: float = 1.2

    def __post_init__(self) -> None:
        for name in ("grid_size", "min_area", "max_area", "max_room_area", "min_room_side"):
            if getattr(self, name) <= 0:
                raise ValueError(f"PlanParameters.{name} must be > 0, got {getattr(self, name)}")
        if self.min_area > self.max_area:
            raise ValueError(
                f"PlanParameters.min_area ({self.min_area}) must not exceed max_area ({self.max_area})"
            )
        for name in ("door_width", "corridor_width", "min_room_side"):
            ratio = getattr(self, name) / self.grid_size
            if abs(ratio - round(ratio)) > 1e-9:
                raise ValueError(
                    f"PlanParameters.{name} = {getattr(self, name)} must be a multiple of "
                    f"grid_size = {self.grid_size}"
                )


def _snap(value: float, grid: float) -> float:
    return round(value / grid) * grid


def _split_rooms(
    rect: tuple[float, float, float, float],
    p: PlanParameters,
    rng: np.random.Generator,
) -> list[tuple[float, float, float, float]]:
    """Binary space partition of ``rect`` into rooms no larger than ``max_room_area``."""
    x0, y0, x1, y1 = rect
    w, h = x1 - x0, y1 - y0
    area = w * h
    can_split_x = w >= 2 * p.min_room_side - 1e-9
    can_split_y = h >= 2 * p.min_room_side - 1e-9
    # Small rooms stay whole; mid-size ones are split now and then, for variety.
    wants_split = area > p.max_room_area or (area > 0.6 * p.max_room_area and rng.random() < 0.35)
    if not wants_split or not (can_split_x or can_split_y):
        return [rect]
    if can_split_x and can_split_y:
        split_x = rng.random() < w / (w + h)  # prefer cutting the long side
    else:
        split_x = can_split_x
    lo, hi = (x0, x1) if split_x else (y0, y1)
    g = p.grid_size
    first = int(round((lo + p.min_room_side) / g))
    last = int(round((hi - p.min_room_side) / g))
    cut = rng.integers(first, last + 1) * g
    if split_x:
        parts = [(x0, y0, cut, y1), (cut, y0, x1, y1)]
    else:
        parts = [(x0, y0, x1, cut), (x0, cut, x1, y1)]
    rooms: list[tuple[float, float, float, float]] = []
    for part in parts:
        rooms.extend(_split_rooms(part, p, rng))
    return rooms


def _shared_edge(a: Room, b: Room) -> tuple[float, float, float, float] | None:
    """The boundary segment two rooms share, or None."""
    eps = 1e-9
    if abs(a.x1 - b.x0) < eps or abs(b.x1 - a.x0) < eps:
        x = a.x1 if abs(a.x1 - b.x0) < eps else a.x0
        lo, hi = max(a.y0, b.y0), min(a.y1, b.y1)
        if hi - lo > eps:
            return (x, lo, x, hi)
    if abs(a.y1 - b.y0) < eps or abs(b.y1 - a.y0) < eps:
        y = a.y1 if abs(a.y1 - b.y0) < eps else a.y0
        lo, hi = max(a.x0, b.x0), min(a.x1, b.x1)
        if hi - lo > eps:
            return (lo, y, hi, y)
    return None


def _place_door(
    edge: tuple[float, float, float, float], p: PlanParameters, rng: np.random.Generator
) -> tuple[float, float, float, float] | None:
    x0, y0, x1, y1 = edge
    g = p.grid_size
    vertical = abs(x1 - x0) < 1e-9
    lo, hi = (y0, y1) if vertical else (x0, x1)
    # Keep a cell of wall at each end so the opening never merges with a corner.
    first = int(round((lo + g) / g))
    last = int(round((hi - g - p.door_width) / g))
    if last < first:
        return None
    start = rng.integers(first, last + 1) * g
    if vertical:
        return (x0, start, x0, start + p.door_width)
    return (start, y0, start + p.door_width, y0)


def _wall_segments(
    rooms: list[Room], doors: list[Doorway], grid: float
) -> np.ndarray:
    """Solid wall pieces: every room edge cut into grid-length pieces, doorways removed,
    duplicates dropped, then collinear neighbours merged back into long segments."""
    pieces: set[tuple[int, int, int, int]] = set()
    for r in rooms:
        gx0, gy0 = int(round(r.x0 / grid)), int(round(r.y0 / grid))
        gx1, gy1 = int(round(r.x1 / grid)), int(round(r.y1 / grid))
        for gx in range(gx0, gx1):
            pieces.add((gx, gy0, gx + 1, gy0))
            pieces.add((gx, gy1, gx + 1, gy1))
        for gy in range(gy0, gy1):
            pieces.add((gx0, gy, gx0, gy + 1))
            pieces.add((gx1, gy, gx1, gy + 1))
    for d in doors:
        dx0, dy0 = int(round(d.x0 / grid)), int(round(d.y0 / grid))
        dx1, dy1 = int(round(d.x1 / grid)), int(round(d.y1 / grid))
        if dx0 == dx1:
            for gy in range(min(dy0, dy1), max(dy0, dy1)):
                pieces.discard((dx0, gy, dx0, gy + 1))
        else:
            for gx in range(min(dx0, dx1), max(dx0, dx1)):
                pieces.discard((gx, dy0, gx + 1, dy0))
    merged: list[tuple[int, int, int, int]] = []
    horizontal = sorted((p for p in pieces if p[1] == p[3]), key=lambda p: (p[1], p[0]))
    vertical = sorted((p for p in pieces if p[0] == p[2]), key=lambda p: (p[0], p[1]))
    for run, along in ((horizontal, 0), (vertical, 1)):
        current: list[int] | None = None
        for piece in run:
            if current is not None:
                same_line = current[1 - along] == piece[1 - along]
                touching = current[2 + along] == piece[along]
                if same_line and touching:
                    current[2 + along] = piece[2 + along]
                    continue
                merged.append(tuple(current))  # type: ignore[arg-type]
            current = list(piece)
        if current is not None:
            merged.append(tuple(current))  # type: ignore[arg-type]
    return np.array(merged, dtype=np.float64).reshape(-1, 4) * grid


def _place_furniture(
    rooms: list[Room],
    doors: list[Doorway],
    p: PlanParameters,
    rng: np.random.Generator,
) -> list[Furniture]:
    kinds = list(FURNITURE_KINDS)
    # Every plan gets at least one obstacle of each height band when it has space for it:
    # below 0.5 m, between 0.5 and 2 m, above 2 m.
    wanted = ["low_table", "sofa", "tall_cabinet"]
    placed: list[Furniture] = []
    door_centres = np.array([d.centre for d in doors]) if doors else np.zeros((0, 2))
    order = [i for i, r in enumerate(rooms) if r.kind == "room"]
    rng.shuffle(order)
    for ri in order:
        room = rooms[ri]
        target = int(rng.poisson(p.furniture_per_10m2 * room.area / 10.0))
        target = min(target + (1 if wanted else 0), 6)
        covered = 0.0
        attempts = 0
        while target > 0 and attempts < 40:
            attempts += 1
            kind = wanted[0] if wanted else kinds[int(rng.integers(len(kinds)))]
            (h_lo, h_hi), (w_lo, w_hi), (d_lo, d_hi) = FURNITURE_KINDS[kind]
            fw, fd = rng.uniform(w_lo, w_hi), rng.uniform(d_lo, d_hi)
            height = float(rng.uniform(h_lo, h_hi))
            side = int(rng.integers(4))  # which wall it stands against (0 E, 1 N, 2 W, 3 S)
            gap = 0.05
            if side in (1, 3):  # against a horizontal wall: width runs along x
                sx, sy = fw, fd
            else:
                sx, sy = fd, fw
            if sx > room.x1 - room.x0 - 0.2 or sy > room.y1 - room.y0 - 0.2:
                continue
            if kind in ("low_table", "table") and rng.random() < 0.5:
                # Tables also stand free in the middle of the room.
                fits_x, fits_y = room.x1 - room.x0 > sx + 1.2, room.y1 - room.y0 > sy + 1.2
                cx = rng.uniform(room.x0 + sx / 2 + 0.6, room.x1 - sx / 2 - 0.6) if fits_x else None
                cy = rng.uniform(room.y0 + sy / 2 + 0.6, room.y1 - sy / 2 - 0.6) if fits_y else None
                if cx is None or cy is None:
                    continue
            elif side == 0:
                cx, cy = room.x1 - gap - sx / 2, rng.uniform(room.y0 + sy / 2 + gap, room.y1 - sy / 2 - gap)
            elif side == 2:
                cx, cy = room.x0 + gap + sx / 2, rng.uniform(room.y0 + sy / 2 + gap, room.y1 - sy / 2 - gap)
            elif side == 1:
                cx, cy = rng.uniform(room.x0 + sx / 2 + gap, room.x1 - sx / 2 - gap), room.y1 - gap - sy / 2
            else:
                cx, cy = rng.uniform(room.x0 + sx / 2 + gap, room.x1 - sx / 2 - gap), room.y0 + gap + sy / 2
            box = Furniture(
                round(cx - sx / 2, 4), round(cy - sy / 2, 4), round(cx + sx / 2, 4), round(cy + sy / 2, 4),
                round(height, 4), kind,
            )
            if (covered + sx * sy) > 0.3 * room.area:
                continue
            # Keep doorways passable: no furniture within 1 m of a doorway's centre.
            if len(door_centres):
                dx = np.maximum(np.maximum(box.x0 - door_centres[:, 0], door_centres[:, 0] - box.x1), 0)
                dy = np.maximum(np.maximum(box.y0 - door_centres[:, 1], door_centres[:, 1] - box.y1), 0)
                if np.any(np.hypot(dx, dy) < 1.0):
                    continue
            # Leave walkable space (0.6 m) between pieces.
            if any(
                box.x0 < o.x1 + 0.6 and o.x0 < box.x1 + 0.6 and box.y0 < o.y1 + 0.6 and o.y0 < box.y1 + 0.6
                for o in placed
            ):
                continue
            placed.append(box)
            covered += sx * sy
            target -= 1
            if wanted and kind == wanted[0]:
                wanted.pop(0)
    return placed


def largest_plan_side(params: PlanParameters) -> float:
    """An upper bound (metres) of either side of every plan :func:`generate_floorplan` makes
    with ``params``: the outline's long side is at most sqrt(2 max_area) (aspect <= 2),
    plus the grid snapping; its short side is shorter."""
    g = params.grid_size
    return float(math.ceil((math.sqrt(2.0 * params.max_area) + g) / g) * g)


def _outline(params: PlanParameters, rng: np.random.Generator) -> tuple[float, float]:
    """The plan's (width, length) (m): a random area in ``[min_area, max_area]`` (log-uniform)
    and aspect ratio in [1, 2], snapped to the grid, the longer side along x or y at random."""
    g = params.grid_size
    area = float(np.exp(rng.uniform(np.log(params.min_area), np.log(params.max_area))))
    aspect = rng.uniform(1.0, 2.0)
    min_side = 2 * g + params.min_room_side * 0  # an outline at least a few cells wide
    width = max(_snap(np.sqrt(area * aspect), g), max(min_side, params.min_room_side))
    length = max(_snap(area / width, g), max(min_side, params.min_room_side))
    # Snapping can push the area out of range: shrink or grow the shorter side to fit.
    while width * length > params.max_area + 1e-9:
        length -= g
    while width * length < params.min_area - 1e-9:
        length += g
    if rng.random() < 0.5:
        width, length = length, width
    return width, length


def _rooms(width: float, length: float, params: PlanParameters, rng: np.random.Generator) -> list[Room]:
    """The rooms of a ``width`` x ``length`` outline by binary space partition; an outline of at
    least ``corridor_min_area`` gets a corridor along the first cut (the last room)."""
    g = params.grid_size
    if width * length < params.corridor_min_area:
        return [Room(*r) for r in _split_rooms((0.0, 0.0, width, length), params, rng)]
    cw = params.corridor_width
    if width >= length:
        cut = _snap(rng.uniform(0.35, 0.65) * length, g)
        cut = min(max(cut, params.min_room_side), length - params.min_room_side - cw)
        corridor = (0.0, cut, width, cut + cw)
        halves = [(0.0, 0.0, width, cut), (0.0, cut + cw, width, length)]
    else:
        cut = _snap(rng.uniform(0.35, 0.65) * width, g)
        cut = min(max(cut, params.min_room_side), width - params.min_room_side - cw)
        corridor = (cut, 0.0, cut + cw, length)
        halves = [(0.0, 0.0, cut, length), (cut + cw, 0.0, width, length)]
    rects: list[tuple[float, float, float, float]] = []
    for half in halves:
        rects.extend(_split_rooms(half, params, rng))
    return [Room(*r) for r in rects] + [Room(*corridor, kind="corridor")]


def _doorways(rooms: list[Room], params: PlanParameters, rng: np.random.Generator) -> list[Doorway]:
    """Doorways along a random spanning tree over the rooms' adjacency (every room reachable),
    extra doors with ``extra_door_probability``, and a door wherever the corridor touches a room."""
    g = params.grid_size
    n = len(rooms)
    edges: list[tuple[int, int, tuple[float, float, float, float]]] = []
    for i in range(n):
        for j in range(i + 1, n):
            e = _shared_edge(rooms[i], rooms[j])
            if e is not None and max(e[2] - e[0], e[3] - e[1]) >= params.door_width + 2 * g - 1e-9:
                edges.append((i, j, e))
    order = rng.permutation(len(edges))
    # Which rooms the doors placed so far connect (a random spanning tree, Kruskal-style).
    connected = DisjointSet(range(n))
    doors: list[Doorway] = []
    for k in order:
        i, j, e = edges[k]
        is_corridor = rooms[i].kind == "corridor" or rooms[j].kind == "corridor"
        joins = not connected.connected(i, j)
        if joins or is_corridor or rng.random() < params.extra_door_probability:
            d = _place_door(e, params, rng)
            if d is None:
                continue
            doors.append(Doorway(*d, rooms=(i, j)))
            connected.merge(i, j)
    return doors


def generate_floorplan(params: PlanParameters, seed: int) -> FloorPlan:
    """A deterministic procedural home for ``params`` and ``seed``.

    The outline is a rectangle of a random area in ``[min_area, max_area]`` (log-uniform)
    and aspect ratio in [1, 2], cut into rooms by binary space partition; plans of at least
    ``corridor_min_area`` get a corridor along the first cut. Adjacent rooms are joined by
    doorways along a random spanning tree (so every room is reachable) plus extra doorways
    with ``extra_door_probability``; the corridor opens onto every room it touches.
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, 0x5B3DA7]))
    width, length = _outline(params, rng)
    rooms = _rooms(width, length, params, rng)
    doors = _doorways(rooms, params, rng)
    walls = _wall_segments(rooms, doors, params.grid_size)
    furniture = _place_furniture(rooms, doors, params, rng)
    ceiling = float(round(rng.uniform(*params.ceiling_range), 3))
    plan = FloorPlan(
        rooms=tuple(rooms),
        walls=walls,
        wall_rooms=np.zeros((0, 2), dtype=np.int64),
        doorways=tuple(doors),
        furniture=tuple(furniture),
        ceiling_height=ceiling,
        width=float(width),
        length=float(length),
        seed=int(seed),
    )
    return _with_wall_rooms(plan)


def _with_wall_rooms(plan: FloorPlan) -> FloorPlan:
    """Fill ``wall_rooms``: the room on each side of every wall segment (-1 = outside)."""
    w = plan.walls
    if len(w) == 0:
        sides = np.zeros((0, 2), dtype=np.int64)
    else:
        mx, my = 0.5 * (w[:, 0] + w[:, 2]), 0.5 * (w[:, 1] + w[:, 3])
        vertical = np.abs(w[:, 0] - w[:, 2]) < 1e-9
        eps = 1e-3
        ox = np.where(vertical, eps, 0.0)
        oy = np.where(vertical, 0.0, eps)
        sides = np.stack([plan.room_of(mx - ox, my - oy), plan.room_of(mx + ox, my + oy)], axis=1)
    return FloorPlan(
        rooms=plan.rooms,
        walls=plan.walls,
        wall_rooms=sides.astype(np.int64),
        doorways=plan.doorways,
        furniture=plan.furniture,
        ceiling_height=plan.ceiling_height,
        width=plan.width,
        length=plan.length,
        seed=plan.seed,
        meta=plan.meta,
    )
