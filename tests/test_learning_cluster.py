"""The learning benchmark beyond one process: the (run, seed)s listed for a job array, a lock
per (run, seed) folder, the baselines left to another job, an agent of one's own in a plan,
the compare command, and Ray (a local cluster of 2 CPUs on loopback)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from sb3_davnav.benchmarks import learning
from sb3_davnav.benchmarks.learning import runner
from sb3_davnav.cli import main
from sb3_davnav.common.errors import InputError

_PLAN = "seeds: [0, 1]\nbaselines: [oracle]\nruns:\n  a: {model: davnav}\n  b: {model: avwan, seeds: [0]}\n"


def _plan(tmp_path, text=_PLAN, name="plan.yml"):
    path = tmp_path / name
    path.write_text(text)
    return learning.load_plan(path)


def _fake_training(monkeypatch):
    """train_one and the baselines recorded instead of run; what it 'trained' returned."""
    done: list = []

    def train_one(plan, run, seed, log_dir, *rest, **kwargs):
        done.append((run.name, seed))
        log_dir.mkdir(parents=True, exist_ok=True)
        (log_dir / "bench.json").write_text(json.dumps({"finished": True, "seconds": 1.0}))

    monkeypatch.setattr(runner, "train_one", train_one)
    monkeypatch.setattr(runner, "evaluate_baselines",
                        lambda plan, *key: done.append(("baselines", key[:3])) if plan.baselines else None)
    return done


def test_list_prints_each_run_and_seed_as_the_options_that_do_it(tmp_path, capsys):
    _plan(tmp_path)
    assert main(["bench", "learning", "--config", str(tmp_path / "plan.yml"), "--list"]) == 0
    config = f"--config {tmp_path / 'plan.yml'} "
    assert capsys.readouterr().out.splitlines() == [
        f"{config}--runs a --seeds 0", f"{config}--runs a --seeds 1", f"{config}--runs b --seeds 0"]
    assert main(["bench", "learning", "--config", str(tmp_path / "plan.yml"), "--list", "--seeds", "1"]) == 0
    assert capsys.readouterr().out.splitlines() == [f"{config}--runs a --seeds 1"]
    assert not (tmp_path / "runs").exists()


def test_no_baselines_leaves_the_tables_baselines_to_another_job(tmp_path, monkeypatch):
    plan = _plan(tmp_path)
    done = _fake_training(monkeypatch)
    learning.run_plan(plan, ["b"], tmp_path / "runs", progress=False, summaries=None, baselines=False)
    assert done == [("b", 0)]
    learning.run_plan(plan, ["a"], tmp_path / "runs", progress=False, summaries=None, seeds=[0])
    assert done[1:] == [("a", 0), ("baselines", ("replica_like", "dynamic", "clean"))]


_HOLD = """
import sys, time
from sb3_davnav.benchmarks.learning.locks import RunLock
lock = RunLock(sys.argv[1])
assert lock.acquire(wait=False)
print("held", flush=True)
time.sleep(120)
"""


def test_a_locked_run_is_skipped_and_a_dead_holders_lock_is_taken_over(tmp_path, monkeypatch, capsys):
    plan = _plan(tmp_path)
    done = _fake_training(monkeypatch)
    lock = tmp_path / "runs" / "b-seed0.lock"
    lock.parent.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, str(lock)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        learning.run_plan(plan, ["b"], tmp_path / "runs", progress=False, summaries=None, baselines=False)
        out = capsys.readouterr().out
        assert done == [] and f"process {holder.pid} on host" in out and "is running it; skipped here" in out
    finally:
        holder.kill()
        holder.wait()
    # Killed while it held the lock: its file still names it; the next process takes it over.
    assert json.loads(lock.read_text())["pid"] == holder.pid
    learning.run_plan(plan, ["b"], tmp_path / "runs", progress=False, summaries=None, baselines=False)
    assert done == [("b", 0)] and f"taking over the lock of process {holder.pid}" in capsys.readouterr().out
    assert lock.read_text() == ""  # released
    learning.run_plan(plan, ["b"], tmp_path / "runs", progress=False, summaries=None, baselines=False)
    assert done == [("b", 0)] and "finished already" in capsys.readouterr().out  # never twice


_EXTRACTOR = '''
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from sb3_davnav.policies import DAVNavPolicy


class TinyAV(BaseFeaturesExtractor):
    """Depth and spectrogram, each flattened and embedded: an extractor of the user's own."""

    def __init__(self, observation_space: spaces.Dict, features_dim: int = 16) -> None:
        super().__init__(observation_space, 2 * features_dim)
        self.depth = nn.Sequential(nn.Flatten(), nn.LazyLinear(features_dim), nn.ReLU())
        self.audio = nn.Sequential(nn.Flatten(), nn.LazyLinear(features_dim), nn.ReLU())
        with th.no_grad():
            self.forward({k: th.as_tensor(s.sample()[None]).float() for k, s in observation_space.items()})

    def forward(self, observations):
        return th.cat([self.depth(observations["depth"].float()), self.audio(observations["spectrogram"].float())], 1)


