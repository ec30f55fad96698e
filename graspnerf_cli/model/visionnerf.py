"""VisionNeRF = Ω (encoder) + Φ (NeRF MLP), conditioned on one source image with known K and E."""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from ..common.precision import fp32_region
from .config import ModelConfig
from .encoder import Encoder
from .encoding import positional_encoding
from .nerf import NerfMLP


@dataclass
class NerfOutput:
    rgb: torch.Tensor  # (B, P, 3) in [0, 1]
    sigma: torch.Tensor  # (B, P) density, >= 0, per metre
    blocks: list[torch.Tensor]  # one (B, P, width) per Φ block; the last one is Φ's output


def to_camera(E: torch.Tensor, x_world: torch.Tensor, d_world: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """E (B, 4, 4) world-to-camera, x, d (B, P, 3) -> x_cam, d_cam (B, P, 3)."""
    R, t = E[:, :3, :3], E[:, :3, 3]
    return x_world @ R.transpose(1, 2) + t[:, None, :], d_world @ R.transpose(1, 2)


def project(K: torch.Tensor, x_cam: torch.Tensor) -> torch.Tensor:
    """K (B, 3, 3), x_cam (B, P, 3) -> pixel (u = column, v = row) (B, P, 2); pixel centres are integers.
    Points at or behind the camera plane are pushed to z = 1 mm so the division stays finite."""
    uvw = x_cam @ K.transpose(1, 2)
    return uvw[..., :2] / uvw[..., 2:].clamp_min(1e-3)


def sample_features(feats: torch.Tensor, uv: torch.Tensor, image_size: tuple[int, int]) -> torch.Tensor:
    """Bilinear feature at full-resolution pixel uv. feats (B, C, h, w) covering the image, uv (B, P, 2)
    -> (B, P, C). With align_corners=False, pixel centre u maps to 2 (u + 0.5) / W - 1 at any map size."""
    h, w = image_size
    grid = torch.stack([2.0 * (uv[..., 0] + 0.5) / w - 1.0, 2.0 * (uv[..., 1] + 0.5) / h - 1.0], dim=-1)
    # Sample in the wider of the two dtypes: bf16 grid coordinates would be off by up to half a pixel.
    dtype = torch.promote_types(feats.dtype, grid.dtype)
    out = F.grid_sample(feats.to(dtype), grid[:, :, None, :].to(dtype), align_corners=False, padding_mode="border")
    return out[..., 0].transpose(1, 2)


class VisionNeRF(nn.Module):
    """``encode(images)`` once per observation, then ``query`` any number of points."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = Encoder(cfg)
        self.mlp = NerfMLP(cfg)

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """images (B, 3, H, W) float in [0, 1] -> feats (B, C, H/2, W/2), C = cfg.feature_dim."""
        return self.encoder(images)

    def mlp_input(
        self, feats: torch.Tensor, K: torch.Tensor, E: torch.Tensor, x_world: torch.Tensor, d_world: torch.Tensor
    ) -> torch.Tensor:
        """[γ(x_cam), γ(d_cam), feature at π_K(x_cam)]: (B, P, Φ in_dim).

        Under bf16 autocast this stays in the points' dtype: the frame change, the projection and γ
        are where a bf16 rounding would move a point by millimetres; only Φ's layers run in bf16."""
        with fp32_region(x_world):
            x_cam, d_cam = to_camera(E.to(x_world.dtype), x_world, d_world)
            feat = sample_features(feats, project(K.to(x_world.dtype), x_cam), self.cfg.image_size)
            return torch.cat(
                [
                    positional_encoding(x_cam * self.cfg.pe_scale, self.cfg.pe_freqs),
                    positional_encoding(d_cam, self.cfg.pe_freqs_dir),
                    feat.to(x_cam.dtype),
                ],
                dim=-1,
            )

    def query(
        self, feats: torch.Tensor, K: torch.Tensor, E: torch.Tensor, x_world: torch.Tensor, d_world: torch.Tensor
    ) -> NerfOutput:
        """feats from encode; K (B, 3, 3) and E (B, 4, 4) world-to-camera of the source image; x, d (B, P, 3).

        Fused conditioning: feats (B, V, C, h, w), K (B, V, 3, 3), E (B, V, 4, 4) are V views of one
        scene each, and x, d (B, P, 3) are queried in all of them; any V >= 1 works."""
        if not self.cfg.fused:
            rgb, sigma, blocks = self.mlp(self.mlp_input(feats, K, E, x_world, d_world))
            return NerfOutput(rgb=rgb, sigma=sigma, blocks=blocks)
        if feats.dim() != 5:
            raise ValueError(f"a fused model takes feats (B, V, C, h, w), got shape {tuple(feats.shape)}")
        B, V = feats.shape[:2]
        P = x_world.shape[1]

        def per_view(t: torch.Tensor) -> torch.Tensor:
            return t.unsqueeze(1).expand(B, V, *t.shape[1:]).reshape(B * V, *t.shape[1:])

        h = self.mlp_input(feats.flatten(0, 1), K.flatten(0, 1), E.flatten(0, 1), per_view(x_world), per_view(d_world))
        rgb, sigma, blocks = self.mlp(h.view(B, V, P, -1))
        return NerfOutput(rgb=rgb, sigma=sigma, blocks=blocks)

    def field(self, feats: torch.Tensor, K: torch.Tensor, E: torch.Tensor):
        """A radiance field for render_rays: (x_world, d_world) -> (rgb, sigma)."""

        def f(x: torch.Tensor, d: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            out = self.query(feats, K, E, x, d)
            return out.rgb, out.sigma

        return f
