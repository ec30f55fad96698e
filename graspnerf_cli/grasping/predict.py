"""Optimise grasps on one observation with a trained grasp model (shared by optimize and evaluate)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..common.errors import UsageError
from ..common.precision import resolve_precision
from .config import OptimizeConfig
from .objective import ThetaObjective
from .optimize import run_method
from .result import OptimizationResult


def check_views(cfg: OptimizeConfig, available: int, where: str) -> None:
    if cfg.views > available:
        raise UsageError(
            f"--views {cfg.views} needs {cfg.views} cameras but {where} gives {available} "
            f"(missing: view {', '.join(str(v) for v in range(available + 1, cfg.views + 1))})",
            hint="pass --views 1, or give every camera's image and calibration",
        )


def optimize_observation(
    model: Any,
    rgb: np.ndarray,
    intrinsics: np.ndarray,
    extrinsics: np.ndarray,
    workspace: Any,
    cfg: OptimizeConfig,
    *,
    seed: int,
    depth: np.ndarray | None = None,
) -> OptimizationResult:
    """rgb (V, H, W, 3) uint8, K (V, 3, 3), E (V, 4, 4) world-to-camera -> the method's result.

    Ω encodes the views once; the objective sums Θ over the first ``cfg.views`` of them (o_1 is the
    front camera, index 0). ``cfg.precision`` is resolved for the model's device (see
    common/precision.py); callers that log it resolve it first. ``depth`` (V, H, W) is ignored by
    the NeRF models; a model with its own ``optimize_observation`` (baselines/transporter.py) gets it.
    """
    from ..training.load import encode_observations

    if hasattr(model, "optimize_observation"):  # a baseline (the Transporter pick model) decides itself
        return model.optimize_observation(rgb, intrinsics, extrinsics, workspace, cfg, seed=seed, depth=depth)
    check_views(cfg, int(rgb.shape[0]), "the observation")
    device = next(model.parameters()).device
    precision = resolve_precision(cfg.precision, device, warn=False)
    with precision.autocast(device):
        feats = encode_observations(model, rgb, intrinsics, extrinsics)
    objective = ThetaObjective(
        model, feats, intrinsics, extrinsics, views=range(cfg.views), direction=cfg.direction, precision=precision
    )
    return run_method(objective, workspace, cfg, seed=seed)
