"""GraspModelManifest: what a `graspnerf transfer` run folder holds and where it came from.

Lineage: dataset (ref + fingerprint) -> backbone run (path + fingerprint, itself naming its
datasets) -> grasp model (this manifest). With ``--backbone none`` the backbone entry is absent
and ``backbone_mode`` is ``"joint"``. `load_transfer_run` reads such a run back (inference/load.py
dispatches every grasp-model kind).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from ..common.errors import ValidationError
from ..common.run_manifest import DatasetLink, StageManifest
from ..common.runs import RunDir, recorded_path
from ..model.config import ModelConfig
from ..model.vit_init import VitInit
from .transfer_config import TransferConfig

if TYPE_CHECKING:  # the loader's imports: reading a manifest needs no torch
    import torch

    from ..model.grasp_head import GraspSuccessModel

SCHEMA_VERSION = 1


class BackboneLink(BaseModel):
    model_config = ConfigDict(extra="forbid")

    path: str = Field(description="the backbone (pretrain) run folder")
    fingerprint: str = Field(description="the backbone run's fingerprint, checked again on load")
    datasets: list[str] = Field(default_factory=list, description="the refs the backbone was pretrained on")


class HeldoutMetrics(BaseModel):
    model_config = ConfigDict(extra="forbid")

    observations: int = Field(ge=0, description="held-out observations scored (3 per scene)")
    top1: float = Field(description="share of observations whose positive scores highest of all candidates")
    mean_rank: float = Field(description="mean rank of the positive, 1 = best")
    median_rank: float
    random_top1: float = Field(description="what a candidate chosen at random would get: 1 / candidates")


class GraspModelManifest(StageManifest):
    """The manifest of a grasp-model run (`graspnerf transfer`)."""

    kind: Literal["grasp_model"] = "grasp_model"
    schema_version: int = SCHEMA_VERSION
    fingerprint: str = Field(description="sha256 over config, inputs' fingerprints and init: skip-if-identical")
    backbone_mode: Literal["frozen", "finetuned", "joint"] = Field(
        description="'frozen': Ω, Φ from the backbone run, only Ψ trained; 'finetuned': Ω, Φ started from the "
        "backbone run and trained with Ψ; 'joint': the no-NeRF baseline"
    )
    backbone: BackboneLink | None = Field(None, description="None for --backbone none")
    vit_init: VitInit | None = Field(None, description="how the ViT was initialised; None: Ω from the backbone run")
    model: ModelConfig = Field(description="the VisionNeRF shapes (Ω, Φ)")
    dataset: DatasetLink = Field(description="the training dataset (with several --data: the first)")
    datasets: list[DatasetLink] | None = Field(
        None, description="every --data dataset, in order, when there are several (their scenes concatenated)"
    )
    val_dataset: DatasetLink | None = None
    heldout_scenes: list[int] = Field(
        default_factory=list,
        description="scene indices of --data kept out of training (when no --val-data); with several --data, "
        "indices into their concatenation",
    )
    config: TransferConfig
    weights_contents: Literal["head", "full"] = Field(
        description="'head': weights.safetensors holds Ψ only (Ω, Φ from the backbone); 'full': Ω, Φ and Ψ"
    )
    steps: int = Field(ge=0)
    epochs: int = Field(ge=0)
    train_observations: int = Field(ge=0)
    wall_time_s: float = Field(ge=0)
    final_loss: float
    heldout: HeldoutMetrics | None = None
    extra: dict[str, Any] = Field(default_factory=dict)


def load_transfer_run(
    run_dir: Path, device: torch.device | str = "cpu"
) -> tuple[GraspSuccessModel, GraspModelManifest]:
    """A transfer run -> (GraspSuccessModel in eval mode on ``device``, its GraspModelManifest).

    A frozen-backbone run stores Ψ only; Ω and Φ come from the backbone run it names, whose
    fingerprint must still be the one recorded (else the grasp model would sit on other weights).
    """
    from ..model.grasp_head import GraspSuccessModel
    from ..model.load import load_state
    from ..model.visionnerf import VisionNeRF
    from .backbone_manifest import load_backbone

    run = RunDir(Path(run_dir))
    run.check_kind("grasp_model", "--model")
    manifest: GraspModelManifest = run.load_manifest(GraspModelManifest)  # type: ignore[assignment]
    state = run.load_weights()
    if manifest.weights_contents == "head":
        if manifest.backbone is None:
            raise ValidationError(f"{run.manifest_path}: weights hold Ψ only but no backbone run is named")
        nerf, bb = load_backbone(recorded_path(manifest.backbone.path, run.path), device)
        if bb.fingerprint != manifest.backbone.fingerprint:
            raise ValidationError(
                f"backbone run {manifest.backbone.path} changed since this grasp model was trained "
                f"(fingerprint {bb.fingerprint[:12]} != {manifest.backbone.fingerprint[:12]})",
                hint="re-run `graspnerf transfer` on the current backbone",
            )
        model = GraspSuccessModel(nerf, manifest.config.head)
        head = {k[len("head.") :]: v for k, v in state.items() if k.startswith("head.")}
        load_state(model.head, head, f"grasp head weights {run.weights_path}")
    else:
        model = GraspSuccessModel(VisionNeRF(manifest.model), manifest.config.head)
        load_state(model, state, f"grasp model weights {run.weights_path}")
    # Nothing trains after loading: gradients flow only to x (and d) when the caller asks for them.
    model.freeze_backbone()
    for p in model.head.parameters():
        p.requires_grad_(False)
    return model.to(device).eval(), manifest
