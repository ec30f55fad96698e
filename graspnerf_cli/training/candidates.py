"""Grasp candidates for training Θ: positives on a demonstrated top face, negatives in the workspace.

All functions are numpy and take an explicit ``np.random.Generator``, so that training, held-out
evaluation and tests draw reproducible candidates.
"""

from __future__ import annotations

import numpy as np

from ..common.errors import ValidationError
from ..common.faces import DOWN, clearance, face_centre, face_outline, inside, point_in_quads


def face_triangles(quads: np.ndarray) -> np.ndarray:
    """quads (F, 4, 3) convex, corners in order -> triangles (2F, 3, 3): fan (0,1,2), (0,2,3)."""
    quads = np.asarray(quads, dtype=np.float64)
    first = quads[:, [0, 1, 2]]
    second = quads[:, [0, 2, 3]]
    return np.concatenate([first, second], axis=0)


def triangle_areas(tris: np.ndarray) -> np.ndarray:
    """tris (T, 3, 3) -> (T,) areas."""
    cross = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    return 0.5 * np.linalg.norm(cross, axis=-1)


def sample_on_faces(quads: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n points uniform over the area of the union of disjoint convex quads (F, 4, 3) -> (n, 3)."""
    tris = face_triangles(quads)
    areas = triangle_areas(tris)
    total = areas.sum()
    if not np.isfinite(total) or total <= 0:
        raise ValidationError("the demonstrated object's top face has zero area", hint="regenerate the dataset")
    which = rng.choice(len(tris), size=n, p=areas / total)
    # Uniform in a triangle: fold the unit square onto it.
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    t = tris[which]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])


def sample_positive(
    faces: np.ndarray, rng: np.random.Generator, margin: float = 0.0, tries: int = 4096, batch: int = 256
) -> np.ndarray:
    """One positive (1, 3) on the face ``faces`` (F, 4, 3) (one object's quads), uniform over the face
    eroded by ``margin`` metres: the points where a disc of that radius (a suction cup) lies entirely on
    the face, found exactly from the face's outline (``common.faces.clearance``).

    ``margin=0`` is the paper's uniform positive, with the same draws as ``sample_on_faces(faces, 1, rng)``.
    Otherwise uniform face points are drawn ``batch`` at a time and the first one whose clearance is at
    least ``margin`` is taken (uniform over the eroded face); a face too small for the disc (no draw in
    ``tries`` fits) gives its centre (``common.faces.face_centre``)."""
    if margin <= 0:
        return sample_on_faces(faces, 1, rng)
    outline = face_outline(faces)
    for _ in range(max(1, tries // batch)):
        pts = sample_on_faces(faces, batch, rng)
        fits = clearance(pts, faces, outline) >= margin
        if fits.any():
            return pts[int(np.argmax(fits))][None]
    return face_centre(faces, outline)[None]


def demonstrated_faces(top_faces: np.ndarray, top_face_count: np.ndarray, grasp_object: int) -> np.ndarray:
    """The quads (F, 4, 3) of the demonstrated object's top face, from a Scene's padded arrays."""
    obj = int(grasp_object)
    if obj < 0 or obj >= len(top_face_count) or int(top_face_count[obj]) <= 0:
        raise ValidationError(
            f"scene has no demonstrated grasp (grasp_object={obj})",
            hint="use a dataset whose scenes record a demonstrated grasp",
        )
    return np.asarray(top_faces[obj, : int(top_face_count[obj])], dtype=np.float64)


def sample_uniform_box(low: np.ndarray, high: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n points uniform in the axis-aligned box [low, high] -> (n, 3)."""
    low = np.asarray(low, dtype=np.float64)
    high = np.asarray(high, dtype=np.float64)
    return low + rng.random((n, 3)) * (high - low)


def offsets_along(
    anchor: np.ndarray,
    direction: np.ndarray,
    n: int,
    distance: tuple[float, float],
    low: np.ndarray,
    high: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """n points at anchor (3,) ± U[distance] along the unit direction (3,), inside the box -> (n, 3).

    The side is random; a point that would leave the box takes the other side, and is clipped only
    if both sides leave it (a box thinner than the distance)."""
    anchor = np.asarray(anchor, dtype=np.float64)
    direction = np.asarray(direction, dtype=np.float64)
    dist = rng.uniform(distance[0], distance[1], size=n)
    side = np.where(rng.random(n) < 0.5, -1.0, 1.0)
    pts = anchor + (side * dist)[:, None] * direction
    outside = np.any((pts < low) | (pts > high), axis=1)
    pts[outside] = anchor - (side[outside] * dist[outside])[:, None] * direction
    return np.clip(pts, low, high)


def sample_candidates(
    faces: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    n_candidates: int,
    rng: np.random.Generator,
    near_negatives: int = 0,
    near_distance: tuple[float, float] = (0.002, 0.02),
    direction: np.ndarray = DOWN,
    other_faces: np.ndarray | None = None,
    near_other: float = 0.0,
    beside_negatives: int = 0,
    beside_distance: tuple[float, float] = (0.003, 0.03),
    beside_above: float = 0.0,
    positive_margin: float = 0.0,
    hole_negatives: int = 0,
    hole_above: float = 0.04,
) -> np.ndarray:
    """(n_candidates, 3): index 0 one positive on ``faces`` (F, 4, 3), then negatives in the box.

    The positive is uniform over the face eroded by ``positive_margin`` metres (`sample_positive`): with
    the suction cup's radius, only points where the cup fits entirely on the face; 0 is the paper's
    uniform positive and draws exactly what it drew.

    With ``near_negatives`` > 0 that many of the negatives (the last ones) lie ``near_distance``
    metres above or below a top face along d, to teach Θ where along d a face is, which uniform
    negatives (about 0.1 of them within 1 cm of the positive) barely do: a share ``near_other`` of
    them around random points of ``other_faces`` (the other objects' top faces, (G, 4, 3)), the rest
    on the positive's own approach line. The draws for the uniform part come first, so
    ``near_negatives=0`` gives the same candidates as the paper's sampler, and ``near_other=0`` the
    same as before other faces were used.

    ``beside_negatives`` more of them (the ones before the near ones) lie beside a top face: a point
    of an edge of any face in the scene moved ``beside_distance`` metres outwards, at a random height
    between the workspace floor and the face (a U's notch, the side of a block, the floor next to
    it), where uniform negatives almost never land and where Θ's maximum otherwise ends below a face.
    ``beside_above`` metres raises the top of their height range above the face (the air over a
    ring's hole or a U's notch, where Θ's maximum otherwise ends above a face). Their draws come after
    all others, so ``beside_negatives=0`` changes nothing.

    ``hole_negatives`` more (the ones before the beside ones) lie over the demonstrated object's holes
    and notches: uniform in the x-y bounding box of its face, outside every face in the scene seen from
    above, between the workspace floor and ``hole_above`` metres over the face (`over_holes`): the air
    over a ring's hole, where Θ's maximum otherwise floats a few centimetres above the ring. A slot
    whose draws all land on a face (a rectangle fills its box) keeps its uniform negative. Their draws
    come after all others, so ``hole_negatives=0`` changes nothing."""
    pos = sample_positive(faces, rng, positive_margin)
    neg = sample_uniform_box(low, high, n_candidates - 1, rng)
    k = min(near_negatives, n_candidates - 1)  # the near negatives: the last k
    if k > 0:
        has_others = other_faces is not None and len(other_faces) > 0 and near_other > 0
        k_other = int(round(k * near_other)) if has_others else 0
        k_own = k - k_other
        if k_own:
            neg[n_candidates - 1 - k : n_candidates - 1 - k_other] = offsets_along(
                pos[0], direction, k_own, near_distance, low, high, rng
            )
        if k_other:
            anchors = sample_on_faces(other_faces, k_other, rng)
            dist = rng.uniform(near_distance[0], near_distance[1], size=k_other)
            side = np.where(rng.random(k_other) < 0.5, -1.0, 1.0)
            unit = np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction)
            neg[n_candidates - 1 - k_other :] = np.clip(anchors + (side * dist)[:, None] * unit, low, high)
    every = faces if other_faces is None or len(other_faces) == 0 else np.concatenate([faces, other_faces])
    end = n_candidates - 1 - k  # the placed negatives fill the slots before the near ones, from the back
    if beside_negatives > 0:
        kb = min(beside_negatives, end)
        neg[end - kb : end] = beside_faces(every, kb, beside_distance, low, high, rng, above=beside_above)
        end -= kb
    if hole_negatives > 0:
        kh = min(hole_negatives, end)
        pts, ok = over_holes(faces, every, kh, low, high, rng, above=hole_above)
        slots = neg[end - kh : end]
        slots[ok] = pts[ok]
    return np.concatenate([pos, neg], axis=0)


def over_holes(
    faces: np.ndarray,
    every: np.ndarray,
    n: int,
    low: np.ndarray,
    high: np.ndarray,
    rng: np.random.Generator,
    above: float = 0.04,
    tries: int = 64,
) -> tuple[np.ndarray, np.ndarray]:
    """n points (n, 3) in the x-y bounding box of the quads ``faces`` (F, 4, 3) that lie on none of the
    quads ``every`` seen from above (a hole, a notch, a concave corner, or beside a turned face), at a
    height uniform between the box's floor and ``above`` metres over the face, clipped to the box; and
    (n,) whether each found such a place within ``tries`` draws (a face that fills its bounding box has
    none)."""
    q = np.asarray(faces, dtype=np.float64)
    low = np.asarray(low, dtype=np.float64)
    high = np.asarray(high, dtype=np.float64)
    lo_xy, hi_xy = q[..., :2].reshape(-1, 2).min(axis=0), q[..., :2].reshape(-1, 2).max(axis=0)
    top = float(q[..., 2].mean())
    out = np.zeros((n, 3))
    ok = np.zeros(n, dtype=bool)
    # The quads are disjoint: when their area is their bounding box's, no draw can miss them.
    if triangle_areas(face_triangles(q)).sum() >= np.prod(hi_xy - lo_xy) * (1 - 1e-9):
        return out, ok
    for _ in range(tries):
        todo = np.flatnonzero(~ok)
        if len(todo) == 0:
            break
        m = len(todo)
        pts = np.empty((m, 3))
        pts[:, :2] = lo_xy + rng.random((m, 2)) * (hi_xy - lo_xy)
        pts[:, 2] = low[2] + rng.random(m) * max(top + above - low[2], 0.0)
        free = ~inside(pts, every)
        out[todo[free]] = np.clip(pts[free], low, high)
        ok[todo[free]] = True
    return out, ok


def beside_faces(
    faces: np.ndarray,
    n: int,
    distance: tuple[float, float],
    low: np.ndarray,
    high: np.ndarray,
    rng: np.random.Generator,
    tries: int = 8,
    above: float = 0.0,
) -> np.ndarray:
    """n points (n, 3) beside the convex quads ``faces`` (F, 4, 3): a random point of a random edge
    moved U[distance] outwards, at a random height between the floor and ``above`` metres over the
    face (clipped to the box).

    A point that lands on another quad seen from above (the next quad of the same cross or U, a
    neighbour) is redrawn up to ``tries`` times; one still inside is below that face, that is inside
    an object, and stays (a negative as well)."""
    faces = np.asarray(faces, dtype=np.float64)
    low = np.asarray(low, dtype=np.float64)
    high = np.asarray(high, dtype=np.float64)
    out = np.empty((n, 3))
    todo = np.arange(n)
    for _ in range(tries):
        m = len(todo)
        quad = faces[rng.integers(0, len(faces), size=m)]
        edge = rng.integers(0, 4, size=m)
        a = quad[np.arange(m), edge]
        b = quad[np.arange(m), (edge + 1) % 4]
        t = rng.random(m)[:, None]
        on_edge = a + t * (b - a)
        tangent = (b - a)[:, :2]
        normal = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
        centre = quad.mean(axis=1)[:, :2]
        flip = np.sum((on_edge[:, :2] - centre) * normal, axis=1) < 0  # either winding: point away from the centre
        normal[flip] *= -1.0
        pts = on_edge.copy()
        pts[:, :2] += rng.uniform(distance[0], distance[1], size=m)[:, None] * normal
        pts[:, 2] = low[2] + rng.random(m) * np.maximum(on_edge[:, 2] + above - low[2], 0.0)
        out[todo] = np.clip(pts, low, high)
        todo = todo[point_in_quads(out[todo], faces, check_height=False)]
        if len(todo) == 0:
            break
    return out


def other_top_faces(top_faces: np.ndarray, top_face_count: np.ndarray, obj_count: int, grasp_object: int) -> np.ndarray:
    """The top-face quads (G, 4, 3) of every object in the scene but the demonstrated one."""
    quads = [
        np.asarray(top_faces[o, : int(top_face_count[o])], dtype=np.float64)
        for o in range(int(obj_count))
        if o != int(grasp_object) and int(top_face_count[o]) > 0
    ]
    return np.concatenate(quads) if quads else np.zeros((0, 4, 3))


def on_top_faces(points: np.ndarray, quads: np.ndarray, margin: float) -> np.ndarray:
    """Whether each of points (N, 3) is a grasp on one of the quads (F, 4, 3): above or below it seen
    from above, and within ``margin`` metres of its height -> (N,) bool."""
    return point_in_quads(points, quads, height_tol=margin)
