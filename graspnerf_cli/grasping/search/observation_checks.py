"""Checks that an observation's calibration describes its images, each naming the field to fix.

- K against the image size: the principal point near the image centre, a focal length that gives a
  field of view a camera can have, square-ish pixels; images of another size than K's are refused
  (or K is scaled to them with ``rescale_k``).
- Every camera sees the workspace: every corner of the box in front of it, inside its image, and
  spanning a visible share of it; a failure says whether the other extrinsics convention, another
  pairing of K with the poses or millimetres would explain it.
- The views agree: points of the workspace volume that every camera sees as the same non-table
  colour (a colour-consistent visual hull) must explain each image's object pixels. Another order of
  the images, or another focal length of one camera, that explains them clearly better is refused.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence

import numpy as np

from ...common.errors import ValidationError

PRINCIPAL_POINT_MARGIN = 0.1
"""The principal point may lie this share of the image's width (height) from its centre."""
FOV_RANGE_DEG = (10.0, 150.0)
"""A focal length must give a horizontal field of view in this range for the image's width."""
ASPECT_TOLERANCE = 0.2
"""fx and fy may differ by this share (pixels are about square)."""
RESCALE_TOLERANCE = 0.02
"""With ``rescale_k``, the width and height ratios between the images and K's size must agree this well."""
IMAGE_TOLERANCE = 0.02
"""A projected workspace corner may lie this share of the image size outside it."""
MIN_WORKSPACE_SPAN = 0.05
"""The projected workspace must span at least this share of the image's width or height."""

AGREEMENT_WIDTH = 160
"""The views are compared at this image width at most (larger images are reduced first)."""
MAX_POINTS = 600_000
FOREGROUND_DISTANCE = 40.0
"""A pixel whose colour, normalised by the table's, lies this far (0-255 RGB) from it shows an object."""
COLOUR_TOLERANCE = 40.0
MIN_FOREGROUND_PX = 30
"""Fewer object pixels than this in a view (at the comparison width): the views are not compared."""
ORDER_MARGIN = 0.15
"""Another image order must explain this much more of the object pixels (mean share) to be refused."""
FOCAL_SCALES = np.round(np.arange(0.8, 1.2501, 0.025), 3)
FOCAL_MIN_ERROR = 0.05
FOCAL_MARGIN = 0.05
"""Another focal length of one camera must explain this much more of its object pixels to be refused."""


def k_image_size(K: np.ndarray) -> tuple[int, int]:
    """The (H, W) whose centre is K's principal point (OpenCV pixel centres: cx = (W - 1) / 2)."""
    return int(round(2 * K[1, 2] + 1)), int(round(2 * K[0, 2] + 1))


