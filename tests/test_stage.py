"""The stage skeleton (common/stage.py): every stage returns one `StageResult`, an identical finished
run is reused ("skipped") without running the stage's body, and the run folder's lock is released
however the stage ends."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import BaseModel

from graspnerf_cli.common.errors import CheckpointError
from graspnerf_cli.common.runs import RunDir
from graspnerf_cli.common.stage import StageResult, StageRun, run_stage
from graspnerf_cli.presets import resolve


class _Manifest(BaseModel):
    kind: str = "backbone"
    fingerprint: str
    steps: int


def _describe(status: str, run: Path, m: _Manifest) -> dict:
    return {"status": status, "run": str(run), "steps": m.steps}


def _stage(out: Path, fp: str = "fp", *, force: bool = False, resume: bool = False, body=None) -> StageResult:
    calls = []

    def work(sr: StageRun) -> _Manifest:
        calls.append(sr.action)
        if body is not None:
            return body(sr)
        return sr.finish(_Manifest(fingerprint=fp, steps=3), {})  # type: ignore[return-value]

    result = run_stage(
        out, fp, kind="backbone", manifest=_Manifest, done="trained", body=work, describe=_describe,
        force=force, resume=resume,
    )  # fmt: skip
    result.doc["calls"] = calls
    return result


def test_fresh_then_identical_rerun_is_skipped_without_running_the_body(tmp_path):
    first = _stage(tmp_path / "r")
    assert isinstance(first, StageResult) and first.status == "trained" and not first.skipped
    assert first.doc["calls"] == ["fresh"] and first.manifest.steps == 3 and first.run == tmp_path / "r"
    again = _stage(tmp_path / "r")
    assert again.skipped and again.doc["calls"] == [] and again.manifest == first.manifest
    assert again.doc["status"] == "skipped" and again.doc["steps"] == 3
    assert _stage(tmp_path / "r", force=True).doc["calls"] == ["fresh"]


def test_the_lock_is_released_when_the_body_fails(tmp_path):
    def boom(sr: StageRun):
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        _stage(tmp_path / "r", body=boom)
    assert RunDir(tmp_path / "r").prepare("fp", kind="backbone", force=False, resume=False) == "fresh"


def test_resume_restores_the_checkpoint_and_reports_resumed(tmp_path):
    out = tmp_path / "r"
    unfinished = RunDir(out)
    unfinished.prepare("fp", kind="backbone", force=False, resume=False)
    unfinished.save_checkpoint(2, {"step": 2, "fingerprint": "fp"})
    unfinished.release()

    def body(sr: StageRun) -> _Manifest:
        step, ckpt = sr.resume_from(lambda c: c["step"], 5)
        assert (step, ckpt["step"]) == (2, 2)
        return sr.finish(_Manifest(fingerprint="fp", steps=5))  # type: ignore[return-value]

    result = _stage(out, resume=True, body=body)
    assert result.status == "resumed" and result.doc["calls"] == ["resume"]
    RunDir(out).save_checkpoint(9, {"step": 9, "fingerprint": "other"})
    (out / "manifest.json").unlink()
    with pytest.raises(CheckpointError, match="another config"):
        _stage(out, resume=True, body=body)


def test_every_stage_returns_a_stage_result(smoke_backbone, smoke_grasp_model, multi_dataset, single_dataset, tmp_path):
    """pretrain and transfer on their fixtures' finished runs (skipped); evaluate, declutter and
    train-baseline fresh, then again (skipped, the same manifest)."""
    from graspnerf_cli.baselines.train_pick import PickRequest, train_pick
    from graspnerf_cli.grasping.evaluation.declutter import DeclutterRequest, declutter
    from graspnerf_cli.grasping.evaluation.evaluate import EvaluateRequest, evaluate
    from graspnerf_cli.training.pretrain import PretrainRequest, pretrain
    from graspnerf_cli.training.transfer import TransferRequest, run_transfer

    quiet = {"log": lambda msg: None}
    cfg = resolve("pretrain", "smoke")
    got = pretrain(PretrainRequest(data=[str(multi_dataset.path)], config=cfg, out=smoke_backbone, plain=True))
    assert isinstance(got, StageResult) and got.skipped and got.doc["status"] == "skipped"
    assert got.manifest == RunDir(smoke_backbone).load_manifest(type(got.manifest))
    req = TransferRequest(
        data=str(single_dataset.path), backbone=smoke_backbone, config=resolve("transfer", "smoke"),
        out=smoke_grasp_model, plain=True,
    )  # fmt: skip
    got = run_transfer(req)
    assert isinstance(got, StageResult) and got.skipped and got.run == smoke_grasp_model

    opt = resolve("optimize", "smoke")
    runs = {
        "evaluate": lambda: evaluate(
            EvaluateRequest(
                smoke_grasp_model, str(single_dataset.path), opt, out=tmp_path / "eval", scenes=[0], **quiet
            )
        ),
        "declutter": lambda: declutter(
            DeclutterRequest(
                None, "B", 1, "oracle", opt, image_size=(64, 80), max_failures=1, out=tmp_path / "declutter", **quiet
            )
        ),
        "train-baseline": lambda: train_pick(
            PickRequest(
                data=str(multi_dataset.path),
                demos=2,
                out=tmp_path / "pick",
                plain=True,
                config=resolve("train-baseline", "smoke", overrides=["steps=2", "checkpoint_every=2"]),
            )
        ),  # fmt: skip
    }
    done = {"evaluate": "evaluated", "declutter": "done", "train-baseline": "trained"}
    for stage, call in runs.items():
        first = call()
        assert isinstance(first, StageResult) and first.status == done[stage], stage
        assert first.doc["status"] == done[stage] and first.main_process
        again = call()
        assert again.skipped and again.doc["status"] == "skipped", stage
        assert again.manifest == first.manifest and again.run == first.run


def test_a_checkpoint_temporary_left_by_a_kill_is_removed_by_the_next_checkpoint(tmp_path):
    run = RunDir(tmp_path / "run")
    run.checkpoint_dir.mkdir(parents=True)
    leftover = run.checkpoint_dir / ".ckpt-00000010.pt.abc123.tmp"
    leftover.write_bytes(b"half a checkpoint")
    other = run.checkpoint_dir / "notes.txt"
    other.write_text("not ours")
    path = run.save_checkpoint(20, {"step": 20})
    assert not leftover.exists() and other.exists()
    assert run.latest_checkpoint_path() == path and run.load_checkpoint()["step"] == 20
