"""`graspnerf transfer`: frozen backbone, features once, lineage, resume, the no-NeRF baseline, bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from grasp_fixtures import invoke, json_out, smoke_transfer_args

from graspnerf_cli.common.atomic import sha256_file
from graspnerf_cli.common.errors import UsageError
from graspnerf_cli.common.runs import RunDir
from graspnerf_cli.inference.load import load_backbone, load_grasp_model
from graspnerf_cli.presets import resolve
from graspnerf_cli.training.transfer import TransferRequest, execute
from graspnerf_cli.training.transfer_trainer import TransferTrainer


def test_help():
    for cmd in ("transfer", "heatmap"):
        res = invoke(cmd, "--help")
        assert res.exit_code == 0 and "--data" in res.stdout


def test_smoke_transfer_with_frozen_backbone(smoke_grasp_model, smoke_backbone, single_dataset):
    run = RunDir(smoke_grasp_model)
    m = json.loads(run.manifest_path.read_text())
    assert m["kind"] == "grasp_model" and m["backbone_mode"] == "frozen"
    bb = json.loads((smoke_backbone / "manifest.json").read_text())
    # lineage: dataset -> backbone -> grasp model, by reference and fingerprint
    assert m["backbone"]["fingerprint"] == bb["fingerprint"]
    assert Path(m["backbone"]["path"]) == smoke_backbone.resolve()
    assert m["backbone"]["datasets"] == [d["ref"] for d in bb["datasets"]]
    assert m["dataset"]["ref"] == single_dataset.ref and m["dataset"]["fingerprint"] == single_dataset.fingerprint
    assert m["config"]["candidates"] == 2048 and m["config"]["lr"] == 1e-4
    assert m["weights_contents"] == "head"
    weights = run.load_weights()
    assert weights and all(k.startswith("head.") for k in weights)
    # every scene gives three observations; one episode of four is held out
    assert m["train_observations"] == 3 * (len(single_dataset) - len(m["heldout_scenes"]))
    assert len(m["heldout_scenes"]) == 1
    held = m["heldout"]
    assert held["observations"] == 3 and 1 <= held["mean_rank"] <= 2048
    assert held["random_top1"] == pytest.approx(1 / 2048)
    metrics = run.read_metrics()
    assert [r["step"] for r in metrics] == list(range(1, m["steps"] + 1))
    assert any("heldout_top1" in r for r in metrics)
    assert run.checkpoint_paths()
    # the loader for the optimize stage gives an inference-only model
    model, manifest = load_grasp_model(smoke_grasp_model, "cpu")
    assert manifest.fingerprint == m["fingerprint"]
    assert not any(p.requires_grad for p in model.parameters())


def test_identical_rerun_is_skipped(smoke_grasp_model, smoke_backbone, single_dataset):
    res = invoke(*smoke_transfer_args(smoke_backbone, single_dataset.path, smoke_grasp_model))
    assert res.exit_code == 0, res.output
    assert json_out(res)["status"] == "skipped"


def _count_encoder_calls(model) -> list[int]:
    """Wrap the instance's encode to count images passed through Ω (an instrumented real call)."""
    seen: list[int] = []
    real = model.nerf.encode

    def counted(images):
        seen.append(int(images.shape[0]))
        return real(images)

    model.nerf.encode = counted
    return seen


def test_frozen_backbone_unchanged_and_encoder_runs_once_per_observation(smoke_backbone, multi_dataset, tmp_path):
    cfg = resolve("transfer", "smoke")
    tr = TransferTrainer(
        TransferRequest(
            data=str(multi_dataset.path), backbone=smoke_backbone, config=cfg, out=tmp_path / "run", plain=True
        )
    )
    before = {k: v.clone() for k, v in tr.model.nerf.state_dict().items()}
    head_before = {k: v.clone() for k, v in tr.model.head.state_dict().items()}
    seen = _count_encoder_calls(tr.model)
    result = execute(tr)
    assert result.status == "trained" and result.manifest.steps == 2 * tr.steps_per_epoch
    # Ω ran exactly once per observation (train + held-out), not once per step
    assert sum(seen) == tr.train.observations + tr.held.observations
    assert tr.total_steps * cfg.obs_per_step > sum(seen) - tr.held.observations  # it would have been more
    after = tr.model.nerf.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)
    assert any(not torch.equal(head_before[k], v) for k, v in tr.model.head.state_dict().items())
    nerf, _ = load_backbone(smoke_backbone)
    assert all(torch.equal(v, after[k]) for k, v in nerf.state_dict().items())


