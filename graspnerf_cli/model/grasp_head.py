"""Ψ, the grasp-success head, and Θ(g, o), the grasp-success estimator built on a VisionNeRF.

Ψ reads, for one 3-D point, Φ's output (RGB and density) concatenated with the output of every
Φ block (the paper's skip connections), applies two pre-activation ResNet MLP blocks and a linear
layer, and gives a logit. Θ(g, o) for g = (x, d) sums Ψ over four points along d centred on x,
2.5 mm apart (offsets -3.75, -1.25, +1.25, +3.75 mm). d stays an input everywhere, so 5-DoF grasps
only need d to become a free variable.
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from ..common.precision import fp32_region
from .config import GraspHeadConfig
from .nerf import ResMLPBlock


class GraspHead(nn.Module):
    """Ψ: (..., in_dim) features of one point -> (...) logit."""

    def __init__(self, in_dim: int, width: int, blocks: int = 2):
        super().__init__()
        self.in_dim = in_dim
        self.lin_in = nn.Linear(in_dim, width)
        self.blocks = nn.ModuleList(ResMLPBlock(width) for _ in range(blocks))
        self.lin_out = nn.Linear(width, 1)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        z = self.lin_in(h)
        for block in self.blocks:
            z = block(z)
        # The logit in at least fp32 even under bf16 autocast: candidates are ranked by sums of these,
        # and bf16's 8-bit mantissa would tie scores that differ in the third digit.
        z = torch.relu(z)
        with fp32_region(z):
            z = z.to(torch.promote_types(z.dtype, torch.float32))
            return F.linear(z, self.lin_out.weight.to(z.dtype), self.lin_out.bias.to(z.dtype)).squeeze(-1)


def head_input(out: Any) -> torch.Tensor:
    """Ψ's input from a NerfOutput: [rgb (3), sigma (1), block_1, ..., block_n] along the last axis.

    out.rgb (B, P, 3), out.sigma (B, P), out.blocks list of (B, P, width) -> (B, P, 4 + n * width).
    """
    return torch.cat([out.rgb, out.sigma.unsqueeze(-1), *out.blocks], dim=-1)


def stencil_offsets(points: int, spacing: float) -> torch.Tensor:
    """(points,) signed distances along d, centred on 0 and ``spacing`` apart."""
    return (torch.arange(points, dtype=torch.float64) - (points - 1) / 2.0) * spacing


def stencil_points(x: torch.Tensor, d: torch.Tensor, points: int, spacing: float) -> torch.Tensor:
    """x, d (B, P, 3) -> (B, P, points, 3): the points x + t_k * d/|d| that Θ evaluates Ψ at."""
    offsets = stencil_offsets(points, spacing).to(dtype=x.dtype, device=x.device)
    unit = d / d.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    return x.unsqueeze(-2) + offsets.view(1, 1, -1, 1) * unit.unsqueeze(-2)


def nerf_head_input_dim(nerf: nn.Module) -> tuple[int, int]:
    """(Ψ input width, Φ block width) of a VisionNeRF, read off its config."""
    cfg = nerf.cfg
    width = int(cfg.mlp_width)
    n_blocks = int(cfg.mlp_blocks)
    return 4 + n_blocks * width, width


class GraspSuccessModel(nn.Module):
    """Θ: a VisionNeRF (Ω, Φ) with the grasp-success head Ψ on top.

    ``freeze_backbone()`` puts Ω and Φ in eval mode without gradients (transfer learning); otherwise
    they train jointly with Ψ (the paper's no-NeRF baseline).

    Like every grasp model it says what an observation must give it: ``image_size`` (H, W) and
    ``needs_depth``; ``has_theta``: it has an objective Θ to search and draw.
    """

    has_theta = True
    needs_depth = False

    def __init__(self, nerf: nn.Module, head_cfg: GraspHeadConfig | None = None):
        super().__init__()
        self.nerf = nerf
        self.head_cfg = head_cfg or GraspHeadConfig()
        in_dim, phi_width = nerf_head_input_dim(nerf)
        self.head = GraspHead(in_dim, self.head_cfg.width or phi_width, self.head_cfg.blocks)
        self.backbone_frozen = False

    @property
    def fused(self) -> bool:
        """Whether Θ conditions on all views at once (ModelConfig.conditioning == 'fused')."""
        return self.nerf.cfg.fused

    def freeze_backbone(self) -> GraspSuccessModel:
        self.backbone_frozen = True
        for p in self.nerf.parameters():
            p.requires_grad_(False)
        self.nerf.eval()
        return self

    def train(self, mode: bool = True) -> GraspSuccessModel:
        super().train(mode)
        if self.backbone_frozen:
            self.nerf.eval()  # a frozen backbone never switches to training behaviour
        return self

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """images (B, 3, H, W) float in [0, 1] -> feats (B, C, H/2, W/2) (Ω)."""
        return self.nerf.encode(images)

    def point_features(
        self, feats: torch.Tensor, K: torch.Tensor, E: torch.Tensor, pts: torch.Tensor, d: torch.Tensor
    ) -> torch.Tensor:
        """Ψ's input at points pts (B, N, 3) with directions d (B, N, 3) -> (B, N, in_dim)."""
        return head_input(self.nerf.query(feats, K, E, pts, d))

    def psi(
        self, feats: torch.Tensor, K: torch.Tensor, E: torch.Tensor, pts: torch.Tensor, d: torch.Tensor
    ) -> torch.Tensor:
        """Ψ at single points pts (B, N, 3) -> (B, N) logits."""
        return self.head(self.point_features(feats, K, E, pts, d))

    def theta(
        self,
        feats: torch.Tensor,
        K: torch.Tensor,
        E: torch.Tensor,
        x_world: torch.Tensor,
        d_world: torch.Tensor,
    ) -> torch.Tensor:
        """Θ(g, o): feats (B, C, h, w), K (B, 3, 3), E (B, 4, 4) world-to-camera, x/d (B, P, 3) -> (B, P).

        Fused conditioning: Θ(g, {o_1..o_V}) with feats (B, V, C, h, w), K (B, V, 3, 3), E (B, V, 4, 4).
        Differentiable in x (and in d). K and E may be numpy or float64; they follow feats.
        """
        K = torch.as_tensor(K, device=feats.device, dtype=x_world.dtype)
        E = torch.as_tensor(E, device=feats.device, dtype=x_world.dtype)
        B, P, _ = x_world.shape
        n = self.head_cfg.points
        pts = stencil_points(x_world, d_world, n, self.head_cfg.spacing).reshape(B, P * n, 3)
        dirs = d_world.unsqueeze(-2).expand(B, P, n, 3).reshape(B, P * n, 3)
        if self.backbone_frozen and torch.is_grad_enabled() and not x_world.requires_grad:
            # Training Ψ on a frozen backbone: Φ needs no autograd graph, only Ψ does.
            with torch.no_grad():
                h = self.point_features(feats, K, E, pts, dirs)
        else:
            h = self.point_features(feats, K, E, pts, dirs)
        return self.head(h).reshape(B, P, n).sum(-1)

    def objective(
        self, feats: torch.Tensor, K: torch.Tensor, E: torch.Tensor, x_world: torch.Tensor, d_world: torch.Tensor
    ) -> torch.Tensor:
        """Σ_i Θ(g, o_i) over the V views of one scene: feats (V, ...), x/d (P, 3) -> (P,).

        Fused conditioning: Θ(g, {o_1..o_V}), one score over all V views."""
        if self.fused:
            return self.theta(feats[None], K[None], E[None], x_world[None], d_world[None])[0]
        V = feats.shape[0]
        x = x_world.unsqueeze(0).expand(V, *x_world.shape)
        d = d_world.unsqueeze(0).expand(V, *d_world.shape)
        return self.theta(feats, K, E, x, d).sum(0)

    @property
    def image_size(self) -> tuple[int, int]:
        """The (H, W) of the images it was trained on, and takes."""
        return tuple(self.nerf.cfg.image_size)

    def propose_grasps(self, query: Any) -> Any:
        """The optimiser's answer for one observation (``query``: grasping.search.predict.GraspQuery): its
        method searches this model's ``objective``."""
        return query.search_objective(self)


def images_to_tensor(rgb: Any, device: torch.device | str, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """rgb (V, H, W, 3) uint8 (numpy or tensor) -> (V, 3, H, W) float in [0, 1]."""
    t = torch.as_tensor(rgb, device=device)
    return t.permute(0, 3, 1, 2).to(dtype) / 255.0
