"""PickModelManifest: what a `graspnerf train-baseline transporter` run folder holds and where it came from."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Literal

from pydantic import Field

from ..common.errors import UsageError
from ..common.run_manifest import DatasetLink, RunManifest
from ..common.runs import RunDir
from .pick_config import PickConfig

if TYPE_CHECKING:  # the loader imports them: reading a manifest needs no torch
    import torch

    from .transporter import PickModel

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


def load_pick_model(run_dir: Path, device: torch.device | str = "cpu") -> tuple[PickModel, PickModelManifest]:
    """A pick-model run -> (PickModel in eval mode on ``device``, its manifest)."""
    import numpy as np

    from ..model.load import load_state
    from .transporter import PickModel

    run = RunDir(Path(run_dir))
    if not run.path.is_dir():
        raise UsageError(f"pick model run {run.path} does not exist", hint="pass a folder written by `train-baseline`")
    run.check_kind(PICK_KIND, "--model")
    m: PickModelManifest = run.load_manifest(PickModelManifest)  # type: ignore[assignment]
    model = PickModel(m.config, (np.asarray(m.workspace[0]), np.asarray(m.workspace[1])))
    load_state(model.net, run.load_weights(), f"pick model weights {run.weights_path}")
    for p in model.parameters():
        p.requires_grad_(False)
    return model.to(device).eval(), m
