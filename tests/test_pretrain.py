"""`graspnerf pretrain` end to end on the multi_dataset fixture (smoke preset, CPU)."""

from __future__ import annotations

import json
import shutil

import pytest
import torch
from grasp_fixtures import interrupted_copy
from safetensors.torch import load_file, save_file
from typer.testing import CliRunner

from graspnerf_cli.cli import app
from graspnerf_cli.common.errors import ValidationError
from graspnerf_cli.common.runs import RunDir
from graspnerf_cli.inference.load import load_backbone
from graspnerf_cli.training.backbone_manifest import BackboneManifest

runner = CliRunner()


def _pretrain(data, out, *extra):
    return runner.invoke(
        app,
        ["pretrain", "--data", str(data), "--preset", "smoke", "--out", str(out), "--device", "cpu", "--json", *extra],
    )


def _summary(result) -> dict:
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout[result.stdout.index("{") :])


@pytest.fixture(scope="module")
def smoke_run(multi_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "smoke"
    return out, _summary(_pretrain(multi_dataset.path, out))


def test_smoke_writes_run_folder(smoke_run, multi_dataset):
    out, summary = smoke_run
    assert summary["status"] == "trained" and summary["steps"] == 6
    run = RunDir(out)
    manifest = run.load_manifest(BackboneManifest)
    assert manifest.kind == "backbone"
    assert manifest.datasets[0].fingerprint == multi_dataset.fingerprint
    assert manifest.config.preset == "smoke" and manifest.config.model.image_size == (64, 80)
    assert manifest.vit_init.source == "random"
    m = manifest.metrics
    assert m.train_scenes == 5 and m.heldout_scenes == 2  # one whole episode of 5 scenes held out
    assert m.heldout_psnr is not None and m.baseline_psnr is not None and m.baseline_psnr > 10
    lines = run.read_metrics()
    assert [r["step"] for r in lines if "loss" in r] == [1, 2, 3, 4, 5, 6]
    assert all(r["lr_omega"] <= manifest.config.lr_omega for r in lines if "loss" in r)
    assert lines[0]["lr_omega"] == pytest.approx(manifest.config.lr_omega / 2)  # warm-up over 2 steps
    assert any("heldout_psnr" in r for r in lines)
    assert run.weights_path.is_file() and run.checkpoint_paths()
    model, bm = load_backbone(out)
    assert bm.fingerprint == manifest.fingerprint
    assert torch.equal(model.state_dict()["mlp.fc_out.weight"], run.load_weights()["mlp.fc_out.weight"])
    ckpt = torch.load(run.latest_checkpoint_path(), weights_only=True)
    assert ckpt["step"] == 6


def test_identical_rerun_skips_and_force_redoes(smoke_run, multi_dataset):
    out, first = smoke_run
    again = _pretrain(multi_dataset.path, out)
    assert _summary(again)["status"] == "skipped"
    assert "skipping" in again.output
    other = _pretrain(multi_dataset.path, out, "--steps", "4")
    assert other.exit_code == 2 and "different config" in other.output


def test_resume_matches_uninterrupted(smoke_run, multi_dataset, tmp_path):
    out, first = smoke_run
    # Interrupted copy: only the step-4 checkpoint of the same run, no manifest/weights, then resume.
    part = interrupted_copy(out, tmp_path / "part", keep="ckpt-00000004.pt")
    resumed = _summary(_pretrain(multi_dataset.path, part, "--resume"))
    assert resumed["status"] == "resumed"
    assert resumed["final_loss"] == pytest.approx(first["final_loss"], rel=1e-4)
    a, b = load_file(str(out / "weights.safetensors")), load_file(str(part / "weights.safetensors"))
    assert all(torch.allclose(a[k], b[k], atol=1e-6) for k in a)
    steps = [r["step"] for r in RunDir(part).read_metrics() if "loss" in r]
    assert steps == [1, 2, 3, 4, 5, 6]  # lines after the checkpoint were redone, not duplicated


def test_unfinished_run_needs_resume_or_force(smoke_run, multi_dataset, tmp_path):
    out, _ = smoke_run
    part = tmp_path / "part"
    shutil.copytree(out, part)
    (part / "manifest.json").unlink()
    result = _pretrain(multi_dataset.path, part)
    assert result.exit_code == 2 and "--resume" in result.output


def test_corrupt_checkpoint_is_corrupt_data_or_a_validation_error(smoke_run, multi_dataset, tmp_path):
    out, _ = smoke_run
    part = tmp_path / "part"
    shutil.copytree(out, part)
    (part / "manifest.json").unlink()
    ckpt = RunDir(part).latest_checkpoint_path()
    ckpt.write_bytes(b"not a checkpoint")
    result = _pretrain(multi_dataset.path, part, "--resume")
    assert result.exit_code == 3 and "does not match the sha256" in result.output  # its recorded hash
    ckpt.with_name(ckpt.name + ".sha256").unlink()  # a checkpoint from before hashes: read, then refused
    result = _pretrain(multi_dataset.path, part, "--resume")
    assert result.exit_code == 2 and "corrupt" in result.output


def test_nan_loss_stops_with_exit_4(multi_dataset, tmp_path):
    out = tmp_path / "nan"
    result = _pretrain(multi_dataset.path, out, "--lr-omega", "1e30", "--lr-phi", "1e30", "--warmup", "0")
    assert result.exit_code == 4, result.output
    assert "loss became nan" in result.output.lower()
    assert not (out / "manifest.json").exists()


def test_missing_dataset_ref(tmp_path):
    result = _pretrain(tmp_path / "no-such-dataset", tmp_path / "out")
    assert result.exit_code == 2


def test_config_file_and_bad_field(multi_dataset, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"model": {"mlp_width": -3}}))
    result = _pretrain(multi_dataset.path, tmp_path / "out", "--config", str(bad))
    assert result.exit_code == 2 and "model.mlp_width" in result.output


