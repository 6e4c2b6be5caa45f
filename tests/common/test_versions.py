"""What a run records of its machine, and the threads the cloning takes."""

import pytest
import torch

from sb3_davnav.common.threads import learner_threads, set_threads
from sb3_davnav.common.versions import PINNED_PACKAGES, environment


def test_environment_names_versions_cpu_instruction_set_and_threads():
    found = environment()
    assert set(found["packages"]) == set(PINNED_PACKAGES)
    assert found["packages"]["torch"] == torch.__version__
    assert found["python"].count(".") == 2 and found["cpu"] and found["cpu_count"] >= 1
    assert found["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert found["threads"]["torch"] == torch.get_num_threads()


def test_the_cloning_takes_the_threads_asked_for_else_every_core():
    before = torch.get_num_threads()
    try:
        set_threads(1)
        assert learner_threads(1) == 1  # --threads 1: one thread, also while the workers wait
        set_threads(None)
        assert learner_threads(1) >= 1 and learner_threads(64) == 64
    finally:
        torch.set_num_threads(before)


@pytest.mark.slow
def test_threads_asked_for_reach_the_cloning(tmp_path, monkeypatch):
    from sb3_davnav.algorithms import cloning
    from sb3_davnav.training.config import train_config
    from sb3_davnav.training.run import run_training

    seen = []
    real = cloning.behaviour_clone

    def spy(*args, **kwargs):
        seen.append(torch.get_num_threads())
        return real(*args, **kwargs)

    monkeypatch.setattr(cloning, "behaviour_clone", spy)
    before = torch.get_num_threads()
    try:
        set_threads(1)  # what `train --threads 1` does
        cfg = train_config("davnav", "static", cloning={"decisions": 20, "epochs": 1}, timesteps=0, n_envs=1,
                           vec_env="dummy", final_episodes=0, eval_episodes=0, eval_freq=0)
        run_training(cfg, tmp_path / "run", progress=False, baselines=False)
    finally:
        torch.set_num_threads(before)
    assert seen == [1]  # was max(threads, cores): --threads could not lower it
