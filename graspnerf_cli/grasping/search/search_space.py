"""The search space every method starts from: the workspace box as tensors and its uniform draws.

Gradient ascent, the random and CEM baselines and the Transporter adapter all draw their initial
candidates here, so the same seed gives every method the same N starting positions.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from .config import OptimizeConfig


class Box:
    """An axis-aligned workspace as tensors: low, high (3,) on one device and dtype."""

    def __init__(self, low: Any, high: Any, *, device: torch.device | str = "cpu", dtype=torch.float32):
        self.low = torch.as_tensor(np.asarray(low, dtype=np.float64), dtype=dtype, device=device)
        self.high = torch.as_tensor(np.asarray(high, dtype=np.float64), dtype=dtype, device=device)
        if self.low.shape != (3,) or self.high.shape != (3,) or bool((self.high <= self.low).any()):
            raise ValueError(f"workspace must have low < high in every axis, got {low} .. {high}")

    @classmethod
    def of(cls, workspace: Any, *, device: torch.device | str = "cpu", dtype=torch.float32) -> Box:
        """From anything with ``low``/``high`` (a dataset's Workspace) or a (low, high) pair."""
        if isinstance(workspace, Box):
            return cls(workspace.low.cpu(), workspace.high.cpu(), device=device, dtype=dtype)
        if hasattr(workspace, "low"):
            return cls(workspace.low, workspace.high, device=device, dtype=dtype)
        low, high = workspace
        return cls(low, high, device=device, dtype=dtype)

    def sample(self, n: int, generator: torch.Generator) -> torch.Tensor:
        """(n, 3) uniform in the box."""
        u = torch.rand(n, 3, generator=generator, dtype=self.low.dtype, device="cpu").to(self.low.device)
        return self.low + u * (self.high - self.low)

    def clamp_(self, x: torch.Tensor) -> torch.Tensor:
        return x.clamp_(min=self.low, max=self.high)


def initial_candidates(box: Box, cfg: OptimizeConfig, seed: int) -> torch.Tensor:
    """The uniform initial candidates, (N, 3); the same seed gives the same candidates to every method."""
    gen = torch.Generator().manual_seed(int(seed))
    return box.sample(cfg.candidates, gen)
