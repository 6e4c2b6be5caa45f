"""Binaural room impulse responses (BRIRs) of the embedded simulator.

:class:`BinauralRIRModel` is an image-source model of the real floor plan (direct sound
when the line of sight holds, shoebox reflections in each room, paths through doorways,
a near-field clamp at the head radius), plus a decorrelated Eyring late tail, every arrival
through the HRIR pair of its direction (MIT KEMAR by default). The same inputs give the same
RIR, bit for bit. Its geometry is :mod:`sb3_davnav.world.image_sources`'; what a listener
hears (convolution, caches, spectrograms) is :mod:`sb3_davnav.world.hearing`'s.

The model in full, what it leaves out, and why it is not pyroomacoustics (with the timings):
``docs/design.md``, "The acoustic model".
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from sb3_davnav.common.caching import LRUCache, array_bytes
from sb3_davnav.common.validation import check_int, check_number, check_point
from sb3_davnav.world.floorplan import FloorPlan
from sb3_davnav.world.hrir import HEAD_RADIUS, SPEED_OF_SOUND, HRIRSet, default_hrir_set
from sb3_davnav.world.image_sources import DoorPaths, RoomImages, room_images, side_coverage

__all__ = [
    "EAR_HEIGHT",
    "MIN_DISTANCE",
    "Arrivals",
    "BinauralRIRModel",
]

EAR_HEIGHT = 1.5  # metres above the floor, sources and ears alike
# Spreading (1 / r) is clamped at the head radius: a source on the listener's node stands
# where the head is, as near the ears as a source can be. (Until 0.1.x this was 0.25 m, which
# made the source's node only about 4.5 dB louder than one 0.5 m hop away - less than the
# level differences between sounds - so no agent could tell that it stood on the source.)
MIN_DISTANCE = HEAD_RADIUS

_EPS = 1e-9
_DECAY_60DB = 3.0 * math.log(10.0)  # amplitude exp(-k t / RT60) falls 60 dB at t = RT60
_SABINE = 24.0 * math.log(10.0) / SPEED_OF_SOUND  # 0.161 s/m: RT60 = _SABINE * V / A
_FADE_OUT_SECONDS = 0.002
_KEMAR_TAPS_44K = 128  # HRIR taps kept at 44.1 kHz: >= 99 % of the energy for most directions
_LUT_STEP_DEG = 1.0  # direction look-up table resolution


@dataclass(frozen=True)
class Arrivals:
    """The compact, heading-independent image list of one (source, receiver) pair.

    :ivar delays: int64 (K,) arrival times, samples from emission.
    :ivar gains: float32 (K,) pressure amplitudes (1 = a direct sound at 1 m).
    :ivar azimuths: float64 (K,) degrees counter-clockwise from +x (plan frame) of the
        direction each arrival comes from, seen from the receiver.
    :ivar elevations: float64 (K,) degrees above the ears' horizontal plane.
    :ivar tail_start: first sample of the late tail.
    :ivar tail_amplitude: the tail's initial per-sample RMS (before the HRIR diffuse level).
    :ivar tail_room: the room whose decay the tail follows.
    :ivar noise_offsets: where each ear's tail noise starts in its pool (samples).
    :ivar length: samples of the rendered RIR.
    :ivar line_of_sight: whether the direct sound is present.
    :ivar source_room: the source's room index.
    :ivar receiver_room: the receiver's room index.
    :ivar lut_rows: int64 (K,) elevation rows of the model's direction look-up table.
    """

    delays: np.ndarray
    gains: np.ndarray
    azimuths: np.ndarray
    elevations: np.ndarray
    tail_start: int
    tail_amplitude: float
    tail_room: int
    noise_offsets: tuple[int, int]
    length: int
    line_of_sight: bool
    source_room: int
    receiver_room: int
    lut_rows: np.ndarray


class BinauralRIRModel:
    """Binaural room impulse responses of a floor plan (see the module docstring).

    :param floorplan: the home; rooms are axis-aligned boxes from the floor to
        ``floorplan.ceiling_height``.
    :param sample_rate: Hz.
    :param hrir_set: head-related impulse responses; default: MIT KEMAR at ``sample_rate``
        (the spherical head if the data file is missing). Resampled if needed.
    :param absorption: energy absorption coefficient of walls, floor and ceiling, in (0, 1).
    :param max_order: reflections per image in the source's room (floor and ceiling included).
    :param rir_seconds: longest RIR rendered, seconds.
    :param door_order: reflections allowed on each side of a doorway path (0 or 1).
    :param max_doors: doorways an early path may cross (0 to 2); farther rooms get the tail only.
    :param door_bend_db: attenuation in dB per 90 degrees of bend at a doorway.
    :param hrir_taps: HRIR taps kept (default 128 at 44.1 kHz, scaled with the rate).
    :param seed: seeds the tail noise.
    :param cache_size: image lists kept (LRU, per (source, receiver) pair).
    """

    def __init__(
        self,
        floorplan: FloorPlan,
        sample_rate: int,
        hrir_set: HRIRSet | None = None,
        absorption: float = 0.25,
        max_order: int = 3,
        rir_seconds: float = 0.5,
        *,
        door_order: int = 1,
        max_doors: int = 2,
        door_bend_db: float = 15.0,
        hrir_taps: int | None = None,
        seed: int = 0,
        cache_size: int = 8192,
    ) -> None:
        if not isinstance(floorplan, FloorPlan):
            raise ValueError(f"floorplan must be a FloorPlan, got {type(floorplan).__name__}")
        if not floorplan.rooms:
            raise ValueError("floorplan must have at least one room, got none")
        self.plan = floorplan
        self.sample_rate = check_int("sample_rate", sample_rate, 1000)
        self.absorption = check_number("absorption", absorption, 0.0, 1.0, low_open=True, high_open=True)
        self.max_order = check_int("max_order", max_order, 0, 6)
        self.rir_seconds = check_number("rir_seconds", rir_seconds, 0.0, 10.0, low_open=True)
        self.door_order = check_int("door_order", door_order, 0, 1)
        self.max_doors = check_int("max_doors", max_doors, 0, 2)
        self.door_bend_db = check_number("door_bend_db", door_bend_db, 0.0, 200.0)
        # dB per 90 degrees -> natural-log amplitude per radian.
        self._bend_per_radian = self.door_bend_db * math.log(10.0) / 20.0 / (math.pi / 2)
        self.seed = check_int("seed", seed, 0)
        self._pairs = LRUCache(check_int("cache_size", cache_size, 1), group="image_sources")
        ceiling = float(floorplan.ceiling_height)
        if not (math.isfinite(ceiling) and ceiling > EAR_HEIGHT):
            raise ValueError(
                f"floorplan.ceiling_height must exceed the ear height {EAR_HEIGHT} m, got {ceiling}"
            )
        self.ceiling_height = ceiling
        self.max_length = max(1, int(round(self.rir_seconds * self.sample_rate)))

        self._setup_hrirs(hrir_set, hrir_taps)
        self._setup_rooms()
        self._setup_doors()
        self._setup_tail()
        self._door_paths: dict[tuple[int, int], DoorPaths | None] = {}
        self._door_chains: dict[tuple[int, int], tuple[np.ndarray, float]] = {}

    # ------------------------------------------------------------------ set-up
    def _setup_hrirs(self, hrir_set: HRIRSet | None, hrir_taps: int | None) -> None:
        if hrir_set is None:
            hrir_set = default_hrir_set(self.sample_rate)
        if not isinstance(hrir_set, HRIRSet):
            raise ValueError(f"hrir_set must be an HRIRSet or None, got {type(hrir_set).__name__}")
        hrir_set = hrir_set.resampled(self.sample_rate)
        if hrir_taps is None:
            hrir_taps = max(16, math.ceil(_KEMAR_TAPS_44K * self.sample_rate / 44100))
        taps = min(check_int("hrir_taps", hrir_taps, 1), hrir_set.taps)
        h = np.array(hrir_set.hrirs[:, :, :taps], dtype=np.float32)
        if taps < hrir_set.taps:
            # A short half-cosine fade instead of a hard cut, which would click.
            fade = min(16, taps // 4)
            if fade:
                ramp = 0.5 + 0.5 * np.cos(np.pi * (np.arange(1, fade + 1) / fade))
                h[:, :, taps - fade :] *= ramp.astype(np.float32)
        self.hrir_set = hrir_set
        self.taps = taps
        self._hrirs = h
        # Diffuse-field level per ear: the RMS over directions of each HRIR's energy.
        self._diffuse = np.sqrt((h.astype(np.float64) ** 2).sum(axis=2).mean(axis=0)).astype(np.float32)
        # Nearest measured direction on a 1-degree grid, so a render is one table look-up.
        el = np.arange(-90.0, 90.0 + _LUT_STEP_DEG / 2, _LUT_STEP_DEG)
        az = np.arange(0.0, 360.0, _LUT_STEP_DEG)
        self._lut = np.asarray(hrir_set.nearest(az[None, :], el[:, None]), dtype=np.int64)
        self._lut_azimuths = len(az)
        self._scatter = np.arange(taps, dtype=np.int64)

    def _setup_rooms(self) -> None:
        plan, h = self.plan, self.ceiling_height
        self._boxes = np.array([[r.x0, r.y0, r.x1, r.y1] for r in plan.rooms], dtype=np.float64)
        self._room_list = [tuple(float(v) for v in box) for box in self._boxes]
        walls = np.asarray(plan.walls, dtype=np.float64).reshape(-1, 4)
        self._walls = self._segments(walls)
        vertical = np.abs(walls[:, 2] - walls[:, 0]) < _EPS
        horizontal = np.abs(walls[:, 3] - walls[:, 1]) < _EPS
        beta_solid = math.sqrt(1.0 - self.absorption)
        self._images: list[RoomImages] = []
        self.rt60 = np.zeros(len(plan.rooms))
        self._reverb_energy = np.zeros(len(plan.rooms))
        self._absorption_area = np.zeros(len(plan.rooms))
        self._fade_seconds = np.zeros(len(plan.rooms))
        for i, (x0, y0, x1, y1) in enumerate(self._boxes):
            lx, ly = x1 - x0, y1 - y0
            if lx <= 0 or ly <= 0:
                raise ValueError(f"floorplan.rooms[{i}] must have positive size, got {plan.rooms[i]}")
            # Fraction of each side that is solid wall: (x0, x1, y0, y1).
            solid = np.array(
                [
                    side_coverage(walls[vertical], 0, x0, y0, y1),
                    side_coverage(walls[vertical], 0, x1, y0, y1),
                    side_coverage(walls[horizontal], 1, y0, x0, x1),
                    side_coverage(walls[horizontal], 1, y1, x0, x1),
                ]
            )
            sides = np.array([ly, ly, lx, lx]) * h
            betas = np.concatenate([np.sqrt((1.0 - self.absorption) * solid), [beta_solid, beta_solid]])
            self._images.append(room_images((x0, y0, x1, y1, h), betas, self.max_order))
            # Eyring's RT60 with open doorways as perfect absorbers.
            volume = lx * ly * h
            surface = 2 * lx * ly + sides.sum()
            open_area = ((1.0 - solid) * sides).sum()
            mean_abs = min((self.absorption * (surface - open_area) + open_area) / surface, 0.99)
            self.rt60[i] = _SABINE * volume / (-surface * math.log(1.0 - mean_abs))
            room_constant = surface * mean_abs / (1.0 - mean_abs)
            self._reverb_energy[i] = 16.0 * math.pi / room_constant
            self._absorption_area[i] = surface * mean_abs
            mean_free_path = 4.0 * volume / surface
            self._fade_seconds[i] = max(1, self.max_order) * mean_free_path / SPEED_OF_SOUND

    def _setup_doors(self) -> None:
        plan = self.plan
        n_rooms = len(plan.rooms)
        doors = plan.doorway_array().reshape(-1, 4)
        self._doors = self._segments(doors)
        self._door_centre = np.column_stack(
            [0.5 * (doors[:, 0] + doors[:, 2]), 0.5 * (doors[:, 1] + doors[:, 3]), np.full(len(doors), EAR_HEIGHT)]
        )
        # Unit normal of each door pointing out of each of its two rooms.
        self._door_normal: dict[tuple[int, int], np.ndarray] = {}
        self._neighbours: list[list[tuple[int, int]]] = [[] for _ in range(n_rooms)]
        for k, door in enumerate(plan.doorways):
            a, b = (int(r) for r in door.rooms)
            if not (0 <= a < n_rooms and 0 <= b < n_rooms) or a == b:
                raise ValueError(
                    f"floorplan.doorways[{k}].rooms must be two different room indices in "
                    f"[0, {n_rooms - 1}], got {door.rooms}"
                )
            vertical = abs(door.x1 - door.x0) < _EPS
            axis = 0 if vertical else 1
            centre = self._door_centre[k, axis]
            for room, other in ((a, b), (b, a)):
                mid = 0.5 * (self._boxes[room, axis] + self._boxes[room, axis + 2])
                normal = np.zeros(3)
                normal[axis] = 1.0 if centre > mid else -1.0
                self._door_normal[(k, room)] = normal
                self._neighbours[room].append((k, other))
        # Door area joining each pair of rooms: the steady-state coupling of their fields.
        area = np.zeros((n_rooms, n_rooms))
        for door in plan.doorways:
            a, b = door.rooms
            area[a, b] += door.width * self.ceiling_height
            area[b, a] += door.width * self.ceiling_height
        self._door_area = area

    def _setup_tail(self) -> None:
        n_rooms = len(self.plan.rooms)
        # Best route for the reverberant energy: maximise the product of the couplings
        # S / (S + A_next), i.e. a shortest path on -log(coupling).
        rows, cols = np.nonzero(self._door_area)
        coupling = self._door_area[rows, cols] / (self._door_area[rows, cols] + self._absorption_area[cols])
        graph = csr_matrix((-np.log(coupling), (rows, cols)), shape=(n_rooms, n_rooms))
        cost, predecessors = dijkstra(graph, directed=True, return_predecessors=True)
        self._tail_transfer = np.exp(-cost)  # 0 where unreachable, 1 on the diagonal
        self._room_predecessors = predecessors
        # Per-room decay envelopes: exp(-6.9 t / RT60), faded in where the images dominate.
        t = np.arange(self.max_length, dtype=np.float64) / self.sample_rate
        self._envelopes = np.empty((n_rooms, self.max_length), dtype=np.float32)
        for i in range(n_rooms):
            ramp = np.minimum(1.0, t / self._fade_seconds[i])
            self._envelopes[i] = ramp * np.exp(-_DECAY_60DB * t / self.rt60[i])
        pool = np.random.default_rng(np.random.SeedSequence([self.seed, 0xAC0057])).standard_normal(
            (2, 3 * self.max_length), dtype=np.float32
        )
        self._noise = pool
        fade = max(1, int(round(_FADE_OUT_SECONDS * self.sample_rate)))
        self._fade_out = (0.5 + 0.5 * np.cos(np.pi * np.arange(1, fade + 1) / fade)).astype(np.float32)

    # ------------------------------------------------------------------ geometry
    def room_index(self, x: float, y: float) -> int:
        """Index of the room containing ``(x, y)`` (m); ValueError outside every room."""
        # A loop over Python floats beats numpy's per-call cost for a few dozen rooms.
        for i, (x0, y0, x1, y1) in enumerate(self._room_list):
            if x0 <= x < x1 and y0 <= y < y1:
                return i
        raise ValueError(f"point ({x}, {y}) m lies in no room of the floor plan")

    @staticmethod
    def _segments(segments: np.ndarray) -> tuple[np.ndarray, ...]:
        """Start x, start y, direction x, direction y of (S, 4) segments, as contiguous rows."""
        segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        return tuple(
            np.ascontiguousarray(c)
            for c in (segments[:, 0], segments[:, 1], segments[:, 2] - segments[:, 0], segments[:, 3] - segments[:, 1])
        )

    @staticmethod
    def _crossings(segments: tuple[np.ndarray, ...], sx: float, sy: float, dx: float, dy: float) -> np.ndarray:
        """Which segments ``start + u dir`` (u in [0, 1]) the open segment from ``(sx, sy)``
        along ``(dx, dy)`` (t in (0, 1)) crosses; parallel ones never do."""
        x0, y0, ex, ey = segments
        wx, wy = x0 - sx, y0 - sy
        denom = dx * ey - dy * ex
        # t = t_num / denom and u = u_num / denom, compared without dividing.
        sign = np.sign(denom)
        size = denom * sign
        t_num = (wx * ey - wy * ex) * sign
        u_num = (wx * dy - wy * dx) * sign
        tol = _EPS * size
        return (size > _EPS) & (t_num > tol) & (t_num < size - tol) & (u_num >= -tol) & (u_num <= size + tol)

    def line_of_sight(self, source_xy: Sequence[float], receiver_xy: Sequence[float]) -> bool:
        """Whether the segment source -> receiver crosses no wall segment."""
        sx, sy = check_point("source_xy", source_xy)
        rx, ry = check_point("receiver_xy", receiver_xy)
        return not self._crossings(self._walls, sx, sy, rx - sx, ry - sy).any()

    def _paths_between(self, a: int, b: int) -> DoorPaths | None:
        """Door paths from room ``a`` to room ``b`` (cached per ordered pair)."""
        key = (a, b)
        if key in self._door_paths:
            return self._door_paths[key]
        routes: list[list[tuple[int, int]]] = []  # [(door, room entered), ...]
        frontier: list[list[tuple[int, int]]] = [[]]
        for _ in range(self.max_doors):
            grown: list[list[tuple[int, int]]] = []
            for route in frontier:
                here = route[-1][1] if route else a
                visited = {a} | {room for _, room in route}
                for door, other in self._neighbours[here]:
                    if other in visited:
                        continue
                    new = [*route, (door, other)]
                    (routes if other == b else grown).append(new)
            frontier = grown
        rows: dict[str, list] = {k: [] for k in DoorPaths.__dataclass_fields__}
        imgs_a, imgs_b = self._images[a], self._images[b]
        first_rows = np.nonzero(imgs_a.orders <= self.door_order)[0]
        last_rows = np.nonzero(imgs_b.orders <= self.door_order)[0]
        for route in routes:
            d1, d_last = route[0][0], route[-1][0]
            q1, q_last = self._door_centre[d1], self._door_centre[d_last]
            if len(route) == 2:
                mid_room = route[0][1]
                vec = q_last - q1
                length = float(np.linalg.norm(vec))
                direction = vec / max(length, _EPS)
                # The middle leg must leave door 1 into the middle room and reach door 2
                # heading out of it; doors on one wall would only graze it.
                if not (
                    -direction @ self._door_normal[(d1, mid_room)] > 1e-6
                    and direction @ self._door_normal[(d_last, mid_room)] > 1e-6
                ):
                    continue
            else:
                length, direction = 0.0, np.zeros(3)
            normal1 = self._door_normal[(d1, a)]
            normal2 = -self._door_normal[(d_last, b)]
            for i in first_rows:
                for j in last_rows:
                    rows["first_sign"].append(imgs_a.signs[i])
                    rows["first_offset"].append(imgs_a.offsets[i])
                    rows["door1"].append(q1)
                    rows["normal1"].append(normal1)
                    rows["door_image"].append(imgs_b.signs[j] * q_last + imgs_b.offsets[j])
                    rows["door_sign"].append(imgs_b.signs[j])
                    rows["normal2"].append(normal2)
                    rows["middle_length"].append(length)
                    rows["middle_dir"].append(direction)
                    rows["one_door"].append(1.0 if len(route) == 1 else 0.0)
                    rows["gain"].append(imgs_a.gains[i] * imgs_b.gains[j])
                    rows["unreflected"].append(imgs_a.orders[i] == 0 and imgs_b.orders[j] == 0)
                    rows["doors"].append((d1, d_last))
        if not rows["gain"]:
            paths = None
        else:
            arrays = {k: np.array(v) for k, v in rows.items()}
            arrays["unreflected"] = arrays["unreflected"].astype(bool)
            arrays["doors"] = arrays["doors"].astype(np.int64).reshape(-1, 2)
            paths = DoorPaths(**arrays)
        self._door_paths[key] = paths
        return paths

    def arrivals(self, source_xy: Sequence[float], receiver_xy: Sequence[float]) -> Arrivals:
        """The image list of a pair (cached, bounded LRU): delays, gains, directions, tail."""
        sx, sy = check_point("source_xy", source_xy)
        rx, ry = check_point("receiver_xy", receiver_xy)
        key = (sx, sy, rx, ry)
        found = self._pairs.get(key)
        if found is None:
            found = self._compute_arrivals(sx, sy, rx, ry)
            self._pairs.put(key, found, array_bytes(found))
        return found

    def _compute_arrivals(self, sx: float, sy: float, rx: float, ry: float) -> Arrivals:
        a, b = self.room_index(sx, sy), self.room_index(rx, ry)
        source = np.array([sx, sy, EAR_HEIGHT])
        receiver = np.array([rx, ry, EAR_HEIGHT])
        dx, dy = sx - rx, sy - ry
        los = not self._crossings(self._walls, rx, ry, dx, dy).any()
        if a == b:
            # Shoebox images; row 0 (the identity) is the direct sound.
            imgs = self._images[a]
            first = 0 if los else 1
            vec = (imgs.signs[first:] * source + imgs.offsets[first:]) - receiver
            length = np.sqrt(np.einsum("ij,ij->i", vec, vec))
            gain = imgs.gains[first:] / np.maximum(length, MIN_DISTANCE)
        else:
            paths = self._paths_between(a, b)
            crossed = self._crossings(self._doors, rx, ry, dx, dy) if los else None
            if paths is not None:
                length, gain, vec = self._door_arrivals(paths, source, receiver, crossed)
            else:
                length, gain, vec = np.zeros(0), np.zeros(0), np.zeros((0, 3))
            if los:
                distance = math.hypot(dx, dy)
                length = np.concatenate([[distance], length])
                gain = np.concatenate([[1.0 / max(distance, MIN_DISTANCE)], gain])
                vec = np.concatenate([[[dx, dy, 0.0]], vec])
        delays = np.rint(length * (self.sample_rate / SPEED_OF_SOUND)).astype(np.int64)
        if len(delays) and delays.max() >= self.max_length:
            keep = delays < self.max_length
            delays, gain, vec = delays[keep], gain[keep], vec[keep]
        azimuths = np.degrees(np.arctan2(vec[:, 1], vec[:, 0]))
        elevations = np.degrees(np.arctan2(vec[:, 2], np.hypot(vec[:, 0], vec[:, 1])))
        lut_rows = np.rint((elevations + 90.0) * (1.0 / _LUT_STEP_DEG)).astype(np.int64)

        # The tail: the source room's diffuse energy, coupled through the doors on the way.
        energy = float(self._reverb_energy[a] * self._tail_transfer[a, b])
        tail_room = a if self.rt60[a] >= self.rt60[b] else b
        rt60 = float(self.rt60[tail_room])
        if len(delays):
            tail_start = int(delays.min())
            early_end = int(delays.max()) + self.taps
        else:
            tail_start = int(round(self._route_length(a, b, source, receiver) * self.sample_rate / SPEED_OF_SOUND))
            early_end = 0
        amplitude = math.sqrt(2.0 * _DECAY_60DB * energy / (self.sample_rate * rt60)) if energy > 0 else 0.0
        end = tail_start + int(math.ceil(rt60 * self.sample_rate)) if amplitude > 0 else 0
        length_samples = max(1, min(self.max_length, max(end, early_end)))
        if tail_start >= length_samples:
            amplitude = 0.0
        # Where each ear's noise starts in its pool: a generator keyed on the pair (mm).
        key = _mix64(self.seed, *(int(round(v * 1000.0)) for v in (sx, sy, rx, ry)))
        span = self._noise.shape[1] - self.max_length + 1
        return Arrivals(
            delays=delays,
            gains=gain.astype(np.float32),
            azimuths=azimuths,
            elevations=elevations,
            tail_start=tail_start,
            tail_amplitude=amplitude,
            tail_room=tail_room,
            noise_offsets=((key & 0xFFFFFFFF) % span, (key >> 32) % span),
            length=length_samples,
            line_of_sight=los,
            source_room=a,
            receiver_room=b,
            lut_rows=lut_rows,
        )

    def _door_arrivals(
        self, paths: DoorPaths, source: np.ndarray, receiver: np.ndarray, crossed_doors: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Lengths, gains and arrival vectors of the door paths for one pair."""
        # Few, whole-array operations: these arrays are short and numpy's per-call cost
        # dominates, so the one- and two-door rows share one formula.
        v1 = paths.door1 - (paths.first_sign * source + paths.first_offset)  # travel into door 1
        l1 = np.sqrt(np.einsum("ij,ij->i", v1, v1))
        v2 = receiver - paths.door_image  # the last leg, unfolded
        l2 = np.sqrt(np.einsum("ij,ij->i", v2, v2))
        depart = paths.door_sign * v2  # travel direction leaving the last door, real space
        valid = (np.einsum("ij,ij->i", v1, paths.normal1) > 1e-6 * l1) & (
            np.einsum("ij,ij->i", depart, paths.normal2) > 1e-6 * l2
        )
        if crossed_doors is not None:
            # The straight line through these very doors is the direct sound, already there.
            through = crossed_doors[paths.doors[:, 0]] & crossed_doors[paths.doors[:, 1]]
            valid &= ~(paths.unreflected & through)
        l2 = np.maximum(l2, _EPS)
        # Out of door 1: towards door 2, or (one door) along the last leg.
        out1 = paths.middle_dir + (paths.one_door / l2)[:, None] * depart
        cos1 = np.einsum("ij,ij->i", v1, out1) / np.maximum(l1, _EPS)
        cos2 = np.einsum("ij,ij->i", paths.middle_dir, depart) / l2 + paths.one_door
        bend = np.arccos(np.clip(cos1, -1.0, 1.0)) + np.arccos(np.clip(cos2, -1.0, 1.0))
        length = l1 + paths.middle_length + l2
        gain = paths.gain * np.exp(bend * -self._bend_per_radian) / np.maximum(length, MIN_DISTANCE)
        return length[valid], gain[valid], -v2[valid]

    def _route_length(self, a: int, b: int, source: np.ndarray, receiver: np.ndarray) -> float:
        """Metres along the tail's best room route via door centres (straight line if none)."""
        chain = self._door_chains.get((a, b))
        if chain is None:
            rooms = [b]
            while rooms[-1] != a and self._room_predecessors[a, rooms[-1]] >= 0:
                rooms.append(int(self._room_predecessors[a, rooms[-1]]))
            if rooms[-1] != a:
                chain = (np.zeros((0, 3)), 0.0)
            else:
                rooms.reverse()
                centres = np.array(
                    [
                        self._door_centre[next(k for k, other in self._neighbours[here] if other == there)]
                        for here, there in itertools.pairwise(rooms)
                    ]
                ).reshape(-1, 3)
                inner = float(np.linalg.norm(np.diff(centres, axis=0), axis=1).sum()) if len(centres) > 1 else 0.0
                chain = (centres, inner)
            self._door_chains[(a, b)] = chain
        centres, inner = chain
        if len(centres) == 0:
            return float(np.linalg.norm(receiver - source))
        return float(np.linalg.norm(centres[0] - source) + inner + np.linalg.norm(receiver - centres[-1]))

    # ------------------------------------------------------------------ rendering
    def render(self, arrivals: Arrivals, heading_deg: float) -> np.ndarray:
        """The RIR of ``arrivals`` for a listener facing ``heading_deg`` (degrees CCW from +x):
        float32 (2, length), channel 0 = left ear."""
        heading = check_number("heading_deg", heading_deg, -1e6, 1e6)
        n = arrivals.length
        taps = self.taps
        stride = n + taps  # ear 1's samples start here in the scatter buffer
        out_len = 2 * stride
        if len(arrivals.delays):
            relative = arrivals.azimuths - heading  # + = to the listener's left
            columns = np.rint(relative / _LUT_STEP_DEG).astype(np.int64) % self._lut_azimuths
            which = self._lut[arrivals.lut_rows, columns]
            weights = self._hrirs[which] * arrivals.gains[:, None, None]  # (K, 2, taps)
            where = arrivals.delays[:, None, None] + np.array([0, stride])[None, :, None] + self._scatter
            flat = np.bincount(where.ravel(), weights.ravel(), minlength=out_len)
            rir = flat.reshape(2, stride)[:, :n].astype(np.float32)
        else:
            rir = np.zeros((2, n), dtype=np.float32)
        t0 = arrivals.tail_start
        if arrivals.tail_amplitude > 0 and t0 < n:
            span = n - t0
            env = self._envelopes[arrivals.tail_room, :span] * np.float32(arrivals.tail_amplitude)
            for ear in range(2):
                o = arrivals.noise_offsets[ear]
                noise = self._noise[ear, o : o + span]
                rir[ear, t0:] += env * noise * self._diffuse[ear]
        if n == self.max_length:
            fade = self._fade_out[-min(len(self._fade_out), n):]
            rir[:, n - len(fade):] *= fade
        return rir

    def rir(self, source_xy: Sequence[float], receiver_xy: Sequence[float], heading_deg: float) -> np.ndarray:
        """The binaural RIR from a source to a listener facing ``heading_deg``.

        :param source_xy: the source's plan position (m), at ``EAR_HEIGHT``.
        :param receiver_xy: the listener's plan position (m), at ``EAR_HEIGHT``.
        :param heading_deg: the listener's heading, degrees counter-clockwise from +x.

        :return: float32 ``(2, n)``, channel 0 = left ear, ``n <= rir_seconds * sample_rate``
            samples from the emission (the propagation delay included).
        """
        return self.render(self.arrivals(source_xy, receiver_xy), heading_deg)

    def clear_cache(self) -> None:
        """Forget the cached image lists."""
        self._pairs.clear()

    def __repr__(self) -> str:
        return (
            f"BinauralRIRModel({len(self.plan.rooms)} rooms, {len(self.plan.walls)} walls, "
            f"{self.sample_rate} Hz, order {self.max_order}, {self.hrir_set.name}, "
            f"<= {self.rir_seconds} s)"
        )


_MASK64 = (1 << 64) - 1


def _mix64(*values: int) -> int:
    """A 64-bit hash of integers (splitmix64 rounds): the same values, the same number."""
    h = 0x9E3779B97F4A7C15
    for v in values:
        h = (h ^ (v & _MASK64)) * 0xBF58476D1CE4E5B9 & _MASK64
        h = (h ^ (h >> 27)) * 0x94D049BB133111EB & _MASK64
        h ^= h >> 31
    return h
