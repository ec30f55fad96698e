"""Rays through pixel centres and ray/box intersection."""

import cv2
import numpy as np
import pytest
import torch

from graspnerf_cli.model import pixel_grid, pixel_rays, ray_box
from graspnerf_cli.model.visionnerf import project, to_camera


def _look_at(eye, target):
    """World-to-camera 4x4 (OpenCV: x right, y down, z forward) looking from eye at target, z up world."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    E = np.eye(4)
    E[:3, :3] = R
    E[:3, 3] = -R @ eye
    return E


K = np.array([[140.0, 0, 79.5], [0, 140.0, 63.5], [0, 0, 1]])
E = _look_at([0.2, -0.6, 0.5], [0.5, 0.0, 0.0])


def test_rays_through_pixel_centres_match_cv2_project_points():
    uv = torch.tensor([[[0.0, 0.0], [79.5, 63.5], [159.0, 127.0], [12.0, 100.0], [150.0, 3.0]]])
    o, d = pixel_rays(torch.tensor(K)[None], torch.tensor(E)[None], uv.double())
    assert torch.allclose(d.norm(dim=-1), torch.ones(1, 5, dtype=torch.float64))
    for depth in (0.3, 0.9):
        pts = (o + depth * d)[0].numpy()
        rvec, _ = cv2.Rodrigues(E[:3, :3])
        proj, _ = cv2.projectPoints(pts, rvec, E[:3, 3], K, None)
        assert np.abs(proj[:, 0, :] - uv[0].numpy()).max() < 1e-6


def test_project_matches_cv2():
    pts = np.random.default_rng(0).uniform([0.3, -0.2, 0.0], [0.7, 0.2, 0.1], size=(20, 3))
    rvec, _ = cv2.Rodrigues(E[:3, :3])
    ref, _ = cv2.projectPoints(pts, rvec, E[:3, 3], K, None)
    x = torch.tensor(pts)[None]
    x_cam, _ = to_camera(torch.tensor(E)[None], x, x)
    uv = project(torch.tensor(K)[None], x_cam)[0].numpy()
    assert np.abs(uv - ref[:, 0, :]).max() < 1e-9


def test_pixel_grid_row_major():
    g = pixel_grid(2, 3)
    assert g.tolist() == [[0, 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]]


def test_ray_box_analytic():
    low, high = torch.tensor([0.0, 0.0, 0.0]), torch.tensor([1.0, 2.0, 3.0])
    o = torch.tensor([[-1.0, 1.0, 1.5], [0.5, 1.0, 10.0], [0.5, 0.5, 0.5], [-1.0, -1.0, -1.0], [-1.0, 5.0, 1.0]])
    d = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 1.0, 1.0], [1.0, 0.0, 0.0]])
    d = d / d.norm(dim=-1, keepdim=True)
    near, far, hit = ray_box(o, d, low, high)
    s3 = 3**0.5
    assert hit.tolist() == [True, True, True, True, False]
    # entry/exit: x-slab 1..2; z from 10 down: 7..10; inside: 0..1.5; diagonal: sqrt3 .. 2 sqrt3
    assert torch.allclose(near[:4], torch.tensor([1.0, 7.0, 0.0, s3]))
    assert torch.allclose(far[:4], torch.tensor([2.0, 10.0, 1.5, 2 * s3]))
    assert near[4] == 0 and far[4] == 0


def test_ray_box_behind_origin_misses():
    near, far, hit = ray_box(
        torch.tensor([[2.0, 0.5, 0.5]]), torch.tensor([[1.0, 0.0, 0.0]]), torch.zeros(3), torch.ones(3)
    )
    assert not hit.item()


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_ray_box_axis_parallel_outside_slab_misses(axis):
    o = torch.full((1, 3), 0.5)
    o[0, axis] = 2.0  # outside the slab of this axis, direction parallel to it
    d = torch.zeros(1, 3)
    d[0, (axis + 1) % 3] = 1.0
    o[0, (axis + 1) % 3] = -1.0
    _, _, hit = ray_box(o, d, torch.zeros(3), torch.ones(3))
    assert not hit.item()
