"""PretrainConfig: the schema of a pretraining run's config. Its presets' values (smoke | cpu | paper and
the derived ones) are graspnerf_cli/presets.py's; any field can be set by --config, --override or flags."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..model.config import ModelConfig, RenderConfig

PresetName = Literal["smoke", "cpu", "paper"]


class PretrainConfig(BaseModel):
    """Everything that determines a pretraining run (with the inputs and the code version)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    preset: PresetName = Field("cpu", description="The preset these values started from.")
    model: ModelConfig = Field(default_factory=ModelConfig)
    render: RenderConfig = Field(default_factory=RenderConfig)
    steps: int = Field(gt=0, description="Optimiser steps; each step is one scene per process.")
    rays_per_step: int = Field(
        gt=0,
        le=1 << 16,
        description="Target-image rays per step (inside the workspace box); at most 65536: the paper's 1024 "
        "rays of 128 samples already hold a few GB of activations",
    )
    object_ray_fraction: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="Share of each step's rays drawn from pixels that show an object (the rest: any box pixel).",
    )
    depth_weight: float = Field(
        0.0,
        ge=0.0,
        allow_inf_nan=False,
        description="Weight W of an L1 loss (metres of camera-frame z) between the rendered expected depth and "
        "the shard's depth on the colour loss's rays, coarse and fine; 0 = the paper (colour only).",
    )
    source_views: int = Field(
        0,
        ge=0,
        le=64,
        description="fused models only: the cameras Φ is conditioned on per step, drawn from those other than "
        "the target (leave-one-view-out); 0 = all the others",
    )
    lr_omega: float = Field(1e-4, gt=0, description="Adam learning rate of Ω (the paper: 1e-4).")
    lr_phi: float = Field(1e-5, gt=0, description="Adam learning rate of Φ (the paper: 1e-5).")
    warmup_steps: int = Field(10000, ge=0, description="Linear warm-up from 0 to the learning rates.")
    lr_decay: Literal["none", "cosine"] = Field(
        "none", description="After the warm-up: constant rates (the paper) or a cosine decay to lr_final_factor."
    )
    lr_final_factor: float = Field(
        0.05, ge=0.0, le=1.0, description="With lr_decay=cosine: the rates at the last step, as a share of the peak."
    )
    precision: Literal["auto", "fp32", "bf16"] = Field(
        "auto",
        description="bf16 autocast for Ω and Φ, or fp32; auto = bf16 where the hardware runs it natively. "
        "A run's manifest holds the resolved choice.",
    )
    seed: int = Field(0, ge=0, lt=1 << 62, description="Seed of the initialisation and of every step's sampling.")
    val_scenes: int = Field(
        50, ge=0, description="Held-out scenes (whole episodes, the last ones) when no --val-data is given."
    )
    eval_scenes: int = Field(25, ge=0, description="Held-out scenes used per evaluation (0: no evaluation).")
    eval_pixels: int = Field(512, gt=0, description="Box pixels per held-out target image in an evaluation.")
    eval_every: int = Field(500, gt=0, description="Steps between held-out evaluations (and at the end).")
    checkpoint_every: int = Field(250, gt=0, description="Steps between atomic checkpoints.")
    log_every: int = Field(10, gt=0, description="Steps between metrics.jsonl lines.")

    @model_validator(mode="after")
    def _check_sources(self) -> PretrainConfig:
        if self.source_views and not self.model.fused:
            raise ValueError("source_views applies to model.conditioning=fused only (a single model sees one view)")
        return self

    @model_validator(mode="before")
    @classmethod
    def _legacy_amp(cls, data: Any) -> Any:
        """Runs and --config files before the precision policy said amp: none | bf16."""
        if isinstance(data, dict) and "amp" in data:
            data = dict(data)
            amp = data.pop("amp")
            data.setdefault("precision", "bf16" if amp == "bf16" else "fp32")
        return data
