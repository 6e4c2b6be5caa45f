"""The restricted unpickler (sb3_davnav.safety.unpickler): a small pickle cannot make a large
array or call anything outside its allow-list; numpy's own pickles still load."""

from __future__ import annotations

import pytest

from sb3_davnav.common.errors import InputError


@pytest.mark.parametrize(("payload", "match"), [
    # 105 bytes: an array of one item of a 1 GiB sub-array dtype.
    (b"\x80\x02cnumpy._core.multiarray\n_reconstruct\n(cnumpy\nndarray\n(J\x01\x00\x00\x00tcnumpy\ndtype\n"
     b"((X\x02\x00\x00\x00u1(L1073741824L\ntttRtR.", r"_reconstruct of shape \(1,\) and dtype .*sub-array"),
    # 117 bytes: an object array of 2**30 items given an empty list (numpy itself crashes on it).
    (b"\x80\x02cnumpy._core.multiarray\n_reconstruct\n(cnumpy\nndarray\n(J\x00\x00\x00\x00tC\x01btR"
     b"(J\x01\x00\x00\x00(L1073741824L\ntcnumpy\ndtype\n(X\x01\x00\x00\x00O\x89\x88tR\x89]tb.",
     r"object array state of shape \(1073741824,\) whose list does not hold 1,073,741,824 items"),
    # A raw-data array whose shape declares more than its bytes.
    (b"\x80\x02cnumpy._core.multiarray\n_reconstruct\n(cnumpy\nndarray\n(J\x00\x00\x00\x00tC\x01btR"
     b"(J\x01\x00\x00\x00(L1073741824L\ntcnumpy\ndtype\n(X\x02\x00\x00\x00f8\x89\x88tR\x89C\x00tb.",
     r"array state of shape \(1073741824,\) and dtype float64 \(8,589,934,592 bytes\) from 0 bytes"),
])
def test_a_small_pickle_cannot_make_a_large_array(tmp_path, payload, match):
    from sb3_davnav.safety.unpickler import load_pickle_restricted

    path = tmp_path / "graph.pkl"
    path.write_bytes(payload)
    with pytest.raises(InputError, match=r"graph\.pkl: refusing to unpickle: it calls numpy " + match):
        load_pickle_restricted(path)


def test_numpy_s_own_pickles_still_load(tmp_path):
    import pickle

    import numpy as np

    from sb3_davnav.safety.unpickler import load_pickle_restricted

    data = {"objects": np.array([1, "a", None], dtype=object), "empty": np.zeros((0, 3)),
            "record": np.zeros(2, dtype=[("x", "f4"), ("y", "i8", (2,))]), "scalar": np.int16(-3),
            "big": np.arange(100_000, dtype=np.float32).reshape(100, 1000), "fortran": np.asfortranarray(np.eye(3))}
    for protocol in (2, 4, 5):
        (tmp_path / "a.pkl").write_bytes(pickle.dumps(data, protocol=protocol))
        loaded = load_pickle_restricted(tmp_path / "a.pkl")
        for key, value in data.items():
            assert np.array_equal(loaded[key], value) and loaded[key].dtype == value.dtype, (protocol, key)


class _Calls:
    """Pickles as ``function(*args)``: what a crafted pickle makes the unpickler call."""

    def __init__(self, function, *args):
        self.function, self.args = function, args

    def __reduce__(self):
        return self.function, self.args


def _vecnormalize_payloads():
    from gymnasium.spaces import Box
    from numpy.random import _pickle as numpy_pickle
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    gib4 = (2**29,)  # float64: 4 GiB
    return {
        # An allowed class called with a shape: RunningMeanStd's np.zeros(shape), Box's np.full(shape).
        "RunningMeanStd": (_Calls(RunningMeanStd, 1e-4, gib4), r"RunningMeanStd\(\) with arguments"),
        "Box": (_Calls(Box, 0.0, 1.0, gib4), r"Box\(\) with arguments"),
        # NEWOBJ: ndarray.__new__(ndarray, (2**29,)) allocates any shape (written by hand: pickle never does it).
        "ndarray.__new__": (b"\x80\x02cnumpy\nndarray\nJ\x00\x00\x00\x20\x85\x85\x81.", r"ndarray\.__new__"),
        # An allowed function handed an allowed class to call with the pickle's argument.
        "__generator_ctor": (_Calls(numpy_pickle.__generator_ctor, gib4, RunningMeanStd),
                             r"__generator_ctor\(\) with a callable argument"),
    }