def test_backbone_none_trains_all_jointly(multi_dataset, tmp_path):
    cfg = resolve("transfer", "smoke", overrides=["epochs=1"])
    tr = TransferTrainer(
        TransferRequest(data=str(multi_dataset.path), backbone=None, config=cfg, out=tmp_path / "none", plain=True)
    )
    # Ψ, Φ and every ViT block Ω uses train (blocks after the last one Ω reads are frozen by design)
    assert all(p.requires_grad for p in tr.model.head.parameters())
    assert all(p.requires_grad for p in tr.model.nerf.mlp.parameters())
    assert all(p.requires_grad for p in tr.model.nerf.encoder.local_branch.parameters())
    assert len(tr.trainable) > len(list(tr.model.head.parameters())) + len(list(tr.model.nerf.mlp.parameters()))
    omega = {k: v.clone() for k, v in tr.model.nerf.encoder.state_dict().items()}
    execute(tr)
    changed = [k for k, v in tr.model.nerf.encoder.state_dict().items() if not torch.equal(omega[k], v)]
    assert changed  # Ω trained too
    m = json.loads((tmp_path / "none" / "manifest.json").read_text())
    assert m["backbone_mode"] == "joint" and m["backbone"] is None and m["weights_contents"] == "full"
    assert m["vit_init"]["source"] == "random"
    keys = RunDir(tmp_path / "none").load_weights().keys()
    assert any(k.startswith("nerf.encoder.") for k in keys) and any(k.startswith("head.") for k in keys)
    model, _ = load_grasp_model(tmp_path / "none")
    torch.testing.assert_close(model.nerf.encoder.state_dict(), tr.model.nerf.encoder.state_dict())


def test_backbone_none_without_vit_is_a_local_cnn_and_reloads(multi_dataset, smoke_backbone, tmp_path):
    cfg = resolve(
        "transfer",
        "smoke",
        overrides=["epochs=1", "joint_model.vit_name=none", "joint_model.local_layers=3", "near_negatives=16"],
    )
    tr = TransferTrainer(
        TransferRequest(data=str(multi_dataset.path), backbone=None, config=cfg, out=tmp_path / "cnn", plain=True)
    )
    enc = tr.model.nerf.encoder
    assert enc.global_branch is None and enc.vit is None and len(enc.local_branch.layers) == 3
    assert tr.model.nerf.cfg.feature_dim == tr.model.nerf.cfg.local_dim
    execute(tr)
    m = json.loads((tmp_path / "cnn" / "manifest.json").read_text())
    assert m["vit_init"]["source"] == "none" and m["model"]["vit_name"] == "none"
    model, _ = load_grasp_model(tmp_path / "cnn")
    torch.testing.assert_close(model.state_dict(), tr.model.state_dict())
    # A backbone run whose model is not the one joint_model describes (a ViT) is refused.
    with pytest.raises(UsageError, match="joint_model.vit_name='none' does not match"):
        TransferTrainer(TransferRequest(data=str(multi_dataset.path), backbone=smoke_backbone, config=cfg))


def test_backbone_none_via_cli(single_dataset, tmp_path):
    res = invoke(
        "transfer",
        "--backbone",
        "none",
        "--data",
        single_dataset.path,
        "--preset",
        "smoke",
        "--set",
        "epochs=1",
        "--out",
        tmp_path / "n",
        "--json",
    )
    assert res.exit_code == 0, res.output
    assert json_out(res)["backbone_mode"] == "joint"


def test_resume_continues_to_the_same_weights(smoke_backbone, single_dataset, smoke_grasp_model, tmp_path):
    # An interrupted copy of the finished smoke run: manifest, weights and last checkpoint gone.
    run = tmp_path / "interrupted"
    shutil.copytree(smoke_grasp_model, run)
    (run / "manifest.json").unlink()
    (run / "weights.safetensors").unlink()
    ckpts = RunDir(run).checkpoint_paths()
    assert len(ckpts) == 2
    ckpts[-1].unlink()
    resumed_from = int(ckpts[0].stem.split("-")[1])
    args = ["transfer", "--backbone", smoke_backbone, "--data", single_dataset.path, "--preset", "smoke", "--out", run]
    res = invoke(*args)
    assert res.exit_code == 2 and "unfinished run" in res.stderr and "--resume" in res.stderr
    res = invoke(*args, "--resume", "--json")
    assert res.exit_code == 0, res.output
    assert json_out(res)["status"] == "resumed"  # as pretrain and train-baseline say (common/stage.py)
    assert f"resuming from step {resumed_from}" in res.stderr
    done = RunDir(run)
    steps = [r["step"] for r in done.read_metrics()]
    assert steps == sorted(set(steps)) and steps[-1] == json_out(res)["steps"]
    ref = RunDir(smoke_grasp_model).load_weights()
    for k, v in done.load_weights().items():
        torch.testing.assert_close(v, ref[k], rtol=1e-5, atol=1e-6)


# -- bad input ------------------------------------------------------------------------------------


def test_backbone_config_that_does_not_fit_its_weights(smoke_backbone, single_dataset, tmp_path):
    bad = tmp_path / "bad-backbone"
    shutil.copytree(smoke_backbone, bad)
    m = json.loads((bad / "manifest.json").read_text())
    m["config"]["model"]["mlp_width"] = m["config"]["model"]["mlp_width"] * 2
    (bad / "manifest.json").write_text(json.dumps(m))
    res = invoke(
        "transfer", "--backbone", bad, "--data", single_dataset.path, "--preset", "smoke", "--out", tmp_path / "o"
    )
    assert res.exit_code == 2
    assert "does not fit" in res.stderr and "Traceback" not in res.output
    assert len(res.stderr.strip().splitlines()) <= 3  # one message (rich may wrap it)


