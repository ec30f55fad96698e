"""An observation that is not in a dataset: what a user with a real robot runs `optimize` on.

Given as files (``--observation`` repeated); the whole path is documented in docs/OBSERVATION.md:
- image files (.png/.jpg/.jpeg, read with OpenCV, any number of views, in the order the camera
  file's ``images`` names them, or as given with ``assume_order``) plus one camera file, .json or .npz, with
  ``extrinsics``: "world_to_camera" or "camera_to_world" (required: the convention of ``poses``),
  ``poses`` (V, 4, 4), the intrinsics as ``intrinsics`` (V, 3, 3) or ROS CameraInfo's flat ``K``
  (V, 9) or ``P`` (V, 12), optionally ``distortion`` (V, N) OpenCV coefficients (the images are then
  undistorted with cv2.undistort), and ``workspace`` ({"low": [x, y, z], "high": [x, y, z]} in JSON;
  ``workspace_low``/``workspace_high`` in npz), optionally ``width``/``height`` (the image size K is for);
- or one .npz holding ``rgb`` (V, H, W, 3) uint8 as well.

Before anything is optimised the geometry is checked: K upper-triangular with positive focal lengths
and fitting the images' size (`observation_checks`), R orthonormal with det +1, a finite workspace of
sane size, every corner of the workspace box in front of every camera and inside its image, and the
views agreeing on what they see. Then images of another size than the model's are resized to it, K
scaled to match.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...common.errors import UsageError, ValidationError
from .observation_checks import check_k_for_images, check_sees_workspace, check_views_agree, scale_k

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg"}
CONVENTIONS = ("world_to_camera", "camera_to_world")
OPENCV_DISTORTION_SIZES = (4, 5, 8, 12, 14)
"""How many distortion coefficients cv2.undistort takes per camera."""
MAX_WORKSPACE_M = 5.0  # a tabletop workspace: anything larger is a unit error (mm?) or a typo
MIN_WORKSPACE_M = 0.01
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
        for k in ("extrinsics", "images"):  # strings in an npz: 0-d / 1-d unicode arrays
            if k in data and data[k].dtype.kind == "U":
                data[k] = data[k].tolist()
        return data
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise UsageError(f"cannot read {path}: {exc}", hint="give a JSON file with intrinsics and extrinsics") from exc
    if not isinstance(raw, dict):
        raise ValidationError(f"{path}: expected a JSON object with 'intrinsics' and 'extrinsics'")
    data: dict = {}
    for k in ("intrinsics", "K", "P", "poses", "distortion"):
        if k in raw:
            try:
                data[k] = np.asarray(raw[k], dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValidationError(f"{path}: field '{k}' is not an array of numbers") from exc
    for k in ("extrinsics", "images", "width", "height"):
        if k in raw:
            data[k] = raw[k]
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


def _intrinsics(data: dict, v: int, path: Path) -> np.ndarray:
    """K (V, 3, 3) from ``intrinsics`` (V, 3, 3), ROS CameraInfo ``K`` (V, 9) or ``P`` (V, 12 / 3x4)."""
    if "intrinsics" in data:
        return _check_shape("intrinsics", data["intrinsics"], (v, 3, 3), path)
    if "K" in data:
        k = np.asarray(data["K"], dtype=np.float64)
        return _check_shape("K", k.reshape(*k.shape[:-1], 3, 3) if k.shape[-1:] == (9,) else k, (v, 3, 3), path)
    if "P" in data:
        p = np.asarray(data["P"], dtype=np.float64)
        p = _check_shape("P", p.reshape(*p.shape[:-1], 3, 4) if p.shape[-1:] == (12,) else p, (v, 3, 4), path)
        return np.ascontiguousarray(p[:, :, :3])  # a monocular P = [K' | 0]: K' of the rectified image
    raise ValidationError(
        f"{path}: no intrinsics", hint="give 'intrinsics' (V,3,3), or ROS CameraInfo 'K' (9) or 'P' (12)"
    )


def _check_intrinsics(K: np.ndarray, path: Path) -> None:
    for i, k in enumerate(K):
        if abs(k[1, 0]) + abs(k[2, 0]) + abs(k[2, 1]) > 1e-9 or abs(k[2, 2] - 1) > 1e-6:
            raise ValidationError(
                f"{path}: camera {i + 1}'s K is not upper-triangular with K[2,2] = 1: {k.tolist()}",
                hint="ROS K and P are row-major: [fx 0 cx, 0 fy cy, 0 0 1]",
            )
        if not (k[0, 0] > 0 and k[1, 1] > 0):
            raise ValidationError(f"{path}: camera {i + 1}'s focal lengths must be positive, got {k[0, 0]}, {k[1, 1]}")


def _world_to_camera(poses: np.ndarray, convention: object, path: Path) -> np.ndarray:
    if convention not in CONVENTIONS:
        raise ValidationError(
            f"{path}: field 'extrinsics' must say the convention of 'poses': "
            f'"world_to_camera" or "camera_to_world", got {convention!r}',
            hint="ROS tf and hand-eye calibration give camera_to_world (the camera's pose in the world)",
        )
    for i, T in enumerate(poses):
        R = T[:3, :3]
        if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-6):
            raise ValidationError(f"{path}: camera {i + 1}'s pose has last row {T[3].tolist()}, expected [0, 0, 0, 1]")
        if np.abs(R @ R.T - np.eye(3)).max() > 1e-3 or np.linalg.det(R) < 0:
            raise ValidationError(
                f"{path}: camera {i + 1}'s rotation is not orthonormal with det +1 (det {np.linalg.det(R):.4f})",
                hint="give a rigid transform in metres; a mirrored or scaled R is a calibration error",
            )
    if convention == "world_to_camera":
        return poses
    out = np.empty_like(poses)
    for i, T in enumerate(poses):
        R, t = T[:3, :3], T[:3, 3]
        out[i] = np.eye(4)
        out[i, :3, :3] = R.T
        out[i, :3, 3] = -R.T @ t
    return out


def _resize(rgb: np.ndarray, K: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Images to (h, w) and K scaled to match (OpenCV pixel centres: c' = (c + 0.5) s - 0.5)."""
    import cv2

    h, w = size
    H, W = rgb.shape[1:3]
    out = np.stack([cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA) for img in rgb])
    return out, np.stack([scale_k(k, w / W, h / H) for k in K])


