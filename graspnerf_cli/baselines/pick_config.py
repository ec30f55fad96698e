"""PickConfig: the Transporter-style pick network's shape, heightmap and training schedule.

Presets (their values: graspnerf_cli/presets.py): ``smoke`` proves the wiring in seconds; ``cpu``
(default) trains on a 2-core CPU in minutes; ``paper`` is Ravens-sized (a deeper, wider hourglass,
20 000 steps), meant for a GPU. Every field can be overridden with ``--override key=value``; the
resolved config is stored in the run's manifest.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

PresetName = Literal["smoke", "cpu", "paper"]


class PickConfig(BaseModel):
    """Everything that decides a pick-model run's result (part of the run's fingerprint)."""

    model_config = ConfigDict(extra="forbid")

    preset: PresetName = "cpu"
    pixel_mm: float = Field(3.125, gt=0, description="heightmap cell width, mm (0.4 m / 128 cells)")
    views: int = Field(3, ge=1, le=3, description="cameras fused into the heightmap (the first N)")
    width: int = Field(16, ge=4, description="channels of the first level; doubled per level down")
    levels: int = Field(4, ge=1, le=5, description="stride-2 levels of the encoder (and upsamplings)")
    blocks: int = Field(1, ge=1, description="residual blocks per level, in the encoder and in the decoder")
    height_scale: float = Field(0.1, gt=0, description="heights are divided by this before the network, m")
    steps: int = Field(1000, ge=1, description="optimiser steps")
    batch: int = Field(2, ge=1, description="heightmaps per step")
    lr: float = Field(5e-4, gt=0, description="Adam learning rate")
    rotate: bool = Field(True, description="SE(2) augmentation: random rotation in [0, 2π)")
    shift: float = Field(0.15, ge=0, le=0.5, description="SE(2) augmentation: random shift, share of the side")
    checkpoint_every: int = Field(250, ge=1, description="checkpoint every this many steps (and at the end)")
    nms_mm: float = Field(10.0, ge=0, description="inference: the top five are at least this far apart (x-y), mm")
    seed: int = 0
