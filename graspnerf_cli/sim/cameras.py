"""Camera math: OpenCV K and world-to-camera extrinsics, and the pybullet matrices built from them.

Measured (tests/test_sim_cameras.py, docs/SIMULATION.md): TinyRenderer samples pixel (column i, row j)
at OpenGL window coordinates (i, H - 1 - j), i.e. at integer positions, whereas OpenGL proper samples at
(i + 0.5, H - j - 0.5). We keep K canonical (principal point at the image centre, ((W-1)/2, (H-1)/2),
integer pixel coordinates = pixel centres) and shift the projection matrix per renderer so that the
rendered image agrees with K.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import CameraSpec

# (du, dv) added to the principal point inside the GL projection, per renderer; see module docstring.
RENDERER_PIXEL_OFFSET = {"tiny": (-0.5, 0.5), "egl": (0.0, 0.0)}

# OpenCV camera (x right, y down, z forward) -> OpenGL camera (x right, y up, z backward).
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def look_at_extrinsics(eye, target, up) -> np.ndarray:
    """World-to-camera 4x4 (OpenCV axes) for a camera at ``eye`` looking at ``target``."""
    eye = np.asarray(eye, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(right) < 1e-9:
        raise ValueError("camera up vector is parallel to its viewing direction")
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    extr = np.eye(4)
    extr[:3, :3] = np.stack([right, down, forward])
    extr[:3, 3] = -extr[:3, :3] @ eye
    return extr


def intrinsics(spec: CameraSpec, height: int, width: int) -> np.ndarray:
    """(3, 3) float64 K; square pixels, principal point at the image centre (OpenCV convention)."""
    f = 0.5 * height / np.tan(np.deg2rad(spec.fov_y_deg) / 2.0)
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def gl_projection(k: np.ndarray, height: int, width: int, near: float, far: float, renderer: str) -> np.ndarray:
    """(4, 4) OpenGL projection whose rendering matches OpenCV ``k`` for the given renderer."""
    du, dv = RENDERER_PIXEL_OFFSET[renderer]
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    proj = np.zeros((4, 4))
    proj[0, 0] = 2.0 * fx / width
    proj[0, 2] = 1.0 - 2.0 * (cx + 0.5 + du) / width
    proj[1, 1] = 2.0 * fy / height
    proj[1, 2] = 2.0 * (cy + 0.5 + dv) / height - 1.0
    proj[2, 2] = -(far + near) / (far - near)
    proj[2, 3] = -2.0 * far * near / (far - near)
    proj[3, 2] = -1.0
    return proj


@dataclass(frozen=True)
class Camera:
    """A camera at a given image size: K, extrinsics and what pybullet needs to render it."""

    name: str
    height: int
    width: int
    near: float
    far: float
    K: np.ndarray  # (3, 3)
    extrinsics: np.ndarray  # (4, 4) world-to-camera, OpenCV
    view_gl: list[float]  # 16, column-major
    proj_gl: list[float]  # 16, column-major

    @property
    def center(self) -> np.ndarray:
        """(3,) camera centre in the world frame."""
        r, t = self.extrinsics[:3, :3], self.extrinsics[:3, 3]
        return -r.T @ t

    def pixel_rays(self) -> np.ndarray:
        """(H, W, 3) world-frame ray directions through pixel centres, scaled so camera-frame z = 1."""
        v, u = np.mgrid[0 : self.height, 0 : self.width].astype(np.float64)
        pix = np.stack([u, v, np.ones_like(u)], axis=-1)
        cam = pix @ np.linalg.inv(self.K).T
        return cam @ self.extrinsics[:3, :3]

    def depth_from_buffer(self, zbuf: np.ndarray) -> np.ndarray:
        """OpenGL depth buffer in [0, 1] -> camera-frame z in metres (same shape, float32)."""
        n, f = self.near, self.far
        return (f * n / (f - (f - n) * zbuf.astype(np.float64))).astype(np.float32)

    def project(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) world points -> (N, 2) pixel (u, v)."""
        return project_points(points, self.K, self.extrinsics)


def project_points(points: np.ndarray, K: np.ndarray, E: np.ndarray) -> np.ndarray:
    """World points (N, 3) -> pixels (N, 2) as (u = column, v = row): the OpenCV pinhole, no distortion.

    K (3, 3), E (4, 4) world-to-camera. The one numpy projection (`model/visionnerf.project` is the
    torch one); it agrees with ``cv2.projectPoints`` to rounding (tests/test_sim_cameras.py).
    """
    E = np.asarray(E, dtype=np.float64)
    cam = np.asarray(points, dtype=np.float64).reshape(-1, 3) @ E[:3, :3].T + E[:3, 3]
    uvw = cam @ np.asarray(K, dtype=np.float64).T
    return uvw[:, :2] / uvw[:, 2:3]


def build_camera(spec: CameraSpec, height: int, width: int, renderer: str) -> Camera:
    k = intrinsics(spec, height, width)
    extr = look_at_extrinsics(spec.eye, spec.target, spec.up)
    view = _CV_TO_GL @ extr
    proj = gl_projection(k, height, width, spec.near, spec.far, renderer)
    return Camera(
        name=spec.name,
        height=height,
        width=width,
        near=spec.near,
        far=spec.far,
        K=k,
        extrinsics=extr,
        view_gl=view.T.reshape(-1).tolist(),
        proj_gl=proj.T.reshape(-1).tolist(),
    )
