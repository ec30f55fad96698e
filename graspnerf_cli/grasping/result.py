"""What one optimisation run returns: the top-k at each recorded step, and the top-k's trajectories."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch


@dataclass(frozen=True)
class TopK:
    """The k best candidates after one recorded step, best first: positions (k, 3), scores (k,)."""

    positions: np.ndarray
    scores: np.ndarray


@dataclass
class OptimizationResult:
    """``records[step]`` is the TopK after that step. For gradient ascent, ``trajectory`` (S+1, k, 3)
    and ``trajectory_scores`` (S+1, k) follow the final top-k from their initial positions (step 0);
    ``lrs`` are the learning rates of the steps taken; ``evaluations`` counts Θ point evaluations."""

    method: str
    records: dict[int, TopK]
    evaluations: int
    lrs: list[float] = field(default_factory=list)
    trajectory: np.ndarray | None = None
    trajectory_scores: np.ndarray | None = None
    initial: np.ndarray | None = None  # (N, 3) the uniform initial candidates

    @property
    def steps_taken(self) -> int:
        return len(self.lrs)


def rank(scores: torch.Tensor, k: int) -> torch.Tensor:
    """Indices of the k highest scores, best first; NaN counts as the worst score."""
    clean = torch.nan_to_num(scores.detach(), nan=-torch.inf)
    return torch.topk(clean, k).indices


def top_k(x: torch.Tensor, scores: torch.Tensor, k: int) -> TopK:
    idx = rank(scores, k)
    return TopK(
        positions=x.detach()[idx].double().cpu().numpy(),
        scores=scores.detach()[idx].double().cpu().numpy(),
    )