def check_k_for_images(
    K: np.ndarray,
    size: tuple[int, int],
    where: str,
    *,
    k_sizes: Sequence[tuple[int, int]] | None = None,
    rescale_k: bool = False,
    log: Callable[[str], None] | None = None,
) -> np.ndarray:
    """K (V, 3, 3) checked against images of ``size`` (H, W); returns K, scaled to that size when
    ``rescale_k`` is given and K is another size's (``k_sizes``: the camera file's width/height, else
    the size whose centre is the principal point)."""
    h, w = size
    K = np.array(K, dtype=np.float64)
    for i, k in enumerate(K):
        kh, kw = k_sizes[i] if k_sizes is not None else k_image_size(k)
        # without width/height, K is another size's when its principal point is the centre of a
        # uniformly scaled image
        other = k_sizes is not None or (_pp_off(k, size) is not None and abs((w / kw) / (h / kh) - 1) <= 0.05)
        if other:
            if (kh, kw) != (h, w) and rescale_k:
                sx, sy = w / kw, h / kh
                if abs(sx / sy - 1) > RESCALE_TOLERANCE:
                    raise ValidationError(
                        f"{where}: camera {i + 1}'s K is for {kw}x{kh} px images, the image is {w}x{h}: "
                        f"the width and height ratios differ ({sx:.3f} vs {sy:.3f}), so --rescale-k cannot scale it",
                        hint="a cropped image needs its own K (intrinsics)",
                    )
                K[i] = scale_k(k, sx, sy)
                if log is not None:
                    log(
                        f"observation: camera {i + 1}'s K scaled from {kw}x{kh} to the images' {w}x{h} px (--rescale-k)"
                    )
            elif (kh, kw) != (h, w):
                raise ValidationError(
                    f"{where}: camera {i + 1}'s image is {w}x{h} px but its K is for {kw}x{kh} px images "
                    f"(principal point ({k[0, 2]:.1f}, {k[1, 2]:.1f}))",
                    hint="give the K of these images (field 'intrinsics'), or pass --rescale-k to scale K to them",
                )
        off = _pp_off(K[i], size)
        if off is not None:
            raise ValidationError(
                f"{where}: camera {i + 1}'s principal point ({K[i, 0, 2]:.1f}, {K[i, 1, 2]:.1f}) is {off} from "
                f"the centre of its {w}x{h} px image (at most {PRINCIPAL_POINT_MARGIN:.0%} of the size)",
                hint="check K (field 'intrinsics'): cx, cy in pixels of these images",
            )
        fx, fy = K[i, 0, 0], K[i, 1, 1]
        lo, hi = (w / (2 * math.tan(math.radians(a) / 2)) for a in FOV_RANGE_DEG[::-1])
        if not lo <= fx <= hi:
            fov = math.degrees(2 * math.atan(w / (2 * fx)))
            raise ValidationError(
                f"{where}: camera {i + 1}'s focal length fx = {fx:.4g} px gives a {fov:.1f}° field of view "
                f"for its {w} px wide image (plausible: {lo:.0f}-{hi:.0f} px)",
                hint="check K (field 'intrinsics'): focal lengths in pixels of these images, not millimetres",
            )
        if abs(fy / fx - 1) > ASPECT_TOLERANCE:
            raise ValidationError(
                f"{where}: camera {i + 1}'s focal lengths differ by {abs(fy / fx - 1):.0%} "
                f"(fx = {fx:.1f}, fy = {fy:.1f} px)",
                hint="check K (field 'intrinsics'): fx = K[0,0] and fy = K[1,1] of one camera",
            )
    return K


def _pp_off(k: np.ndarray, size: tuple[int, int]) -> str | None:
    h, w = size
    dx, dy = k[0, 2] - (w - 1) / 2, k[1, 2] - (h - 1) / 2
    if abs(dx) <= PRINCIPAL_POINT_MARGIN * w and abs(dy) <= PRINCIPAL_POINT_MARGIN * h:
        return None
    return f"({dx:+.1f}, {dy:+.1f}) px"


def scale_k(k: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """K of the same camera with images scaled by (sx, sy) (OpenCV pixel centres: c' = (c + 0.5) s - 0.5)."""
    k = np.array(k, dtype=np.float64)
    k[0, 0] *= sx
    k[0, 1] *= sx
    k[1, 1] *= sy
    k[0, 2] = (k[0, 2] + 0.5) * sx - 0.5
    k[1, 2] = (k[1, 2] + 0.5) * sy - 0.5
    return k


def _corners(workspace) -> np.ndarray:
    low, high = (np.asarray(a, dtype=np.float64) for a in workspace)
    return np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1]) for z in (low[2], high[2])])


def _sees(K: np.ndarray, E: np.ndarray, size: tuple[int, int], corners: np.ndarray) -> tuple[int, float, float]:
    """(corners behind the camera, px the farthest corner lies outside the image beyond the
    tolerance, the projected box's span as a share of the image)."""
    h, w = size
    cam = corners @ E[:3, :3].T + E[:3, 3]
    behind = int((cam[:, 2] <= 1e-6).sum())
    if behind:
        return behind, math.inf, 0.0
    uv = cam @ K.T
    uv = uv[:, :2] / uv[:, 2:]
    tol = IMAGE_TOLERANCE * np.array([w, h])
    outside = np.maximum(np.maximum(-0.5 - tol - uv, uv - (np.array([w, h]) - 0.5 + tol)), 0).max()
    span = float(((uv.max(0) - uv.min(0)) / np.array([w, h])).max())
    return 0, float(outside), span


