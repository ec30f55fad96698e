"""SimConfig: everything that determines generated scenes apart from the seed and the episode ids.

It is embedded in every dataset manifest, so it is frozen, JSON-serialisable and strict.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, field_validator, model_validator

from .catalog import OBJECT_SETS

Vec3 = tuple[float, float, float]
CAMERA_NAMES = ("front", "left", "right")


class Workspace(BaseModel):
    """Axis-aligned box in world coordinates (metres); objects lie fully inside its x-y extent."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    low: Vec3 = (0.3, -0.2, 0.0)
    high: Vec3 = (0.7, 0.2, 0.12)

    @model_validator(mode="after")
    def _ordered(self) -> Workspace:
        if not all(lo < hi for lo, hi in zip(self.low, self.high, strict=True)):
            raise ValueError(f"workspace low {self.low} must be below high {self.high} on every axis")
        return self


class CameraSpec(BaseModel):
    """A fixed pinhole camera looking from ``eye`` at ``target``; square pixels, vertical field of view."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str
    eye: Vec3
    target: Vec3
    up: Vec3 = (0.0, 0.0, 1.0)
    fov_y_deg: float = 45.0
    near: float = 0.1
    far: float = 3.0


# Ravens-like layout (front camera opposite the robot, left/right cameras behind the workspace at the
# sides), pulled closer so the 4-8 cm objects are large enough at 128x160; see docs/SIMULATION.md.
DEFAULT_CAMERAS: tuple[CameraSpec, CameraSpec, CameraSpec] = (
    CameraSpec(name="front", eye=(1.0, 0.0, 0.6), target=(0.5, 0.0, 0.0), fov_y_deg=34.0),
    CameraSpec(name="left", eye=(0.3, 0.45, 0.6), target=(0.5, 0.0, 0.0), fov_y_deg=39.5),
    CameraSpec(name="right", eye=(0.3, -0.45, 0.6), target=(0.5, 0.0, 0.0), fov_y_deg=39.5),
)


class SimConfig(BaseModel):
    """Scene generation settings. ``task`` single: 1 object, 1 scene per episode; multi: 5 objects, 5 scenes."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    task: Literal["single", "multi"] = "single"
    object_set: Literal["single", "A", "B", "C"] = "single"
    image_size: tuple[int, int] = (128, 160)  # (H, W)
    renderer: Literal["tiny", "egl"] = "tiny"
    workspace: Workspace = Workspace()
    cameras: tuple[CameraSpec, CameraSpec, CameraSpec] = DEFAULT_CAMERAS
    placement_margin: float = 0.01  # minimum gap between object footprints, metres
    light_direction: Vec3 = (0.4, 0.3, 1.0)

    @classmethod
    def for_set(cls, object_set: str, **kwargs) -> SimConfig:
        """The paper's pairing: set "single" -> single-object task, A/B/C -> multi-object task."""
        return cls(task="single" if object_set == "single" else "multi", object_set=object_set, **kwargs)

    @field_validator("object_set", mode="before")
    @classmethod
    def _known_set(cls, v):
        if v not in OBJECT_SETS:
            raise ValueError(f"unknown object set {v!r}; use one of {', '.join(OBJECT_SETS)}")
        return v

    @field_validator("image_size")
    @classmethod
    def _divisible(cls, v: tuple[int, int]) -> tuple[int, int]:
        h, w = v
        if h < 16 or w < 16 or h % 16 or w % 16:
            raise ValueError(f"image size {h}x{w} must be positive multiples of 16 (e.g. 128x160)")
        return v

    @field_validator("cameras")
    @classmethod
    def _camera_order(cls, v):
        names = tuple(c.name for c in v)
        if names != CAMERA_NAMES:
            raise ValueError(f"cameras must be named {CAMERA_NAMES} in that order, got {names}")
        return v

    @field_validator("placement_margin")
    @classmethod
    def _margin(cls, v: float) -> float:
        if not 0.0 <= v <= 0.05:
            raise ValueError(f"placement_margin {v} must be within [0, 0.05] m")
        return v
