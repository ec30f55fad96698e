"""An observation that is not in a dataset: what a user with a real robot runs `optimize` on.

Given as files (``--observation`` repeated):
- image files (.png/.jpg/.jpeg, read with OpenCV, any number of views, in camera order) plus one
  camera file, .json or .npz, with ``intrinsics`` (V, 3, 3) and ``extrinsics`` (V, 4, 4)
  world-to-camera (OpenCV convention, as in a dataset), and optionally ``workspace``
  ({"low": [x, y, z], "high": [x, y, z]} in JSON; ``workspace_low``/``workspace_high`` in npz);
- or one .npz holding ``rgb`` (V, H, W, 3) uint8 as well.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..common.errors import UsageError, ValidationError

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg"}
CAMERA_SUFFIXES = {".json", ".npz"}


@dataclass(frozen=True)
class Observation:
    """rgb (V, H, W, 3) uint8, intrinsics (V, 3, 3), extrinsics (V, 4, 4) world-to-camera, and the
    workspace (low (3,), high (3,)) when the camera file gives one."""

    rgb: np.ndarray
    intrinsics: np.ndarray
    extrinsics: np.ndarray
    workspace: tuple[np.ndarray, np.ndarray] | None
    sources: tuple[str, ...]

    @property
    def views(self) -> int:
        return int(self.rgb.shape[0])


def _read_image(path: Path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise UsageError(f"cannot read image {path}", hint="give a PNG or JPG file")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)  # OpenCV reads BGR; the model sees RGB


def _read_cameras(path: Path) -> dict[str, np.ndarray]:
    if path.suffix.lower() == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: np.asarray(z[k]) for k in z.files}
        except (OSError, ValueError) as exc:
            raise UsageError(f"cannot read {path}: {exc}", hint="give an .npz written by numpy.savez") from exc
        if "workspace_low" in data and "workspace_high" in data:
            data["workspace"] = np.stack([data.pop("workspace_low"), data.pop("workspace_high")])
        return data
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise UsageError(f"cannot read {path}: {exc}", hint="give a JSON file with intrinsics and extrinsics") from exc
    if not isinstance(raw, dict):
        raise ValidationError(f"{path}: expected a JSON object with 'intrinsics' and 'extrinsics'")
    data = {k: np.asarray(raw[k], dtype=np.float64) for k in ("intrinsics", "extrinsics") if k in raw}
    ws = raw.get("workspace")
    if ws is not None:
        try:
            data["workspace"] = np.asarray([ws["low"], ws["high"]], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValidationError(f"{path}: field 'workspace' must be {{'low': [x,y,z], 'high': [x,y,z]}}") from exc
    return data


def _check_shape(name: str, arr: np.ndarray, shape: tuple[int, ...], path: Path) -> np.ndarray:
    arr = np.asarray(arr, dtype=np.float64)
    if arr.ndim == len(shape) - 1:
        arr = arr[None]  # one camera given without the view axis
    if arr.shape[1:] != shape[1:] or (shape[0] > 0 and arr.shape[0] != shape[0]):
        want = "x".join("V" if s < 0 else str(s) for s in shape)
        raise ValidationError(f"{path}: field '{name}' has shape {arr.shape}, expected ({want})")
    if not np.all(np.isfinite(arr)):
        raise ValidationError(f"{path}: field '{name}' holds NaN or infinite values")
    return arr


def load_observation(files: list[Path]) -> Observation:
    """Images + one camera file (or one .npz with rgb) -> Observation; bad input is a one-line error."""
    files = [Path(f) for f in files]
    for f in files:
        if not f.is_file():
            raise UsageError(f"observation file {f} does not exist")
    images = [f for f in files if f.suffix.lower() in IMAGE_SUFFIXES]
    cams = [f for f in files if f.suffix.lower() in CAMERA_SUFFIXES]
    other = [f for f in files if f not in images and f not in cams]
    if other:
        raise UsageError(
            f"observation file {other[0]} is neither an image nor a camera file", hint="use .png/.jpg + .json/.npz"
        )
    if len(cams) != 1:
        raise UsageError(
            f"--observation needs exactly one camera file (.json or .npz), got {len(cams)}",
            hint="give K and extrinsics for every image",
        )
    cam_path = cams[0]
    data = _read_cameras(cam_path)
    if images:
        rgbs = [_read_image(f) for f in images]
        if len({r.shape for r in rgbs}) != 1:
            raise ValidationError(f"observation images differ in size: {sorted({r.shape for r in rgbs})}")
        rgb = np.stack(rgbs)
    elif "rgb" in data:
        rgb = np.asarray(data["rgb"])
        if rgb.ndim == 3:
            rgb = rgb[None]
        if rgb.ndim != 4 or rgb.shape[-1] != 3 or rgb.dtype != np.uint8:
            raise ValidationError(f"{cam_path}: field 'rgb' must be (V, H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    else:
        raise UsageError("--observation gave no images", hint="add PNG/JPG files or an 'rgb' array to the .npz")
    v = rgb.shape[0]
    for key in ("intrinsics", "extrinsics"):
        if key not in data:
            raise ValidationError(
                f"{cam_path}: field '{key}' is missing", hint="give K (V,3,3) and world-to-camera (V,4,4)"
            )
    K = _check_shape("intrinsics", data["intrinsics"], (v, 3, 3), cam_path)
    E = _check_shape("extrinsics", data["extrinsics"], (v, 4, 4), cam_path)
    ws = None
    if "workspace" in data:
        w = np.asarray(data["workspace"], dtype=np.float64)
        if w.shape != (2, 3) or not np.all(w[1] > w[0]):
            raise ValidationError(f"{cam_path}: field 'workspace' must have low < high in x, y and z")
        ws = (w[0], w[1])
    sources = tuple(str(f) for f in images) or (str(cam_path),)
    return Observation(rgb=rgb, intrinsics=K, extrinsics=E, workspace=ws, sources=sources)
