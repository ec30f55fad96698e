"""``datasets show``: a dataset summary, one scene's summary, and the three-camera PNG of a scene."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..common.errors import UsageError
from ..common.outputs import output_path
from ..sim.cameras import project_points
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


AXIS_LEN_M = 0.05  # the drawn world axes: 5 cm each
AXIS_RGB = ((230, 40, 40), (40, 200, 40), (60, 110, 255))  # x red, y green, z blue
TITLE_H = 34
FONT = cv2.FONT_HERSHEY_SIMPLEX


def _axes_origin(scene: Scene, workspace: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray | None:
    """A table point near a workspace corner whose 5 cm axes every camera sees (None if none does)."""
    if workspace is None:
        return None
    low, high = (np.asarray(a, dtype=np.float64) for a in workspace)
    _, h, w, _ = scene.rgb.shape
    inset = 0.03
    for x in (low[0] + inset, high[0] - inset - AXIS_LEN_M):
        for y in (low[1] + inset, high[1] - inset - AXIS_LEN_M):
            o = np.array([x, y, 0.0])
            pts = np.stack([o, *(o + AXIS_LEN_M * np.eye(3))])
            if all(
                np.all((uv >= 0) & (uv <= [w - 1, h - 1]))
                for uv in (project_points(pts, scene.intrinsics[c], scene.extrinsics[c]) for c in range(3))
            ):
                return o
    return None


def _text(img: np.ndarray, text: str, org: tuple[int, int], scale: float, color=(255, 255, 255)) -> None:
    """Text on a dark box: legible on any background."""
    (tw, th), base = cv2.getTextSize(text, FONT, scale, 1)
    x, y = org
    cv2.rectangle(img, (x - 2, y - th - 3), (x + tw + 2, y + base), (30, 30, 30), -1)
    cv2.putText(img, text, org, FONT, scale, color, 1, cv2.LINE_AA)


def _legend_bar(width: int, axes_drawn: bool) -> np.ndarray:
    """White strip under the panels naming every mark."""
    bar = np.full((34, width, 3), 255, np.uint8)
    x = 8
    stripes = np.full((16, 28, 3), 200, np.uint8)
    r, c = np.indices(stripes.shape[:2])
    stripes[((r + c) // 3) % 2 == 0] = 255
    stripes[((r + c) // 3) % 2 == 1] = (120, 120, 120)
    items = [
        ("stripes", "white stripes: valid-grasp mask (top-face pixels)"),
        ("face", "cyan outline: top face (ground truth)"),
        ("grasp", "magenta circle + cross: demonstrated grasp"),
    ]
    if axes_drawn:
        items.append(("axes", f"world axes x / y / z, {AXIS_LEN_M * 100:.0f} cm each"))
    for kind, text in items:
        if kind == "stripes":
            bar[9:25, x : x + 28] = stripes
        elif kind == "face":
            cv2.rectangle(bar, (x + 2, 10), (x + 26, 24), FACE_COLOR, 2, cv2.LINE_AA)
        elif kind == "grasp":
            cv2.circle(bar, (x + 14, 17), 7, GRASP_COLOR, 2, cv2.LINE_AA)
            cv2.drawMarker(bar, (x + 14, 17), GRASP_COLOR, cv2.MARKER_CROSS, 14, 2, cv2.LINE_AA)
        else:
            for i, col in enumerate(AXIS_RGB):
                cv2.line(bar, (x + 2 + 9 * i, 24), (x + 2 + 9 * i, 10), col, 3)
        cv2.putText(bar, text, (x + 34, 22), FONT, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        x += 34 + cv2.getTextSize(text, FONT, 0.45, 1)[0][0] + 22
    return bar


def render_scene_png(
    scene: Scene, *, title: str | None = None, workspace: tuple[np.ndarray, np.ndarray] | None = None
) -> np.ndarray:
    """The three cameras side by side under a title bar, with a legend strip below (RGB uint8):
    valid-mask pixels tinted with white diagonal stripes (objects of any colour stay recognisable),
    top faces outlined cyan, the demonstrated grasp as a magenta cross and circle, and (given the
    workspace) the world axes, 5 cm each, on the table near a workspace corner."""
    _, h, w, _ = scene.rgb.shape
    s = max(1, round(TARGET_CAMERA_WIDTH / w))
    origin = _axes_origin(scene, workspace)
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
            cv2.polylines(big, [to_big(project_points(quad, K, E))], True, FACE_COLOR, 1, cv2.LINE_AA)
        if origin is not None:
            ends = to_big(project_points(np.stack([origin, *(origin + AXIS_LEN_M * np.eye(3))]), K, E))
            for i, (col, name) in enumerate(zip(AXIS_RGB, "xyz", strict=True)):
                cv2.arrowedLine(
                    big, tuple(map(int, ends[0])), tuple(map(int, ends[i + 1])), col, 2, cv2.LINE_AA, 0, 0.2
                )
                org = (int(ends[i + 1][0]) + 3, int(ends[i + 1][1]) - 3)
                cv2.putText(big, name, org, FONT, 0.55, col, 2, cv2.LINE_AA)
        u, v = to_big(project_points(scene.grasp_x[None], K, E))[0]
        r = max(6, 3 * s)
        cv2.circle(big, (int(u), int(v)), r, GRASP_COLOR, 2, cv2.LINE_AA)
        cv2.drawMarker(big, (int(u), int(v)), GRASP_COLOR, cv2.MARKER_CROSS, 2 * r, 2, cv2.LINE_AA)
        _text(big, f"{CAMERA_NAMES[cam]} camera", (8, 22), 0.6)
        panels.append(big)
        if cam < 2:
            panels.append(np.full((h * s, 4, 3), 255, np.uint8))  # white gutter
    picture = np.concatenate(panels, axis=1)
    head = np.full((TITLE_H, picture.shape[1], 3), 255, np.uint8)
    if title:
        cv2.putText(head, title, (8, 23), FONT, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([head, picture, _legend_bar(picture.shape[1], origin is not None)], axis=0)


def scene_title(ds: Dataset, index: int, scene: Scene) -> str:
    return (
        f"{ds.ref} scene {index}: episode {scene.episode}, removal step {scene.step}, "
        f"{scene.obj_count} object(s); image {scene.rgb.shape[2]}x{scene.rgb.shape[1]} px"
    )


def write_scene_png(ds: Dataset, index: int, out: Path) -> tuple[int, int]:
    """Write the picture of scene ``index`` to ``out`` atomically; returns its (height, width)."""
    if out.suffix.lower() != ".png":
        raise UsageError(f"--png {out} must end in .png")
    scene = get_scene(ds, index)
    if index < 0:
        index += len(ds)
    picture = render_scene_png(scene, title=scene_title(ds, index, scene), workspace=tuple(ds.workspace))
    ok, buf = cv2.imencode(".png", cv2.cvtColor(picture, cv2.COLOR_RGB2BGR))
    if not ok:
        raise UsageError(f"could not encode {out} as PNG")
    try:
        with output_path(out, "--png") as tmp:
            tmp.write_bytes(buf.tobytes())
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
