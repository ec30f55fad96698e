"""Ψ and Θ: the four-point stencil, the gradient in x, the frozen backbone; the candidate sampler."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from graspnerf_cli.common.faces import point_in_quads
from graspnerf_cli.model import ModelConfig, VisionNeRF
from graspnerf_cli.model.grasp_head import (
    GraspHeadConfig,
    GraspSuccessModel,
    head_input,
    stencil_points,
)
from graspnerf_cli.training.candidates import (
    demonstrated_faces,
    face_triangles,
    sample_candidates,
    sample_on_faces,
    sample_uniform_box,
    triangle_areas,
)

TINY = ModelConfig(
    image_size=(32, 48),
    vit_blocks=(0, 1, 2, 3),
    reassemble_dim=8,
    global_dim=8,
    local_dim=4,
    local_layers=1,
    mlp_width=16,
    mlp_blocks=2,
)


def _camera(dtype=torch.float64):
    """A camera 0.6 m above the table looking straight down at (0.5, 0, 0)."""
    K = torch.tensor([[[40.0, 0, 23.5], [0, 40.0, 15.5], [0, 0, 1]]], dtype=dtype)
    # world-to-camera: camera x = world -y, camera y = world -x, camera z = world -z (looks down)
    R = torch.tensor([[0.0, -1, 0], [-1, 0, 0], [0, 0, -1]], dtype=dtype)
    c = torch.tensor([0.5, 0.0, 0.6], dtype=dtype)
    E = torch.eye(4, dtype=dtype)
    E[:3, :3] = R
    E[:3, 3] = -R @ c
    return K, E[None]


def _randomised_model(seed: int = 0) -> GraspSuccessModel:
    torch.manual_seed(seed)
    model = GraspSuccessModel(VisionNeRF(TINY), GraspHeadConfig(width=12))
    with torch.no_grad():  # residual branches start at zero; give them weights so every path matters
        for p in model.parameters():
            if p.abs().sum() == 0:
                p.normal_(0, 0.2)
    return model


def test_stencil_four_points_2_5mm_apart_centred_on_x_along_d():
    x = torch.tensor([[[0.5, 0.1, 0.05], [0.4, -0.1, 0.02]]], dtype=torch.float64)
    d = torch.tensor([[[0.0, 0.0, -1.0], [0.0, 3.0, -4.0]]], dtype=torch.float64)  # second not unit length
    pts = stencil_points(x, d, 4, 0.0025)
    assert pts.shape == (1, 2, 4, 3)
    torch.testing.assert_close(pts.mean(2), x)
    steps = pts[0, :, 1:] - pts[0, :, :-1]  # (2, 3, 3)
    torch.testing.assert_close(steps.norm(dim=-1), torch.full((2, 3), 0.0025, dtype=torch.float64))
    unit = d[0] / d[0].norm(dim=-1, keepdim=True)
    torch.testing.assert_close(steps, unit[:, None, :].expand(2, 3, 3) * 0.0025)
    assert torch.allclose(pts[0, 0, :, 2], torch.tensor([0.05375, 0.05125, 0.04875, 0.04625], dtype=torch.float64))


def test_theta_sums_psi_over_the_stencil_and_objective_sums_views():
    model = _randomised_model().double().eval()
    K, E = _camera()
    img = torch.rand(1, 3, *TINY.image_size, dtype=torch.float64)
    feats = model.encode(img)
    x = torch.tensor([[[0.5, 0.02, 0.04], [0.45, -0.05, 0.01], [0.6, 0.1, 0.08]]], dtype=torch.float64)
    d = torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64).expand_as(x)
    theta = model.theta(feats, K, E, x, d)
    assert theta.shape == (1, 3)
    pts = stencil_points(x, d, 4, 0.0025)
    psi = model.psi(feats, K, E, pts.reshape(1, 12, 3), d.repeat_interleave(4, dim=1)).reshape(1, 3, 4)
    torch.testing.assert_close(theta, psi.sum(-1))
    # The 3-views objective is the sum of Θ over views.
    feats3 = model.encode(torch.rand(3, 3, *TINY.image_size, dtype=torch.float64))
    K3, E3 = K.expand(3, 3, 3), E.expand(3, 4, 4)
    obj = model.objective(feats3, K3, E3, x[0], d[0])
    per_view = model.theta(feats3, K3, E3, x.expand(3, 3, 3), d.expand(3, 3, 3))
    torch.testing.assert_close(obj, per_view.sum(0))


def test_head_input_is_phi_output_and_every_block():
    model = _randomised_model()
    K, E = _camera(torch.float32)
    feats = model.encode(torch.rand(1, 3, *TINY.image_size))
    x = torch.rand(1, 5, 3) * 0.1 + torch.tensor([0.45, -0.05, 0.0])
    out = model.nerf.query(feats, K, E, x, torch.tensor([0.0, 0, -1]).expand_as(x))
    h = head_input(out)
    assert h.shape == (1, 5, 4 + TINY.mlp_blocks * TINY.mlp_width) == (1, 5, model.head.in_dim)
    torch.testing.assert_close(h[..., :3], out.rgb)
    torch.testing.assert_close(h[..., -TINY.mlp_width :], out.blocks[-1])


def test_theta_gradient_in_x_matches_finite_differences_float64():
    model = _randomised_model(seed=3).double().eval()
    K, E = _camera()
    feats = model.encode(
        torch.rand(1, 3, *TINY.image_size, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    )
    gen = torch.Generator().manual_seed(2)
    x = torch.rand(1, 6, 3, dtype=torch.float64, generator=gen) * torch.tensor([0.2, 0.2, 0.1]) + torch.tensor(
        [0.4, -0.1, 0.0]
    )
    x.requires_grad_(True)
    d = torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64).expand(1, 6, 3)
    (grad,) = torch.autograd.grad(model.theta(feats, K, E, x, d).sum(), x)
    h = 1e-6
    fd = torch.zeros_like(grad)
    with torch.no_grad():
        for i in range(6):
            for j in range(3):
                xp, xm = x.detach().clone(), x.detach().clone()
                xp[0, i, j] += h
                xm[0, i, j] -= h
                fd[0, i, j] = (model.theta(feats, K, E, xp, d)[0, i] - model.theta(feats, K, E, xm, d)[0, i]) / (2 * h)
    assert grad.abs().max() > 1e-3  # a gradient that is there
    # All in float64 (Φ's heads too): central differences at h=1e-6 agree to ~1e-8 of the gradient.
    torch.testing.assert_close(grad, fd, rtol=1e-6, atol=1e-6 * float(grad.abs().max()))


def test_theta_differentiable_in_d_too():
    model = _randomised_model().double().eval()
    K, E = _camera()
    feats = model.encode(torch.rand(1, 3, *TINY.image_size, dtype=torch.float64))
    x = torch.tensor([[[0.5, 0.0, 0.03]]], dtype=torch.float64)
    d = torch.tensor([[[0.1, 0.0, -1.0]]], dtype=torch.float64, requires_grad=True)
    (g,) = torch.autograd.grad(model.theta(feats, K, E, x, d).sum(), d)
    assert torch.isfinite(g).all() and g.abs().sum() > 0


def test_freeze_backbone_stops_gradients_and_keeps_eval_mode():
    model = _randomised_model().freeze_backbone()
    model.train()
    assert not model.nerf.training and model.head.training
    assert all(not p.requires_grad for p in model.nerf.parameters())
    assert all(p.requires_grad for p in model.head.parameters())
    K, E = _camera(torch.float32)
    feats = model.encode(torch.rand(1, 3, *TINY.image_size))
    x = torch.rand(1, 8, 3) * 0.1 + torch.tensor([0.45, -0.05, 0.0])
    loss = model.theta(feats, K, E, x, torch.tensor([0.0, 0, -1]).expand_as(x)).sum()
    loss.backward()
    assert all(p.grad is None for p in model.nerf.parameters())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.head.parameters())


# -- candidates -----------------------------------------------------------------------------------


def test_positives_lie_on_the_demonstrated_top_face(multi_dataset):
    rng = np.random.default_rng(0)
    for i in range(len(multi_dataset)):
        scene = multi_dataset[i]
        faces = demonstrated_faces(scene.top_faces, scene.top_face_count, scene.grasp_object)
        pts = sample_on_faces(faces, 400, rng)
        assert point_in_quads(pts, faces).all()
        assert np.allclose(pts[:, 2], scene.obj_height[scene.grasp_object], atol=1e-5)
        # ... and not on the top face of any other object present (those are disjoint in x-y)
        others = [
            scene.top_faces[j, : scene.top_face_count[j]]
            for j in range(scene.obj_count)
            if j != scene.grasp_object and scene.obj_shape[j] >= 0
        ]
        for f in others:
            assert not point_in_quads(pts, f, check_height=False).any()
        # the demonstrated grasp itself is on that face: the sampler and the data agree
        assert point_in_quads(scene.grasp_x[None].astype(np.float64), faces, tol=1e-4)[0]


def test_positives_are_uniform_over_the_face_area():
    # A cross of three disjoint rectangles of areas 1 : 2 : 1 (like the red cross, 2D units in cm).
    quads = np.array(
        [
            [[-3, -1, 0.05], [-1, -1, 0.05], [-1, 1, 0.05], [-3, 1, 0.05]],
            [[-1, -3, 0.05], [1, -3, 0.05], [1, 3, 0.05], [-1, 3, 0.05]],
            [[1, -1, 0.05], [3, -1, 0.05], [3, 1, 0.05], [1, 1, 0.05]],
        ],
        dtype=np.float64,
    )
    assert triangle_areas(face_triangles(quads)).sum() == pytest.approx(20.0)  # 2x2 + 2x6 + 2x2
    pts = sample_on_faces(quads, 20000, np.random.default_rng(1))
    counts = np.array([point_in_quads(pts, q[None]).sum() for q in quads]) / len(pts)
    np.testing.assert_allclose(counts, [0.2, 0.6, 0.2], atol=0.015)
    # within the long bar, uniform along y: the mean of |y| is half its half-length
    bar = pts[point_in_quads(pts, quads[1:2])]
    assert np.abs(bar[:, 1]).mean() == pytest.approx(1.5, abs=0.05)


def test_negatives_inside_the_workspace_and_positive_first(multi_dataset):
    low, high = multi_dataset.workspace
    scene = multi_dataset[0]
    faces = demonstrated_faces(scene.top_faces, scene.top_face_count, scene.grasp_object)
    cands = sample_candidates(faces, low, high, 2048, np.random.default_rng(5))
    assert cands.shape == (2048, 3)
    assert point_in_quads(cands[:1], faces).all()
    neg = cands[1:]
    assert (neg >= low).all() and (neg <= high).all()
    # they spread over the whole box, not a corner of it
    assert np.all(neg.min(0) < low + 0.05 * (high - low)) and np.all(neg.max(0) > high - 0.05 * (high - low))
    box = sample_uniform_box(low, high, 50000, np.random.default_rng(6))
    np.testing.assert_allclose(box.mean(0), (low + high) / 2, atol=0.01 * (high - low).max())


def test_scene_without_demonstrated_grasp_is_an_error():
    from graspnerf_cli.common.errors import ValidationError

    faces = np.zeros((5, 4, 4, 3), dtype=np.float32)
    with pytest.raises(ValidationError, match="no demonstrated grasp"):
        demonstrated_faces(faces, np.zeros(5, dtype=np.int32), -1)


def test_near_negatives_lie_on_the_approach_line_at_the_asked_distance():
    low, high = np.array([0.3, -0.2, 0.0]), np.array([0.7, 0.2, 0.12])
    face = np.array([[[0.40, 0.00, 0.11], [0.42, 0.00, 0.11], [0.42, 0.02, 0.11], [0.40, 0.02, 0.11]]])
    plain = sample_candidates(face, low, high, 512, np.random.default_rng(3))
    near = sample_candidates(
        face, low, high, 512, np.random.default_rng(3), near_negatives=100, near_distance=(0.005, 0.03)
    )
    # the uniform part and the positive are the same draws as without near negatives
    np.testing.assert_array_equal(plain[:-100], near[:-100])
    pos, hard = near[0], near[-100:]
    np.testing.assert_allclose(hard[:, :2], np.broadcast_to(pos[:2], (100, 2)))
    dz = np.abs(hard[:, 2] - pos[2])
    # 1 cm below the box top: a point more than 1 cm above would leave the box, so it goes below instead
    assert (dz >= 0.005 - 1e-12).all() and (dz <= 0.03 + 1e-12).all()
    above = hard[:, 2] > pos[2]
    assert (hard[:, 2] <= high[2]).all() and (dz[above] <= 0.01 + 1e-12).all() and above.sum() < 25


def test_near_negatives_around_other_faces_are_above_or_below_them():

    low, high = np.array([0.3, -0.2, 0.0]), np.array([0.7, 0.2, 0.12])
    face = np.array([[[0.40, 0.00, 0.05], [0.42, 0.00, 0.05], [0.42, 0.02, 0.05], [0.40, 0.02, 0.05]]])
    other = np.array([[[0.55, 0.10, 0.03], [0.60, 0.10, 0.03], [0.60, 0.14, 0.03], [0.55, 0.14, 0.03]]])
    base = sample_candidates(face, low, high, 512, np.random.default_rng(5), near_negatives=100)
    mixed = sample_candidates(
        face, low, high, 512, np.random.default_rng(5), near_negatives=100, other_faces=other, near_other=0.4
    )
    np.testing.assert_array_equal(base[:-100], mixed[:-100])  # positive and uniform part unchanged
    own, around = mixed[-100:-40], mixed[-40:]
    np.testing.assert_allclose(own[:, :2], np.broadcast_to(mixed[0, :2], (60, 2)))
    assert point_in_quads(around, other, check_height=False).all()  # over the other face, seen from above
    dz = np.abs(around[:, 2] - 0.03)
    assert (dz >= 0.002 - 1e-12).all() and (dz <= 0.02 + 1e-12).all()
    assert (around[:, 2] > 0.03).any() and (around[:, 2] < 0.03).any()
    # no other objects: every near negative goes on the positive's line
    alone = sample_candidates(
        face, low, high, 512, np.random.default_rng(5), near_negatives=100, other_faces=other[:0], near_other=0.4
    )
    np.testing.assert_array_equal(alone, base)


def test_near_negatives_config_is_validated():
    from graspnerf_cli.common.errors import UsageError
    from graspnerf_cli.presets import resolve

    assert resolve("transfer", "cpu", overrides=["near_negatives=64"]).near_negatives == 64
    with pytest.raises(UsageError, match="near_negatives"):
        resolve("transfer", "cpu", overrides=["near_negatives=2048"])
    with pytest.raises(UsageError, match="near_distance"):
        resolve("transfer", "cpu", overrides=["near_distance=[0.02, 0.01]"])


def _u_faces(z: float = 0.06) -> np.ndarray:
    """A U seen from above: two arms and a base, its notch 2 cm wide between the arms."""

    def quad(x0, x1, y0, y1):
        return [[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]]

    return np.array([quad(0.44, 0.50, 0.05, 0.07), quad(0.44, 0.50, 0.09, 0.11), quad(0.48, 0.50, 0.07, 0.09)])


def test_beside_negatives_lie_beside_the_faces_below_them_and_outside_every_face():
    from graspnerf_cli.training.candidates import beside_faces

    low, high = np.array([0.3, -0.2, 0.0]), np.array([0.7, 0.2, 0.12])
    u = _u_faces()
    other = np.array([[[0.55, -0.10, 0.03], [0.60, -0.10, 0.03], [0.60, -0.05, 0.03], [0.55, -0.05, 0.03]]])
    base = sample_candidates(u[:1], low, high, 512, np.random.default_rng(7), near_negatives=100,
                             other_faces=np.concatenate([u[1:], other]), near_other=0.5)  # fmt: skip
    beside = sample_candidates(u[:1], low, high, 512, np.random.default_rng(7), near_negatives=100,
                               other_faces=np.concatenate([u[1:], other]), near_other=0.5,
                               beside_negatives=200, beside_distance=(0.003, 0.03))  # fmt: skip
    # the positive, the uniform part before them and the near negatives are the same draws
    np.testing.assert_array_equal(base[:-300], beside[:-300])
    np.testing.assert_array_equal(base[-100:], beside[-100:])
    pts = beside[-300:-100]
    every = np.concatenate([u, other])
    inside = point_in_quads(pts, every, check_height=False)
    assert inside.mean() < 0.05  # outside every face seen from above (a few stay: inside an object)
    assert (pts[:, 2] >= low[2]).all() and (pts[:, 2] <= 0.06 + 1e-12).all()  # at most the face height
    # each is within the distance of some face (these quads are axis-aligned boxes seen from above)
    centres = every.mean(1)[:, :2]
    half = (every.max(1) - every.min(1))[:, :2] / 2
    gap = np.linalg.norm(np.maximum(np.abs(pts[:, None, :2] - centres[None]) - half[None], 0), axis=-1).min(-1)
    assert (gap <= 0.03 + 1e-9).all() and (gap[~inside] >= 0.003 - 1e-9).mean() > 0.5
    notch = (pts[:, 0] > 0.44) & (pts[:, 0] < 0.48) & (pts[:, 1] > 0.07) & (pts[:, 1] < 0.09)
    assert notch.any()  # some land inside the U's notch, where a trained Θ's maximum once fell
    again = beside_faces(every, 50, (0.003, 0.03), low, high, np.random.default_rng(1))
    np.testing.assert_array_equal(again, beside_faces(every, 50, (0.003, 0.03), low, high, np.random.default_rng(1)))


def test_beside_negatives_above_the_faces_reach_the_air_over_a_hole_and_stay_outside_every_face():
    from graspnerf_cli.training.candidates import beside_faces

    low, high = np.array([0.3, -0.2, 0.0]), np.array([0.7, 0.2, 0.12])
    u = _u_faces()  # face height 0.06
    flat = beside_faces(u, 400, (0.003, 0.03), low, high, np.random.default_rng(3))
    up = beside_faces(u, 400, (0.003, 0.03), low, high, np.random.default_rng(3), above=0.04)
    np.testing.assert_array_equal(flat[:, :2], up[:, :2])  # the same draws: only the height range grows
    assert flat[:, 2].max() <= 0.06 + 1e-12 and (up[:, 2] <= 0.10 + 1e-12).all()
    # the heights are uniform on [floor, face + above]: 40 % of them above the face, none through the box top
    assert 0.3 < (up[:, 2] > 0.06).mean() < 0.5
    np.testing.assert_allclose(up[:, 2] / flat[:, 2], 0.10 / 0.06)
    assert point_in_quads(up, u, check_height=False).mean() < 0.05
    capped = beside_faces(u, 400, (0.003, 0.03), low, high, np.random.default_rng(3), above=0.1)
    assert capped[:, 2].max() <= high[2]


def test_beside_negatives_are_validated_and_left_out_of_the_fingerprint_at_zero():
    from graspnerf_cli.common.errors import UsageError
    from graspnerf_cli.presets import resolve

    cfg = resolve("transfer", "cpu")
    assert "beside_negatives" not in cfg.fingerprint_dump() and "beside_distance" not in cfg.fingerprint_dump()
    on = resolve("transfer", "cpu", overrides=["beside_negatives=128"])
    assert on.fingerprint_dump()["beside_negatives"] == 128
    assert "beside_above" not in on.fingerprint_dump()
    assert resolve("transfer", "cpu", overrides=["beside_above=0.04"]).fingerprint_dump()["beside_above"] == 0.04
    assert {k: v for k, v in on.fingerprint_dump().items() if k != "beside_negatives"} == cfg.fingerprint_dump()
    with pytest.raises(UsageError, match="beside_negatives"):
        resolve("transfer", "cpu", overrides=["near_negatives=1000", "beside_negatives=1048"])
    with pytest.raises(UsageError, match="beside_distance"):
        resolve("transfer", "cpu", overrides=["beside_distance=[0.03, 0.01]"])


def test_cosine_lr_schedule_falls_from_lr_to_zero_and_is_left_out_of_the_fingerprint_when_constant(
    multi_dataset, tmp_path
):
    from graspnerf_cli.presets import resolve
    from graspnerf_cli.training.transfer import TransferRequest
    from graspnerf_cli.training.transfer_trainer import TransferTrainer

    assert "lr_schedule" not in resolve("transfer", "smoke").fingerprint_dump()
    cfg = resolve("transfer", "smoke", overrides=["epochs=1", "lr_schedule=cosine", "lr=0.002"])
    assert cfg.fingerprint_dump()["lr_schedule"] == "cosine"
    tr = TransferTrainer(
        TransferRequest(data=str(multi_dataset.path), backbone=None, config=cfg, out=tmp_path / "c", plain=True)
    )
    n = tr.total_steps
    import math

    assert tr.lr_at(0) == pytest.approx(0.002) and tr.lr_at(n) == pytest.approx(0.0, abs=1e-12)
    assert all(tr.lr_at(k) == pytest.approx(0.001 * (1 + math.cos(math.pi * k / n))) for k in range(n + 1))
    assert all(tr.lr_at(k + 1) <= tr.lr_at(k) for k in range(n))
    tr.train_step(0, 0, np.arange(tr.units))
    assert tr.optim.param_groups[0]["lr"] == pytest.approx(tr.lr_at(0))


def test_on_top_faces_is_above_or_below_a_face_within_the_margin():
    from graspnerf_cli.training.candidates import on_top_faces

    u = _u_faces()
    pts = np.array(
        [
            [0.47, 0.06, 0.06],  # on an arm
            [0.47, 0.06, 0.0615],  # 1.5 mm above it
            [0.47, 0.06, 0.0575],  # 2.5 mm below it
            [0.46, 0.08, 0.03],  # in the notch, 3 cm down
            [0.46, 0.08, 0.06],  # in the notch at the top's height: not on a face
            [0.49, 0.08, 0.0605],  # on the base
        ]
    )
    np.testing.assert_array_equal(on_top_faces(pts, u, 0.002), [True, True, False, False, False, True])
    np.testing.assert_array_equal(on_top_faces(pts, u, 0.003), [True, True, True, False, False, True])
    assert not on_top_faces(pts, np.zeros((0, 4, 3)), 0.002).any()


def test_mined_negatives_climb_theta_stay_in_the_workspace_and_grasps_among_them_are_masked(multi_dataset, tmp_path):
    from graspnerf_cli.common.errors import UsageError
    from graspnerf_cli.presets import resolve
    from graspnerf_cli.training.candidates import on_top_faces
    from graspnerf_cli.training.transfer import TransferRequest
    from graspnerf_cli.training.transfer_trainer import TransferTrainer

    plain = resolve("transfer", "smoke", overrides=["epochs=1", "candidates=64"])
    assert not {"mined_negatives", "mined_steps", "mined_lr", "mined_margin"} & set(plain.fingerprint_dump())
    cfg = resolve("transfer", "smoke", overrides=["epochs=1", "candidates=64", "mined_negatives=16", "mined_steps=3"])
    assert cfg.fingerprint_dump()["mined_negatives"] == 16
    with pytest.raises(UsageError, match="mined_negatives"):
        resolve("transfer", "smoke", overrides=["candidates=64", "near_negatives=40", "mined_negatives=24"])

    def trainer(c, name):
        req = TransferRequest(data=str(multi_dataset.path), backbone=None, config=c, out=tmp_path / name, plain=True)
        return TransferTrainer(req)

    tr = trainer(cfg, "m")
    obs = np.arange(tr.batch_units)
    feats, K, E, x, d = tr.batch(tr.train, None, obs, lambda k: np.random.default_rng([0, k]))
    starts = x[:, 1:17]
    scenes = obs if tr.fused else tr.train.split(obs)[0]
    pts, grasp = tr.mine(feats, K, E, starts, scenes)
    assert pts.shape == starts.shape and grasp.shape == starts.shape[:2] and grasp.dtype == torch.bool
    low, high = (torch.as_tensor(a, dtype=pts.dtype) for a in (tr.low, tr.high))
    assert bool(((pts >= low) & (pts <= high)).all()) and not torch.equal(pts, starts)
    with torch.no_grad():
        before = tr.model.theta(feats, K, E, starts, d[:, 1:17])
        after = tr.model.theta(feats, K, E, pts, d[:, 1:17])
    assert float(after.mean()) > float(before.mean())  # Θ's ascent, with Adam's steps
    for k, s in enumerate(scenes):
        faces = np.concatenate([tr.train.faces[s], tr.train.others[s]])
        expect = on_top_faces(pts[k].double().numpy(), faces, cfg.mined_margin)
        np.testing.assert_array_equal(grasp[k].numpy(), expect)
    # the same step twice from the same weights: the same loss; no mining: the paper's loss path
    loss = [trainer(cfg, f"r{i}").train_step(0, 0, np.arange(tr.units)) for i in range(2)]
    assert loss[0] == loss[1] and np.isfinite(loss[0])
    assert trainer(plain, "p").train_step(0, 0, np.arange(tr.units)) != loss[0]
    # every mined point a grasp: all masked, and the loss is exactly the loss without mining
    masked = trainer(cfg, "all")
    masked.mine = lambda f, K, E, s, sc: (s.detach(), torch.ones(s.shape[:2], dtype=torch.bool))
    assert masked.train_step(0, 0, np.arange(tr.units)) == pytest.approx(
        trainer(plain, "p2").train_step(0, 0, np.arange(tr.units)), rel=1e-6
    )
