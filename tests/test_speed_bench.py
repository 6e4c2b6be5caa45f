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
