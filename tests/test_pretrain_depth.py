"""Depth-supervised pretraining (`pretrain --depth-weight W`) and the held-out depth error."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from graspnerf_cli.cli import app
from graspnerf_cli.common.runs import RunDir
from graspnerf_cli.model import RenderConfig, render_rays
from graspnerf_cli.model.rays import box_rays, depth_cosines
from graspnerf_cli.model.render import terminated_depth
from graspnerf_cli.presets import resolve
from graspnerf_cli.training.backbone_manifest import BackboneManifest
from graspnerf_cli.training.nerf_data import load_views
from graspnerf_cli.training.pretrain_body import _draw, depth_l1

runner = CliRunner()


def _pretrain(data, out, *extra):
    r = runner.invoke(
        app,
        ["pretrain", "--data", str(data), "--preset", "smoke", "--out", str(out), "--device", "cpu", "--json", *extra],
    )
    assert r.exit_code == 0, r.output
    return json.loads(r.stdout[r.stdout.index("{") :])


@pytest.mark.parametrize("n_fine", [0, 16])
def test_expected_depth_of_an_opaque_slab_is_its_distance(n_fine):
    # Density only beyond distance 1.3 along each ray (an opaque wall): expected depth = 1.3, acc = 1.
    wall = 1.3
    cfg = RenderConfig(n_coarse=256, n_fine=n_fine, background="white")
    o = torch.zeros(1, 2, 3)
    d = torch.nn.functional.normalize(torch.tensor([[[0.0, 0.0, 1.0], [0.3, -0.2, 1.0]]]), dim=-1)

    def field(x, dirs):
        t = (x * d.repeat_interleave(x.shape[1] // 2, dim=1)).sum(-1)  # distance along the own ray
        return torch.full((*x.shape[:-1], 3), 0.5), torch.where(t > wall, 1e4, 0.0)

    near, far = torch.full((1, 2), 1.0), torch.full((1, 2), 2.0)
    out = render_rays(field, o, d, near, far, cfg, perturb=False)
    assert torch.allclose(out.acc, torch.ones(1, 2), atol=1e-4)
    assert torch.allclose(out.depth, torch.full((1, 2), wall), atol=(far - near)[0, 0].item() / 256 + 1e-4)
    assert torch.allclose(out.depth_coarse, torch.full((1, 2), wall), atol=1 / 256 + 1e-4)
    # No density at all: the light stops at far, so the terminated depth is far.
    empty = render_rays(lambda x, _: (torch.zeros(*x.shape[:-1], 3), torch.zeros(x.shape[:-1])), o, d, near, far,
                        cfg, perturb=False)  # fmt: skip
    assert torch.allclose(terminated_depth(empty.depth, empty.acc, far), far)


def test_depth_cosine_turns_ray_length_into_camera_z(multi_dataset):
    # The shard's depth is camera-frame z: a point at ray length s along pixel p has z = s * cos.
    scene = multi_dataset[0]
    K, E = scene.intrinsics[0], scene.extrinsics[0]
    low, high = multi_dataset.workspace
    o, d, near, far, hit = box_rays(K, E, low - 0.02, high + 0.02, multi_dataset.image_size)
    cos = depth_cosines(E, d)
    s = 0.7
    x = o + s * d  # world points
    z_cam = (x @ torch.from_numpy(E[:3, :3]).T + torch.from_numpy(E[:3, 3]))[:, 2]
    assert torch.allclose(z_cam, s * cos, atol=1e-9)
    # The true surface: z / cos along the ray reaches the table or an object, inside the box where hit.
    z = torch.from_numpy(scene.depth[0].reshape(-1).astype(np.float64))
    pts = o + (z / cos)[:, None] * d
    on_table = torch.from_numpy(scene.segmentation[0].reshape(-1) < 0) & hit
    assert torch.allclose(pts[on_table, 2], torch.zeros(()).double(), atol=2e-3)


def test_depth_loss_has_gradients_and_decreases_with_steps(multi_dataset):
    from graspnerf_cli.model.visionnerf import VisionNeRF
    from graspnerf_cli.training.nerf_eval import RenderStep

    torch.manual_seed(0)
    cfg = resolve("pretrain", "smoke", **{"depth_weight": 1.0, "model.image_size": [64, 80], "rays_per_step": 64})
    views = load_views([multi_dataset])
    low, high = multi_dataset.workspace
    model = VisionNeRF(cfg.model)
    step_module = RenderStep(model, cfg.render)
    opt = torch.optim.Adam(model.mlp.parameters(), lr=3e-3)
    train = np.arange(len(views))
    batch, gt, gen, target = _draw(views, train, cfg, 0, 0, low - 0.02, high + 0.02, "cpu")
    assert target is not None and target["z"].shape == gt.shape[:2]
    losses = []
    for _ in range(25):  # the same rays every step: the depth loss alone must go down
        out = step_module(**batch, perturb=False)
        loss = depth_l1(out, target)
        opt.zero_grad()
        loss.backward()
        if not losses:
            grads = [p.grad for p in model.mlp.parameters() if p.grad is not None]
            assert grads and sum(float(g.abs().sum()) for g in grads) > 0
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.7 * losses[0], losses
    # Without depth supervision _draw returns no target (and takes nothing more from the step's RNG).
    cfg0 = cfg.model_copy(update={"depth_weight": 0.0})
    batch0, gt0, _, target0 = _draw(views, train, cfg0, 0, 0, low - 0.02, high + 0.02, "cpu")
    assert target0 is None and torch.equal(gt0, gt) and torch.equal(batch0["dirs"], batch["dirs"])


def _tensor_bytes(path) -> bytes:
    """The tensor data of a .safetensors file (its JSON header's metadata order is not fixed)."""
    raw = path.read_bytes()
    return raw[8 + struct.unpack("<Q", raw[:8])[0] :]


def test_weight_zero_is_the_colour_only_run_and_the_metrics_appear(multi_dataset, tmp_path):
    plain = _pretrain(multi_dataset.path, tmp_path / "plain")
    zero = _pretrain(multi_dataset.path, tmp_path / "zero", "--depth-weight", "0")
    a, b = RunDir(tmp_path / "plain"), RunDir(tmp_path / "zero")
    assert _tensor_bytes(a.weights_path) == _tensor_bytes(b.weights_path)
    ma, mb = a.load_manifest(BackboneManifest), b.load_manifest(BackboneManifest)
    assert ma.fingerprint == mb.fingerprint and mb.config.depth_weight == 0.0
    for s in (plain, zero):  # the depth error is reported for every backbone, W = 0 included
        assert s["heldout_depth_mae_mm"] > 0 and s["heldout_object_depth_mae_mm"] > 0
    evals = [r for r in b.read_metrics() if "heldout_psnr" in r]
    assert evals and all(r["heldout_depth_mae_mm"] > 0 for r in evals)
    assert not any("depth_l1_mm" in r for r in b.read_metrics())

    w = _pretrain(multi_dataset.path, tmp_path / "w", "--depth-weight", "5")
    mw = RunDir(tmp_path / "w").load_manifest(BackboneManifest)
    assert mw.config.depth_weight == 5.0 and mw.fingerprint != ma.fingerprint
    assert _tensor_bytes(RunDir(tmp_path / "w").weights_path) != _tensor_bytes(a.weights_path)
    assert all("depth_l1_mm" in r for r in RunDir(tmp_path / "w").read_metrics() if "loss" in r)
    assert w["heldout_depth_mae_mm"] is not None


@pytest.mark.parametrize("value", ["-1", "inf", "nan"])
def test_bad_depth_weight_exits_2(multi_dataset, tmp_path, value):
    r = runner.invoke(
        app, ["pretrain", "--data", str(multi_dataset.path), "--preset", "smoke", "--out", str(tmp_path / "x"),
              f"--depth-weight={value}"],
    )  # fmt: skip
    assert r.exit_code == 2, r.output
    assert "depth_weight" in r.output and "Traceback" not in r.output