def _all_see(K: np.ndarray, E: np.ndarray, size: tuple[int, int], corners: np.ndarray) -> bool:
    return all(
        (lambda r: r[0] == 0 and r[1] == 0 and r[2] >= MIN_WORKSPACE_SPAN)(_sees(K[i], E[i], size, corners))
        for i in range(len(K))
    )


def _inverse(E: np.ndarray) -> np.ndarray:
    return np.stack([np.linalg.inv(e) for e in E])


def check_sees_workspace(
    K: np.ndarray, E: np.ndarray, image_size: tuple[int, int], workspace, convention: str | None = None
) -> None:
    """Every corner of the workspace box in front of every camera and inside its image (2 %
    tolerance), the box spanning at least 5 % of it; otherwise which camera, by how much, and the
    field whose change would explain it (the extrinsics convention, the pairing of K with the poses,
    millimetres)."""
    corners = _corners(workspace)
    h, w = image_size
    for i in range(len(K)):
        behind, outside, span = _sees(K[i], E[i], image_size, corners)
        if behind == 0 and outside == 0 and span >= MIN_WORKSPACE_SPAN:
            continue
        if behind:
            what = f"{behind} of the workspace's 8 corners lie behind it"
        elif outside:
            what = (
                f"a workspace corner projects {outside:.1f} px beyond its {w}x{h} px image's "
                f"{IMAGE_TOLERANCE:.0%} margin"
            )
        else:
            what = f"the workspace spans only {span:.1%} of its image"
        other = {"world_to_camera": "camera_to_world", "camera_to_world": "world_to_camera"}.get(convention or "")
        if other and _all_see(K, _inverse(E), image_size, corners):
            fix, field = f'with "extrinsics": "{other}" every camera sees it', "extrinsics (the convention)"
        elif any(
            _all_see(K[list(p)], E, image_size, corners)
            for p in itertools.permutations(range(len(K)))
            if list(p) != list(range(len(K)))
        ):
            fix, field = (
                "with K in another camera order every camera sees it",
                "intrinsics (the camera order of K and poses)",
            )
        elif (s := _focal_fix(K, E, image_size, corners, i)) is not None:
            fix = f"with camera {i + 1}'s focal lengths {s:.1%} of these every camera sees it (too long?)"
            field = "intrinsics (K, the focal lengths)"
        elif _all_see(K, _scale_translation(E, 1e-3), image_size, corners) or span < MIN_WORKSPACE_SPAN:
            fix, field = "the poses' translations look like millimetres", "poses (units: metres)"
        else:
            fix, field = (
                "no other convention, order or unit explains it",
                "poses (extrinsics), intrinsics (K) and workspace",
            )
        raise ValidationError(
            f"camera {i + 1} does not see the workspace: {what}; {fix}",
            hint=f"check field {field} (docs/OBSERVATION.md)",
        )


def _focal_fix(K: np.ndarray, E: np.ndarray, size: tuple[int, int], corners: np.ndarray, i: int) -> float | None:
    """The shrink of camera i's focal lengths nearest 1 (of FOCAL_SCALES) with which every camera sees the
    workspace, or None."""
    for s in sorted((s for s in FOCAL_SCALES if s < 1), reverse=True):
        k = K.copy()
        k[i, 0, 0] *= s
        k[i, 1, 1] *= s
        if _all_see(k, E, size, corners):
            return float(s)
    return None


def _scale_translation(E: np.ndarray, s: float) -> np.ndarray:
    E = E.copy()
    E[:, :3, 3] *= s
    return E


