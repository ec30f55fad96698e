"""GraspModelManifest: what a `graspnerf transfer` run folder holds and where it came from.

Lineage: dataset (ref + fingerprint) -> backbone run (path + fingerprint, itself naming its
datasets) -> grasp model (this manifest). With ``--backbone none`` the backbone entry is absent
and ``backbone_mode`` is ``"joint"``.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from ..model.config import ModelConfig
from ..model.vit_weights import VitInit
from .transfer_config import TransferConfig

GRASP_MANIFEST_SCHEMA = 1


class DatasetLink(BaseModel):
    model_config = ConfigDict(extra="forbid")

    ref: str = Field(description="dataset reference 'name@vK' as resolved when the run was made")
    path: str = Field(description="the dataset version folder")
    fingerprint: str = Field(description="the dataset's content fingerprint (sha256 over its shards)")
    scenes: int = Field(ge=0)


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


class GraspModelManifest(BaseModel):
    """The manifest of a grasp-model run (`graspnerf transfer`)."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["grasp_model"] = "grasp_model"
    schema_version: int = GRASP_MANIFEST_SCHEMA
    graspnerf_version: str
    fingerprint: str = Field(description="sha256 over config, inputs' fingerprints and init: skip-if-identical")
    created_utc: str
    backbone_mode: Literal["frozen", "joint"] = Field(
        description="'frozen': Ω, Φ from the backbone run, only Ψ trained; 'joint': the no-NeRF baseline"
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
