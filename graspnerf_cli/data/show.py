"""``datasets show``: a dataset summary, one scene's summary, and the three-camera PNG of a scene."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..common.atomic import write_bytes_atomic
from ..common.errors import UsageError
from .reader import Dataset, Scene

CAMERA_NAMES = ("front", "left", "right")
MASK_TINT = np.array([255, 255, 255], dtype=np.float32)  # white stripes: visible on every object colour
GRASP_COLOR = (255, 0, 255)  # RGB magenta
FACE_COLOR = (0, 220, 255)  # RGB cyan: top-face outlines
TARGET_CAMERA_WIDTH = 480  # px per upscaled camera image


def dataset_summary(ds: Dataset) -> dict[str, Any]:
    m = ds.manifest
    c = m.config
    return {
        "ref": ds.ref,
        "path": str(ds.path),
        "task": c.task,
        "set": c.set,
        "split": c.split,
        "seed": c.seed,
        "episodes": m.totals.episodes,
        "scenes": m.totals.scenes,
        "shards": len(m.shards),
        "bytes": m.totals.bytes,
        "image_size": list(c.sim.image_size),
        "renderer": c.sim.renderer,
        "workspace": {"low": list(c.sim.workspace.low), "high": list(c.sim.workspace.high)},
        "fingerprint": ds.fingerprint,
        "generator_version": m.generator_version,
        "schema_version": m.schema_version,
        "created_at": m.created_at,
    }


def scene_summary(ds: Dataset, index: int) -> dict[str, Any]:
    s = get_scene(ds, index)
    from ..sim.random_objects import FAMILIES, RANDOM_SHAPE_BASE, family_name

    names = {c.index: c.name for c in ds.manifest.catalog}
    names.update({RANDOM_SHAPE_BASE + f: family_name(RANDOM_SHAPE_BASE + f) for f in range(len(FAMILIES))})
    objects = [
        {
            "slot": j,
            "name": names.get(int(s.obj_shape[j]), str(int(s.obj_shape[j]))),
            "position": [round(float(v), 4) for v in s.obj_position[j]],
            "yaw": round(float(s.obj_yaw[j]), 4),
            "height": round(float(s.obj_height[j]), 4),
        }
        for j in range(len(s.obj_shape))
        if s.obj_shape[j] >= 0
    ]
    return {
        "scene": index,
        "episode": s.episode,
        "step": s.step,
        "obj_count": s.obj_count,
        "objects": objects,
        "grasp_object": s.grasp_object,
        "grasp_x": [round(float(v), 4) for v in s.grasp_x],
        "valid_pixels_per_camera": [int(m.sum()) for m in s.valid_mask],
    }


def get_scene(ds: Dataset, index: int) -> Scene:
    if not -len(ds) <= index < len(ds):
        raise UsageError(f"--scene {index} is out of range", hint=f"{ds.ref} has scenes 0..{len(ds) - 1}")
    return ds[index]


def project(points: np.ndarray, K: np.ndarray, E: np.ndarray) -> np.ndarray:
    """World points (N, 3) -> pixels (N, 2) as (u = column, v = row), with OpenCV's convention."""
    rvec, _ = cv2.Rodrigues(np.ascontiguousarray(E[:3, :3], dtype=np.float64))
    uv, _ = cv2.projectPoints(
        np.asarray(points, np.float64).reshape(-1, 1, 3), rvec, E[:3, 3].astype(np.float64), K.astype(np.float64), None
    )
    return uv.reshape(-1, 2)


def render_scene_png(scene: Scene) -> np.ndarray:
    """The three cameras side by side (H*s, 3*W*s + 8, 3) uint8 RGB: valid-mask pixels tinted with white
    diagonal stripes (objects of any colour stay recognisable), top faces outlined cyan, the
    demonstrated grasp as a magenta cross and circle."""
    _, h, w, _ = scene.rgb.shape
    s = max(1, round(TARGET_CAMERA_WIDTH / w))
    panels = []
    for cam in range(3):
        big = cv2.resize(scene.rgb[cam], (w * s, h * s), interpolation=cv2.INTER_NEAREST).astype(np.float32)
        mask = cv2.resize(scene.valid_mask[cam].astype(np.uint8), (w * s, h * s), interpolation=cv2.INTER_NEAREST)
        rows, cols = np.indices(mask.shape)
        stripes = (mask > 0) & (((rows + cols) // 3) % 2 == 0)
        big[stripes] = 0.4 * big[stripes] + 0.6 * MASK_TINT
        big = np.ascontiguousarray(big.astype(np.uint8))
        K, E = scene.intrinsics[cam], scene.extrinsics[cam]

        def to_big(uv: np.ndarray) -> np.ndarray:
            # pixel centres: integer u is the centre of column u, so it maps to (u + 0.5) * s - 0.5
            return np.round((uv + 0.5) * s - 0.5).astype(np.int32)

        for quad in scene.top_face_polygons():
            cv2.polylines(big, [to_big(project(quad, K, E))], True, FACE_COLOR, 1, cv2.LINE_AA)
        u, v = to_big(project(scene.grasp_x[None], K, E))[0]
        r = max(6, 3 * s)
        cv2.circle(big, (int(u), int(v)), r, GRASP_COLOR, 2, cv2.LINE_AA)
        cv2.drawMarker(big, (int(u), int(v)), GRASP_COLOR, cv2.MARKER_CROSS, 2 * r, 2, cv2.LINE_AA)
        cv2.putText(big, CAMERA_NAMES[cam], (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(big, CAMERA_NAMES[cam], (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
        panels.append(big)
        if cam < 2:
            panels.append(np.full((h * s, 4, 3), 255, np.uint8))  # white gutter
    return np.concatenate(panels, axis=1)


def write_scene_png(ds: Dataset, index: int, out: Path) -> tuple[int, int]:
    """Write the picture of scene ``index`` to ``out`` atomically; returns its (height, width)."""
    if out.suffix.lower() != ".png":
        raise UsageError(f"--png {out} must end in .png")
    picture = render_scene_png(get_scene(ds, index))
    ok, buf = cv2.imencode(".png", cv2.cvtColor(picture, cv2.COLOR_RGB2BGR))
    if not ok:
        raise UsageError(f"could not encode {out} as PNG")
    try:
        write_bytes_atomic(out, buf.tobytes())
    except OSError as exc:
        raise UsageError(f"cannot write {out}: {exc.strerror}", hint="choose another --png path") from exc
    return picture.shape[0], picture.shape[1]


def store_listing(store: Path) -> list[dict[str, Any]]:
    """One row per complete version in the store (newest last per name); a broken manifest is listed too."""
    from ..common.errors import ValidationError
    from .manifest import load_manifest
    from .store import MANIFEST_NAME, complete_versions, dataset_names, version_dir

    rows = []
    for name in dataset_names(store):
        for k in complete_versions(store, name):
            path = version_dir(store, name, k)
            try:
                m = load_manifest(path / MANIFEST_NAME)
            except ValidationError as exc:
                rows.append({"ref": f"{name}@v{k}", "path": str(path), "error": exc.one_line()})
                continue
            c = m.config
            rows.append(
                {
                    "ref": f"{name}@v{k}",
                    "path": str(path),
                    "task": c.task,
                    "set": c.set,
                    "split": c.split,
                    "seed": c.seed,
                    "scenes": m.totals.scenes,
                    "image_size": list(c.sim.image_size),
                    "bytes": m.totals.bytes,
                    "created_at": m.created_at,
                }
            )
    return rows
