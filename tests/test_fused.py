"""Fused conditioning (pixelNeRF-style): Θ(g, {o_1..o_V}) pools Φ's per-view blocks over the views."""

from __future__ import annotations

import json

import pytest
import torch
from typer.testing import CliRunner

from graspnerf_cli.cli import app
from graspnerf_cli.model.config import ModelConfig
from graspnerf_cli.model.grasp_head import GraspSuccessModel
from graspnerf_cli.model.nerf import pool_views
from graspnerf_cli.model.visionnerf import VisionNeRF

runner = CliRunner()


def _model(**kw) -> GraspSuccessModel:
    torch.manual_seed(0)
    cfg = ModelConfig(vit_name="none", image_size=(64, 80), mlp_width=32, mlp_blocks=3, conditioning="fused", **kw)
    model = GraspSuccessModel(VisionNeRF(cfg)).double()
    with torch.no_grad():  # the zero-initialised block outputs would hide the pooling
        for p in model.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return model.eval()


def _views(v: int = 3):
    torch.manual_seed(1)
    images = torch.rand(v, 3, 64, 80, dtype=torch.float64)
    K = torch.tensor([[80.0, 0, 40], [0, 80, 32], [0, 0, 1]], dtype=torch.float64).expand(v, 3, 3)
    E = torch.eye(4, dtype=torch.float64).repeat(v, 1, 1)
    E[:, 2, 3] = torch.tensor([0.5, 0.55, 0.6])[:v]
    E[:, 0, 3] = torch.tensor([0.0, 0.02, -0.03])[:v]
    x = torch.rand(9, 3, dtype=torch.float64) * 0.1
    d = torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64).expand(9, 3)
    return images, K, E, x, d


def test_pool_views_is_mean_and_population_variance():
    x = torch.randn(2, 3, 5, 4)
    pooled = pool_views(x)
    torch.testing.assert_close(pooled[..., :4], x.mean(1))
    torch.testing.assert_close(pooled[..., 4:], x.var(1, unbiased=False))


def test_fused_objective_ignores_view_order_and_takes_any_view_count():
    model = _model()
    images, K, E, x, d = _views()
    with torch.no_grad():
        feats = model.encode(images)
        s3 = model.objective(feats, K, E, x, d)
        perm = [2, 0, 1]
        torch.testing.assert_close(model.objective(feats[perm], K[perm], E[perm], x, d), s3)
        s1 = model.objective(feats[:1], K[:1], E[:1], x, d)
        # One view repeated three times: the same mean and zero variance as that view alone.
        rep = [0, 0, 0]
        torch.testing.assert_close(model.objective(feats[rep], K[rep], E[rep], x, d), s1)
        assert not torch.allclose(s1, s3)  # the other views change the score
        # A batch of two scenes gives each scene's score.
        batch = model.theta(
            feats[None].repeat(2, 1, 1, 1, 1),
            K[None].repeat(2, 1, 1, 1),
            E[None].repeat(2, 1, 1, 1),
            x[None].repeat(2, 1, 1),
            d[None].repeat(2, 1, 1),
        )
        torch.testing.assert_close(batch[1], s3)


def test_fused_objective_has_a_gradient_in_x():
    model = _model()
    images, K, E, x, d = _views()
    feats = model.encode(images).detach()
    x = x.clone().requires_grad_(True)
    model.objective(feats, K, E, x, d).sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all() and x.grad.abs().sum() > 0


def test_fused_blocks_must_leave_a_shared_block():
    with pytest.raises(ValueError, match="fused_blocks 3 must be fewer than mlp_blocks 3"):
        ModelConfig(vit_name="none", mlp_blocks=3, conditioning="fused", fused_blocks=3)


def test_fused_joint_transfer_trains_reloads_and_evaluates(multi_dataset, single_dataset, tmp_path):
    out = tmp_path / "fused"
    res = runner.invoke(
        app,
        [
            "transfer",
            "--backbone",
            "none",
            "--data",
            str(multi_dataset.path),
            "--preset",
            "smoke",
            "--set",
            "epochs=1",
            "--set",
            "joint_model.vit_name=none",
            "--set",
            "joint_model.conditioning=fused",
            "--set",
            "joint_model.local_stride=1",  # full-resolution features must reload for evaluate too
            "--set",
            "near_negatives=8",
            "--out",
            str(out),
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    m = json.loads((out / "manifest.json").read_text())
    assert m["model"]["conditioning"] == "fused" and m["config"]["view_subsets"] is True
    assert m["model"]["local_stride"] == 1
    # A fused model's held-out metric ranks one candidate set per scene (all views at once).
    assert m["heldout"]["observations"] == len(m["heldout_scenes"])
    for views in ("1", "3"):
        ev = runner.invoke(
            app,
            [
                "evaluate",
                "--model",
                str(out),
                "--data",
                str(single_dataset.path),
                "--views",
                views,
                "--preset",
                "smoke",
                "--scenes",
                "0",
                "--out",
                str(tmp_path / f"eval{views}"),
                "--json",
            ],
        )
        assert ev.exit_code == 0, ev.output
        assert json.loads(ev.stdout)["views"] == int(views)


def test_three_views_of_a_two_image_observation_names_the_missing_view():
    from graspnerf_cli.common.errors import UsageError
    from graspnerf_cli.grasping.search.checks import check_views
    from graspnerf_cli.grasping.search.config import OptimizeConfig

    with pytest.raises(UsageError, match=r"gives 2 \(missing: view 3\)"):
        check_views(OptimizeConfig(views=3), 2, "the observation")
