"""Φ: a linear input layer, then pre-activation ResNet MLP blocks, then RGB (sigmoid) and density heads."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .config import ModelConfig
from .encoding import encoded_dim


class ResMLPBlock(nn.Module):
    """x + fc1(relu(fc0(relu(x)))): pre-activation, so the identity path is never squashed."""

    def __init__(self, width: int):
        super().__init__()
        self.fc0 = nn.Linear(width, width)
        self.fc1 = nn.Linear(width, width)
        # Start each block close to the identity: training begins from the input layer's features.
        nn.init.zeros_(self.fc1.weight)
        nn.init.zeros_(self.fc1.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.fc1(F.relu(self.fc0(F.relu(x))))


def pool_views(x: torch.Tensor) -> torch.Tensor:
    """(B, V, N, W) -> (B, N, 2W): mean and variance over the views, in at least fp32.

    The variance is the explicit mean of squared deviations: torch.var over a middle axis was
    measured to take most of a fused training step on a CPU."""
    x = x.to(torch.promote_types(x.dtype, torch.float32))
    mean = x.mean(1)
    var = (x - mean.unsqueeze(1)).square().mean(1)
    return torch.cat([mean, var], dim=-1)


class NerfMLP(nn.Module):
    """Φ([γ(x_cam), γ(d_cam), feature]) -> rgb, sigma and the output of every block."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.in_dim = encoded_dim(cfg.pe_freqs) + encoded_dim(cfg.pe_freqs_dir) + cfg.feature_dim
        self.fc_in = nn.Linear(self.in_dim, cfg.mlp_width)
        self.blocks = nn.ModuleList(ResMLPBlock(cfg.mlp_width) for _ in range(cfg.mlp_blocks))
        self.fc_out = nn.Linear(cfg.mlp_width, 4)
        self.density_activation = cfg.density_activation
        self.fused_blocks = cfg.fused_blocks if cfg.fused else None
        if cfg.fused:
            self.fc_pool = nn.Linear(2 * cfg.mlp_width, cfg.mlp_width)

    def forward(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, list[torch.Tensor]]:
        """h (..., in_dim) -> rgb (..., 3) in [0, 1], sigma (..., ) >= 0, blocks: list of (..., width).

        Fused conditioning: h (B, V, N, in_dim), one slice per view -> outputs (B, N, ...); the
        per-view blocks' outputs are given as their mean over the views."""
        x = self.fc_in(h)
        outs = []
        for i, block in enumerate(self.blocks):
            if i == self.fused_blocks:
                x = self.fc_pool(pool_views(x))
            x = block(x)
            outs.append(x.mean(1) if self.fused_blocks is not None and i < self.fused_blocks else x)
        raw = self.fc_out(F.relu(x))
        # Heads in at least fp32 even under bf16 autocast (sigmoid/softplus precision); float64 stays float64.
        raw = raw.to(torch.promote_types(raw.dtype, torch.float32))
        rgb = torch.sigmoid(raw[..., :3])
        sigma = F.softplus(raw[..., 3]) if self.density_activation == "softplus" else F.relu(raw[..., 3])
        return rgb, sigma, outs
