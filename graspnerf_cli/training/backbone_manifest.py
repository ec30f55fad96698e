"""BackboneManifest: what `graspnerf pretrain` writes last into its run folder (its presence = complete),
and `load_backbone`, which reads such a run back."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Literal

from pydantic import BaseModel, ConfigDict, Field

from ..common.errors import UsageError
from ..common.run_manifest import DatasetLink, RunManifest
from ..common.runs import RunDir
from ..model.config import ModelConfig
from ..model.vit_init import VitInit
from .presets import PretrainConfig

if TYPE_CHECKING:  # the loader's imports: reading a manifest needs no torch
    import torch

    from ..model.visionnerf import VisionNeRF

SCHEMA_VERSION = 1


class BackboneMetrics(BaseModel):
    """Final numbers of the run. PSNRs are over workspace-box pixels of novel target views (dB)."""

    model_config = ConfigDict(extra="forbid")

    steps: int
    final_loss: float = Field(
        description="Mean of coarse + fine MSE (+ depth_weight x coarse + fine depth L1) over the last logged steps."
    )
    train_psnr: float = Field(description="Fine-render PSNR on the training rays of the last logged steps.")
    heldout_psnr: float | None = Field(description="Mean PSNR over held-out (scene, source != target) pairs.")
    heldout_same_view_psnr: float | None = Field(description="The same with source == target (reconstruction).")
    baseline_psnr: float | None = Field(
        description="PSNR on the same pixels of predicting the mean training image of the target camera."
    )
    heldout_depth_mae_mm: float | None = Field(
        None,
        description="Mean |rendered - true| camera-frame depth (mm) over the held-out novel-view pixels (all "
        "evaluated workspace-box pixels); the rendered depth is the expected ray termination, light passing "
        "every sample stopping at the box's far side; the truth is clamped to the box.",
    )
    heldout_object_depth_mae_mm: float | None = Field(
        None, description="The same over the evaluated pixels that show an object."
    )
    heldout_scenes: int = Field(description="Held-out scenes evaluated.")
    train_scenes: int
    seconds: float = Field(description="Wall time of the training loop in this (last) invocation.")
    rays_per_s: float = Field(description="Training rays per second over all processes.")


class BackboneManifest(RunManifest):
    """A trained VisionNeRF (Ω + Φ): config, lineage and final metrics."""

    kind: Literal["backbone"] = "backbone"
    schema_version: int = SCHEMA_VERSION
    fingerprint: str = Field(description="sha256 of (inputs, config, code version, ViT init): the skip key.")
    datasets: list[DatasetLink] = Field(description="Training datasets.")
    val_datasets: list[DatasetLink] = Field(description="--val-data datasets; empty: held out from training.")
    heldout: str = Field(description="How the held-out scenes were chosen.")
    workspace_low: tuple[float, float, float]
    workspace_high: tuple[float, float, float]
    config: PretrainConfig
    code_version: str
    vit_init: VitInit
    world_size: int = Field(description="DDP processes.")
    device: str
    metrics: BackboneMetrics

    @property
    def model(self) -> ModelConfig:
        """Shapes of Ω and Φ (what VisionNeRF(cfg) needs to load weights.safetensors)."""
        return self.config.model


def read_backbone(run_dir: Path) -> tuple[RunDir, BackboneManifest]:
    """A pretrain run's folder and manifest, checked to be a backbone run; no weights are read."""
    run = RunDir(Path(run_dir))
    if not run.path.is_dir():
        raise UsageError(
            f"backbone run {run.path} does not exist", hint="pass a folder written by `graspnerf pretrain`"
        )
    run.check_kind("backbone", "--backbone")
    return run, run.load_manifest(BackboneManifest)  # type: ignore[return-value]


def load_backbone(run_dir: Path, device: torch.device | str = "cpu") -> tuple[VisionNeRF, BackboneManifest]:
    """A pretrain run -> (VisionNeRF in eval mode on ``device``, its BackboneManifest)."""
    from ..model.load import load_state
    from ..model.visionnerf import VisionNeRF

    run, manifest = read_backbone(run_dir)
    nerf = VisionNeRF(manifest.model)
    load_state(nerf, run.load_weights(), f"backbone weights {run.weights_path}")
    return nerf.to(device).eval(), manifest
