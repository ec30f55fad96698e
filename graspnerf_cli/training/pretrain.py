"""`graspnerf pretrain`: VisionNeRF novel-view training on the three fixed cameras.

Each step takes one scene (per process), a source and a target camera drawn from the three, and a
batch of rays from the target image inside the workspace box. A fused model (conditioning on all
views at once) is trained leave-one-view-out: the target camera is drawn, and Φ is conditioned on the
other cameras only (``source_views`` of them; 0 = all the others), so it never sees the view it renders. The loss is the MSE of the coarse and of
the fine render, plus, with ``depth_weight`` W > 0, W x the L1 error (metres of camera-frame z) of
their expected depths against the shard's depth on the same rays. Every step's randomness derives from (seed, step, rank), so a resumed run repeats the
uninterrupted one exactly.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..common import ddp
from ..common.runs import run_path, runs_root
from ..common.stage import StageResult, StageRun
from ..common.torch_utils import stage_device
from ..common.trainer import run_training
from ..data.store import check_name
from .backbone_manifest import BackboneManifest
from .pretrain_plan import PretrainPlan, PretrainRequest, plan_pretrain, run_fingerprint

if TYPE_CHECKING:
    import torch

__all__ = ["PretrainRequest", "default_out", "pretrain", "run_fingerprint", "summary"]


def summary(status: str, run: Path, manifest: BackboneManifest) -> dict[str, Any]:
    """What `pretrain --json` prints."""
    return {"status": status, "run": str(run), **manifest.metrics.model_dump()}


def default_out(refs: list[str], preset: str) -> Path:
    names = "+".join(check_name(r.split("@")[0]) for r in refs)
    return run_path(runs_root() / "nerf", f"{names}--{preset}")


def pretrain(req: PretrainRequest) -> StageResult:
    """Train (or skip, or resume) a VisionNeRF run (common/stage.py). Library entry of the CLI."""
    device = stage_device(req.device)
    info = ddp.init_distributed(device)
    device = ddp.local_device(device, info)
    try:
        return _pretrain(req, device, info)
    finally:
        ddp.shutdown(info)


def _pretrain(req: PretrainRequest, device: torch.device, info: ddp.DistInfo) -> StageResult:
    plan = plan_pretrain(req, device, info)
    out = req.out or default_out([d.ref for d in plan.datasets], req.preset_name or plan.cfg.preset)
    result = run_training(
        out,
        plan.fp,
        req,
        setup=lambda: _with_model(plan),  # a ViT file that does not load is refused before the folder is touched
        body=_body,
        kind="backbone",
        manifest=BackboneManifest,
        describe=summary,
        main=info.is_main,
        share=lambda action: ddp.broadcast_object(action, info),
    )
    if not result.skipped:
        ddp.barrier(info)  # the main process has written the weights and manifest
    return result


def _with_model(plan: PretrainPlan) -> PretrainPlan:
    from .pretrain_body import with_model

    return with_model(plan)


def _body(sr: StageRun):
    """The training body of a run with work to do, on the plan with its model (``sr.setup``)."""
    from .pretrain_body import PretrainBody

    return PretrainBody(sr, sr.setup)
