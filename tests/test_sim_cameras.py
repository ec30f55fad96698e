"""Cameras: stored K and extrinsics agree with what pybullet renders, to well under a pixel."""

from __future__ import annotations

import cv2
import numpy as np
import pybullet as p
import pytest

from graspnerf_cli.common.errors import UsageError
from graspnerf_cli.sim import CATALOG, SimConfig, Simulator
from graspnerf_cli.sim.measure import top_face_footprints
from graspnerf_cli.sim.tasks import Placement


@pytest.fixture(scope="module")
def sim():
    with Simulator(SimConfig()) as s:
        yield s


def project_cv(points: np.ndarray, K: np.ndarray, E: np.ndarray) -> np.ndarray:
    rvec, _ = cv2.Rodrigues(E[:3, :3])
    uv, _ = cv2.projectPoints(points.astype(np.float64), rvec, E[:3, 3], K, None)
    return uv.reshape(-1, 2)


def test_intrinsics_and_extrinsics_are_well_formed(sim):
    h, w = sim.config.image_size
    assert (h, w) == (128, 160)
    for i, cam in enumerate(sim.cameras):
        K, E = sim.intrinsics[i], sim.extrinsics[i]
        assert K.dtype == np.float64 and E.dtype == np.float64
        assert K[0, 2] == (w - 1) / 2 and K[1, 2] == (h - 1) / 2 and K[0, 0] == K[1, 1]
        R = E[:3, :3]
        assert np.allclose(R @ R.T, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
        spec = sim.config.cameras[i]
        assert np.allclose(cam.center, spec.eye)
        # Camera z (forward) points at the target; camera y (down) has a negative world z component.
        fwd = np.asarray(spec.target) - np.asarray(spec.eye)
        assert np.allclose(R[2], fwd / np.linalg.norm(fwd)) and R[1, 2] < 0
        # Our GL view matrix is pybullet's own look-at for the same parameters.
        ref = p.computeViewMatrix(spec.eye, spec.target, spec.up)
        assert np.allclose(cam.view_gl, ref, atol=1e-6)
    assert [c.name for c in sim.cameras] == ["front", "left", "right"]


@pytest.fixture(scope="module", params=["tiny", "egl"])
def any_sim(request):
    try:
        s = Simulator(SimConfig(renderer=request.param))
    except UsageError:
        pytest.skip("EGL is not available on this machine")
    yield s
    s.close()


def test_marker_centroid_matches_projection(any_sim):
    """A flat square marker: the centroid of its rendered pixels is the centroid of its projected quad.

    This is the measurement that fixes each renderer's pixel offset (cameras.RENDERER_PIXEL_OFFSET)."""
    sim = any_sim
    world = sim.world
    world.reset()
    half = 0.04
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[half, half, 1e-4], physicsClientId=world.client)
    marker = p.createMultiBody(0, -1, vis, basePosition=[0.5, 0, 1e-4], physicsClientId=world.client)
    rng = np.random.default_rng(3)
    residuals = []
    for _ in range(12):
        x, y, yaw = 0.4 + 0.2 * rng.random(), -0.1 + 0.2 * rng.random(), rng.uniform(-np.pi, np.pi)
        quat = p.getQuaternionFromEuler([0, 0, yaw])
        p.resetBasePositionAndOrientation(marker, [x, y, 1e-4], quat, physicsClientId=world.client)
        c, s = np.cos(yaw), np.sin(yaw)
        local = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
        corners = np.column_stack([x + local @ [c, -s], y + local @ [s, c], np.full(4, 2e-4)])
        for i, cam in enumerate(sim.cameras):
            _, _, seg = world.render(cam)
            v, u = np.nonzero(seg == marker)
            quad = project_cv(corners, sim.intrinsics[i], sim.extrinsics[i])
            assert quad.min() > 1 and quad[:, 0].max() < 158 and quad[:, 1].max() < 126  # not clipped
            qx, qy = quad[:, 0], quad[:, 1]
            cross = qx * np.roll(qy, -1) - np.roll(qx, -1) * qy
            area = cross.sum() / 2
            centroid = np.array([((qx + np.roll(qx, -1)) * cross).sum(), ((qy + np.roll(qy, -1)) * cross).sum()])
            residuals.append(np.array([u.mean(), v.mean()]) - centroid / (6 * area))
            assert abs(len(u) - abs(area)) < 0.1 * abs(area)
    residuals = np.asarray(residuals)
    assert np.abs(residuals).max() < 0.25, residuals
    assert np.abs(residuals.mean(0)).max() < 0.06, residuals.mean(0)


@pytest.mark.parametrize("object_set", ["A", "B", "C"])
def test_projected_top_face_points_land_on_the_object(object_set):
    """Single-object scenes (nothing occludes a top face): shrunk top-face corners hit the object's pixels."""
    cfg = SimConfig(task="single", object_set=object_set)
    with Simulator(cfg) as sim:
        for episode in range(4):
            (scene,) = sim.generate_episode(seed=5, episode=episode)
            n = scene["top_face_count"][0]
            quads = scene["top_faces"][0, :n].astype(np.float64)  # (F, 4, 3)
            centres = quads.mean(axis=1, keepdims=True)
            pts = (centres + 0.6 * (quads - centres)).reshape(-1, 3)
            for i in range(3):
                uv = project_cv(pts, scene["intrinsics"][i], scene["extrinsics"][i])
                col, row = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
                assert np.all(scene["segmentation"][i, row, col] == 0), (episode, i)
                assert np.all(scene["valid_mask"][i, row, col]), (episode, i)


def test_depth_of_table_pixels_back_projects_to_the_table(sim):
    scene = sim.render_placements([])
    for i in range(3):
        K, E = scene["intrinsics"][i], scene["extrinsics"][i]
        v, u = np.nonzero(scene["segmentation"][i] == -1)
        assert len(u) == 128 * 160  # the table fills every view
        cam = np.linalg.inv(K) @ np.stack([u, v, np.ones_like(u)]) * scene["depth"][i, v, u]
        world = E[:3, :3].T @ (cam - E[:3, 3:4])
        assert np.abs(world[2]).max() < 1e-3


def test_every_top_face_covers_8x8_pixels_in_two_cameras(sim):
    """The smallest footprints, at the workspace extremes: >= 64 valid pixels in the second-best camera."""
    rows = top_face_footprints(sim, grid=2, yaws=2)
    assert len(rows) == len(CATALOG)
    worst = min(rows, key=lambda r: r["second_best_min"])
    assert worst["second_best_min"] >= 64, worst


def test_render_of_a_placement_shows_it(sim):
    scene = sim.render_placements([Placement(0, 0.5, 0.0, 0.0)])
    assert all((scene["segmentation"][i] == 0).sum() > 64 for i in range(3))


def test_egl_renderer_works_or_fails_clearly():
    try:
        with Simulator(SimConfig(renderer="egl")) as sim:
            (scene,) = sim.generate_episode(0, 0)
            assert scene["valid_mask"].sum() > 0
    except UsageError as err:
        assert "EGL" in str(err) and "tiny" in err.one_line()