@pytest.mark.parametrize("name", list(_vecnormalize_payloads()))
def test_an_allowed_class_is_rebuilt_from_its_state_never_built_from_a_shape(tmp_path, name):
    import pickle
    import tracemalloc

    from sb3_davnav.safety.classes import VECNORMALIZE_GLOBALS
    from sb3_davnav.safety.unpickler import load_pickle_restricted

    payload, match = _vecnormalize_payloads()[name]
    path = tmp_path / "vecnormalize.pkl"
    path.write_bytes(payload if isinstance(payload, bytes) else pickle.dumps(payload, protocol=2))
    assert path.stat().st_size < 400  # a 0.2 KB file, 4 GiB if it were built
    tracemalloc.start()
    try:
        with pytest.raises(InputError, match=r"vecnormalize\.pkl: refusing to unpickle: it calls .*" + match):
            load_pickle_restricted(path, allow=VECNORMALIZE_GLOBALS)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 16 * 1024**2, peak


def test_a_model_s_hostile_vecnormalize_pickle_is_one_line(tmp_path, tiny_model, capsys):
    import pickle
    import shutil

    from sb3_davnav.cli import main

    model = tmp_path / "final.zip"
    shutil.copyfile(tiny_model, model)
    payload, _match = _vecnormalize_payloads()["RunningMeanStd"]
    (tmp_path / "final.vecnormalize.pkl").write_bytes(pickle.dumps(payload, protocol=2))
    assert main(["evaluate", str(model), "--episodes", "1", "--workers", "1", "-o", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "RunningMeanStd() with arguments" in err, err
    assert not (tmp_path / "e" / "results.md").exists()


def test_networkx_graphs_and_vecnormalize_statistics_still_load(tmp_path):
    import pickle

    import gymnasium as gym
    import networkx as nx
    import numpy as np
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from sb3_davnav.safety.classes import VECNORMALIZE_GLOBALS
    from sb3_davnav.safety.unpickler import load_pickle_restricted

    graph = nx.Graph()
    graph.add_node(0, point=(np.float64(0.5), np.float64(0.0), np.float64(1.0)))
    graph.add_edge(0, 1)
    _ = graph.nodes, graph.adj  # cached views, as SoundSpaces' pickles carry
    for protocol in (2, 4):
        (tmp_path / "graph.pkl").write_bytes(pickle.dumps(graph, protocol=protocol))
        loaded = load_pickle_restricted(tmp_path / "graph.pkl")
        assert list(loaded.edges) == [(0, 1)] and loaded.nodes[0]["point"] == (0.5, 0.0, 1.0)

    class Env(gym.Env):
        observation_space = gym.spaces.Dict({"a": gym.spaces.Box(0, 1, (3,)), "b": gym.spaces.Discrete(3)})
        action_space = gym.spaces.Discrete(2)

        def reset(self, seed=None, options=None):
            return self.observation_space.sample(), {}

    statistics = VecNormalize(DummyVecEnv([Env]), norm_obs_keys=["a"])
    statistics.obs_rms["a"].update(np.ones((4, 3)))
    statistics.save(tmp_path / "vecnormalize.pkl")
    loaded = load_pickle_restricted(tmp_path / "vecnormalize.pkl", allow=VECNORMALIZE_GLOBALS)
    assert isinstance(loaded, VecNormalize) and np.allclose(loaded.obs_rms["a"].mean, statistics.obs_rms["a"].mean)
