"""Camera rays (OpenCV pinhole, integer pixel coordinates are pixel centres), ray/box intersection, and a
camera's every-pixel rays clipped to the box (``box_rays``), for training, evaluation and rendering alike."""

from __future__ import annotations

import numpy as np
import torch


def pixel_grid(height: int, width: int, device=None) -> torch.Tensor:
    """All pixel centres, row-major: (H*W, 2) float as (u = column, v = row)."""
    v, u = torch.meshgrid(
        torch.arange(height, device=device, dtype=torch.float32),
        torch.arange(width, device=device, dtype=torch.float32),
        indexing="ij",
    )
    return torch.stack([u.reshape(-1), v.reshape(-1)], dim=-1)


def camera_center(E: torch.Tensor) -> torch.Tensor:
    """E (..., 4, 4) world-to-camera -> the camera centre in world coordinates (..., 3): -R^T t."""
    R, t = E[..., :3, :3], E[..., :3, 3]
    return -(R.transpose(-1, -2) @ t[..., None])[..., 0]


def pixel_rays(K: torch.Tensor, E: torch.Tensor, uv: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Rays through pixels uv.

    K (B, 3, 3), E (B, 4, 4) world-to-camera, uv (B, R, 2) as (column, row) -> origins (B, R, 3) and
    unit directions (B, R, 3), both in the world frame.
    """
    ones = torch.ones_like(uv[..., :1])
    pix = torch.cat([uv, ones], dim=-1)  # (B, R, 3)
    d_cam = pix @ torch.linalg.inv(K).transpose(-1, -2)  # K^-1 [u, v, 1]
    R = E[..., :3, :3]
    d_world = d_cam @ R  # R^T d_cam, row-vector form
    d_world = d_world / d_world.norm(dim=-1, keepdim=True)
    origins = camera_center(E)[:, None, :].expand_as(d_world)
    return origins, d_world


def ray_box(
    origins: torch.Tensor, dirs: torch.Tensor, low: torch.Tensor, high: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Slab-method intersection of rays o + t d (t >= 0) with the box [low, high].

    origins, dirs (..., 3); low, high (3,) -> near (...), far (...), hit (...) bool. A ray that misses
    (or whose box lies behind it) gets hit = False and near = far = 0, so it contributes no samples.
    """
    # Directions parallel to a slab: a tiny epsilon keeps the division finite with the right sign.
    eps = 1e-9
    safe = torch.where(dirs.abs() < eps, torch.full_like(dirs, eps) * torch.where(dirs < 0, -1.0, 1.0), dirs)
    t0 = (low - origins) / safe
    t1 = (high - origins) / safe
    near = torch.minimum(t0, t1).amax(dim=-1).clamp_min(0.0)
    far = torch.maximum(t0, t1).amin(dim=-1)
    hit = far > near
    zero = torch.zeros_like(near)
    return torch.where(hit, near, zero), torch.where(hit, far, zero), hit


def box_rays(K: np.ndarray, E: np.ndarray, low: np.ndarray, high: np.ndarray, image_size: tuple[int, int]):
    """Every pixel's ray of one camera, in float64, and where it enters and leaves the box.

    -> origins (H*W, 3), dirs (H*W, 3), near (H*W,), far (H*W,), hit (H*W,) bool (torch, float64)."""
    h, w = image_size
    uv = pixel_grid(h, w).double()[None]
    o, d = pixel_rays(torch.from_numpy(K)[None], torch.from_numpy(E)[None], uv)
    near, far, hit = ray_box(o[0], d[0], torch.from_numpy(low), torch.from_numpy(high))
    return o[0], d[0], near, far, hit


def depth_cosines(E: np.ndarray, dirs: torch.Tensor) -> torch.Tensor:
    """cos between unit world ray directions (..., 3) and the camera's optical axis: camera-frame z of a
    point = its ray length x this cosine (the shards store z, the renderer integrates ray length)."""
    axis = torch.as_tensor(np.asarray(E)[2, :3], dtype=dirs.dtype)  # row 2 of R: the camera z axis in world
    return dirs @ axis
