"""Scene cache files are checked, not trusted: another scene's valid file is not used, a crafted
one with a recomputed checksum is checked and rebuilt."""

from __future__ import annotations

import pytest


def test_another_scene_s_valid_cache_file_is_not_used(scene_cache):
    import shutil

    import numpy as np

    from sb3_davnav.datasets import embedded
    from sb3_davnav.datasets.embedded import load_scene

    ours = load_scene("replica_like", "val", 0)
    other = load_scene("replica_like", "val", 1)
    assert ours.num_nodes != other.num_nodes or not np.array_equal(ours.cells, other.cells)
    shutil.copyfile(embedded._scene_path("replica_like", "val", 1), embedded._scene_path("replica_like", "val", 0))
    embedded._SCENES.clear()
    again = load_scene("replica_like", "val", 0)
    assert np.array_equal(again.cells, ours.cells) and np.array_equal(again.neighbors, ours.neighbors)


@pytest.mark.parametrize("damage", ["neighbour out of range", "one-way edge", "missing array", "moved node"])
def test_a_crafted_cache_file_with_a_recomputed_checksum_is_checked_and_rebuilt(scene_cache, damage):
    import numpy as np

    from sb3_davnav.datasets import embedded
    from sb3_davnav.datasets.embedded import load_scene

    first = load_scene("replica_like", "val", 2)
    path = embedded._scene_path("replica_like", "val", 2)
    with np.load(path) as stored:
        arrays = {k: stored[k] for k in stored.files if k != "checksum"}
    if damage == "neighbour out of range":
        arrays["neighbors"][0, 0] = 10**6
    elif damage == "one-way edge":
        node, heading = np.argwhere(arrays["neighbors"] >= 0)[0]
        arrays["neighbors"][arrays["neighbors"][node, heading], (heading + 2) % 4] = -1
    elif damage == "missing array":
        del arrays["neighbors"]
    else:
        arrays["positions"][0] += 3.0
    embedded.write_npz_atomic(path, arrays, embedded._scene_address("replica_like", "val", 2))  # a valid checksum
    embedded._SCENES.clear()
    again = load_scene("replica_like", "val", 2)
    assert np.array_equal(again.neighbors, first.neighbors) and np.array_equal(again.positions, first.positions)
    assert embedded.read_npz_checked(path, embedded._scene_address("replica_like", "val", 2))["neighbors"].shape
