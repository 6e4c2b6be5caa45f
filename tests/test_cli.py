"""The command line's own subcommands (scenes, bench) and its error convention."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
from PIL import Image

from sb3_davnav.cli import main


def test_scenes_lists_families_and_splits(capsys):
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    assert "replica_like" in out and "mp3d_like" in out
    assert "train 9, val 4, test 5" in out and "train 59, val 10, test 12" in out


def test_scenes_show_writes_a_png_of_the_plan(tmp_path, capsys):
    path = tmp_path / "scene.png"
    assert main(["scenes", "--show", "replica_like/val/0", "-o", str(path)]) == 0
    image = np.asarray(Image.open(path))
    assert image.ndim == 3 and image.shape[2] == 3 and image.shape[0] > 100
    assert str(path) in capsys.readouterr().out


def test_bad_input_is_one_line_and_exit_code_2(tmp_path, capsys):
    assert main(["scenes", "--show", "replica_like/train/99"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "[0, 8]" in err
    assert main(["scenes", "--show", "nonsense"]) == 2


def test_python_dash_m_runs_the_cli():
    result = subprocess.run(
        [sys.executable, "-m", "sb3_davnav", "scenes"], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0 and "replica_like" in result.stdout
