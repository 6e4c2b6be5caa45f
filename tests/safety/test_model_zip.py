"""The model-zip checks (sb3_davnav.safety.model_zip, formats.model_files.load_model): a model
file is read without unpickling; its entries, the network its policy_kwargs build and the
counts its data saves are bounded before anything is allocated."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch as th

from sb3_davnav.cli import main
from sb3_davnav.common.errors import InputError


def _rewrite_zip(source: Path, target: Path, replace: dict[str, bytes], compress: bool = False) -> Path:
    """A copy of a model zip with the entries of ``replace`` swapped (deflated with ``compress``)."""
    import zipfile

    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for info in old.infolist():
            data = replace.get(info.filename, old.read(info.filename))
            new.writestr(info.filename, data, zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED)
    return target


def _model_data(path: Path) -> dict:
    import zipfile

    with zipfile.ZipFile(path) as archive:
        return json.loads(archive.read("data"))


def test_a_model_zip_whose_entry_inflates_past_the_cap_is_refused_unread(tmp_path, tiny_model):
    import tracemalloc

    from sb3_davnav.formats.model_files import MAX_JSON_ENTRY_BYTES, load_model, read_metadata

    bomb = b" " * (MAX_JSON_ENTRY_BYTES + 1024)  # 64 MiB of JSON whitespace deflate to about 64 kB
    path = _rewrite_zip(tiny_model, tmp_path / "bomb.zip", {"data": bomb}, compress=True)
    del bomb
    assert path.stat().st_size < 4 * 1024**2  # a few MB on disk
    tracemalloc.start()
    try:
        for read in (load_model, read_metadata):
            with pytest.raises(InputError, match=rf"bomb\.zip is refused unread: its 'data' entry declares "
                                                 rf"67,109,888 bytes \(at most {MAX_JSON_ENTRY_BYTES:,}\)"):
                read(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 16 * 1024**2, peak


def test_a_model_file_whose_policy_kwargs_build_gigabytes_is_refused_before_building(tmp_path, tiny_model):
    from sb3_davnav.formats.model_files import load_model

    data = _model_data(tiny_model)
    assert isinstance(data["policy_kwargs"], dict)  # plain JSON: SB3 builds what it says
    data["policy_kwargs"]["hidden_size"] = 1_000_000
    path = _rewrite_zip(tiny_model, tmp_path / "wide.zip", {"data": json.dumps(data).encode()})
    with pytest.raises(InputError, match=r"wide\.zip: its policy_kwargs build a network of [\d,]+ bytes, but its "
                                         r"policy\.pth holds [\d,]+"):
        load_model(path)


def test_a_model_file_whose_n_steps_the_memory_cannot_hold_is_refused_for_training(tmp_path, tiny_model):
    from sb3_davnav.formats.model_files import load_model

    data = _model_data(tiny_model)
    data["n_steps"] = 10**12
    path = _rewrite_zip(tiny_model, tmp_path / "long.zip", {"data": json.dumps(data).encode()})
    with pytest.raises(InputError, match=r"long\.zip: n_steps=1,000,000,000,000 x n_envs=1 needs a rollout buffer "
                                         r"of [\d,]+ bytes, more than the [\d,]+ bytes of memory available"):
        load_model(path, for_training=True, hyperparams={})


class _NotATensor:
    pass


def test_a_pth_payload_weights_only_refuses_is_one_line(tmp_path, tiny_model, capsys):
    import io

    buffer = io.BytesIO()
    th.save({"weights": th.zeros(1_000_000), "other": _NotATensor()}, buffer)  # as large as the network
    path = _rewrite_zip(tiny_model, tmp_path / "pth.zip", {"policy.pth": buffer.getvalue()})
    from sb3_davnav.formats.model_files import load_model

    with pytest.raises(InputError, match=r"pth\.zip: its tensors hold objects torch's weights_only loader refuses"):
        load_model(path)
    _one_line(capsys, ["evaluate", str(path), "--episodes", "1", "-o", str(tmp_path / "e")], "weights_only")


def _one_line(capsys, argv: list[str], message: str) -> str:
    assert main(argv) == 2, argv
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith(f"sb3-davnav {argv[0]}: error: ") and message in err, err
    return err


def test_a_model_file_whose_n_steps_the_memory_cannot_hold_is_refused_for_evaluation(tmp_path, tiny_model, capsys):
    from sb3_davnav.formats.model_files import load_model

    data = _model_data(tiny_model)
    data["n_steps"] = 10**12  # SB3's load makes the rollout buffer, also for an evaluation (131 TiB)
    path = _rewrite_zip(tiny_model, tmp_path / "long.zip", {"data": json.dumps(data).encode()})
    with pytest.raises(InputError, match=r"long\.zip: n_steps=1,000,000,000,000 x n_envs=1 needs a rollout buffer"):
        load_model(path)
    _one_line(capsys, ["evaluate", str(path), "--episodes", "1", "-o", str(tmp_path / "e")], "needs a rollout buffer")
    data["n_steps"], data["n_envs"] = 16, -3
    path = _rewrite_zip(tiny_model, tmp_path / "negative.zip", {"data": json.dumps(data).encode()})
    with pytest.raises(InputError, match=r"negative\.zip: its data entry's n_envs must be an integer in \[1, "):
        load_model(path)


def _hostile_optimizer() -> bytes:
    import io

    buffer = io.BytesIO()
    th.save({"state": {}, "param_groups": [], "other": _NotATensor()}, buffer)  # weights_only refuses the object
    return buffer.getvalue()


@pytest.mark.parametrize("entry", ["hostile", "damaged"])
def test_a_resume_whose_optimizer_entry_is_bad_is_one_line(tmp_path, tiny_model, capsys, entry):
    import shutil

    folder = tmp_path / "run"
    shutil.copytree(tiny_model.parent, folder)
    content = _hostile_optimizer() if entry == "hostile" else b"not a torch file"
    points = [folder / "final.zip", *(folder / "checkpoints").glob("*.zip")]
    for point in points:  # every saved state of the run
        _rewrite_zip(point, point.with_suffix(".tmp"), {"policy.optimizer.pth": content}).replace(point)
    assert main(["train", "--resume", "--log-dir", str(folder), "--timesteps", "1000000"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    if entry == "hostile":  # needs trust, not damage: refused at once
        assert "weights_only" in err and "--trust-model-file" in err, err
    else:
        assert "no saved state" in err and all(p.name in err for p in points), err
