"""Top-face geometry seen from above: an object's top face is the union of its convex quads.

A catalogue object's face is a union of disjoint rectangles that touch along shared edges (a cross, an
L, a ring), so the outline of the union is not the quads' edges: the parts of an edge shared with a
neighbouring quad are inside the face. ``face_outline`` finds the outline exactly (up to ``tol``, which
absorbs the float32 rounding of stored corners), and ``clearance`` is the x–y distance from a point to
it, signed: positive inside the face. The face eroded by a disc of radius r (where a suction cup of
radius r fits entirely on the face) is exactly ``clearance >= r``: no polygon offsetting, so no arcs
approximated by chords at the face's inner corners.
"""

from __future__ import annotations

import numpy as np

DOWN = np.array([0.0, 0.0, -1.0])  # the paper's 3-DoF approach direction: faces are seen along it

OUTLINE_TOL = 1e-6
"""Metres: corners this close to an edge split it, and an edge is inside the face when the face lies
this far on both sides of it. Above the float32 rounding of stored world coordinates (about 6e-8 m),
far below any face's size."""


def footprints(quads: np.ndarray) -> np.ndarray:
    """quads (F, 4, 3) or (F, 4, 2) -> (F, 4, 2) float64: their corners seen from above."""
    return np.asarray(quads, dtype=np.float64)[..., :2]