def test_wrong_kind_manifest_and_shape_mismatch(smoke_run, multi_dataset, tmp_path):
    out, _ = smoke_run
    wrong = tmp_path / "wrong"
    shutil.copytree(out, wrong)
    data = json.loads((wrong / "manifest.json").read_text())
    data["kind"] = "grasp_model"
    (wrong / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(ValidationError, match="'grasp_model' manifest, not a 'backbone'"):
        load_backbone(wrong)
    result = runner.invoke(app, ["render", "--model", str(wrong), "--data", str(multi_dataset.path), "--scene", "0"])
    assert result.exit_code == 2 and "backbone" in result.output

    shaped = tmp_path / "shaped"
    shutil.copytree(out, shaped)
    state = load_file(str(shaped / "weights.safetensors"))
    state["mlp.fc_in.weight"] = torch.zeros(3, 3)
    save_file(state, str(shaped / "weights.safetensors"))
    from graspnerf_cli.common.runs import write_hash

    write_hash(shaped / "weights.safetensors")  # weights written this way: only their shapes are wrong
    with pytest.raises(ValidationError, match="mlp.fc_in.weight"):
        load_backbone(shaped)


def test_learning_rate_warms_up_then_follows_the_schedule():
    from graspnerf_cli.presets import resolve
    from graspnerf_cli.training.pretrain_body import lr_factor

    paper = resolve("pretrain", "paper")
    assert lr_factor(paper, 0) == pytest.approx(1 / 10000)
    assert lr_factor(paper, 4999) == pytest.approx(0.5)
    assert lr_factor(paper, 10_000) == lr_factor(paper, paper.steps - 1) == 1.0  # the paper: constant after
    cos = resolve("pretrain", "smoke", steps=102, warmup_steps=1, lr_decay="cosine")
    assert lr_factor(cos, 0) == 1.0
    assert lr_factor(cos, 51) == pytest.approx(cos.lr_final_factor + (1 - cos.lr_final_factor) / 2)
    assert lr_factor(cos, 101) == pytest.approx(cos.lr_final_factor)
    steps = [lr_factor(cos, s) for s in range(1, 102)]
    assert all(a >= b for a, b in zip(steps, steps[1:], strict=False))
