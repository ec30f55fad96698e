"""The objective the optimiser and the baselines maximise: a score per candidate position.

Everything in `optimize`, `baselines` and `evaluate` sees only ``objective(x (N, 3)) -> (N,)``, so it
can be tested on analytic functions; `ThetaObjective` adapts a grasp-success model Θ to it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from ...common.precision import Precision

Objective = Callable[[torch.Tensor], torch.Tensor]
"""x (N, 3) world-frame positions -> (N,) scores (higher is better); differentiable in x."""


class CountingObjective:
    """Wraps an objective and counts the candidate points it was evaluated on (the Θ budget)."""

    def __init__(self, objective: Objective):
        self.objective = objective
        self.evaluations = 0

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        self.evaluations += int(x.shape[0])
        return self.objective(x)


class ThetaObjective:
    """Σ_{i in views} Θ(g = (x, d), o_i) of a GraspSuccessModel, with d fixed (Θ(g, {o_i}) if fused).

    feats (V, C, h, w) from ``model.encode`` (computed once per observation), K (V, 3, 3),
    E (V, 4, 4) world-to-camera. ``views`` picks the observations the sum runs over: (0,) is the
    paper's 1-view objective, (0, 1, 2) its 3-views objective. ``precision`` bf16 runs Θ's layers
    under autocast; the positions, the geometry and the returned scores stay in x's dtype.
    """

    def __init__(
        self,
        model: Any,
        feats: torch.Tensor,
        intrinsics: np.ndarray | torch.Tensor,
        extrinsics: np.ndarray | torch.Tensor,
        views: Sequence[int],
        direction: Sequence[float] = (0.0, 0.0, -1.0),
        precision: Precision | None = None,
    ):
        idx = list(views)
        self.precision = precision or Precision("fp32", "default")
        device, dtype = feats.device, feats.dtype
        self.model = model
        self.feats = feats[idx]
        self.K = torch.as_tensor(np.asarray(intrinsics)[idx], dtype=dtype, device=device)
        self.E = torch.as_tensor(np.asarray(extrinsics)[idx], dtype=dtype, device=device)
        self.d = torch.tensor(direction, dtype=dtype, device=device)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        xf = x.to(device=self.feats.device, dtype=self.feats.dtype)
        with self.precision.autocast(self.feats.device):
            theta = self.model.objective(self.feats, self.K, self.E, xf, self.d.view(1, 3).expand(x.shape[0], 3))
        return theta.to(device=x.device, dtype=x.dtype)
