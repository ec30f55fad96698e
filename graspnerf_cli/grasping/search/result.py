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


def select(x: torch.Tensor, scores: torch.Tensor, k: int, radius: float = 0.0) -> torch.Tensor:
    """Indices of the k best candidates, best first. With ``radius`` > 0 (metres), greedy
    non-maximum suppression: each pick removes every candidate closer than ``radius`` to it, so the
    k are distinct grasps (fewer than k only if the scored candidates do not spread that far)."""
    if radius <= 0:
        return rank(scores, k)
    clean = torch.nan_to_num(scores.detach(), nan=-torch.inf)
    order = torch.argsort(clean, descending=True, stable=True)
    pts = x.detach()[order].double()
    alive = clean[order] > -torch.inf  # dropped (halving) and NaN-scored candidates are never picked
    picked: list[int] = []
    while len(picked) < k and bool(alive.any()):
        i = int(torch.nonzero(alive)[0])
        picked.append(i)
        alive &= (pts - pts[i]).norm(dim=-1) >= radius
    return order[torch.tensor(picked, dtype=torch.long)]


def top_k(x: torch.Tensor, scores: torch.Tensor, k: int, radius: float = 0.0) -> TopK:
    idx = select(x, scores, k, radius)
    return TopK(
        positions=x.detach()[idx].double().cpu().numpy(),
        scores=scores.detach()[idx].double().cpu().numpy(),
    )
