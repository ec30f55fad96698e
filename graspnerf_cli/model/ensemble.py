"""An ensemble Θ: the mean of several grasp-success models' scores, Θ̄(g, o) = (1/M) Σ_m Θ_m(g, o).

Models trained with the same config but different seeds place Θ's maximum with independent errors
of a few millimetres (docs/RESULTS.md: up to 1.8 mm apart in mean best-success); the
mean of their scores has its maximum where they agree. It is a drop-in for `GraspSuccessModel` in
the later stages: ``encode`` concatenates the members' Ω features along the channel axis (so the
per-view indexing of grasping/search/objective.py is unchanged) and ``objective`` hands each member its
own channels.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import nn

from ..common.errors import ValidationError
from .grasp_head import GraspSuccessModel


class GraspEnsemble(nn.Module):
    """The mean of ``members``' objectives; every member must take images of the same size."""

    has_theta = True
    needs_depth = False

    def __init__(self, members: Sequence[GraspSuccessModel]):
        super().__init__()
        if not members:
            raise ValidationError("an ensemble needs at least one grasp model")
        sizes = {tuple(m.nerf.cfg.image_size) for m in members}
        if len(sizes) != 1:
            raise ValidationError(
                f"the ensemble's models were trained at different image sizes: {sorted(sizes)}",
                hint="ensemble models trained on datasets of one image size",
            )
        self.members = nn.ModuleList(members)
        self._channels: list[int] | None = None

    @property
    def image_size(self) -> tuple[int, int]:
        return self.members[0].image_size

    @property
    def nerf(self):
        """The first member's VisionNeRF: what callers read the image size from."""
        return self.members[0].nerf

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """images (V, 3, H, W) -> every member's Ω features, concatenated along channels."""
        feats = [m.encode(images) for m in self.members]
        shapes = {tuple(f.shape[2:]) for f in feats}
        if len(shapes) != 1:
            raise ValidationError(
                f"the ensemble's models give feature maps of different sizes {sorted(shapes)}",
                hint="ensemble models of one architecture (the same preset, other seeds)",
            )
        self._channels = [f.shape[1] for f in feats]
        return torch.cat(feats, dim=1)

    def split(self, feats: torch.Tensor) -> list[torch.Tensor]:
        """The members' own feature channels of ``encode``'s output (any leading view axes)."""
        if self._channels is None:
            raise RuntimeError("GraspEnsemble.split before encode")
        return list(torch.split(feats, self._channels, dim=-3))

    def objective(
        self, feats: torch.Tensor, K: torch.Tensor, E: torch.Tensor, x_world: torch.Tensor, d_world: torch.Tensor
    ) -> torch.Tensor:
        """The mean of the members' `GraspSuccessModel.objective` at x (P, 3) -> (P,)."""
        scores = [m.objective(f, K, E, x_world, d_world) for m, f in zip(self.members, self.split(feats), strict=True)]
        return torch.stack(scores).mean(0)

    def propose_grasps(self, query: Any) -> Any:
        """As `GraspSuccessModel.propose_grasps`: the optimiser's method searches the mean objective."""
        return query.search_objective(self)
