"""Translation error: exact distances to convex top-face quads, checked on cases with known answers."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from graspnerf_cli.common.errors import ValidationError
from graspnerf_cli.grasping.evaluation.metrics import best_and_lowest, polygon_distance, scene_quads, translation_error


def rect(cx: float, cy: float, w: float, h: float, z: float, yaw: float = 0.0, ccw: bool = True) -> np.ndarray:
    """A (4, 3) rectangle centred on (cx, cy) at height z, rotated by yaw."""
    corners = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    if not ccw:
        corners = corners[::-1]
    c, s = np.cos(yaw), np.sin(yaw)
    xy = corners @ np.array([[c, s], [-s, c]]) + [cx, cy]
    return np.column_stack([xy, np.full(4, z)])


SQUARE = rect(0.5, 0.0, 0.04, 0.04, 0.05)


def test_point_above_face_centre_is_height_difference() -> None:
    err = translation_error(np.array([[0.5, 0.0, 0.08], [0.5, 0.0, 0.05], [0.51, 0.01, 0.02]]), SQUARE[None])
    np.testing.assert_allclose(err, [0.03, 0.0, 0.03], atol=1e-12)


def test_point_beside_quad_is_distance_to_edge_or_corner() -> None:
    pts = np.array(
        [
            [0.53, 0.0, 0.05],  # 1 cm beyond the +x edge, at face height
            [0.53, 0.0, 0.07],  # beyond the edge and 2 cm above it
            [0.53, 0.03, 0.05],  # diagonal: nearest point is the corner (0.52, 0.02)
        ]
    )
    err = translation_error(pts, SQUARE[None])
    np.testing.assert_allclose(err, [0.01, np.hypot(0.01, 0.02), np.hypot(0.01, 0.01)], atol=1e-12)


def test_inside_the_opening_of_a_u() -> None:
    # U: two 1 cm wide arms (x in [0.46, 0.47] and [0.53, 0.54]) joined by a base (y in [-0.03, -0.02]).
    u = np.stack(
        [
            rect(0.465, 0.005, 0.01, 0.05, 0.06),
            rect(0.535, 0.005, 0.01, 0.05, 0.06),
            rect(0.5, -0.025, 0.06, 0.01, 0.06),
        ]
    )
    centre_of_opening = np.array([[0.5, 0.01, 0.06]])
    np.testing.assert_allclose(translation_error(centre_of_opening, u), [0.03], atol=1e-12)
    # Closer to the base than to the arms: 0.5 cm above the base's inner edge.
    near_base = np.array([[0.5, -0.015, 0.06]])
    np.testing.assert_allclose(translation_error(near_base, u), [0.005], atol=1e-12)
    # Convex-hull distance would be zero here; the exact union is not.
    assert translation_error(centre_of_opening, u)[0] > 0.02


@pytest.mark.parametrize("ccw", [True, False])
def test_matches_dense_sampling_for_rotated_and_tilted_polygons(ccw: bool) -> None:
    rng = np.random.default_rng(0)
    flat = rect(0.4, -0.1, 0.06, 0.02, 0.03, yaw=0.7, ccw=ccw)
    tilt = flat.copy()
    tilt[:, 2] += 0.3 * (tilt[:, 0] - 0.4)  # a plane that is not horizontal
    polys = np.stack([flat, tilt])
    pts = rng.uniform([0.3, -0.2, 0.0], [0.5, 0.0, 0.1], size=(200, 3))
    exact = polygon_distance(pts, polys)
    # Dense samples of each (planar, convex) polygon by bilinear interpolation of its corners.
    u, v = np.meshgrid(np.linspace(0, 1, 301), np.linspace(0, 1, 301))
    u, v = u.ravel()[:, None], v.ravel()[:, None]
    for q, p in enumerate(polys):
        samples = (1 - u) * (1 - v) * p[0] + u * (1 - v) * p[1] + u * v * p[2] + (1 - u) * v * p[3]
        brute = np.linalg.norm(pts[:, None] - samples[None], axis=-1).min(axis=1)
        assert np.all(exact[:, q] <= brute + 1e-12)  # exact is a lower bound of any sample...
        assert np.all(brute - exact[:, q] < 2.5e-4)  # ...and the grid is 0.2 mm fine


def test_union_takes_the_nearest_face() -> None:
    quads = np.stack([SQUARE, rect(0.7, 0.0, 0.04, 0.04, 0.02)])
    err = translation_error(np.array([[0.7, 0.0, 0.0], [0.5, 0.0, 0.0]]), quads)
    np.testing.assert_allclose(err, [0.02, 0.05], atol=1e-12)


def test_scene_quads_skips_padding_and_absent_objects() -> None:
    faces = np.zeros((5, 4, 4, 3), np.float32)
    faces[0, :2] = [SQUARE, SQUARE + [0.1, 0, 0]]
    faces[1, 0] = SQUARE + [0, 0.1, 0]
    faces[2, 0] = SQUARE + [0, 0.2, 0]  # a removed object keeps its slot, marked -1
    faces[3, 0] = SQUARE + [0, 0.3, 0]
    scene = SimpleNamespace(
        top_faces=faces, top_face_count=np.array([2, 1, 1, 1, 0]), obj_shape=np.array([3, 0, -1, 2, -1]), obj_count=3
    )
    quads = scene_quads(scene)
    assert quads.shape == (4, 4, 3)
    np.testing.assert_allclose(quads[2], SQUARE + [0, 0.1, 0], atol=1e-6)
    np.testing.assert_allclose(quads[3], SQUARE + [0, 0.3, 0], atol=1e-6)


def test_no_top_faces_is_a_validation_error() -> None:
    with pytest.raises(ValidationError, match="top faces"):
        translation_error(np.zeros((1, 3)), np.zeros((0, 4, 3)))
    with pytest.raises(ValidationError, match="top faces"):
        scene_quads(SimpleNamespace(obj_count=1))


def test_best_and_lowest() -> None:
    assert best_and_lowest(np.array([0.004, 0.001, 0.009])) == (0.004, 0.001)


def test_signed_height_is_above_or_below_the_nearest_face() -> None:
    from graspnerf_cli.grasping.evaluation.metrics import signed_height

    low = np.array([[[0, 0, 0.02], [0.05, 0, 0.02], [0.05, 0.05, 0.02], [0, 0.05, 0.02]]], dtype=np.float64)
    high = low + [0.2, 0, 0.06]  # a second face 8 cm high, 20 cm away in x
    quads = np.concatenate([low, high])
    pts = np.array([[0.02, 0.02, 0.025], [0.22, 0.02, 0.07], [0.23, 0.01, 0.09]])
    np.testing.assert_allclose(signed_height(pts, quads), [0.005, -0.01, 0.01], atol=1e-12)
