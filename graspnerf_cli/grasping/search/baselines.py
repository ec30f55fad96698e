"""Baselines that show what the optimisation adds. Both go through the same metric code.

- random: the best of the uniform initial candidates by Θ, with no steps (N evaluations).
- cem: the cross-entropy method on the same Θ with the same budget as gradient ascent: the same N
  initial candidates, then ``steps`` generations of N samples from a diagonal Gaussian fitted to the
  elite, N (steps + 1) evaluations in all. After generation k it has spent exactly what gradient
  ascent has spent after step k, so their records at a step are comparable.
"""

from __future__ import annotations

from typing import Any

import torch

from .config import OptimizeConfig
from .objective import CountingObjective, Objective
from .optimize import scores_only
from .result import OptimizationResult, rank, top_k
from .search_space import Box, initial_candidates


def random_best(
    objective: Objective, workspace: Any, cfg: OptimizeConfig, *, seed: int | None = None
) -> OptimizationResult:
    """Rank the initial candidates by Θ; the same top-k is the record at every recorded step."""
    counted = CountingObjective(objective)
    box = Box.of(workspace)
    x0 = initial_candidates(box, cfg, cfg.seed if seed is None else seed)
    s0 = scores_only(counted, x0, cfg.chunk)
    best = top_k(x0, s0, cfg.top_k, cfg.nms_mm / 1000.0)
    return OptimizationResult(
        method="random",
        records={step: best for step in cfg.record},
        evaluations=counted.evaluations,
        initial=x0.double().cpu().numpy(),
    )


def cross_entropy_method(
    objective: Objective, workspace: Any, cfg: OptimizeConfig, *, seed: int | None = None
) -> OptimizationResult:
    """CEM with elitism: each generation's elite is the best ``cem_elite`` share of everything seen.

    The Gaussian's mean and per-axis std are smoothed (``cem_smoothing`` of the old value kept), the
    std has a floor of 0.5 mm so that sampling never collapses to a point, and samples are clamped
    to the workspace. The record after generation k is the top-k of all candidates seen so far.
    """
    seed = cfg.seed if seed is None else seed
    counted = CountingObjective(objective)
    box = Box.of(workspace)
    gen = torch.Generator().manual_seed(int(seed) + 1)
    x = x0 = initial_candidates(box, cfg, seed)
    s = scores_only(counted, x, cfg.chunk)
    n_elite = max(cfg.top_k, int(round(cfg.cem_elite * cfg.candidates)))
    pool_x, pool_s = x, s
    mean = std = None
    records = {}
    if 0 in cfg.record:
        records[0] = top_k(pool_x, pool_s, cfg.top_k, cfg.nms_mm / 1000.0)
    for step in range(1, cfg.steps + 1):
        keep = rank(pool_s, min(n_elite, pool_s.shape[0]))
        elite, elite_s = pool_x[keep], pool_s[keep]
        new_mean, new_std = elite.mean(dim=0), elite.std(dim=0, unbiased=False).clamp_min(5e-4)
        if mean is None:
            mean, std = new_mean, new_std
        else:
            a = cfg.cem_smoothing
            mean, std = a * mean + (1 - a) * new_mean, a * std + (1 - a) * new_std
        noise = torch.randn(cfg.candidates, 3, generator=gen, dtype=mean.dtype)
        x = box.clamp_(mean + noise * std)
        s = scores_only(counted, x, cfg.chunk)
        # Keep only the elite-sized best of the pool: the records need no more, and memory stays flat.
        pool_x, pool_s = torch.cat([elite, x]), torch.cat([elite_s, s])
        if step in cfg.record:
            records[step] = top_k(pool_x, pool_s, cfg.top_k, cfg.nms_mm / 1000.0)
    return OptimizationResult(
        method="cem", records=records, evaluations=counted.evaluations, initial=x0.double().cpu().numpy()
    )
