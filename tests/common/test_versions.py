"""What a run records of its machine, and the threads the cloning takes."""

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