# --- the views agree -------------------------------------------------------------------------------


def _footprint(K: np.ndarray, E: np.ndarray, size: tuple[int, int], corners: np.ndarray) -> np.ndarray:
    import cv2

    cam = corners @ E[:3, :3].T + E[:3, 3]
    uv = cam @ K.T
    uv = uv[:, :2] / uv[:, 2:]
    hull = cv2.convexHull(np.rint(uv).astype(np.int32))
    mask = np.zeros(size, np.uint8)
    cv2.fillConvexPoly(mask, hull, 1)
    return mask.astype(bool)


class _Views:
    """The images at the comparison width, their object masks, and the workspace's grid points."""

    def __init__(self, rgb: np.ndarray, K: np.ndarray, E: np.ndarray, workspace) -> None:
        import cv2

        v, h, w = rgb.shape[:3]
        s = min(1.0, AGREEMENT_WIDTH / w)
        if s < 1:
            size = (max(1, round(h * s)), AGREEMENT_WIDTH)
            rgb = np.stack([cv2.resize(im, size[::-1], interpolation=cv2.INTER_AREA) for im in rgb])
            K = np.stack([scale_k(k, size[1] / w, size[0] / h) for k in K])
            h, w = size
        self.h, self.w, self.K, self.E = h, w, K, E
        corners = _corners(workspace)
        rgb = rgb.astype(np.float32)
        self.fg, self.rgb = [], []
        for i in range(v):
            foot = _footprint(K[i], E[i], (h, w), corners)
            table = np.median(rgb[i][foot], axis=0) if foot.any() else np.median(rgb[i].reshape(-1, 3), axis=0)
            norm = rgb[i] * (128.0 / np.maximum(table, 1.0))  # a white balance per camera
            self.rgb.append(norm)
            self.fg.append(foot & (np.linalg.norm(norm - 128.0, axis=-1) > FOREGROUND_DISTANCE))
        low, high = (np.asarray(a, dtype=np.float64) for a in workspace)
        centre = (low + high) / 2
        px = min(float((E[i, :3, :3] @ centre + E[i, :3, 3])[2] / K[i, 0, 0]) for i in range(v))
        step = 0.8 * px
        while np.prod(np.ceil((high - low) / step)) > MAX_POINTS:
            step *= 1.2
        axes = [np.arange(lo + step / 2, hi, step) for lo, hi in zip(low, high, strict=True)]
        self.points = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        self.uv = []  # per camera: (P, 2) float pixel coordinates
        for i in range(v):
            cam = self.points @ E[i, :3, :3].T + E[i, :3, 3]
            uv = cam @ K[i].T
            self.uv.append(uv[:, :2] / np.maximum(uv[:, 2:], 1e-9))

    @property
    def foreground_px(self) -> list[int]:
        return [int(f.sum()) for f in self.fg]

    def sample(self, uv: np.ndarray, image: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(object-pixel flag, colour, flat pixel index) of image ``image`` at ``uv``; off-image points
        count as no object."""
        u, v = np.rint(uv[:, 0]).astype(np.int64), np.rint(uv[:, 1]).astype(np.int64)
        inside = (u >= 0) & (u < self.w) & (v >= 0) & (v < self.h)
        u, v = np.clip(u, 0, self.w - 1), np.clip(v, 0, self.h - 1)
        return inside & self.fg[image][v, u], self.rgb[image][v, u], v * self.w + u

    def agreement(
        self, samples: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]], images: Sequence[int]
    ) -> list[float]:
        """Per camera: the share of its image's object pixels that colour-consistent points of the
        workspace, seen as objects by every camera, explain (``samples``: `sample` per camera)."""
        hull = np.logical_and.reduce([s[0] for s in samples])
        cols = np.stack([s[1][hull] for s in samples])
        consistent = np.linalg.norm(cols - cols.mean(0), axis=-1).max(0) < COLOUR_TOLERANCE
        idx = np.flatnonzero(hull)[consistent]
        return [len(np.unique(s[2][idx])) / max(int(self.fg[j].sum()), 1) for s, j in zip(samples, images, strict=True)]

    def order_scores(self) -> dict[tuple[int, ...], list[float]]:
        """Per image order (image j seen through camera i's calibration as order[i]): `agreement`."""
        v = len(self.uv)
        grid = [[self.sample(self.uv[i], j) for j in range(v)] for i in range(v)]
        return {p: self.agreement([grid[i][p[i]] for i in range(v)], p) for p in itertools.permutations(range(v))}

    def focal_scores(self, i: int) -> list[float]:
        """Camera i's `agreement` with its focal lengths scaled by each of FOCAL_SCALES."""
        v = len(self.uv)
        others = [self.sample(self.uv[j], j) for j in range(v) if j != i]
        keep = np.logical_and.reduce([s[0] for s in others])
        others = [(s[0][keep], s[1][keep], s[2][keep]) for s in others]
        c = self.K[i, :2, 2]
        uv = self.uv[i][keep]
        out = []
        for s in FOCAL_SCALES:
            mine = self.sample(c + s * (uv - c), i)
            out.append(self.agreement([mine, *others], [i, *[j for j in range(v) if j != i]])[0])
        return out


def check_views_agree(
    rgb: np.ndarray,
    K: np.ndarray,
    E: np.ndarray,
    workspace,
    names: Sequence[str],
    *,
    log: Callable[[str], None] | None = None,
) -> list[float] | None:
    """Refuses images in another order than the cameras', or one camera's focal length off by 5-25 %,
    when that other order or focal length explains the images' object pixels clearly better. Returns
    each camera's share of explained object pixels, or None when the views hold too few object pixels
    to be compared (``log`` says so)."""
    v = rgb.shape[0]
    if v < 2:
        return None
    views = _Views(rgb, K, E, workspace)
    if min(views.foreground_px) < MIN_FOREGROUND_PX:
        if log is not None:
            log(
                f"observation: too few object pixels ({views.foreground_px}) to compare the views; "
                "the image order and each camera's focal length were not checked against the images"
            )
        return None
    scores = views.order_scores()
    identity = tuple(range(v))
    given = scores[identity]
    best = max(scores, key=lambda p: float(np.mean(scores[p])))
    gain = float(np.mean(scores[best]) - np.mean(given))
    if best != identity and gain >= ORDER_MARGIN:
        order = [names[j] for j in best]
        raise ValidationError(
            f"the images look to be in another camera order: as {order} they explain "
            f"{np.mean(scores[best]):.0%} of the object pixels, as given {np.mean(given):.0%}",
            hint="check field 'images' (the camera order: one image file per pose, in the order of 'poses')",
        )
    worst = None  # (gain, camera, scale, explained)
    for i in range(v):
        focal = views.focal_scores(i)
        k = int(np.argmax(focal))
        s = float(FOCAL_SCALES[k])
        g = focal[k] - focal[int(np.argmin(np.abs(FOCAL_SCALES - 1)))]
        if abs(s - 1) >= FOCAL_MIN_ERROR and g >= FOCAL_MARGIN and (worst is None or g > worst[0]):
            worst = (g, i, s, focal[k])
    if worst is not None:
        g, i, s, explained = worst
        direction = "short" if s > 1 else "long"
        raise ValidationError(
            f"camera {i + 1}'s focal length looks {abs(1 - 1 / s):.0%} too {direction}: its image agrees "
            f"with the other views best with fx, fy x {s:.3f} ({given[i]:.0%} -> {explained:.0%} of its "
            "object pixels explained)",
            hint=f"check camera {i + 1}'s K (field 'intrinsics'), then the others': a focal length too long "
            "in one camera can look like one too short in another",
        )
    if log is not None:
        log(
            f"observation: the views agree (object pixels explained per camera: {', '.join(f'{a:.0%}' for a in given)})"
        )
    return given