def test_wrong_kind_of_run(smoke_grasp_model, smoke_backbone, single_dataset, tmp_path):
    res = invoke(
        "transfer",
        "--backbone",
        smoke_grasp_model,
        "--data",
        single_dataset.path,
        "--preset",
        "smoke",
        "--out",
        tmp_path / "o",
    )
    assert res.exit_code == 2 and "'grasp_model' manifest, not a 'backbone'" in res.stderr
    res = invoke(
        "heatmap", "--model", smoke_backbone, "--data", single_dataset.path, "--scene", "0", "--png", tmp_path / "x.png"
    )
    assert res.exit_code == 2 and "'backbone' manifest, not a 'grasp_model'" in res.stderr
    res = invoke("transfer", "--backbone", tmp_path / "nothing", "--data", single_dataset.path, "--out", tmp_path / "o")
    assert res.exit_code == 2 and "not a run folder" in res.stderr


def test_dataset_without_demonstrated_grasps(smoke_backbone, single_dataset, tmp_path):
    ds = tmp_path / "nograsp" / "v1"
    shutil.copytree(single_dataset.path, ds)
    for shard in ds.glob("shard-*.h5"):
        with h5py.File(shard, "r+") as f:
            f["grasp_object"][...] = -1
    # A consistent dataset without grasps (a hand edit is caught as corruption first): re-hash the shards.
    m = json.loads((ds / "manifest.json").read_text())
    for entry in m["shards"]:
        entry["bytes"] = (ds / entry["file"]).stat().st_size
        entry["sha256"] = sha256_file(ds / entry["file"])
    m["totals"]["bytes"] = sum(e["bytes"] for e in m["shards"])
    (ds / "manifest.json").write_text(json.dumps(m))
    res = invoke("transfer", "--backbone", smoke_backbone, "--data", ds, "--preset", "smoke", "--out", tmp_path / "o")
    assert res.exit_code == 2 and "no demonstrated grasp" in res.stderr


def test_empty_dataset(smoke_backbone, single_dataset, tmp_path):
    ds = tmp_path / "empty" / "v1"
    shutil.copytree(single_dataset.path, ds)
    for shard in ds.glob("shard-*.h5"):
        shard.unlink()
    m = json.loads((ds / "manifest.json").read_text())
    m["shards"], m["totals"]["scenes"], m["totals"]["bytes"] = [], 0, 0
    (ds / "manifest.json").write_text(json.dumps(m))
    res = invoke("transfer", "--backbone", smoke_backbone, "--data", ds, "--preset", "smoke", "--out", tmp_path / "o")
    assert res.exit_code == 2 and "Traceback" not in res.output and res.stderr.startswith("error:")


def test_bad_override_and_vit_weights_with_backbone(smoke_backbone, single_dataset, tmp_path):
    res = invoke("transfer", "--backbone", smoke_backbone, "--data", single_dataset.path, "--set", "candidates=1")
    assert res.exit_code == 2 and "candidates" in res.stderr
    res = invoke("transfer", "--backbone", smoke_backbone, "--data", single_dataset.path, "--set", "nope")
    assert res.exit_code == 2 and "key=value" in res.stderr
    res = invoke(
        "transfer",
        "--backbone",
        smoke_backbone,
        "--data",
        single_dataset.path,
        "--preset",
        "smoke",
        "--vit-weights",
        tmp_path / "w.safetensors",
        "--out",
        tmp_path / "o",
    )
    assert res.exit_code == 2 and "--backbone none" in res.stderr


def test_heldout_split_keeps_whole_episodes():
    from graspnerf_cli.training.transfer_data import heldout_split

    episodes = [0] * 5 + [1] * 5 + [2] * 5 + [3] * 5
    train, held = heldout_split(episodes, 0.25, 50)
    assert held == list(range(15, 20)) and train == list(range(15))
    train, held = heldout_split([7], 0.5, 50)  # never hold out everything
    assert train == [0] and held == []
    assert heldout_split(episodes, 0.0, 50) == (list(range(20)), [])
    assert np.array_equal(heldout_split(episodes, 0.5, 3)[1], [10, 11, 12])


def test_mined_negatives_on_a_frozen_backbone_leave_it_unchanged(smoke_backbone, multi_dataset, tmp_path):
    cfg = resolve("transfer", "smoke", overrides=["mined_negatives=64", "mined_steps=2"])
    req = TransferRequest(
        data=str(multi_dataset.path), backbone=smoke_backbone, config=cfg, out=tmp_path / "m", plain=True
    )
    tr = TransferTrainer(req)
    before = {k: v.clone() for k, v in tr.model.nerf.state_dict().items()}
    result = execute(tr)
    assert result.status == "trained" and np.isfinite(result.manifest.final_loss)
    assert result.manifest.config.mined_negatives == 64
    assert all(torch.equal(before[k], v) for k, v in tr.model.nerf.state_dict().items())
