"""PickModelManifest: what a `graspnerf train-baseline transporter` run folder holds and where it came from."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..common.run_manifest import DatasetLink, RunManifest
from .pick_config import PickConfig

PICK_KIND = "pick_model"
SCHEMA_VERSION = 1


class PickModelManifest(RunManifest):
    """The manifest of a Transporter-style pick-model run."""

    kind: Literal["pick_model"] = PICK_KIND
    baseline: Literal["transporter"] = "transporter"
    schema_version: int = SCHEMA_VERSION
    graspnerf_version: str
    fingerprint: str = Field(description="sha256 over config, dataset fingerprint and demos: skip-if-identical")
    created_utc: str
    dataset: DatasetLink
    demos: int = Field(ge=1, description="training demonstrations used: the first N scenes of the dataset")
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]] = Field(
        description="the workspace box (low, high) the heightmap covers, m"
    )
    heightmap_shape: tuple[int, int] = Field(description="(rows along y, columns along x) cells")
    config: PickConfig
    parameters: int = Field(ge=0, description="trainable parameters of the network")
    steps: int = Field(ge=0)
    wall_time_s: float = Field(ge=0, description="training time, heightmap fusion included")
    final_loss: float
    train_top1_mm: float | None = Field(
        None, description="mean x-y distance of the argmax to the demonstrated grasp on the training heightmaps, mm"
    )
    device: str