def inside(points: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """Whether each of points (N, >=2) lies on one of the convex quads (F, 4, >=2) seen from above (closed)."""
    pts = np.asarray(points, dtype=np.float64)[:, None, None, :2]  # (N, 1, 1, 2)
    a = footprints(quads)[None]  # (1, F, 4, 2)
    edge = np.roll(a, -1, axis=2) - a
    rel = pts - a
    cross = edge[..., 0] * rel[..., 1] - edge[..., 1] * rel[..., 0]  # (N, F, 4)
    # Either winding: all on the left or all on the right of the edges.
    return (np.all(cross >= 0, axis=2) | np.all(cross <= 0, axis=2)).any(axis=1)


def point_in_quads(
    points: np.ndarray,
    quads: np.ndarray,
    tol: float = 1e-6,
    check_height: bool = True,
    height_tol: float | None = None,
) -> np.ndarray:
    """Whether each of points (N, 3) lies on one of the convex quads (F, 4, 3) -> (N,) bool: ``inside``
    within ``tol`` of the edges and, unless ``check_height=False``, at the quad's height.

    A point is inside when it is on the inner side of every edge in x-y and (if ``check_height``)
    at the quad's height within ``height_tol`` (default: ``tol``, at least 1e-5);
    ``check_height=False`` asks "seen from above".
    """
    level = max(tol, 1e-5) if height_tol is None else height_tol
    pts = np.asarray(points, dtype=np.float64)
    inside_any = np.zeros(len(pts), dtype=bool)
    for quad in np.asarray(quads, dtype=np.float64):
        a = quad[:, :2]
        b = np.roll(a, -1, axis=0)
        edge = b - a  # (4, 2)
        rel = pts[:, None, :2] - a[None]  # (N, 4, 2)
        cross = edge[None, :, 0] * rel[..., 1] - edge[None, :, 1] * rel[..., 0]
        # Accept either winding, so a mislabelled order does not silently empty the set.
        on = np.all(cross >= -tol, axis=1) | np.all(cross <= tol, axis=1)
        if check_height:
            on &= np.abs(pts[:, 2] - quad[:, 2].mean()) <= level
        inside_any |= on
    return inside_any


def face_outline(quads: np.ndarray, tol: float = OUTLINE_TOL) -> np.ndarray:
    """The outline of the union of the quads (F, 4, >=2) seen from above -> segments (S, 2, 2).

    Every quad edge is split where another quad's corner lies on it or another edge crosses it; a piece
    is on the outline when the union lies on exactly one side of it (tested ``tol`` to either side of
    its midpoint)."""
    poly = footprints(quads)
    a = poly.reshape(-1, 2)
    b = np.roll(poly, -1, axis=1).reshape(-1, 2)
    d = b - a
    length2 = np.maximum(np.einsum("ek,ek->e", d, d), 1e-300)
    cuts: list[np.ndarray] = []
    for i in range(len(a)):
        # Corners of every edge that lie on edge i (T-junctions, shared corners).
        ends = np.concatenate([a, b])
        t = (ends - a[i]) @ d[i] / length2[i]
        foot = a[i] + np.clip(t, 0, 1)[:, None] * d[i]
        near = np.linalg.norm(ends - foot, axis=1) <= tol
        # Proper crossings with the other edges (overlapping quads).
        denom = d[i, 0] * d[:, 1] - d[i, 1] * d[:, 0]
        rel = a - a[i]
        ok = np.abs(denom) > 1e-300
        safe = np.where(ok, denom, 1.0)
        ti = (rel[:, 0] * d[:, 1] - rel[:, 1] * d[:, 0]) / safe
        sj = (rel[:, 0] * d[i, 1] - rel[:, 1] * d[i, 0]) / safe
        crossing = ok & (sj >= 0) & (sj <= 1)
        ts = np.concatenate([[0.0, 1.0], t[near], ti[crossing]])
        cuts.append(np.unique(np.clip(ts, 0.0, 1.0)))
    pieces = []
    for i, ts in enumerate(cuts):
        for t0, t1 in zip(ts[:-1], ts[1:], strict=True):
            if (t1 - t0) * np.sqrt(length2[i]) <= tol:
                continue
            pieces.append((a[i] + t0 * d[i], a[i] + t1 * d[i]))
    if not pieces:
        return np.zeros((0, 2, 2))
    seg = np.asarray(pieces)  # (P, 2, 2)
    mid = seg.mean(axis=1)
    along = seg[:, 1] - seg[:, 0]
    normal = np.stack([-along[:, 1], along[:, 0]], axis=1) / np.linalg.norm(along, axis=1, keepdims=True)
    left = inside(mid + tol * normal, poly)
    right = inside(mid - tol * normal, poly)
    return seg[left != right]


def outline_distance(points: np.ndarray, outline: np.ndarray) -> np.ndarray:
    """x–y distance from each of points (N, >=2) to the nearest segment of outline (S, 2, 2) -> (N,)."""
    pts = np.asarray(points, dtype=np.float64)[:, None, :2]
    if len(outline) == 0:
        return np.full(len(pts), np.inf)
    a, b = outline[None, :, 0], outline[None, :, 1]
    ab = b - a
    t = np.clip(np.sum((pts - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-300), 0.0, 1.0)
    return np.linalg.norm(pts - (a + t[..., None] * ab), axis=-1).min(axis=1)


def clearance(points: np.ndarray, quads: np.ndarray, outline: np.ndarray | None = None) -> np.ndarray:
    """Signed x–y distance from each of points (N, >=2) to the outline of the face (F, 4, >=2) -> (N,):
    positive inside the face, negative outside. A disc of radius r centred on a point lies entirely on
    the face exactly when its clearance is at least r."""
    outline = face_outline(quads) if outline is None else outline
    dist = outline_distance(points, outline)
    return np.where(inside(points, quads), dist, -dist)


def face_centre(quads: np.ndarray, outline: np.ndarray | None = None) -> np.ndarray:
    """The face's deepest "centre" (3,): of the area centroid of the union and each quad's centre, the
    one with the largest clearance (the first of equals). For a rectangle, its centre."""
    q = np.asarray(quads, dtype=np.float64)
    centres = q.mean(axis=1)  # each quad's centre (a parallelogram's is its corners' mean)
    tri = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    u, v = tri[:, 1, :2] - tri[:, 0, :2], tri[:, 2, :2] - tri[:, 0, :2]
    area = 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    centroid = (tri.mean(axis=1) * area[:, None]).sum(axis=0) / max(float(area.sum()), 1e-300)
    options = np.concatenate([centroid[None], centres])
    return options[int(np.argmax(clearance(options, q, outline)))]
