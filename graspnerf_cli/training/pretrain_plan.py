"""What a `graspnerf pretrain` run is, found without torch: its datasets, resolved config, ViT
initialisation and fingerprint. training/pretrain.py decides from the fingerprint whether there is
work; only then does `PretrainBody` (training/pretrain_body.py) build the model and load the views."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import FINGERPRINT_CODE_VERSION
from ..common import ddp
from ..common.atomic import fingerprint as json_fingerprint
from ..common.errors import UsageError, ValidationError
from ..common.precision import Precision, resolve_precision
from ..common.run_manifest import DatasetLink
from ..model.vit_init import VitInit, planned_vit_init
from .presets import PretrainConfig

if TYPE_CHECKING:
    import torch


@dataclass
class PretrainRequest:
    data: list[str]
    config: PretrainConfig
    out: Path | None = None
    val_data: list[str] = field(default_factory=list)
    resume: bool = False
    force: bool = False
    vit_weights: Path | None = None
    vit_pretrained: bool = False
    device: str = "auto"
    plain: bool | None = None  # progress as plain lines (None: when stderr is not a terminal)
    preset_name: str | None = None  # the --preset given, for the default run folder (None: config.preset)


@dataclass
class PretrainPlan:
    """A pretrain run before any weights or scenes are loaded: what the training body takes from the stage."""

    req: PretrainRequest
    cfg: PretrainConfig
    device: torch.device
    info: ddp.DistInfo
    precision: Precision
    datasets: list
    val_datasets: list
    inputs: list[DatasetLink]
    val_inputs: list[DatasetLink]
    low: np.ndarray
    high: np.ndarray
    vit: VitInit  # planned (model/vit_init.py); the body loads it
    fp: str
    vit_warnings: list = field(default_factory=list)  # of the ViT's initialisation, logged when training starts
    model: Any = None  # Ω and Φ: built by the body, after the stage found work to do

    @property
    def box(self) -> tuple[np.ndarray, np.ndarray]:
        return self.low - self.cfg.render.box_margin, self.high + self.cfg.render.box_margin


def _open(refs: list[str], flag: str):
    from ..data import open_dataset

    if not refs and flag == "--data":
        raise UsageError("no training data", hint="pass --data REF (e.g. multi-A-train)")
    out = []
    for ref in refs:
        ds = open_dataset(ref, verify_bytes=True)
        if len(ds) == 0:
            raise ValidationError(f"{flag} {ds.ref} has no scenes", hint="generate scenes with `graspnerf gen-scenes`")
        out.append(ds)
    return out


def _check_compatible(datasets, cfg: PretrainConfig) -> tuple[PretrainConfig, np.ndarray, np.ndarray]:
    """One image size and one workspace for all inputs; the model takes the data's image size."""
    sizes = {tuple(d.image_size) for d in datasets}
    spaces = {(tuple(d.workspace.low), tuple(d.workspace.high)) for d in datasets}
    if len(sizes) > 1:
        raise UsageError(f"datasets have different image sizes {sorted(sizes)}", hint="pretrain on one image size")
    if len(spaces) > 1:
        raise UsageError("datasets have different workspaces", hint="pretrain on datasets of one workspace")
    size = sizes.pop()
    if tuple(cfg.model.image_size) != size:
        cfg = cfg.model_copy(update={"model": cfg.model.model_copy(update={"image_size": size})})
        cfg = PretrainConfig.model_validate(cfg.model_dump())  # re-validate (divisible by 16)
    low, high = spaces.pop()
    return cfg, np.asarray(low, np.float64), np.asarray(high, np.float64)


def run_fingerprint(inputs, val_inputs, cfg: PretrainConfig, vit: VitInit) -> str:
    config = cfg.model_dump(mode="json")
    if config.get("depth_weight") == 0.0:
        del config["depth_weight"]  # colour-only runs keep the fingerprint they had before the option existed
    if config.get("source_views") == 0:
        del config["source_views"]  # likewise for runs made before fused pretraining
    return json_fingerprint(
        {
            "kind": "backbone",
            "inputs": [(i.ref, i.fingerprint) for i in inputs],
            "val_inputs": [(i.ref, i.fingerprint) for i in val_inputs],
            "config": config,
            "code_version": FINGERPRINT_CODE_VERSION,
            "vit": [vit.source, vit.vit_name, vit.file_sha256],
        }
    )


def plan_pretrain(req: PretrainRequest, device: torch.device, info: ddp.DistInfo) -> PretrainPlan:
    """Open and check the datasets, resolve the precision, plan the ViT initialisation and fingerprint the run."""
    datasets = _open(req.data, "--data")
    val_datasets = _open(req.val_data, "--val-data")
    trained = {d.fingerprint for d in datasets}
    for v in val_datasets:
        if v.fingerprint in trained:
            raise UsageError(
                f"--val-data {v.ref} is one of the training datasets: its held-out PSNR would measure the training "
                "scenes",
                hint="pass a dataset of other scenes (gen-scenes --split test --seed S), or leave --val-data out",
            )
    cfg, low, high = _check_compatible(datasets + val_datasets, req.config)
    precision = resolve_precision(cfg.precision, device)
    cfg = cfg.model_copy(update={"precision": precision.name})  # the fingerprint and manifest say what ran
    inputs, val_inputs = [DatasetLink.of(d) for d in datasets], [DatasetLink.of(d) for d in val_datasets]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        vit = planned_vit_init(cfg.model, file=req.vit_weights, pretrained=req.vit_pretrained)
    fp = run_fingerprint(inputs, val_inputs, cfg, vit)
    return PretrainPlan(
        req, cfg, device, info, precision, datasets, val_datasets, inputs, val_inputs, low, high, vit, fp, caught
    )