def _order_images(images: list[Path], names: object, path: Path) -> list[Path]:
    """The images in the order the camera file's ``images`` lists them (by file name)."""
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ValidationError(f"{path}: field 'images' must be a list of image file names, one per camera")
    by_name = {f.name: f for f in images}
    missing = [n for n in names if Path(n).name not in by_name]
    if missing or len(names) != len(images):
        raise UsageError(
            f"the camera file names images {names} but --observation gave {[f.name for f in images]}",
            hint="give exactly the images the camera file lists",
        )
    return [by_name[Path(n).name] for n in names]


OBSERVATION_FOLDER_FILES = ("cameras.json", "cameras.npz")


def expand_observation(files: list[Path]) -> list[Path]:
    """``--observation DIR`` -> the camera file in DIR (cameras.json or cameras.npz) and the images its
    ``images`` field names, in that order; files are returned unchanged."""
    files = [Path(f) for f in files]
    if not any(f.is_dir() for f in files):
        return files
    if len(files) != 1:
        raise UsageError("--observation takes one folder, or image and camera files, not both")
    folder = files[0]
    cams = [folder / n for n in OBSERVATION_FOLDER_FILES if (folder / n).is_file()]
    if len(cams) != 1:
        raise UsageError(
            f"observation folder {folder} must hold exactly one of {', '.join(OBSERVATION_FOLDER_FILES)}",
            hint="see docs/OBSERVATION.md (graspnerf datasets export-observation writes such a folder)",
        )
    data = _read_cameras(cams[0])
    if cams[0].suffix == ".npz" and "rgb" in data and "images" not in data:
        return cams
    names = data.get("images")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise ValidationError(
            f"{cams[0]}: field 'images' must list the image files of the folder, one per camera, in camera order",
            hint='add e.g. "images": ["front.png", "left.png", "right.png"]',
        )
    return [folder / Path(n).name for n in names] + cams


