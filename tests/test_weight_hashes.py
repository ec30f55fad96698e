"""Weights and checkpoints carry the sha256 of their bytes beside them; a changed file is corrupt data."""

from __future__ import annotations

import shutil

import pytest
import torch
from typer.testing import CliRunner

from graspnerf_cli.cli import app
from graspnerf_cli.common.errors import DataCorruptionError
from graspnerf_cli.common.runs import HASH_SUFFIX, RunDir

runner = CliRunner()


def _flip(path, at: int | None = None) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2 if at is None else at] ^= 0xFF
    path.write_bytes(bytes(data))


def test_a_run_records_the_hash_of_its_weights_and_checkpoints(smoke_grasp_model):
    run = RunDir(smoke_grasp_model)
    assert (run.path / ("weights.safetensors" + HASH_SUFFIX)).is_file()
    for ckpt in run.checkpoint_paths():
        assert ckpt.with_name(ckpt.name + HASH_SUFFIX).is_file()
    # the old checkpoints' hashes go with them: one hash per kept checkpoint
    assert len(list(run.checkpoint_dir.glob("*" + HASH_SUFFIX))) == len(run.checkpoint_paths())


def test_flipped_weight_bytes_exit_3_naming_the_file(smoke_grasp_model, single_dataset, tmp_path):
    copy = tmp_path / "model"
    shutil.copytree(smoke_grasp_model, copy)
    _flip(copy / "weights.safetensors")
    with pytest.raises(DataCorruptionError, match="weights.safetensors does not match the sha256"):
        RunDir(copy).load_weights()
    res = runner.invoke(
        app,
        ["optimize", "--model", str(copy), "--data", str(single_dataset.path), "--scenes", "0", "--preset", "smoke"],
    )
    assert res.exit_code == 3 and "weights.safetensors" in res.output


def test_another_runs_weights_swapped_in_are_refused(smoke_grasp_model, tmp_path):
    copy = tmp_path / "model"
    shutil.copytree(smoke_grasp_model, copy)
    state = RunDir(copy).load_weights()
    other = {k: v + 1 if v.is_floating_point() else v for k, v in state.items()}
    from graspnerf_cli.common.runs import safetensors_bytes

    (copy / "weights.safetensors").write_bytes(safetensors_bytes({k: v.contiguous() for k, v in other.items()}))
    with pytest.raises(DataCorruptionError):
        RunDir(copy).load_weights()


def test_resume_from_a_damaged_checkpoint_exits_3(smoke_grasp_model, tmp_path):
    copy = tmp_path / "model"
    shutil.copytree(smoke_grasp_model, copy)
    run = RunDir(copy)
    ckpt = run.latest_checkpoint_path()
    state = torch.load(ckpt, weights_only=True)
    state["step"] = int(state["step"])  # a valid checkpoint after the change: only the hash can tell
    torch.save({**state, "trainable": {k: v * 2 for k, v in state["trainable"].items()}}, ckpt)
    with pytest.raises(DataCorruptionError, match="does not match the sha256"):
        run.load_checkpoint()


def test_files_written_before_hashes_load_as_they_are(smoke_grasp_model, tmp_path):
    copy = tmp_path / "model"
    shutil.copytree(smoke_grasp_model, copy)
    (copy / ("weights.safetensors" + HASH_SUFFIX)).unlink()
    assert RunDir(copy).load_weights()
