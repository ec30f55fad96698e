"""Load trained grasp models for the later stages (optimize, evaluate, declutter, heatmap, view).

model, manifest = load_grasp_model(run_dir, device)
feats = encode_observations(model, scene.rgb, scene.intrinsics, scene.extrinsics)  # once
score = model.objective(feats, K, E, x (P, 3), d (P, 3))                           # many times

A grasp-model run is one of the kinds of `common.run_kinds.RUN_KINDS` with a loader (`GRASP_MODEL_KINDS`):
``grasp_model`` (`graspnerf transfer`), ``grasp_ensemble`` (`graspnerf ensemble`: the mean Θ of several
transfer runs) or ``pick_model`` (`graspnerf train-baseline transporter`, which optimize/evaluate drive
through the same `grasping.search.predict.optimize_observation`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from ..common.errors import UsageError
from ..common.run_kinds import BY_KIND, GRASP_MODEL_KINDS, resolve
from ..common.runs import RunDir
from ..model.load import encode_observations, load_state
from ..training.backbone_manifest import load_backbone

__all__ = ["encode_observations", "load_backbone", "load_grasp_model", "load_state"]


def load_grasp_model(run_dir: Path, device: torch.device | str = "cpu") -> tuple[Any, Any]:
    """A grasp-model run of any kind in `GRASP_MODEL_KINDS` -> (model in eval mode on ``device``, manifest)."""
    run = RunDir(Path(run_dir))
    if not run.path.is_dir():
        raise UsageError(
            f"grasp model run {run.path} does not exist", hint="pass a folder written by `graspnerf transfer`"
        )
    kind = run.read_manifest_json().get("kind") if run.is_complete() else None
    if kind not in GRASP_MODEL_KINDS:
        run.check_kind("grasp_model", "--model")  # raises: not finished, not JSON, or another kind
    return resolve(BY_KIND[kind].loader)(run.path, device)
