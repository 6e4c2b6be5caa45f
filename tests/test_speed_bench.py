"""bench speed: the table gives each tree's medians and new against old, a tree that is no
checkout of the package is refused in one line, and a quickstart that fails names its log."""

from __future__ import annotations

import pytest

from sb3_davnav.benchmarks import speed
from sb3_davnav.common.errors import InputError


def _run(wall: float, agreement: float) -> dict:
    return {"wall_s": wall, "cpu_s": wall / 2, "record_s": wall / 3, "clone_s": 5.0, "validation_s": 4.0,
            "agreement": agreement, "validation_heard_success": 0.0}


def test_the_table_gives_medians_and_new_against_old():
    runs = {"old": [_run(80, 0.46), _run(74, 0.46), _run(76, 0.46)],
            "new": [_run(40, 0.45), _run(38, 0.45), _run(90, 0.45)]}
    table = speed.format_table(runs)
    old, new, ratio = table.splitlines()[2:]
    assert old.startswith("| old | 3 | 76.0 | 38.0 |") and new.startswith("| new | 3 | 40.0 | 20.0 |")
    assert "| 0.53x | 0.53x |" in ratio and "-0.010" in ratio  # wall, CPU; the agreement's difference


def test_an_old_tree_that_is_no_checkout_is_refused(tmp_path):
    with pytest.raises(InputError, match="--old"):
        speed.run(tmp_path, repeats=1, cpus=None, progress=False)
    with pytest.raises(InputError, match="repeats"):
        speed.run(None, repeats=0)


@pytest.mark.slow
def test_a_quickstart_that_fails_names_its_log(tmp_path):
    with pytest.raises(RuntimeError, match=r"exit status 2; see .*bad\.log"):
        speed.run_once(None, tmp_path / "bad", cpus=None, args=("quickstart", "--decisions", "0"))
    assert "decisions" in (tmp_path / "bad.log").read_text()


def test_the_cpu_of_an_orphaned_grandchild_is_counted():
    # A child that double-forks a busy grandchild and leaves it, as a forkserver leaves the
    # env workers it reaped: this process adopts it, so its CPU time counts.
    import subprocess
    import sys

    code = ("import os, time\nif os.fork() == 0:\n    if os.fork() == 0:\n        t = time.process_time()\n"
            "        while time.process_time() - t < 0.6:\n            pass\n        os._exit(0)\n"
            "    os.wait()\n    time.sleep(0.2)\n    os._exit(0)\nos._exit(0)\n")
    if not speed._adopt_orphans():
        pytest.skip("no PR_SET_CHILD_SUBREAPER here")
    before = speed._cpu_seconds()
    subprocess.run([sys.executable, "-c", code], check=True)
    speed._reap_orphans()
    assert speed._cpu_seconds() - before >= 0.5
