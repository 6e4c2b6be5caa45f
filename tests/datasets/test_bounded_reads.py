"""Data files are read bounded and strictly: a file that decompresses past its cap, a long wav,
episodes that are not episodes, each refused (or cut) naming the file."""

from __future__ import annotations

import json

import pytest

from sb3_davnav.common.errors import InputError


def test_an_episode_file_that_decompresses_past_the_cap_is_refused_naming_it(tmp_path, monkeypatch):
    import gzip

    from sb3_davnav.common import files
    from sb3_davnav.datasets.episodes import load_episodes

    path = tmp_path / "episodes.json.gz"
    path.write_bytes(gzip.compress(json.dumps({"episodes": [], "pad": " " * 3_000_000}).encode()))
    monkeypatch.setattr(files, "MAX_GZIP_BYTES", 1_000_000)
    with pytest.raises(InputError, match=r"episodes\.json\.gz decompresses to more than 1,000,000 bytes"):
        load_episodes(path)


def test_a_cache_file_is_not_decompressed_past_its_cap(tmp_path, monkeypatch):
    import tracemalloc

    import numpy as np

    from sb3_davnav.datasets import embedded

    path = tmp_path / "scene.npz"
    np.savez_compressed(path, junk=np.zeros(64 * 1024**2, dtype=np.uint8))  # 64 MiB that deflate to 64 kB
    monkeypatch.setattr(embedded, "MAX_CACHE_BYTES", 32 * 1024**2)
    tracemalloc.start()
    try:
        assert embedded.read_npz_checked(path) is None
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 * 1024**2, peak


def test_a_long_wav_is_read_for_its_first_second_only(tmp_path):
    import tracemalloc

    import numpy as np
    import scipy.io.wavfile

    from sb3_davnav.world import sounds

    rate = 44_100
    samples = (np.sin(np.arange(rate * 120) / 10.0) * 10_000).astype(np.int16)  # two minutes, 10.6 MB
    scipy.io.wavfile.write(tmp_path / "long.wav", rate, samples)
    del samples
    tracemalloc.start()
    try:
        clip, found = sounds._read_wav(tmp_path / "long.wav", seconds=1.0)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert found == rate and clip.shape == (rate,)
    assert peak < 2 * 1024**2, peak  # a second of float64 samples is 353 kB


def test_episodes_that_are_not_episodes_are_one_line(tmp_path):
    import gzip

    import gymnasium as gym

    from sb3_davnav.datasets.episodes import load_episodes

    with pytest.raises(InputError, match=r"episodes must be None, 'fixed' or a list of Episode, got a list holding in"):
        gym.make("AudioGoal-v0", episodes=[1, 2])
    path = tmp_path / "episodes.json.gz"
    path.write_bytes(gzip.compress(json.dumps({"episodes": [[1, 2]]}).encode()))
    with pytest.raises(InputError, match=r"episode 0 of .*episodes\.json\.gz must be a JSON object, got list"):
        load_episodes(path)


def test_soundspaces_episode_entries_that_are_not_objects_are_named(tmp_path):
    import gzip

    from sb3_davnav.datasets.soundspaces import SoundSpacesSource

    (tmp_path / "metadata" / "replica" / "flat_0").mkdir(parents=True)
    split = tmp_path / "datasets" / "audionav" / "replica" / "v1" / "val"
    split.mkdir(parents=True)
    path = split / "val.json.gz"
    listed = {"episodes": [["replica/flat_0/habitat/mesh_semantic.ply", 1]]}
    path.write_bytes(gzip.compress(json.dumps(listed).encode()))
    with pytest.raises(InputError, match=r"episode 0 of .*val\.json\.gz must be a JSON object, got list"):
        SoundSpacesSource(tmp_path, "replica")  # the splits are read from the episode files
    episode = {"episode_id": "1", "scene_id": "replica/flat_0/habitat/mesh_semantic.ply",
               "start_position": [0, 0, 0], "start_rotation": [0, 0, 0, 1],
               "goals": [{"position": [0, 0, 0]}], "info": ["geodesic_distance", 1.0]}
    path.write_bytes(gzip.compress(json.dumps({"episodes": [episode]}).encode()))
    with pytest.raises(InputError, match=r"episode 0 of .*val\.json\.gz is malformed: .*info must be a JSON object"):
        SoundSpacesSource(tmp_path, "replica").episodes("val")
