"""The fused RGB-D heightmap of the Transporter baseline, on real generated scenes."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from graspnerf_cli.baselines.heightmap import MIN_CELLS, Grid, fuse, scene_heightmap
from graspnerf_cli.common.errors import UsageError, ValidationError
from graspnerf_cli.grasping.evaluation.metrics import translation_error

PIXEL = 0.4 / 128


def _inside_faces(points_xy: np.ndarray, quads: np.ndarray, margin: float) -> np.ndarray:
    """Which x-y points lie inside one of the quads, at least ``margin`` from its edges."""
    inside = np.zeros(len(points_xy), dtype=bool)
    for q in quads:
        contour = q[:, :2].astype(np.float32)
        for k, p in enumerate(points_xy):
            if not inside[k] and cv2.pointPolygonTest(contour, (float(p[0]), float(p[1])), True) >= margin:
                inside[k] = True
    return inside


@pytest.mark.parametrize("fixture", ["single_dataset", "multi_dataset"])
def test_objects_read_their_height(fixture, request):
    ds = request.getfixturevalue(fixture)
    grid = Grid.over(ds.workspace, PIXEL)
    for index in (0, len(ds) - 1):
        scene = ds[index]
        hm = scene_heightmap(scene, grid)
        centres = grid.centres().reshape(-1, 2)
        for j in range(scene.obj_count):
            quads = scene.top_faces[j, : scene.top_face_count[j]]
            on = _inside_faces(centres, quads, margin=0.006).reshape(grid.shape)
            assert on.sum() > 20
            err = np.abs(hm.height[on] - scene.obj_height[j])
            # Another object may occlude a few cells from every camera; the median cell is exact.
            assert np.median(err) < 0.002, (fixture, index, j)
            assert (err < 0.005).mean() > 0.9, (fixture, index, j)
        # Away from every object the heightmap reads the table.
        faces = np.concatenate([scene.top_faces[j, : scene.top_face_count[j]] for j in range(scene.obj_count)])
        pts = np.concatenate([centres, np.zeros((len(centres), 1))], axis=1)
        far = translation_error(pts, faces).reshape(grid.shape) > 0.03
        assert np.median(hm.height[far]) < 0.002


def test_cell_centres_project_onto_the_object_they_show(multi_dataset):
    scene = multi_dataset[0]
    grid = Grid.over(multi_dataset.workspace, PIXEL)
    hm = scene_heightmap(scene, grid)
    cells = hm.observed & (hm.objects >= 0)
    assert cells.sum() > 100
    pts = hm.points()[cells]
    labels = hm.objects[cells]
    hits = np.zeros(len(pts), dtype=bool)
    h, w = scene.depth.shape[1:]
    for v in range(3):
        E = scene.extrinsics[v]
        rvec, _ = cv2.Rodrigues(E[:3, :3])
        uv, _ = cv2.projectPoints(pts, rvec, E[:3, 3], scene.intrinsics[v], None)
        uv = np.rint(uv.reshape(-1, 2)).astype(int)
        ok = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        seg = np.full(len(pts), -2)
        seg[ok] = scene.segmentation[v][uv[ok, 1], uv[ok, 0]]
        hits |= seg == labels
    assert hits.mean() > 0.95


def test_grid_world_conversions_invert(multi_dataset):
    grid = Grid.over(multi_dataset.workspace, PIXEL)
    rows, cols = grid.shape
    assert (rows, cols) == (128, 128)
    rc = np.stack(np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij"), -1).reshape(-1, 2)
    assert np.array_equal(grid.world_to_cell(grid.cell_to_world(rc)), rc)
    rng = np.random.default_rng(0)
    xy = grid.low[:2] + rng.random((500, 2)) * (grid.high[:2] - grid.low[:2] - 1e-9)
    back = grid.cell_to_world(grid.world_to_cell(xy))
    assert np.abs(back - xy).max() <= grid.pixel / 2 + 1e-12


def test_every_cell_is_filled_by_the_nearest_observed_one(single_dataset):
    scene = single_dataset[0]
    grid = Grid.over(single_dataset.workspace, PIXEL)
    hm = scene_heightmap(scene, grid, views=1)  # one camera leaves cells behind the object unseen
    assert not hm.observed.all()
    r, c = np.nonzero(~hm.observed)
    k = len(r) // 2
    orow, ocol = np.nonzero(hm.observed)
    d = (orow - r[k]) ** 2 + (ocol - c[k]) ** 2
    nearest = d == d.min()
    assert hm.height[r[k], c[k]] in set(hm.height[orow[nearest], ocol[nearest]].tolist())


def test_too_coarse_a_grid_and_missing_depth_are_refused(single_dataset):
    with pytest.raises(UsageError, match=f"at least {MIN_CELLS}"):
        Grid.over(single_dataset.workspace, 0.4 / 31)
    scene = single_dataset[0]
    grid = Grid.over(single_dataset.workspace, PIXEL)
    with pytest.raises(ValidationError, match="no valid depth"):
        fuse(scene.rgb, np.zeros_like(scene.depth), scene.intrinsics, scene.extrinsics, grid)
