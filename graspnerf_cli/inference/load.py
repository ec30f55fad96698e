"""Load trained grasp models for the later stages (optimize, evaluate, declutter, heatmap, view).

model, manifest = load_grasp_model(run_dir, device)
feats = encode_observations(model, scene.rgb, scene.intrinsics, scene.extrinsics)  # once
score = model.objective(feats, K, E, x (P, 3), d (P, 3))                           # many times

A grasp-model run is one of the kinds in `GRASP_MODEL_LOADERS`: ``grasp_model`` (`graspnerf
transfer`), ``grasp_ensemble`` (`graspnerf ensemble`: the mean Θ of several transfer runs) or ``pick_model`` (`graspnerf train-baseline transporter`, which optimize/evaluate drive
through the same `grasping.predict.optimize_observation`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from ..baselines.train_pick import load_pick_model
from ..common.errors import UsageError
from ..common.runs import RunDir
from ..model.load import encode_observations, load_state
from ..training.backbone_manifest import load_backbone
from ..training.ensemble import load_ensemble_run
from ..training.grasp_manifest import load_transfer_run

GRASP_MODEL_LOADERS: dict[str, Callable[[Path, Any], tuple[Any, Any]]] = {
    "grasp_model": load_transfer_run,
    "grasp_ensemble": load_ensemble_run,
    "pick_model": load_pick_model,
}
"""Run kind -> loader(run_dir, device) -> (model in eval mode, its manifest)."""

__all__ = ["GRASP_MODEL_LOADERS", "encode_observations", "load_backbone", "load_grasp_model", "load_state"]


def load_grasp_model(run_dir: Path, device: torch.device | str = "cpu") -> tuple[Any, Any]:
    """A grasp-model run of any kind in `GRASP_MODEL_LOADERS` -> (model in eval mode on ``device``, manifest)."""
    run = RunDir(Path(run_dir))
    if not run.path.is_dir():
        raise UsageError(
            f"grasp model run {run.path} does not exist", hint="pass a folder written by `graspnerf transfer`"
        )
    kind = run.read_manifest_json().get("kind") if run.is_complete() else None
    if kind not in GRASP_MODEL_LOADERS:
        run.check_kind("grasp_model", "--model")  # raises: not finished, not JSON, or another kind
    return GRASP_MODEL_LOADERS[kind](run.path, device)