class TinyPolicy(DAVNavPolicy):
    """A policy class of the user's own."""
'''


def test_an_own_extractor_is_refused_untrusted_in_one_line_and_admitted_with_trust(tmp_path, monkeypatch):
    (tmp_path / "mine_extractors.py").write_text(_EXTRACTOR)
    monkeypatch.syspath_prepend(str(tmp_path))
    plan = _plan(tmp_path, "baselines: []\nruns:\n  mine:\n    model: davnav\n"
                 "    policy_kwargs: {features_extractor_class: mine_extractors.TinyAV,"
                 " features_extractor_kwargs: {features_dim: 8}}\n")
    done = _fake_training(monkeypatch)
    with pytest.raises(InputError, match="pass --trust-model-file") as refused:
        learning.run_plan(plan, None, tmp_path / "runs", progress=False, summaries=None)
    assert "\n" not in str(refused.value) and "mine_extractors.TinyAV" in str(refused.value) and done == []
    assert main(["bench", "learning", "--config", str(tmp_path / "plan.yml"), "--log-root", str(tmp_path / "r"),
                 "--summaries", str(tmp_path / "kept"), "--output", str(tmp_path / "r.md")]) == 2
    learning.run_plan(plan, None, tmp_path / "runs", progress=False, summaries=None, trust=True)
    assert done == [("mine", 0)]
    cfg = learning.run_config(plan, plan.runs["mine"], 0)
    # Its row is named after its class, and it gets only its own extractor kwargs (not the recipe's).
    assert cfg.label == "TinyAV" and cfg.policy_kwargs["features_extractor_kwargs"] == {"features_dim": 8}
    assert cfg.policy == "DAVNavPolicy"
    # A policy class of one's own, by its dotted path: refused the same way, named after its class.
    own = _plan(tmp_path, "baselines: []\nruns:\n  p: {model: davnav, policy: mine_extractors.TinyPolicy}\n", "p.yml")
    with pytest.raises(InputError, match=r"policy 'mine_extractors.TinyPolicy' is not .*pass --trust-model-file"):
        learning.run_plan(own, None, tmp_path / "runs", progress=False, summaries=None)
    learning.run_plan(own, None, tmp_path / "runs", progress=False, summaries=None, trust=True)
    cfg = learning.run_config(own, own.runs["p"], 0)
    assert done[-1] == ("p", 0) and cfg.label == "TinyPolicy" and cfg.policy == "mine_extractors.TinyPolicy"


def test_a_plain_extractor_gets_no_profile_and_the_projects_get_it(monkeypatch):
    from stable_baselines3.common.torch_layers import CombinedExtractor

    from sb3_davnav.algorithms import DAVNavPPO
    from sb3_davnav.envs.kinds import env_config_for
    from sb3_davnav.policies import DAVNavExtractor

    venv = env_config_for("davnav", map_size=24).make_vec(1)
    try:
        plain = DAVNavPPO("DAVNavPolicy", venv, n_steps=8, policy_kwargs={
            "profile": "small", "features_extractor_class": CombinedExtractor})
        assert type(plain.policy.features_extractor) is CombinedExtractor and plain.policy.profile == "small"
        ours = DAVNavPPO("DAVNavPolicy", venv, n_steps=8, policy_kwargs={"profile": "small"})
        assert isinstance(ours.policy.features_extractor, DAVNavExtractor)
        assert ours.policy.features_extractor_kwargs["profile"] == "small"
    finally:
        venv.close()


# ---------------------------------------------------------------------------- compare
def _kept(folder: Path, label: str, successes: dict[int, int], episodes: int = 20, seed_folders: bool = True):
    """A kept run's summaries (one seed folder per seed): the first ``successes[seed]`` episodes succeed."""
    for seed, wins in successes.items():
        target = (folder / f"seed{seed}" if seed_folders else folder) / "evaluation"
        target.mkdir(parents=True)
        rows = [{"model": label, "agent": "final.zip", "task": "dynamic", "env_id": "DynamicAudioGoal-v0",
                 "scenes": "replica_like", "scene_split": "test", "sounds": "heard", "scenario": "clean",
                 "episode_id": i, "scene_index": i % 5, "success": float(i < wins), "spl": 0.5 * (i < wins),
                 "dspl": 0.5 * (i < wins), "sna": 0.4 * (i < wins), "dsna": 0.4 * (i < wins), "num_actions": 20,
                 "decisions": 8, "path_length": 5.0, "reward": 1.0, "collisions": 0} for i in range(episodes)]
        (target / "episodes.json").write_text(json.dumps(rows))
        (target.parent / "bench.json").write_text(json.dumps({"finished": True, "seconds": 1, "timesteps": 0}))


def test_compare_pairs_an_agent_with_a_kept_run_on_the_same_episodes(tmp_path, capsys):
    _kept(tmp_path / "kept" / "davnav-dynamic", "DAV-Nav (small)", {0: 10, 1: 10, 2: 10})
    # The agent was evaluated once, on the first 10 of those episodes: all succeed.
    _kept(tmp_path / "mine", "TinyAV", {0: 10}, episodes=10, seed_folders=False)
    # Its run folder's evaluation holds the baselines beside it, as train's does: they are left out.
    episodes = tmp_path / "mine" / "evaluation" / "episodes.json"
    rows = json.loads(episodes.read_text())
    episodes.write_text(json.dumps(rows + [{**r, "model": "Oracle", "agent": "oracle", "success": 0.0} for r in rows]))
    assert main(["compare", str(tmp_path / "mine"), "--against", "davnav-dynamic", "--summaries",
                 str(tmp_path / "kept"), "--json", str(tmp_path / "diff.json")]) == 0
    out = capsys.readouterr().out
    assert "TinyAV" in out and "DAV-Nav (small) (davnav-dynamic)" in out and "Oracle" not in out
    # The kept run also succeeds on each of those 10 episodes: a difference of exactly 0 there.
    assert "heard sounds, clean audio (10 paired episodes): SR +0.0 [+0.0, +0.0], DSPL +0.0 [+0.0, +0.0]" in out
    (row,) = json.loads((tmp_path / "diff.json").read_text())
    assert row["metrics"]["success"]["against"] == pytest.approx(1.0)  # on the episodes the agent played
    assert "(SR 100.0 against 100.0; DSPL 50.0 against 50.0)" in out
    # Its episodes.json alone, and a worse agent: the difference and its interval turn negative.
    worse = tmp_path / "worse"
    _kept(worse, "Worse", {0: 0}, episodes=10, seed_folders=False)
    rows = learning_compare(worse / "evaluation" / "episodes.json", tmp_path / "kept" / "davnav-dynamic")
    assert rows[0]["metrics"]["success"]["difference"] == pytest.approx(-1.0)
    assert rows[0]["metrics"]["success"]["interval"][1] < 0
    assert main(["compare", str(tmp_path / "nothing"), "--against", "davnav-dynamic"]) == 2


@pytest.mark.slow
def test_compare_evaluates_a_model_zip_on_the_kept_runs_episodes(tmp_path, tiny_model, capsys):
    _kept(tmp_path / "kept" / "davnav-dynamic", "DAV-Nav (small)", {0: 2, 1: 2}, episodes=2)
    assert main(["compare", str(tiny_model), "--against", str(tmp_path / "kept" / "davnav-dynamic"),
                 "--label", "tiny", "--workers", "1", "--json", str(tmp_path / "diff.json")]) == 0
    (row,) = json.loads((tmp_path / "diff.json").read_text())  # heard only: the kept run played no other
    assert row["agent"] == "tiny" and row["pairs"] == 2 and row["sounds"] == "heard"
    assert "tiny (" in capsys.readouterr().out


def learning_compare(agent: Path, kept: Path) -> list[dict]:
    from sb3_davnav.benchmarks.compare import compare, load_results

    return compare(load_results(str(agent)), load_results(str(kept)))


# ---------------------------------------------------------------------------- Ray
_TINY = """\
final_episodes: 1
eval_episodes: 0
baselines: []
seeds: [0]
runs:
  first: {model: avnav, task: static, cloning: {decisions: 20, epochs: 1}}
  second: {model: avnav, task: static, seeds: [1], cloning: {decisions: %d, epochs: 1}}
"""


@pytest.fixture
def local_ray(tmp_path, monkeypatch):
    """A Ray of 2 CPUs on loopback, its session files under a short temporary folder; shut down after."""
    ray = pytest.importorskip("ray")
    monkeypatch.setenv("RAY_AUTH_MODE", "disabled")
    if ray.is_initialized():
        pytest.skip("this process already runs a Ray")
    # Its session files (Unix sockets among them) need a short path: tmp_path's is too long for them.
    temp = tempfile.mkdtemp(prefix="ray", dir=os.environ.get("TMPDIR", "/tmp"))
    ray.init(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1", _temp_dir=temp,
             log_to_driver=False)
    yield ray
    ray.shutdown()
    shutil.rmtree(temp, ignore_errors=True)


def _figures(kept: Path) -> dict:
    """Each kept (run, seed)'s episodes (but the model file's path) and its cloning's loss and agreement."""
    out = {}
    for path in sorted(kept.rglob("episodes.json")):
        folder = path.parent.parent
        cloning = json.loads((folder / "cloning.json").read_text())
        out[folder.relative_to(kept).as_posix()] = (
            [{k: v for k, v in row.items() if k != "agent"} for row in json.loads(path.read_text())],
            [(r["loss"], r["agreement"]) for r in cloning["rounds_done"]])
    return out


@pytest.mark.slow
def test_ray_writes_the_sequential_summaries_and_retries_a_killed_worker(tmp_path, scene_cache, local_ray):
    plan = _plan(tmp_path, _TINY % 200, "tiny.yml")
    learning.run_plan(plan, None, tmp_path / "seq", progress=False, summaries=tmp_path / "seq-kept", threads=1)
    # Under Ray, the worker of (second, 1) is killed once it has started: Ray runs the task again.
    killed: list[int] = []
    finished = threading.Event()

    def kill_second_worker() -> None:
        lock, run = tmp_path / "ray" / "second-seed1.lock", tmp_path / "ray" / "second-seed1" / "run.json"
        while not finished.is_set() and not killed:
            if run.is_file() and lock.is_file() and lock.read_text():
                pid = json.loads(lock.read_text())["pid"]
                os.kill(pid, 9)
                killed.append(pid)
            time.sleep(0.2)

    killer = threading.Thread(target=kill_second_worker)
    killer.start()
    try:
        learning.run_plan(plan, None, tmp_path / "ray", progress=False, summaries=tmp_path / "ray-kept", ray="")
    finally:
        finished.set()
        killer.join()
    assert killed and _figures(tmp_path / "ray-kept") == _figures(tmp_path / "seq-kept")
    bench = json.loads((tmp_path / "ray-kept" / "second" / "seed1" / "bench.json").read_text())
    assert bench["finished"] and bench["executor"] == "ray" and bench["pid"] != os.getpid()
    assert next(a["pid"] for a in bench["attempts"]) == killed[0] and len(bench["attempts"]) == 2
    assert json.loads((tmp_path / "seq-kept" / "first" / "seed0" / "bench.json").read_text())["executor"] \
        == "sequential"
