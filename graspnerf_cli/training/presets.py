"""PretrainConfig and its presets (smoke | cpu | paper); any field can be overridden by --config, --override or flags."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..common.overrides import resolve_preset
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


_PRESETS: dict[str, dict[str, Any]] = {
    # Proves the wiring in seconds: the first 4 ViT blocks only, a narrow Φ, few rays.
    "smoke": dict(
        model=dict(vit_blocks=(0, 1, 2, 3), reassemble_dim=16, global_dim=16, local_dim=8, mlp_width=32, mlp_blocks=2),
        render=dict(n_coarse=8, n_fine=8),
        steps=6,
        rays_per_step=64,
        warmup_steps=2,
        val_scenes=5,
        eval_scenes=2,
        eval_pixels=64,
        eval_every=3,
        checkpoint_every=2,
        log_every=1,
    ),
    # A 2-core CPU (its wall time: docs/MODEL.md). The paper's 10 000-step warm-up is
    # longer than the whole CPU run, so it is scaled down, and Φ gets a NeRF-typical 5e-4 (1e-5 barely moves Φ in 2500 steps).
    # A short run ends on a cosine decay: at a constant rate the held-out PSNR swung by 1.5 dB between evaluations.
    "cpu": dict(
        model=dict(reassemble_dim=64, global_dim=64, local_dim=32, mlp_width=256, mlp_blocks=4),
        render=dict(n_coarse=24, n_fine=24),
        steps=2500,
        rays_per_step=256,
        lr_omega=1e-4,
        lr_phi=5e-4,
        warmup_steps=100,
        lr_decay="cosine",
        val_scenes=50,
        eval_scenes=20,
        eval_pixels=256,
        eval_every=1250,
        checkpoint_every=250,
    ),
    # The paper: ViT-B/16, VisionNeRF widths, 8000 epochs of 500 scenes at batch size 1, 10 000 warm-up.
    "paper": dict(
        model=dict(
            vit_name="vit_base_patch16_224",
            reassemble_dim=256,
            global_dim=256,
            local_dim=64,
            mlp_width=512,
            mlp_blocks=6,
        ),
        render=dict(n_coarse=64, n_fine=64),
        steps=8000 * 500,
        rays_per_step=1024,
        lr_omega=1e-4,
        lr_phi=1e-5,
        warmup_steps=10000,
        val_scenes=50,
        eval_scenes=50,
        eval_pixels=2048,
        eval_every=20000,
        checkpoint_every=5000,
        log_every=100,
    ),
}


def resolve_config(
    preset: str = "cpu",
    config_file: Path | None = None,
    overrides: dict[str, Any] | None = None,
    *,
    items: list[str] | None = None,
    base: dict[str, Any] | None = None,
) -> PretrainConfig:
    """preset < ``base`` (a derived preset's values) < --config file < --override ``items`` < flags
    (``overrides``: field -> value, dotted keys for groups: {"model.mlp_width": 512}; None = not given)."""
    return resolve_preset(
        PretrainConfig, _PRESETS, preset, base=base, config_file=config_file, overrides=items, flags=overrides,
        what="pretrain", example="steps=100",
    )  # fmt: skip


resolve_pretrain_config = resolve_config  # the name the transfer stage imports
