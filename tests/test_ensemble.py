"""`graspnerf ensemble`: one grasp model made of several transfer runs, Θ the mean of theirs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch
from grasp_fixtures import invoke, json_out, smoke_transfer_args

from graspnerf_cli.data import open_dataset
from graspnerf_cli.grasping.lineage import read_lineage
from graspnerf_cli.inference.load import encode_observations, load_grasp_model
from graspnerf_cli.model.ensemble import GraspEnsemble


@pytest.fixture(scope="module")
def seed1_model(tmp_path_factory, smoke_backbone, single_dataset) -> Path:
    out = tmp_path_factory.mktemp("ens") / "grasp-smoke-seed1"
    res = invoke(*smoke_transfer_args(smoke_backbone, single_dataset.path, out), "--override", "seed=1")
    assert res.exit_code == 0, res.output
    return out


def _scores(model, scene, x: torch.Tensor) -> torch.Tensor:
    feats = encode_observations(model, scene.rgb, scene.intrinsics, scene.extrinsics)
    K, E = torch.as_tensor(scene.intrinsics).float(), torch.as_tensor(scene.extrinsics).float()
    with torch.no_grad():
        return model.objective(feats, K, E, x, torch.tensor([[0.0, 0.0, -1.0]]).expand(len(x), 3))


def test_the_ensemble_scores_the_mean_of_its_members(smoke_grasp_model, seed1_model, single_dataset, tmp_path):
    res = invoke("ensemble", "--model", smoke_grasp_model, "--model", seed1_model, "--out", tmp_path / "x2", "--json")
    assert res.exit_code == 0, res.output
    doc = json_out(res)
    assert doc["status"] == "made" and doc["members"] == [str(smoke_grasp_model), str(seed1_model)]
    ens, manifest = load_grasp_model(tmp_path / "x2")
    assert isinstance(ens, GraspEnsemble) and len(ens.members) == 2 and manifest.kind == "grasp_ensemble"
    a, b = load_grasp_model(smoke_grasp_model)[0], load_grasp_model(seed1_model)[0]
    scene = open_dataset(single_dataset.path)[0]
    x = torch.rand(64, 3) * torch.tensor([0.4, 0.4, 0.1]) + torch.tensor([0.3, -0.2, 0.0])
    sa, sb, se = _scores(a, scene, x), _scores(b, scene, x), _scores(ens, scene, x)
    assert not torch.allclose(sa, sb)  # two seeds, two different Θ
    torch.testing.assert_close(se, (sa + sb) / 2, rtol=0, atol=1e-5)
    again = invoke("ensemble", "--model", smoke_grasp_model, "--model", seed1_model, "--out", tmp_path / "x2")
    assert again.exit_code == 0 and "skipped" in again.stderr


def test_an_ensemble_of_one_model_twice_is_that_model(smoke_grasp_model, single_dataset, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(smoke_grasp_model, copy)
    assert invoke("ensemble", "--model", smoke_grasp_model, "--model", copy, "--out", tmp_path / "x2").exit_code == 0
    scene = open_dataset(single_dataset.path)[1]
    x = torch.rand(32, 3) * 0.1 + torch.tensor([0.45, -0.05, 0.0])
    single = _scores(load_grasp_model(smoke_grasp_model)[0], scene, x)
    torch.testing.assert_close(_scores(load_grasp_model(tmp_path / "x2")[0], scene, x), single, rtol=0, atol=1e-6)


def test_evaluate_takes_an_ensemble_and_labels_it_as_its_members(
    smoke_grasp_model, seed1_model, single_dataset, tmp_path
):
    ens = tmp_path / "x2"
    assert invoke("ensemble", "--model", smoke_grasp_model, "--model", seed1_model, "--out", ens).exit_code == 0
    args = ["evaluate", "--model", ens, "--data", single_dataset.path, "--preset", "smoke", "--views", "3",
            "--scenes", "0,1", "--json"]  # fmt: skip
    res = invoke(*args, "--out", tmp_path / "eval")
    assert res.exit_code == 0, res.output
    m = json.loads((tmp_path / "eval" / "manifest.json").read_text())
    member = read_lineage(smoke_grasp_model)
    assert m["model"]["members"] == [str(smoke_grasp_model), str(seed1_model)]
    assert (m["model"]["backbone"], m["model"]["head"]) == (member.backbone, member.head)
    assert m["model"]["fingerprint"] == json.loads((ens / "manifest.json").read_text())["fingerprint"]
    assert invoke(*args, "--out", tmp_path / "eval2").exit_code == 0
    assert (tmp_path / "eval" / "results.jsonl").read_bytes() == (tmp_path / "eval2" / "results.jsonl").read_bytes()


def test_a_changed_or_missing_member_is_refused_with_exit_2(smoke_grasp_model, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(smoke_grasp_model, copy)
    assert invoke("ensemble", "--model", smoke_grasp_model, "--model", copy, "--out", tmp_path / "x2").exit_code == 0
    man = copy / "manifest.json"
    doc = json.loads(man.read_text())
    man.write_text(json.dumps({**doc, "fingerprint": "0" * 64}))
    res = invoke("heatmap", "--model", tmp_path / "x2", "--data", "x", "--scene", "0")
    assert res.exit_code == 2 and "changed since ensemble" in res.stderr
    shutil.rmtree(copy)
    res = invoke("heatmap", "--model", tmp_path / "x2", "--data", "x", "--scene", "0")
    assert res.exit_code == 2 and "is missing" in res.stderr and "Traceback" not in res.output


def test_bad_ensembles_exit_2_and_write_nothing(smoke_grasp_model, multi_dataset, tmp_path):
    out = tmp_path / "bad"
    one = invoke("ensemble", "--model", smoke_grasp_model, "--out", out)
    assert one.exit_code == 2 and "at least 2" in one.stderr
    twice = invoke("ensemble", "--model", smoke_grasp_model, "--model", smoke_grasp_model, "--out", out)
    assert twice.exit_code == 2 and "twice" in twice.stderr
    res = invoke("transfer", "--backbone", "none", "--data", multi_dataset.path, "--preset", "smoke",
                 "--override", "epochs=1", "--out", tmp_path / "nonerf")  # fmt: skip
    assert res.exit_code == 0, res.output
    mixed = invoke("ensemble", "--model", smoke_grasp_model, "--model", tmp_path / "nonerf", "--out", out)
    assert mixed.exit_code == 2 and "different Table 1 columns" in mixed.stderr
    res = invoke("transfer", "--backbone", "none", "--data", multi_dataset.path, "--preset", "smoke",
                 "--override", "epochs=1", "--override", "joint_model.vit_name=none",
                 "--override", "joint_model.local_stride=1", "--out", tmp_path / "full")  # fmt: skip
    assert res.exit_code == 0, res.output
    maps = invoke("ensemble", "--model", tmp_path / "nonerf", "--model", tmp_path / "full", "--out", out)
    assert maps.exit_code == 2 and "feature maps of different sizes" in maps.stderr
    missing = invoke("ensemble", "--model", smoke_grasp_model, "--model", tmp_path / "nope", "--out", out)
    assert missing.exit_code == 2 and "does not exist" in missing.stderr
    assert not out.exists()
    ok = tmp_path / "ok"
    copy = tmp_path / "copy"
    shutil.copytree(smoke_grasp_model, copy)
    assert invoke("ensemble", "--model", smoke_grasp_model, "--model", copy, "--out", ok).exit_code == 0
    nested = invoke("ensemble", "--model", ok, "--model", smoke_grasp_model, "--out", out)
    assert nested.exit_code == 2 and "'grasp_ensemble' run" in nested.stderr


def test_members_of_other_feature_sizes_cannot_be_averaged():
    class Fake(torch.nn.Module):
        def __init__(self, size, hw):
            super().__init__()
            self.nerf = type("N", (), {"cfg": type("C", (), {"image_size": size})()})()
            self.hw, self.fused = hw, False

        def encode(self, images):
            return torch.zeros(images.shape[0], 4, *self.hw)

    from graspnerf_cli.common.errors import ValidationError

    with pytest.raises(ValidationError, match="different image sizes"):
        GraspEnsemble([Fake((64, 80), (32, 40)), Fake((128, 160), (64, 80))])
    ens = GraspEnsemble([Fake((64, 80), (32, 40)), Fake((64, 80), (16, 20))])
    with pytest.raises(ValidationError, match="feature maps of different sizes"):
        ens.encode(torch.zeros(3, 3, 64, 80))


def test_heatmap_draws_an_ensemble(smoke_grasp_model, seed1_model, single_dataset, tmp_path):
    ens = tmp_path / "x2"
    assert invoke("ensemble", "--model", smoke_grasp_model, "--model", seed1_model, "--out", ens).exit_code == 0
    png = tmp_path / "heat.png"
    res = invoke("heatmap", "--model", ens, "--data", single_dataset.path, "--scene", "0", "--png", png,
                 "--resolution", "8", "--z-levels", "2", "--json")  # fmt: skip
    assert res.exit_code == 0, res.output
    assert png.stat().st_size > 0 and json_out(res)["png"] == str(png)
