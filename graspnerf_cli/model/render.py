"""Volume rendering: stratified coarse samples, importance (fine) samples, alpha compositing.

Samples lie between each ray's entry into and exit from the workspace box. Φ is evaluated once per
sample: the fine render reuses the coarse samples' outputs and adds only the importance samples
(the same network would give the same values twice). ``psnr`` scores a render against the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .config import RenderConfig


@dataclass
class RenderOutput:
    rgb_coarse: torch.Tensor  # (B, R, 3)
    rgb_fine: torch.Tensor  # (B, R, 3); equals rgb_coarse when n_fine = 0
    depth: torch.Tensor  # (B, R) expected ray length of the fine render: sum_i w_i t_i (t from the ray origin)
    acc: torch.Tensor  # (B, R) opacity of the fine render: sum_i w_i
    depth_coarse: torch.Tensor | None = None  # (B, R) the same for the coarse render
    acc_coarse: torch.Tensor | None = None  # (B, R)


def terminated_depth(depth: torch.Tensor, acc: torch.Tensor, far: torch.Tensor) -> torch.Tensor:
    """Expected ray length where the light that passes every sample stops at ``far`` (as the background
    colour stands at the end of the ray): sum_i w_i t_i + (1 - acc) far. Always within [near, far], so it
    compares with a surface depth clamped to the sampled interval."""
    return depth + (1.0 - acc) * far


def stratified_samples(
    near: torch.Tensor, far: torch.Tensor, n: int, perturb: bool, generator: torch.Generator | None = None
) -> torch.Tensor:
    """near, far (B, R) -> t (B, R, n): one sample per equal bin, uniformly jittered when ``perturb``."""
    u = torch.arange(n, device=near.device, dtype=near.dtype)
    if perturb:
        u = u + torch.rand(*near.shape, n, device=near.device, dtype=near.dtype, generator=generator)
    else:
        u = u + 0.5
    return near[..., None] + (far - near)[..., None] * (u / n)


def interval_lengths(t: torch.Tensor, near: torch.Tensor, far: torch.Tensor) -> torch.Tensor:
    """Each sample stands for the interval between the midpoints to its neighbours; the first starts at
    near and the last ends at far, so the lengths sum to far - near exactly. t (B, R, S) sorted."""
    mids = 0.5 * (t[..., 1:] + t[..., :-1])
    edges = torch.cat([near[..., None], mids, far[..., None]], dim=-1)
    return (edges[..., 1:] - edges[..., :-1]).clamp_min(0.0)


def composite(
    rgb: torch.Tensor, sigma: torch.Tensor, t: torch.Tensor, near: torch.Tensor, far: torch.Tensor, background: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Alpha compositing. rgb (B, R, S, 3), sigma (B, R, S), t (B, R, S) sorted ->
    colour (B, R, 3), weights (B, R, S), depth (B, R), acc (B, R)."""
    delta = interval_lengths(t, near, far)
    tau = sigma * delta
    alpha = 1.0 - torch.exp(-tau)
    # Transmittance before each sample: exp(-sum of earlier optical depths); cumsum is stable.
    trans = torch.exp(-torch.cumsum(torch.cat([torch.zeros_like(tau[..., :1]), tau[..., :-1]], dim=-1), dim=-1))
    weights = alpha * trans
    acc = weights.sum(dim=-1)
    colour = (weights[..., None] * rgb).sum(dim=-2) + (1.0 - acc[..., None]) * background
    depth = (weights * t).sum(dim=-1)
    return colour, weights, depth, acc


def importance_samples(
    t: torch.Tensor,
    weights: torch.Tensor,
    near: torch.Tensor,
    far: torch.Tensor,
    n: int,
    perturb: bool,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Inverse-CDF samples of the piecewise-constant pdf given by the coarse weights over the coarse
    intervals. t, weights (B, R, S) -> (B, R, n), detached (no gradient through sample positions)."""
    t, weights = t.detach(), weights.detach()
    mids = 0.5 * (t[..., 1:] + t[..., :-1])
    edges = torch.cat([near[..., None], mids, far[..., None]], dim=-1)  # (B, R, S+1)
    w = weights + 1e-5  # a floor so empty rays still sample their whole interval
    pdf = w / w.sum(dim=-1, keepdim=True)
    cdf = torch.cat([torch.zeros_like(pdf[..., :1]), torch.cumsum(pdf, dim=-1)], dim=-1)
    if perturb:
        u = torch.rand(*t.shape[:-1], n, device=t.device, dtype=t.dtype, generator=generator)
    else:
        u = (torch.arange(n, device=t.device, dtype=t.dtype) + 0.5).expand(*t.shape[:-1], n) / n
    u = u.contiguous()
    idx = torch.searchsorted(cdf.contiguous(), u, right=True).clamp(1, cdf.shape[-1] - 1)
    cdf_lo, cdf_hi = cdf.gather(-1, idx - 1), cdf.gather(-1, idx)
    e_lo, e_hi = edges.gather(-1, idx - 1), edges.gather(-1, idx)
    frac = ((u - cdf_lo) / (cdf_hi - cdf_lo).clamp_min(1e-8)).clamp(0.0, 1.0)
    return e_lo + frac * (e_hi - e_lo)


def render_rays(
    field,
    origins: torch.Tensor,
    dirs: torch.Tensor,
    near: torch.Tensor,
    far: torch.Tensor,
    cfg: RenderConfig,
    perturb: bool,
    generator: torch.Generator | None = None,
) -> RenderOutput:
    """Render rays through a radiance field.

    field(x_world (B, P, 3), d_world (B, P, 3)) -> (rgb (B, P, 3), sigma (B, P)); origins, dirs (B, R, 3);
    near, far (B, R) from ray_box (near = far for rays that miss: they render the background).
    """
    bg = 1.0 if cfg.background == "white" else 0.0
    b, r, _ = origins.shape

    def evaluate(t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        s = t.shape[-1]
        x = origins[:, :, None, :] + t[..., None] * dirs[:, :, None, :]
        d = dirs[:, :, None, :].expand(b, r, s, 3)
        rgb, sigma = field(x.reshape(b, r * s, 3), d.reshape(b, r * s, 3))
        return rgb.reshape(b, r, s, 3), sigma.reshape(b, r, s)

    t_c = stratified_samples(near, far, cfg.n_coarse, perturb, generator)
    rgb_c, sigma_c = evaluate(t_c)
    col_c, w_c, depth_c, acc_c = composite(rgb_c, sigma_c, t_c, near, far, bg)
    if cfg.n_fine == 0:
        return RenderOutput(col_c, col_c, depth_c, acc_c, depth_c, acc_c)
    t_f = importance_samples(t_c, w_c, near, far, cfg.n_fine, perturb, generator)
    rgb_f, sigma_f = evaluate(t_f)
    t_all, order = torch.sort(torch.cat([t_c, t_f], dim=-1), dim=-1)
    rgb_all = torch.cat([rgb_c, rgb_f], dim=-2).gather(-2, order[..., None].expand(b, r, order.shape[-1], 3))
    sigma_all = torch.cat([sigma_c, sigma_f], dim=-1).gather(-1, order)
    col_f, _, depth_f, acc_f = composite(rgb_all, sigma_all, t_all, near, far, bg)
    return RenderOutput(col_c, col_f, depth_f, acc_f, depth_c, acc_c)


def psnr(mse: float) -> float:
    return float(-10.0 * np.log10(max(mse, 1e-12)))
