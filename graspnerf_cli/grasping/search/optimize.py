"""Gradient-based grasp optimisation (paper §3.2): Adam on x maximises the objective.

2^13 candidates start uniformly in the workspace with d fixed; Adam minimises -Θ with a learning
rate of 0.05 multiplied by 0.8 after each step, for 16 steps, clamping x to the workspace after
each step. After each recorded step the top five by Θ are kept, and the trajectories of the final
top five are kept for Fig. 4. Optionally (`polish_mm`, not in the paper) the best five then take
Θ's maximum on a fine grid along d before the last record. Every option lives in `OptimizeConfig`.
"""

from __future__ import annotations

from typing import Any

import torch

from .config import OptimizeConfig
from .objective import CountingObjective, Objective
from .result import OptimizationResult, rank, select, top_k
from .search_space import Box, initial_candidates


def scores_and_grads(objective: Objective, x: torch.Tensor, chunk: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Scores (N,) and their gradients d score / d x (N, 3), computed ``chunk`` candidates at a time.

    Candidates do not interact, so the gradient of a chunk's summed score is each candidate's own
    gradient; chunking only bounds the memory of the backward pass.
    """
    scores = torch.empty(x.shape[0], dtype=x.dtype, device=x.device)
    grads = torch.empty_like(x)
    for start in range(0, x.shape[0], chunk):
        xs = x[start : start + chunk].detach().requires_grad_(True)
        with torch.enable_grad():
            s = objective(xs)
            (g,) = torch.autograd.grad(s.sum(), xs)
        scores[start : start + chunk] = s.detach()
        grads[start : start + chunk] = g
    return scores, grads


def scores_only(objective: Objective, x: torch.Tensor, chunk: int) -> torch.Tensor:
    """Scores (N,) without a graph, ``chunk`` candidates at a time."""
    with torch.no_grad():
        return torch.cat([objective(x[s : s + chunk]).detach() for s in range(0, x.shape[0], chunk)])


def _keep_rows(x: torch.Tensor, opt: torch.optim.Adam, keep: torch.Tensor) -> tuple[torch.Tensor, torch.optim.Adam]:
    """A new leaf x[keep] and an Adam over it whose moments are the kept rows of the old ones."""
    group = {k: v for k, v in opt.param_groups[0].items() if k != "params"}
    state = opt.state.get(x, {})
    x_new = x.detach()[keep].clone().requires_grad_(True)
    opt_new = torch.optim.Adam([x_new], **group)
    if state:
        opt_new.state[x_new] = {
            k: (v[keep].clone() if torch.is_tensor(v) and v.dim() > 0 and v.shape[0] == x.shape[0] else v)
            for k, v in state.items()
        }
    return x_new, opt_new


def gradient_ascent(
    objective: Objective, workspace: Any, cfg: OptimizeConfig, *, seed: int | None = None
) -> OptimizationResult:
    """Maximise ``objective`` from ``cfg.candidates`` uniform starts; see the module docstring.

    Θ is evaluated N times per step plus once more after the last step: N (steps + 1) in all. With
    ``cfg.halving``, the candidates are ranked on Θ at step h (which the next step computes anyway)
    and the lower-scoring half is dropped before the step is taken, Adam's moments with them; a
    dropped candidate keeps its last position and scores -inf in every later step's record.
    """
    counted = CountingObjective(objective)
    box = Box.of(workspace)
    x0 = initial_candidates(box, cfg, cfg.seed if seed is None else seed)
    n = x0.shape[0]
    alive = torch.arange(n)
    halve = set(cfg.halving)
    x = x0.clone().requires_grad_(True)
    opt = torch.optim.Adam([x], lr=cfg.lr)
    lr = cfg.lr
    pos = x0.clone()
    xs: list[torch.Tensor] = [pos]
    ss: list[torch.Tensor] = []
    lrs: list[float] = []
    for step in range(cfg.steps):
        s, g = scores_and_grads(counted, x, cfg.chunk)
        ss.append(_scatter(s, alive, n))
        if step in halve:
            keep = torch.sort(rank(s, s.shape[0] - s.shape[0] // 2)).values  # original order among the kept
            x, opt = _keep_rows(x, opt, keep)
            alive, g = alive[keep], g[keep]
        x.grad = -g  # Adam minimises -Θ
        lrs.append(lr)
        opt.step()
        lr = lr * cfg.decay  # as ExponentialLR does it, so the rates are bit-identical to it
        opt.param_groups[0]["lr"] = lr
        with torch.no_grad():
            box.clamp_(x)
        pos = pos.clone()
        pos[alive] = x.detach()
        xs.append(pos)
    ss.append(_scatter(scores_only(counted, x.detach(), cfg.chunk), alive, n))
    radius = cfg.nms_mm / 1000.0
    if cfg.polish_mm > 0:
        xs[-1], ss[-1] = polish(counted, box, xs[-1], ss[-1], cfg, radius)
    records = {step: top_k(xs[step], ss[step], cfg.top_k, radius) for step in cfg.record}
    final = select(xs[-1], ss[-1], cfg.top_k, radius)
    traj = torch.stack([p[final] for p in xs]).double().cpu().numpy()
    traj_scores = torch.stack([s[final] for s in ss]).double().cpu().numpy()
    return OptimizationResult(
        method="gradient",
        records=records,
        evaluations=counted.evaluations,
        lrs=lrs,
        trajectory=traj,
        trajectory_scores=traj_scores,
        initial=x0.double().cpu().numpy(),
    )


def polish(
    objective: Objective, box: Box, x: torch.Tensor, scores: torch.Tensor, cfg: OptimizeConfig, radius: float = 0.0
) -> tuple[torch.Tensor, torch.Tensor]:
    """Move each of the ``cfg.polish_top`` best candidates (``radius`` apart, as the record picks
    them) to Θ's maximum on its line along d.

    Adam's last steps are still about a millimetre long (0.05 m × 0.8^15 = 1.8 mm), so the search
    stops within a step of Θ's maximum, and the error is almost all height (docs/RESULTS.md). A grid of offsets -R..R along d (offset 0 included, so no candidate's score falls) finds the
    maximum to the grid's spacing; the polished candidates are then ranked with the rest.
    """
    idx = select(x, scores, min(cfg.polish_top, int(torch.isfinite(scores).sum())), radius)
    k = int(idx.shape[0])
    if k == 0:
        return x, scores
    half = cfg.polish_points // 2
    offsets = torch.arange(-half, half + 1, dtype=x.dtype, device=x.device) * (cfg.polish_step_mm / 1000.0)
    d = torch.tensor(cfg.direction, dtype=x.dtype, device=x.device)
    d = d / d.norm()
    line = x[idx, None, :] + offsets[None, :, None] * d  # (k, points, 3)
    line = box.clamp_(line.reshape(-1, 3)).reshape(k, -1, 3)
    s = scores_only(objective, line.reshape(-1, 3), cfg.chunk).reshape(k, -1)
    best = torch.nan_to_num(s, nan=-torch.inf).argmax(dim=1)
    rows = torch.arange(k, device=x.device)
    x, scores = x.clone(), scores.clone()
    x[idx] = line[rows, best]
    scores[idx] = s[rows, best]
    return x, scores


def _scatter(scores: torch.Tensor, alive: torch.Tensor, n: int) -> torch.Tensor:
    """Scores of the ``alive`` candidates placed among n; the dropped ones score -inf."""
    if alive.shape[0] == n:
        return scores
    full = torch.full((n,), -torch.inf, dtype=scores.dtype, device=scores.device)
    full[alive] = scores
    return full