def write_observation(
    folder: Path, rgb: np.ndarray, K: np.ndarray, E: np.ndarray, workspace, names: tuple[str, ...]
) -> Path:
    """An observation folder `load_observation` reads back: one PNG per view and cameras.json
    (world-to-camera poses, intrinsics, the images' names, the workspace). Written beside and renamed
    into place, so an interrupted export leaves no half folder."""
    import os
    import shutil
    import tempfile

    import cv2

    folder = Path(folder)
    if folder.exists():
        raise UsageError(f"--out {folder} already exists", hint="choose a new folder")
    images = [f"{n}.png" for n in names]
    doc = {
        "extrinsics": "world_to_camera",
        "images": images,
        "intrinsics": np.asarray(K, np.float64).tolist(),
        "poses": np.asarray(E, np.float64).tolist(),
        "workspace": {"low": [float(v) for v in workspace[0]], "high": [float(v) for v in workspace[1]]},
    }
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        for name, img in zip(images, rgb, strict=True):
            ok, buf = cv2.imencode(".png", cv2.cvtColor(np.asarray(img), cv2.COLOR_RGB2BGR))
            (tmp / name).write_bytes(buf.tobytes())
        (tmp / "cameras.json").write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp's folder is private; the observation is not
        os.rename(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder


def load_observation(
    files: list[Path],
    *,
    image_size: tuple[int, int] | None = None,
    log: Callable[[str], None] | None = None,
    assume_order: bool = False,
    rescale_k: bool = False,
) -> Observation:
    """Images + one camera file (or one .npz with rgb) -> Observation; bad input is a one-line error.

    ``image_size`` (H, W): the model's; images of another size are resized to it (K scaled), and
    ``log`` says so in one line. ``files`` may be one observation folder (`expand_observation`).
    Several image files need the camera file's ``images`` names unless ``assume_order`` (the order
    given is the cameras'); images of another size than K's are refused unless ``rescale_k`` (K is
    scaled to them). Then the checks of `observation_checks` run on the images as given."""
    images, cam_path = _observation_files(files)
    data = _read_cameras(cam_path)
    rgb, images = _observation_rgb(images, data, cam_path, assume_order)
    v = rgb.shape[0]
    _check_pose_fields(data, cam_path)
    K = _intrinsics(data, v, cam_path)
    _check_intrinsics(K, cam_path)
    K = check_k_for_images(
        K, rgb.shape[1:3], str(cam_path), k_sizes=_k_sizes(data, v, cam_path), rescale_k=rescale_k, log=log
    )
    E = _world_to_camera(_check_shape("poses", data["poses"], (v, 4, 4), cam_path), data["extrinsics"], cam_path)
    if "distortion" in data:
        rgb = _undistort(rgb, K, data["distortion"], cam_path, log)
    ws = _workspace(data, cam_path)
    if ws is not None:
        check_sees_workspace(K, E, rgb.shape[1:3], ws, convention=data["extrinsics"])
        names = [f.name for f in images] or [f"view {i + 1}" for i in range(v)]
        check_views_agree(rgb, K, E, ws, names, log=log)
    if image_size is not None and tuple(rgb.shape[1:3]) != tuple(image_size):
        H, W = rgb.shape[1:3]
        rgb, K = _resize(rgb, K, image_size)
        if log is not None:
            log(
                f"observation: resized {v} image(s) from {W}x{H} to the model's {image_size[1]}x{image_size[0]} px, K scaled to match"
            )
    sources = tuple(str(f) for f in images) or (str(cam_path),)
    return Observation(rgb=rgb, intrinsics=K, extrinsics=E, workspace=ws, sources=sources)


def _observation_files(files: list[Path]) -> tuple[list[Path], Path]:
    """The image files and the one camera file of ``--observation``."""
    files = expand_observation(files)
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
    return images, cams[0]


def _observation_rgb(
    images: list[Path], data: dict, cam_path: Path, assume_order: bool
) -> tuple[np.ndarray, list[Path]]:
    """(V, H, W, 3) uint8 from the image files, in the camera file's order ('images'), or its 'rgb' array;
    and the image files in that order."""
    if images and "images" in data:
        images = _order_images(images, data["images"], cam_path)
    elif len(images) > 1 and not assume_order:
        raise ValidationError(
            f"{cam_path}: field 'images' is missing, so the order of the {len(images)} images is a guess",
            hint='name them in the order of \'poses\', e.g. "images": ["front.png", "left.png", "right.png"], '
            "or pass --assume-order to take them in the order given",
        )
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
    return rgb, images


def _check_pose_fields(data: dict, cam_path: Path) -> None:
    """'extrinsics' (the convention's name) and 'poses' (the matrices) are both there."""
    if "extrinsics" in data and not isinstance(data["extrinsics"], str):
        raise ValidationError(
            f"{cam_path}: field 'extrinsics' must be \"world_to_camera\" or \"camera_to_world\"; the matrices go in 'poses'",
            hint="see docs/OBSERVATION.md",
        )
    for key, hint in (
        ("extrinsics", 'say "extrinsics": "world_to_camera" or "camera_to_world" (docs/OBSERVATION.md)'),
        ("poses", "give each camera's 4x4 pose, in the convention 'extrinsics' names"),
    ):
        if key not in data:
            raise ValidationError(f"{cam_path}: field '{key}' is missing", hint=hint)


def _undistort(
    rgb: np.ndarray, K: np.ndarray, distortion: object, cam_path: Path, log: Callable[[str], None] | None
) -> np.ndarray:
    """The images undistorted with the camera file's OpenCV coefficients (one row per camera)."""
    import cv2

    v = rgb.shape[0]
    try:
        D = np.asarray(distortion, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{cam_path}: field 'distortion' must be a list of numbers per camera") from exc
    if D.ndim == 1 and D.size % v == 0:
        D = D.reshape(v, -1)
    if D.ndim != 2 or D.shape[0] != v or D.shape[1] not in OPENCV_DISTORTION_SIZES:
        raise ValidationError(
            f"{cam_path}: field 'distortion' has shape {list(D.shape)}, expected [{v}, N]",
            hint="N = 4, 5, 8, 12 or 14 OpenCV coefficients per camera (k1 k2 p1 p2 [k3 ...])",
        )
    if not np.all(np.isfinite(D)):
        raise ValidationError(f"{cam_path}: field 'distortion' holds NaN or infinite values")
    rgb = np.stack([cv2.undistort(rgb[i], K[i], D[i]) for i in range(v)])
    if log is not None:
        log(f"observation: undistorted {v} image(s) with the camera file's distortion coefficients")
    return rgb


def _workspace(data: dict, cam_path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """The camera file's workspace box (low, high), checked to be a tabletop box; None when it gives none."""
    if "workspace" not in data:
        return None
    w = np.asarray(data["workspace"], dtype=np.float64)
    if w.shape != (2, 3) or not np.all(np.isfinite(w)) or not np.all(w[1] > w[0]):
        raise ValidationError(f"{cam_path}: field 'workspace' must be finite with low < high in x, y and z")
    ext = w[1] - w[0]
    if ext.max() > MAX_WORKSPACE_M or ext.min() < MIN_WORKSPACE_M:
        raise ValidationError(
            f"{cam_path}: workspace extent {ext.round(4).tolist()} m is not a tabletop box "
            f"({MIN_WORKSPACE_M}-{MAX_WORKSPACE_M} m per side)",
            hint="the workspace is in metres, in the world frame",
        )
    return w[0], w[1]


def _k_sizes(data: dict, v: int, path: Path) -> list[tuple[int, int]] | None:
    """The image size (H, W) each camera's K is for, from the camera file's ``width`` and ``height``
    (one number, or one per camera, as ROS CameraInfo gives them); None when it gives neither."""
    if "width" not in data and "height" not in data:
        return None
    out = []
    for key in ("height", "width"):
        val = data.get(key)
        vals = val if isinstance(val, list) else [val] * v
        if len(vals) != v or not all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in vals):
            raise ValidationError(
                f"{path}: fields 'width' and 'height' must both be positive integers, one or one per camera",
                hint="the image size in pixels that K is for (ROS CameraInfo width, height), or leave both out",
            )
        out.append(vals)
    return list(zip(out[0], out[1], strict=True))
