"""The embedded scene families: generated plans and scenes, their splits and ranges, addresses,
and the disk cache."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_davnav.datasets import embedded
from sb3_davnav.datasets.embedded import FAMILIES, floorplan_from_arrays, floorplan_to_arrays, load_scene
from sb3_davnav.world.floorplan import FloorPlan, generate_floorplan

pytestmark = pytest.mark.usefixtures("scene_cache")


def _plans_equal(a: FloorPlan, b: FloorPlan) -> bool:
    return (
        a.rooms == b.rooms
        and a.doorways == b.doorways
        and a.furniture == b.furniture
        and np.array_equal(a.walls, b.walls)
        and np.array_equal(a.wall_rooms, b.wall_rooms)
        and a.ceiling_height == b.ceiling_height
    )


def test_same_seed_same_plan_bit_for_bit_and_different_seeds_differ():
    params = FAMILIES["replica_like"].params
    a, b = generate_floorplan(params, 7), generate_floorplan(params, 7)
    assert _plans_equal(a, b)
    assert a.walls.tobytes() == b.walls.tobytes()
    c = generate_floorplan(params, 8)
    assert not _plans_equal(a, c)


def test_scene_is_deterministic_across_builds():
    a = load_scene("replica_like", "train", 3, use_cache=False)
    b = load_scene("replica_like", "train", 3, use_cache=False)
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.neighbors, b.neighbors)


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_every_split_builds_within_the_family_ranges(family):
    fam = FAMILIES[family]
    lo, hi = fam.params.min_area, fam.params.max_area
    for split, count in fam.splits.items():
        for index in range(count):
            scene = load_scene(family, split, index)
            assert lo - 1e-9 <= scene.plan.area <= hi + 1e-9
            assert scene.grid_size == fam.grid_size
            assert scene.sample_rate == fam.sample_rate
            # Nodes: at most one per grid cell of floor, and most of the floor is walkable.
            cells = scene.plan.area / fam.grid_size**2
            assert 0.4 * cells <= scene.num_nodes <= cells
            assert scene.family == family and scene.split == split and scene.index == index


def test_split_sizes_mirror_the_thesis_datasets():
    assert FAMILIES["replica_like"].splits == {"train": 9, "val": 4, "test": 5}
    assert FAMILIES["mp3d_like"].splits == {"train": 59, "val": 10, "test": 12}
    assert FAMILIES["replica_like"].grid_size == 0.5 and FAMILIES["mp3d_like"].grid_size == 1.0
    assert FAMILIES["replica_like"].sample_rate == 44100 and FAMILIES["mp3d_like"].sample_rate == 16000


def test_furniture_covers_the_three_height_bands_across_a_family():
    heights = np.concatenate(
        [load_scene("replica_like", "train", i).plan.furniture_array()[:, 4] for i in range(9)]
    )
    assert (heights < 0.5).any()
    assert ((heights > 0.5) & (heights < 2.0)).any()
    assert (heights > 2.0).any()


@pytest.mark.parametrize(
    "args, match",
    [
        (("habitat", "train", 0), "family must be one of"),
        (("replica_like", "dev", 0), "split must be one of"),
        (("replica_like", "train", 9), r"\[0, 8\]"),
        (("mp3d_like", "test", -1), r"\[0, 11\]"),
    ],
)
def test_bad_addresses_name_the_allowed_values(args, match):
    with pytest.raises(ValueError, match=match):
        load_scene(*args)


def test_floorplan_round_trips_through_arrays():
    plan = load_scene("mp3d_like", "val", 2).plan
    assert _plans_equal(floorplan_from_arrays(floorplan_to_arrays(plan)), plan)


def test_disk_cache_is_used_and_a_corrupt_file_is_rebuilt(tmp_path):
    first = load_scene("replica_like", "test", 2)
    path = embedded._scene_path("replica_like", "test", 2)
    address = embedded._scene_address("replica_like", "test", 2)
    assert path.exists()
    embedded._SCENES.clear()
    again = load_scene("replica_like", "test", 2)
    assert np.array_equal(again.positions, first.positions)
    # A partial write (truncated file) is detected, never used, and replaced.
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    embedded._SCENES.clear()
    rebuilt = load_scene("replica_like", "test", 2)
    assert np.array_equal(rebuilt.neighbors, first.neighbors)
    assert embedded.read_npz_checked(path, address) is not None
    # A file whose content was altered fails its checksum.
    with np.load(path) as stored:
        arrays = {k: stored[k] for k in stored.files}
    assert "checksum" in arrays
    arrays["positions"] = arrays["positions"] + 1.0
    np.savez(path, **arrays)
    assert embedded.read_npz_checked(path, address) is None
    embedded._SCENES.clear()
    assert np.array_equal(load_scene("replica_like", "test", 2).positions, first.positions)
    assert not list(path.parent.glob("*.tmp"))


def test_a_flipped_bit_anywhere_in_a_cached_scene_means_a_rebuild():
    first = load_scene("replica_like", "val", 1)
    path = embedded._scene_path("replica_like", "val", 1)
    address = embedded._scene_address("replica_like", "val", 1)
    good = path.read_bytes()
    # One bit in the compressed arrays (a zlib error), in a header or a CRC: never an error,
    # and what is read is the scene (its checksum holds) or nothing.
    refused = 0
    for position in range(0, len(good), max(1, len(good) // 97)):
        data = bytearray(good)
        data[position] ^= 0x10
        path.write_bytes(bytes(data))
        arrays = embedded.read_npz_checked(path, address)
        assert arrays is None or np.array_equal(arrays["neighbors"], first.neighbors), position
        refused += arrays is None
    assert refused > 80
    embedded._SCENES.clear()
    assert np.array_equal(load_scene("replica_like", "val", 1).neighbors, first.neighbors)
    assert embedded.read_npz_checked(path, address) is not None  # rebuilt and written again
