"""Optimise grasps on one observation with a trained grasp model (shared by optimize and evaluate)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ...common.errors import UsageError
from ...common.precision import resolve_precision
from ...model.load import encode_observations
from .checks import check_query, check_views
from .config import OptimizeConfig
from .methods import run_method
from .objective import ThetaObjective
from .result import OptimizationResult, TopK
from .search_space import Box, initial_candidates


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

    Every grasp model answers through ``model.propose_grasps(query)`` with the `GraspQuery` of this
    observation. ``cfg.precision`` is resolved for the model's device (see common/precision.py);
    callers that log it resolve it first. ``depth`` (V, H, W) is ignored by the NeRF models; the
    Transporter pick model (baselines/transporter.py) needs it.
    """
    return model.propose_grasps(GraspQuery(rgb, intrinsics, extrinsics, workspace, cfg, seed, depth))


@dataclass(frozen=True)
class GraspQuery:
    """One observation and the optimiser's settings, as a grasp model is asked them. A model's
    ``propose_grasps(query)`` answers with one of the two ways below: a Θ model (GraspSuccessModel,
    GraspEnsemble) has its objective searched, the Transporter pick model ranks its own cells."""

    rgb: np.ndarray
    intrinsics: np.ndarray
    extrinsics: np.ndarray
    workspace: Any
    cfg: OptimizeConfig
    seed: int
    depth: np.ndarray | None = None

    def search_objective(self, model: Any) -> OptimizationResult:
        """``cfg.method`` on Θ: Ω encodes the views once; the objective sums Θ over the first
        ``cfg.views`` of them (o_1 is the front camera, index 0)."""
        cfg = self.cfg
        check_views(cfg, int(self.rgb.shape[0]), "the observation")
        device = next(model.parameters()).device
        precision = resolve_precision(cfg.precision, device, warn=False)
        with precision.autocast(device):
            feats = encode_observations(model, self.rgb, self.intrinsics, self.extrinsics)
        views = range(cfg.views)
        objective = ThetaObjective(
            model, feats, self.intrinsics, self.extrinsics, views=views, direction=cfg.direction, precision=precision
        )
        return run_method(objective, self.workspace, cfg, seed=self.seed)

    def take_ranking(self, model: Any) -> OptimizationResult:
        """The Transporter pick model as a method: its top five is the record at every recorded step."""
        cfg = self.cfg
        if self.depth is None:
            raise UsageError(
                "the Transporter pick model needs depth images, and this observation has none",
                hint="evaluate or optimize it on a dataset (--data), which stores depth",
            )
        check_query(model, cfg, self.workspace)
        box = Box.of(self.workspace)
        hm = model.heightmap(self.rgb, self.depth, self.intrinsics, self.extrinsics)
        pos, sc = model.predict(hm, cfg.top_k)
        top = TopK(positions=pos, scores=sc)
        return OptimizationResult(
            method="transporter",
            records={step: top for step in cfg.record},
            evaluations=int(hm.height.size),
            # The same uniform candidates the NeRF methods start from: the report's random-candidate column.
            initial=initial_candidates(box, cfg, self.seed).double().numpy(),
        )
