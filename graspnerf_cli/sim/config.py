"""SimConfig: everything that determines generated scenes apart from the seed and the episode ids.

It is embedded in every dataset manifest, so it is frozen, JSON-serialisable and strict.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from ..common.dumps import OmitsAddedDefaults
from .catalog import OBJECT_SETS
from .random_objects import ColorMode

RANDOM_SET = "R"
"""The procedurally randomised training set (sim/random_objects.py); not a catalogue set."""

Vec3 = tuple[float, float, float]
CAMERA_NAMES = ("front", "left", "right")


MAX_IMAGE_SIDE = 2048
"""px: the largest image height or width (the paper's scenes are 128x160)."""
SCENE_BYTES_PER_PIXEL = 3 * (3 + 4 + 4 + 1 + 12)
"""Memory a rendered scene takes per pixel: three cameras, each with rgb, depth, segmentation and mask,
plus pybullet's RGBA, depth and segmentation buffers while it renders."""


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

    def arrays(self) -> WorkspaceArrays:
        """The same box as float64 arrays, the form readers and the optimiser work with."""
        return WorkspaceArrays(np.asarray(self.low, dtype=np.float64), np.asarray(self.high, dtype=np.float64))


class WorkspaceArrays(NamedTuple):
    """A `Workspace` as arrays: low (3,), high (3,) float64, world frame, metres; unpacks as (low, high).

    `Dataset.workspace` returns it; `grasping.search.search_space.Box` holds it as tensors on a device.
    """

    low: np.ndarray
    high: np.ndarray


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


def _ordered_range(v: tuple[float, float], what: str, low: str, high: str) -> tuple[float, float]:
    """``v`` = (min, max) in metres when ``low`` <= min <= max <= ``high``, else a ValueError naming ``what``."""
    lo, hi = v
    if not (float(low) <= lo <= hi <= float(high)):
        raise ValueError(f"{what} range {lo}-{hi} m must satisfy {low} <= min <= max <= {high}")
    return v


class RandomObjects(OmitsAddedDefaults):
    """Set R's object distribution: bounding-box sides and heights uniform in these ranges (metres)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    extent_m: tuple[float, float] = Field(
        (0.04, 0.08), description="Range of each footprint bounding-box side (the catalogue's 4-8 cm)."
    )
    height_m: tuple[float, float] = Field((0.01, 0.10), description="Range of the prism heights (1-10 cm).")
    colors: ColorMode = Field(
        "rgb",
        description="Colour distribution. rgb: uniform in the RGB cube (few dark saturated colours); hsv: hue and "
        "saturation uniform, value uniform in 0.2-0.95 (as many dark colours as bright ones, like the catalogue's "
        "dark blue); rgb-grey: rgb, but a quarter of the draws are greys of value 0.05-0.95 (near-white and "
        "near-black objects, like the catalogue's white U, which rgb almost never draws).",
    )

    # The default rgb dumps as before the field existed: every earlier set R keeps its fingerprint.
    ADDED_FIELDS = ("colors",)

    @field_validator("extent_m")
    @classmethod
    def _extent(cls, v: tuple[float, float]) -> tuple[float, float]:
        return _ordered_range(v, "footprint size", "0.02", "0.30")

    @field_validator("height_m")
    @classmethod
    def _height(cls, v: tuple[float, float]) -> tuple[float, float]:
        return _ordered_range(v, "height", "0.005", "0.30")


class SimConfig(OmitsAddedDefaults):
    """Scene generation settings. ``task`` single: 1 object, 1 scene per episode; multi: 5 objects, 5 scenes."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    task: Literal["single", "multi"] = "single"
    object_set: Literal["single", "A", "B", "C", "R"] = "single"
    image_size: tuple[int, int] = (128, 160)  # (H, W)
    renderer: Literal["tiny", "egl"] = "tiny"
    workspace: Workspace = Workspace()
    cameras: tuple[CameraSpec, CameraSpec, CameraSpec] = DEFAULT_CAMERAS
    placement_margin: float = 0.01  # minimum gap between object footprints, metres
    light_direction: Vec3 = (0.4, 0.3, 1.0)
    random_objects: RandomObjects | None = None  # set R only (then required); absent from dumps otherwise

    # Without random objects a config dumps as before the field existed: the fingerprints (and bytes) of
    # every dataset of sets single/A/B/C are unchanged.
    ADDED_FIELDS = ("random_objects",)

    @classmethod
    def for_set(cls, object_set: str, **kwargs) -> SimConfig:
        """The paper's pairing: set "single" -> single-object task, A/B/C -> multi-object task."""
        return cls(task="single" if object_set == "single" else "multi", object_set=object_set, **kwargs)

    @field_validator("object_set", mode="before")
    @classmethod
    def _known_set(cls, v):
        if v not in OBJECT_SETS and v != RANDOM_SET:
            raise ValueError(f"unknown object set {v!r}; use one of {', '.join([*OBJECT_SETS, RANDOM_SET])}")
        return v

    @model_validator(mode="after")
    def _random_objects(self) -> SimConfig:
        if self.object_set != RANDOM_SET:
            if self.random_objects is not None:
                raise ValueError(f"random_objects only applies to set {RANDOM_SET}, not {self.object_set!r}")
            return self
        if self.task != "multi":
            raise ValueError(f"set {RANDOM_SET} is a multi-object set (task multi)")
        if self.random_objects is None:
            object.__setattr__(self, "random_objects", RandomObjects())
        from .random_objects import placement_problem

        lo, hi = self.workspace.low, self.workspace.high
        problem = placement_problem(self.random_objects.extent_m, (hi[0] - lo[0], hi[1] - lo[1]), self.placement_margin)
        if problem:
            raise ValueError(f"set {RANDOM_SET} cannot place its objects: {problem}")
        if self.random_objects.height_m[1] > hi[2] - lo[2]:
            raise ValueError(
                f"set {RANDOM_SET}: heights up to {self.random_objects.height_m[1]} m exceed the workspace "
                f"height {hi[2] - lo[2]:.3f} m"
            )
        return self

    @field_validator("image_size")
    @classmethod
    def _divisible(cls, v: tuple[int, int]) -> tuple[int, int]:
        h, w = v
        if h < 16 or w < 16 or h % 16 or w % 16:
            raise ValueError(f"image size {h}x{w} must be positive multiples of 16 (e.g. 128x160)")
        if max(h, w) > MAX_IMAGE_SIDE:
            need = h * w * SCENE_BYTES_PER_PIXEL / 2**30
            raise ValueError(
                f"image size {h}x{w} would need about {need:.3g} GiB of memory per scene "
                f"({SCENE_BYTES_PER_PIXEL} bytes a pixel over the three cameras); at most {MAX_IMAGE_SIDE} a side"
            )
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
