"""What a `graspnerf transfer` run is, found without torch: its resolved config, datasets, model shapes,
ViT initialisation and fingerprint. training/transfer.py decides from the fingerprint whether there is
work; only then does `TransferTrainer` (training/transfer_trainer.py) build Θ and load the scenes."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..common.errors import UsageError, ValidationError
from ..common.precision import resolve_precision
from ..common.torch_utils import stage_device
from ..model.config import ModelConfig
from ..model.vit_init import VitInit, planned_vit_init
from .backbone_manifest import BackboneManifest, read_backbone
from .multi_data import open_training_data
from .transfer_config import TransferConfig, check_backbone_agrees, grasp_model_fingerprint, joint_model_config


@dataclass
class TransferRequest:
    """What `graspnerf transfer` was asked to do (the CLI fills it; usable from Python)."""

    data: str | list[str]  # one REF, or several: their scenes are concatenated (training/multi_data.py)
    backbone: Path | None  # None = the no-NeRF baseline
    config: TransferConfig
    out: Path | None = None
    val_data: str | None = None
    vit_weights: Path | None = None
    resume: bool = False
    force: bool = False
    device: str = "auto"
    plain: bool | None = None
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class TransferPlan:
    """A transfer run before any weights or scenes are loaded."""

    cfg: TransferConfig  # the request's, with the precision that runs
    ds: Any  # the training data (several datasets joined: training/multi_data.py)
    datasets: list  # the datasets behind it
    val_ds: Any | None  # --val-data, opened
    backbone_manifest: BackboneManifest | None
    model: ModelConfig  # Ω, Φ shapes: the backbone run's, or the no-NeRF baseline's
    vit_init: VitInit | None  # planned (model/vit_init.py); None: Ω comes from the backbone run
    fingerprint: str


def open_transfer_data(req: TransferRequest) -> tuple[Any, list, Any | None]:
    """The training data, its datasets and the --val-data one (checked to be another, with scenes)."""
    from ..data import open_dataset

    ds, datasets = open_training_data(req.data)
    val_ds = open_dataset(req.val_data, verify_bytes=True) if req.val_data else None
    if val_ds is not None and len(val_ds) == 0:
        raise ValidationError(f"--val-data {val_ds.ref} is empty", hint="pass a dataset with scenes")
    if val_ds is not None and any(d.fingerprint == val_ds.fingerprint for d in datasets):
        raise UsageError(
            f"--val-data {val_ds.ref} is one of the training datasets: its metric would measure the training scenes",
            hint="pass a dataset of other scenes (gen-scenes --split test --seed S), or leave --val-data out",
        )
    return ds, datasets, val_ds


def plan_transfer(req: TransferRequest) -> TransferPlan:
    """The run ``req`` asks for, its option mistakes refused, and its fingerprint."""
    precision = resolve_precision(req.config.precision, stage_device(req.device), warn=False)
    cfg = req.config.model_copy(update={"precision": precision.name})  # what ran, in the manifest
    ds, datasets, val_ds = open_transfer_data(req)
    bm, vit = None, None
    if req.backbone is not None:
        if req.vit_weights is not None:
            raise UsageError("--vit-weights only applies to --backbone none", hint="Ω comes from the backbone run")
        _, bm = read_backbone(req.backbone)
        model = bm.model
        check_backbone_agrees(model, cfg.joint_model, req.backbone)
    else:
        if cfg.backbone_training != "frozen":
            raise UsageError(
                "backbone_training=finetune needs a backbone run", hint="pass --backbone RUN (a pretrain run)"
            )
        model = joint_model_config(cfg.preset, ds.image_size, cfg.joint_model)
        vit = planned_vit_init(model, file=req.vit_weights)
    fp = grasp_model_fingerprint(
        cfg, bm.fingerprint if bm else None, vit, model, ds.fingerprint, val_ds.fingerprint if val_ds else None
    )
    return TransferPlan(cfg, ds, datasets, val_ds, bm, model, vit, fp)
