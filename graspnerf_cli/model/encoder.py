"""Ω: global ViT features reassembled DPT-style, plus local CNN features, concatenated at H/2.

With ``vit_name: none`` Ω is the local CNN alone: pixel-aligned features without a global branch,
far cheaper on a CPU (a cpu-scale option, measured in docs/RESULTS.md)."""

from __future__ import annotations

import timm
import torch
import torch.nn.functional as F
from torch import nn

from .config import ModelConfig


def create_vit(cfg: ModelConfig, **kwargs) -> nn.Module:
    """The timm ViT of ``cfg`` at the dataset's image size, without a classifier head."""
    return timm.create_model(cfg.vit_name, num_classes=0, img_size=tuple(cfg.image_size), **kwargs)


def block_indices(cfg: ModelConfig, depth: int) -> list[int]:
    if cfg.vit_blocks is not None:
        bad = [i for i in cfg.vit_blocks if not 0 <= i < depth]
        if bad:
            raise ValueError(f"vit_blocks {cfg.vit_blocks}: {bad} outside the {depth} blocks of {cfg.vit_name}")
        if list(cfg.vit_blocks) != sorted(set(cfg.vit_blocks)):
            raise ValueError(f"vit_blocks {cfg.vit_blocks} must be 4 distinct blocks in increasing order")
        return list(cfg.vit_blocks)
    return [depth // 4 - 1, depth // 2 - 1, 3 * depth // 4 - 1, depth - 1]


class ResidualConv(nn.Module):
    """DPT's residual conv unit: x + conv(relu(conv(relu(x))))."""

    def __init__(self, ch: int):
        super().__init__()
        self.conv0 = nn.Conv2d(ch, ch, 3, padding=1)
        self.conv1 = nn.Conv2d(ch, ch, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.conv1(F.relu(self.conv0(F.relu(x))))


class GlobalBranch(nn.Module):
    """ViT tokens of 4 blocks (each (B, D, H/16, W/16)) -> maps at H/4, H/8, H/16, H/32 -> fused -> H/2."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.vit = create_vit(cfg, pretrained=False)
        self.indices = block_indices(cfg, len(self.vit.blocks))
        # Intermediates are taken before the final norm, and blocks after the last one used are skipped:
        # freeze both so that DDP sees no unused trainable parameters (their weights still load).
        self.vit.norm.requires_grad_(False)
        for block in self.vit.blocks[max(self.indices) + 1 :]:
            block.requires_grad_(False)
        d, r = self.vit.embed_dim, cfg.reassemble_dim
        # Reassemble: project tokens, then resample each block to its own scale (coarser blocks go deeper).
        self.project = nn.ModuleList(nn.Conv2d(d, r, 1) for _ in range(4))
        self.resample = nn.ModuleList(
            [
                nn.ConvTranspose2d(r, r, 4, stride=4),  # H/4
                nn.ConvTranspose2d(r, r, 2, stride=2),  # H/8
                nn.Identity(),  # H/16
                nn.Conv2d(r, r, 3, stride=2, padding=1),  # H/32
            ]
        )
        self.skip_rcu = nn.ModuleList(ResidualConv(r) for _ in range(4))
        self.fuse_rcu = nn.ModuleList(ResidualConv(r) for _ in range(4))
        self.head = nn.Sequential(nn.Conv2d(r, cfg.global_dim, 3, padding=1), nn.ReLU())
        self.head_out = nn.Conv2d(cfg.global_dim, cfg.global_dim, 3, padding=1)
        mean = self.vit.pretrained_cfg.get("mean", (0.5, 0.5, 0.5))
        std = self.vit.pretrained_cfg.get("std", (0.5, 0.5, 0.5))
        self.register_buffer("mean", torch.tensor(mean).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std).view(1, 3, 1, 1), persistent=False)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        h, w = images.shape[-2:]
        tokens = self.vit.forward_intermediates(
            (images - self.mean) / self.std,
            indices=self.indices,
            intermediates_only=True,
            output_fmt="NCHW",
            stop_early=True,
        )
        maps = [rs(pr(t)) for t, pr, rs in zip(tokens, self.project, self.resample, strict=True)]
        # Fuse coarse to fine: each level adds the upsampled coarser path to its own refined map.
        path = self.fuse_rcu[3](self.skip_rcu[3](maps[3]))
        for level in (2, 1, 0):
            skip = self.skip_rcu[level](maps[level])
            path = F.interpolate(path, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            path = self.fuse_rcu[level](path + skip)
        out = self.head(path)
        out = F.interpolate(out, size=(h // 2, w // 2), mode="bilinear", align_corners=False)
        return self.head_out(out)


class LocalBranch(nn.Module):
    """A small CNN: a stem to H/2 (stride 2, or H with ``local_stride`` 1), then residual 3x3 convs.
    Keeps the pixel-level detail."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.stem = nn.Conv2d(3, cfg.local_dim, 3, stride=cfg.local_stride, padding=1)
        self.layers = nn.ModuleList(ResidualConv(cfg.local_dim) for _ in range(cfg.local_layers))
        self.downsample = cfg.local_downsample

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if self.downsample > 1:
            images = F.avg_pool2d(images, self.downsample)
        x = self.stem(images * 2.0 - 1.0)
        for layer in self.layers:
            x = layer(x)
        return x


class Encoder(nn.Module):
    """Ω: images (B, 3, H, W) in [0, 1] -> features (B, global_dim + local_dim, H/2, W/2)
    (H/2k, W/2k without a ViT and with local_downsample k; H/k, W/k with local_stride 1)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.global_branch = GlobalBranch(cfg) if cfg.has_vit else None
        self.local_branch = LocalBranch(cfg)

    @property
    def vit(self) -> nn.Module | None:
        return self.global_branch.vit if self.global_branch is not None else None

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if tuple(images.shape[-2:]) != tuple(self.cfg.image_size):
            raise ValueError(f"images of size {tuple(images.shape[-2:])}, the model expects {self.cfg.image_size}")
        if self.global_branch is None:
            return self.local_branch(images)  # (B, C, H/2k, W/2k): sample_features reads any map size
        glob = self.global_branch(images)
        local = self.local_branch(images)
        if local.shape[-2:] != glob.shape[-2:]:
            local = F.interpolate(local, size=glob.shape[-2:], mode="bilinear", align_corners=False)
        return torch.cat([glob, local], dim=1)
