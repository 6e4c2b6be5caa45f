"""Binaural RIRs of the embedded simulator: geometry, physics sanity, caching, determinism."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sb3_davnav.world.acoustics import EAR_HEIGHT, MIN_DISTANCE, BinauralRIRModel
from sb3_davnav.world.floorplan import Doorway, FloorPlan, Room
from sb3_davnav.world.hearing import BinauralHearing, convolve_binaural
from sb3_davnav.world.hrir import SPEED_OF_SOUND, spherical_head_set

CEILING = 2.5


def _plan(rooms, walls, doors=(), ceiling=CEILING) -> FloorPlan:
    xs = [r.x1 for r in rooms]
    ys = [r.y1 for r in rooms]
    return FloorPlan(
        rooms=tuple(rooms),
        walls=np.array(walls, dtype=np.float64),
        wall_rooms=np.zeros((0, 2), dtype=np.int64),
        doorways=tuple(doors),
        furniture=(),
        ceiling_height=ceiling,
        width=max(xs),
        length=max(ys),
    )


def one_room() -> FloorPlan:
    """A closed 5 m x 4 m box."""
    return _plan([Room(0, 0, 5, 4)], [[0, 0, 5, 0], [5, 0, 5, 4], [5, 4, 0, 4], [0, 4, 0, 0]])


def two_rooms(door: bool = True) -> FloorPlan:
    """Rooms [0, 5] x [0, 4] and [5, 10] x [0, 4]; the doorway is x = 5, y in [0.5, 1.5]."""
    outer = [[0, 0, 10, 0], [0, 4, 10, 4], [0, 0, 0, 4], [10, 0, 10, 4]]
    if not door:
        return _plan([Room(0, 0, 5, 4), Room(5, 0, 10, 4)], [*outer, [5, 0, 5, 4]])
    return _plan(
        [Room(0, 0, 5, 4), Room(5, 0, 10, 4)],
        [*outer, [5, 0, 5, 0.5], [5, 1.5, 5, 4]],
        [Doorway(5, 0.5, 5, 1.5, rooms=(0, 1))],
    )


def three_rooms() -> FloorPlan:
    """Three 4 m x 4 m rooms in a row; doorways at x = 4 (y in [0.5, 1.5]) and
    x = 8 (y in [2.5, 3.5])."""
    return _plan(
        [Room(0, 0, 4, 4), Room(4, 0, 8, 4), Room(8, 0, 12, 4)],
        [
            [0, 0, 12, 0], [0, 4, 12, 4], [0, 0, 0, 4], [12, 0, 12, 4],
            [4, 0, 4, 0.5], [4, 1.5, 4, 4], [8, 0, 8, 2.5], [8, 3.5, 8, 4],
        ],
        [Doorway(4, 0.5, 4, 1.5, rooms=(0, 1)), Doorway(8, 2.5, 8, 3.5, rooms=(1, 2))],
    )


@pytest.fixture(scope="module")
def room16() -> BinauralRIRModel:
    return BinauralRIRModel(one_room(), 16000)


@pytest.fixture(scope="module")
def doors16() -> BinauralRIRModel:
    return BinauralRIRModel(two_rooms(), 16000)


def _energy(rir: np.ndarray) -> np.ndarray:
    return (rir.astype(np.float64) ** 2).sum(axis=1)


def _onset(channel: np.ndarray) -> int:
    return int(np.argmax(np.abs(channel) > 0.1 * np.abs(channel).max()))


def _direct_to_reverberant_db(model: BinauralRIRModel, rir: np.ndarray, first: int) -> float:
    """Energy in the 2.5 ms (plus HRIR length) after the first arrival over the rest."""
    split = first + int(0.0025 * model.sample_rate) + model.taps
    e = rir.astype(np.float64) ** 2
    return float(10 * np.log10(e[:, first:split].sum() / e[:, split:].sum()))


# ------------------------------------------------------------------------------ geometry
def test_first_order_images_of_a_box_match_the_analytic_image_sources():
    model = BinauralRIRModel(one_room(), 16000, absorption=0.3, max_order=1)
    s, r = np.array([1.0, 3.0]), np.array([3.5, 1.2])
    arr = model.arrivals(s, r)
    dz_floor, dz_ceiling = 2 * EAR_HEIGHT, 2 * (CEILING - EAR_HEIGHT)
    images = [  # (dx, dy, dz) from the receiver, reflection count
        (s[0] - r[0], s[1] - r[1], 0.0, 0),
        (-s[0] - r[0], s[1] - r[1], 0.0, 1),
        (10 - s[0] - r[0], s[1] - r[1], 0.0, 1),
        (s[0] - r[0], -s[1] - r[1], 0.0, 1),
        (s[0] - r[0], 8 - s[1] - r[1], 0.0, 1),
        (s[0] - r[0], s[1] - r[1], -dz_floor, 1),
        (s[0] - r[0], s[1] - r[1], dz_ceiling, 1),
    ]
    dist = np.array([math.sqrt(dx * dx + dy * dy + dz * dz) for dx, dy, dz, _ in images])
    gains = np.array([math.sqrt(0.7) ** k for *_, k in images]) / dist
    elevations = np.degrees(np.arcsin([dz / d for (_, _, dz, _), d in zip(images, dist)]))
    order = np.argsort(dist)
    got = np.argsort(arr.delays, kind="stable")
    np.testing.assert_array_equal(np.sort(arr.delays), np.rint(dist[order] * 16000 / SPEED_OF_SOUND))
    np.testing.assert_allclose(np.sort(arr.gains)[::-1], np.sort(gains)[::-1], rtol=1e-6)
    np.testing.assert_allclose(np.sort(arr.elevations[got]), np.sort(elevations), atol=1e-9)
    assert arr.line_of_sight


def test_a_box_has_the_expected_number_of_images_per_order():
    # 3-D shoebox images of order exactly k: 4 k^2 + 2 (k >= 1), plus the direct sound.
    model = BinauralRIRModel(one_room(), 16000, max_order=3, rir_seconds=1.0)
    arr = model.arrivals((1.0, 1.0), (4.0, 3.0))
    assert len(arr.delays) == 1 + 6 + 18 + 38


def test_a_doorway_path_follows_the_door_centre_with_bend_attenuation():
    model = BinauralRIRModel(two_rooms(), 16000, max_order=0, door_order=0, door_bend_db=12.0)
    s, r = np.array([6.0, 3.0, EAR_HEIGHT]), np.array([4.0, 3.0, EAR_HEIGHT])
    q = np.array([5.0, 1.0, EAR_HEIGHT])
    arr = model.arrivals(s[:2], r[:2])
    assert not arr.line_of_sight
    assert len(arr.delays) == 1
    length = np.linalg.norm(q - s) + np.linalg.norm(r - q)
    into, out = (q - s) / np.linalg.norm(q - s), (r - q) / np.linalg.norm(r - q)
    bend = math.degrees(math.acos(into @ out))
    assert arr.delays[0] == round(length * 16000 / SPEED_OF_SOUND)
    assert arr.gains[0] == pytest.approx(10 ** (-12.0 * bend / 90 / 20) / length, rel=1e-6)
    # It comes from the doorway: ahead and to the right of a listener facing east.
    assert arr.azimuths[0] == pytest.approx(math.degrees(math.atan2(-2.0, 1.0)))


def test_line_of_sight_through_a_doorway_replaces_the_door_path():
    model = BinauralRIRModel(two_rooms(), 16000, max_order=0, door_order=0)
    arr = model.arrivals((7.0, 1.0), (3.0, 1.0))
    assert arr.line_of_sight
    assert len(arr.delays) == 1
    assert arr.delays[0] == round(4.0 * 16000 / SPEED_OF_SOUND)
    assert arr.gains[0] == pytest.approx(1 / 4.0)


def test_two_doors_away_the_path_crosses_both_doors_and_beyond_max_doors_only_the_tail():
    s, r = np.array([10.0, 1.0, EAR_HEIGHT]), np.array([2.0, 3.0, EAR_HEIGHT])
    q_far, q_near = np.array([8.0, 3.0, EAR_HEIGHT]), np.array([4.0, 1.0, EAR_HEIGHT])
    length = np.linalg.norm(q_far - s) + np.linalg.norm(q_near - q_far) + np.linalg.norm(r - q_near)
    model = BinauralRIRModel(three_rooms(), 16000, max_order=0, door_order=0, max_doors=2)
    arr = model.arrivals(s[:2], r[:2])
    assert len(arr.delays) == 1
    assert arr.delays[0] == round(length * 16000 / SPEED_OF_SOUND)
    # One door allowed: no early sound, the tail still starts when sound could arrive.
    tail_only = BinauralRIRModel(three_rooms(), 16000, max_order=0, door_order=0, max_doors=1)
    arr = tail_only.arrivals(s[:2], r[:2])
    assert len(arr.delays) == 0 and arr.tail_amplitude > 0
    assert arr.tail_start == round(length * 16000 / SPEED_OF_SOUND)
    assert _energy(tail_only.rir(s[:2], r[:2], 0.0)).min() > 0


def test_rooms_without_a_doorway_do_not_hear_each_other():
    model = BinauralRIRModel(two_rooms(door=False), 16000)
    rir = model.rir((7.0, 2.0), (2.0, 2.0), 0.0)
    assert not np.any(rir)


# ------------------------------------------------------------------------------ physics sanity
@pytest.mark.parametrize("rate, hrirs", [(44100, "kemar"), (16000, "spherical head")])
def test_source_on_the_left_is_louder_and_earlier_on_the_left_and_turning_swaps(rate, hrirs):
    hrir_set = spherical_head_set(rate) if hrirs == "spherical head" else None
    model = BinauralRIRModel(one_room(), rate, hrir_set=hrir_set)
    source, receiver = (2.5, 3.4), (2.5, 1.5)  # north of a listener facing east: the left
    facing_east = model.rir(source, receiver, 0.0)
    e = _energy(facing_east)
    assert e[0] > 1.5 * e[1]
    assert _onset(facing_east[0]) < _onset(facing_east[1])
    facing_west = model.rir(source, receiver, 180.0)
    e = _energy(facing_west)
    assert e[1] > 1.5 * e[0]
    assert _onset(facing_west[1]) < _onset(facing_west[0])


def test_level_falls_with_distance(room16):
    receiver = (0.5, 2.0)
    energies = [_energy(room16.rir((0.5 + d, 2.0), receiver, 0.0)).sum() for d in (0.5, 1.0, 2.0, 4.0)]
    assert all(a > b for a, b in itertools.pairwise(energies))


def test_a_source_on_the_listeners_node_stands_out_by_its_level(room16):
    # Spreading is clamped at the head radius: standing on the source is far louder than one
    # grid step (0.5 m) away, more than the level differences between sounds (the STOP cue).
    assert MIN_DISTANCE == pytest.approx(0.0875)
    receiver = (2.0, 2.0)
    for heading in (0.0, 90.0, 180.0, 270.0):
        on = _energy(room16.rir(receiver, receiver, heading)).sum()
        one_step = _energy(room16.rir((2.5, 2.0), receiver, heading)).sum()
        assert 10 * math.log10(on / one_step) > 8.0


def test_a_source_behind_a_wall_is_quieter_and_more_reverberant(doors16):
    receiver = (4.0, 3.0)
    in_view, behind_wall = (2.0, 3.0), (6.0, 3.0)  # both 2 m away; a wall between the second
    assert doors16.line_of_sight(in_view, receiver)
    assert not doors16.line_of_sight(behind_wall, receiver)
    a = doors16.arrivals(in_view, receiver)
    b = doors16.arrivals(behind_wall, receiver)
    rir_a, rir_b = doors16.rir(in_view, receiver, 0.0), doors16.rir(behind_wall, receiver, 0.0)
    assert _energy(rir_b).sum() < 0.5 * _energy(rir_a).sum()
    drr_a = _direct_to_reverberant_db(doors16, rir_a, int(a.delays.min()))
    drr_b = _direct_to_reverberant_db(doors16, rir_b, int(b.delays.min()))
    assert drr_b < drr_a - 3.0
    assert b.delays.min() > a.delays.min()  # around the wall is the longer way


def test_tail_decays_at_the_eyring_rt60_and_is_decorrelated_between_the_ears():
    alpha = 0.3
    model = BinauralRIRModel(one_room(), 16000, absorption=alpha, max_order=0, rir_seconds=1.0)
    volume, surface = 5 * 4 * CEILING, 2 * 5 * 4 + 2 * (5 + 4) * CEILING
    eyring = 24 * math.log(10) / SPEED_OF_SOUND * volume / (-surface * math.log(1 - alpha))
    assert model.rt60[0] == pytest.approx(eyring, rel=1e-9)
    rir = model.rir((1.0, 1.0), (4.0, 3.0), 0.0).astype(np.float64)
    start = model.arrivals((1.0, 1.0), (4.0, 3.0)).tail_start
    late = rir[:, start + int(0.03 * 16000) :]
    # Schroeder backward integration; T20 from the -5 dB and -25 dB crossings.
    edc = np.cumsum((late**2).sum(axis=0)[::-1])[::-1]
    edc_db = 10 * np.log10(edc / edc[0])
    t5, t25 = np.argmax(edc_db < -5.0), np.argmax(edc_db < -25.0)
    rt60 = 3.0 * (t25 - t5) / 16000
    assert rt60 == pytest.approx(eyring, rel=0.15)
    correlation = np.corrcoef(late[0], late[1])[0, 1]
    assert abs(correlation) < 0.1


def test_nothing_arrives_before_or_louder_than_the_straight_line_on_a_generated_plan():
    from sb3_davnav.datasets.embedded import FAMILIES
    from sb3_davnav.world.floorplan import generate_floorplan
    from sb3_davnav.world.scene import build_graph

    family = FAMILIES["replica_like"]
    plan = generate_floorplan(family.params, 4)
    _, positions, _ = build_graph(plan, family.grid_size)
    model = BinauralRIRModel(plan, 16000)
    rng = np.random.default_rng(0)
    for i, j in rng.integers(len(positions), size=(60, 2)):
        s, r = positions[i], positions[j]
        arr = model.arrivals(s, r)
        straight = float(np.hypot(*(s - r)))
        if len(arr.delays):
            assert arr.delays.min() >= math.floor(straight * 16000 / SPEED_OF_SOUND)
            assert arr.gains.max() <= 1.0 / max(straight, MIN_DISTANCE) * (1 + 1e-6)
        rir = model.rir(s, r, 90.0)
        assert np.isfinite(rir).all()


# ------------------------------------------------------------------------------ determinism
def test_same_inputs_give_the_same_rir_bit_for_bit():
    a = BinauralRIRModel(two_rooms(), 44100).rir((6.5, 3.0), (1.5, 2.0), 90.0)
    model = BinauralRIRModel(two_rooms(), 44100)
    b = model.rir((6.5, 3.0), (1.5, 2.0), 90.0)
    model.clear_cache()
    c = model.rir((6.5, 3.0), (1.5, 2.0), 90.0)
    assert a.tobytes() == b.tobytes() == c.tobytes()
    # Another pair draws other tail noise: the tails are not copies of each other.
    d = model.rir((6.5, 2.5), (1.5, 2.0), 90.0)
    n = min(a.shape[1], d.shape[1])
    late = slice(n // 2, n)
    assert abs(np.corrcoef(a[0, late], d[0, late])[0, 1]) < 0.2


def test_rerendering_for_another_heading_reuses_the_image_list(doors16):
    first = doors16.arrivals((6.0, 3.0), (2.0, 2.0))
    assert doors16.arrivals((6.0, 3.0), (2.0, 2.0)) is first
    east, north = doors16.rir((6.0, 3.0), (2.0, 2.0), 0.0), doors16.rir((6.0, 3.0), (2.0, 2.0), 90.0)
    assert east.shape == north.shape and not np.array_equal(east, north)


# ------------------------------------------------------------------------------ hearing
@pytest.mark.parametrize("rate, frames", [(44100, 69), (16000, 26)])
def test_shapes_and_dtypes(rate, frames):
    model = BinauralRIRModel(two_rooms(), rate)
    hearing = BinauralHearing(model)
    rir = model.rir((7.0, 3.0), (2.0, 1.0), 270.0)
    assert rir.dtype == np.float32 and rir.ndim == 2 and rir.shape[0] == 2
    assert 0 < rir.shape[1] <= model.max_length == round(0.5 * rate)
    clip = np.random.default_rng(1).standard_normal(rate).astype(np.float32)
    audio = hearing.hear(clip, (7.0, 3.0), (2.0, 1.0), 270.0, "noise")
    assert audio.shape == (2, rate) and audio.dtype == np.float32
    spec = hearing.spectrogram(clip, (7.0, 3.0), (2.0, 1.0), 270.0, "noise")
    assert spec.shape == (65, frames, 2) and spec.dtype == np.float32
    assert not spec.flags.writeable


def test_hear_keeps_the_clip_length_and_matches_numpy_convolution(doors16):
    hearing = BinauralHearing(doors16)
    clip = np.random.default_rng(2).standard_normal(12000).astype(np.float32)
    source, receiver = (8.0, 2.5), (1.0, 3.0)
    rir = doors16.rir(source, receiver, 90.0).astype(np.float64)
    expected = np.stack([np.convolve(clip.astype(np.float64), rir[e])[: len(clip)] for e in range(2)])
    heard = hearing.hear(clip, source, receiver, 90.0, "clip")
    assert heard.shape == (2, len(clip))
    np.testing.assert_allclose(heard, expected, atol=1e-4, rtol=0)
    np.testing.assert_allclose(hearing.hear(clip, source, receiver, 90.0, "clip"), expected, atol=1e-4, rtol=0)
    np.testing.assert_allclose(convolve_binaural(clip, rir), expected, atol=1e-4, rtol=0)


def test_several_sources_add_up(doors16):
    hearing = BinauralHearing(doors16)
    rng = np.random.default_rng(3)
    a = rng.standard_normal(8000).astype(np.float32)
    b = rng.standard_normal(8000).astype(np.float32)
    receiver = (2.0, 2.0)
    together = hearing.hear_many([(a, "a", (3.0, 3.5)), (b, "b", (8.0, 1.0))], receiver, 180.0)
    apart = hearing.hear(a, (3.0, 3.5), receiver, 180.0, "a") + hearing.hear(b, (8.0, 1.0), receiver, 180.0, "b")
    np.testing.assert_allclose(together, apart, atol=1e-5 * np.abs(apart).max())
    from sb3_davnav.world.spectrogram import binaural_spectrogram

    mix = hearing.spectrogram_many([(a, "a", (3.0, 3.5)), (b, "b", (8.0, 1.0))], receiver, 180.0)
    np.testing.assert_allclose(mix, binaural_spectrogram(together), atol=1e-5)


def test_spectrograms_are_cached_per_key_and_cleared(doors16):
    hearing = BinauralHearing(doors16)
    clip = np.random.default_rng(4).standard_normal(4000).astype(np.float32)
    first = hearing.spectrogram(clip, (7.0, 3.0), (2.0, 2.0), 0.0, "k")
    assert hearing.spectrogram(clip, (7.0, 3.0), (2.0, 2.0), 0.0, "k") is first
    turned = hearing.spectrogram(clip, (7.0, 3.0), (2.0, 2.0), 90.0, "k")
    assert turned is not first and not np.array_equal(turned, first)
    hearing.clear()
    again = hearing.spectrogram(clip, (7.0, 3.0), (2.0, 2.0), 0.0, "k")
    assert again is not first and np.array_equal(again, first)
    # Without a key nothing is cached, and the result is the same.
    assert np.array_equal(hearing.spectrogram(clip, (7.0, 3.0), (2.0, 2.0), 0.0), first)


def test_caches_stay_within_their_bounds(doors16):
    spec_bytes = 65 * 4 * 2 * 4  # a 2000-sample clip: 13 frames -> 4 pooled columns
    hearing = BinauralHearing(doors16, rir_cache_mb=0.15, spectrogram_cache_mb=3 * spec_bytes / 2**20)
    clip = np.zeros(2000, dtype=np.float32)
    clip[0] = 1.0
    for k in range(6):
        hearing.spectrogram(clip, (6.0 + 0.5 * k, 3.0), (2.0, 2.0), 0.0, "impulse")
    assert len(hearing._spectrograms) == 3
    assert 0 < hearing._rir_spectra.nbytes <= 0.15 * 2**20
    assert len(hearing._rir_spectra) < 6


# ------------------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"absorption": 1.0}, "absorption"),
        ({"absorption": 0.0}, "absorption"),
        ({"max_order": -1}, "max_order"),
        ({"rir_seconds": 0.0}, "rir_seconds"),
        ({"door_order": 2}, "door_order"),
        ({"sample_rate": 0}, "sample_rate"),
        ({"hrir_taps": 0}, "hrir_taps"),
    ],
)
def test_bad_arguments_raise_naming_the_field(kwargs, field):
    args = {"sample_rate": 16000, **kwargs}
    with pytest.raises(ValueError, match=field):
        BinauralRIRModel(one_room(), **args)


def test_points_outside_the_plan_and_bad_clips_are_rejected(room16):
    with pytest.raises(ValueError, match="no room"):
        room16.rir((9.0, 1.0), (1.0, 1.0), 0.0)
    with pytest.raises(TypeError, match="source_xy"):
        room16.rir((1.0,), (1.0, 1.0), 0.0)
    with pytest.raises(ValueError, match="sound"):
        BinauralHearing(room16).hear(np.zeros((2, 100), np.float32), (1.0, 1.0), (2.0, 2.0), 0.0)
