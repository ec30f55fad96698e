"""Translation error: the distance from a grasp position to the nearest valid grasp position; and the
seal: whether a suction cup sent straight down through it would sit entirely on one top face.

Valid positions are the union of the scene's top faces, stored exactly as convex planar quads
(`Scene.top_faces`, padded, with `top_face_count` per object). The distance to a convex planar
polygon is exact here: if the point projects inside the polygon, it is the distance to the plane;
otherwise the nearest point lies on the polygon's boundary, i.e. on one of its edges.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ...common.errors import ValidationError
from ...common.faces import clearance

MM = 1000.0
"""Metres to millimetres: errors are computed in metres and reported in mm."""


def scene_faces(scene: Any) -> list[np.ndarray]:
    """The top face of every object present in a scene, one (F, 4, 3) float64 array of quads each.

    Present objects are the slots with ``obj_shape >= 0`` (removed objects keep their slot, marked
    -1); each uses ``top_face_count[slot]`` of its padded ``top_faces[slot]`` (MAX_FACES, 4, 3).
    """
    try:
        faces = np.asarray(scene.top_faces, dtype=np.float64)
        counts = np.asarray(scene.top_face_count).tolist()
        present = (np.asarray(scene.obj_shape) >= 0).tolist()
    except AttributeError as exc:
        raise ValidationError(
            f"scene has no ground-truth top faces ({exc})", hint="evaluate needs a labelled test dataset"
        ) from exc
    return [faces[j, :c] for j, (c, p) in enumerate(zip(counts, present, strict=True)) if p and c > 0]


def scene_quads(scene: Any) -> np.ndarray:
    """The top-face quads of the objects present in a scene (`scene_faces`, all together): (Q, 4, 3)."""
    quads = scene_faces(scene)
    if not quads:
        return np.zeros((0, 4, 3))
    return np.concatenate(quads, axis=0)


def _segment_distance(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x (N, 1, 1, 3), a/b (Q, E, 3) segment ends -> (N, Q, E) distances from x to the segments."""
    ab = b - a
    t = np.einsum("nqek,qek->nqe", x - a, ab) / np.maximum(np.einsum("qek,qek->qe", ab, ab), 1e-300)
    t = np.clip(t, 0.0, 1.0)
    nearest = a + t[..., None] * ab
    return np.linalg.norm(x - nearest, axis=-1)


def polygon_distance(points: np.ndarray, polygons: np.ndarray) -> np.ndarray:
    """Exact distance from each point to each convex planar polygon.

    points (N, 3); polygons (Q, V, 3), vertices in order around the polygon (either orientation)
    -> (N, Q) distances in the points' units.
    """
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    poly = np.asarray(polygons, dtype=np.float64)
    if poly.ndim != 3 or poly.shape[-1] != 3 or poly.shape[1] < 3:
        raise ValueError(f"polygons must be (Q, V>=3, 3), got {poly.shape}")
    nxt = np.roll(poly, -1, axis=1)
    # Newell's normal is robust for any vertex order and fixes the orientation of the inside test.
    normal = np.cross(poly, nxt).sum(axis=1)
    normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-300)
    centre = poly.mean(axis=1)
    rel = x[:, None, :] - centre[None]  # (N, Q, 3)
    height = np.einsum("nqk,qk->nq", rel, normal)
    foot = x[:, None, :] - height[..., None] * normal[None]  # projection onto each plane
    edges = nxt - poly  # (Q, V, 3)
    side = np.einsum("qvk,nqvk->nqv", np.cross(edges, normal[:, None, :]), foot[:, :, None, :] - poly[None])
    inside = np.all(side <= 1e-12, axis=-1)  # left of every edge (cross(e, n) points outwards)
    boundary = _segment_distance(x[:, None, None, :], poly, nxt).min(axis=-1)
    return np.where(inside, np.abs(height), boundary)


def translation_error(points: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """points (N, 3) metres, quads (Q, 4, 3) -> (N,) metres: distance to the union of the quads."""
    quads = np.asarray(quads, dtype=np.float64)
    if quads.shape[0] == 0:
        raise ValidationError(
            "scene has no ground-truth top faces", hint="evaluate needs a labelled test dataset (gen-scenes output)"
        )
    return polygon_distance(points, quads).min(axis=1)


def signed_height(points: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """points (N, 3), quads (Q, 4, 3) -> (N,) metres: the point's height above (+) or below (-) the
    plane of its nearest top face, the part of the error that the paper's Fig. 4 shows along d."""
    quads = np.asarray(quads, dtype=np.float64)
    nearest = polygon_distance(points, quads).argmin(axis=1)
    return np.asarray(points, dtype=np.float64).reshape(-1, 3)[:, 2] - quads[nearest, :, 2].mean(axis=1)


def best_and_lowest(errors_top: np.ndarray) -> tuple[float, float]:
    """errors of the top-k candidates, best first -> (best-success, lowest-from-k), same units."""
    errors_top = np.asarray(errors_top, dtype=np.float64)
    return float(errors_top[0]), float(errors_top.min())


def seals(
    points: np.ndarray, faces: Sequence[np.ndarray], radius: float, reach: tuple[float, float] = (0.02, 0.10)
) -> np.ndarray:
    """Whether a suction cup of ``radius`` sent straight down (d = (0, 0, -1)) through each of points
    (N, 3) seals on a top face: for one object's face of ``faces`` (one (F, 4, 3) array per object)

    - the cup's disc, centred on x in x-y, lies entirely on the face (its clearance, `common.faces`, is
      at least ``radius``; a face is the union of its quads, so the seam between two quads is inside);
    - the guarded move meets the face: its height lies between ``reach[0]`` below x and ``reach[1]``
      above it (`GripperConfig.overshoot` and `.pregrasp`: the move runs from x - pregrasp d to
      x + overshoot d);
    - no higher face of another object reaches under the disc (the cup would meet that one first).

    -> (N,) bool. Geometry only, no simulation."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not faces:
        return np.zeros(len(pts), dtype=bool)
    heights = np.array([float(np.asarray(f)[..., 2].mean()) for f in faces])
    clear = np.stack([clearance(pts, f) for f in faces], axis=1)  # (N, O)
    reached = (heights[None] >= pts[:, 2:3] - reach[0]) & (heights[None] <= pts[:, 2:3] + reach[1])
    under = clear > -radius  # the face reaches under the disc
    on = (clear >= radius) & reached
    higher = heights[None, :] > heights[:, None]  # (O, O'): face o' is higher than face o
    blocked = (under[:, None, :] & higher[None]).any(axis=2)  # (N, O)
    return (on & ~blocked).any(axis=1)
