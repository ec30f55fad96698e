"""Ω (encoder), Φ (NeRF MLP), rays and volume rendering; see docs/MODEL.md."""

from .config import ModelConfig, RenderConfig
from .rays import camera_center, pixel_grid, pixel_rays, ray_box
from .render import RenderOutput, composite, render_rays
from .visionnerf import NerfOutput, VisionNeRF

__all__ = [
    "ModelConfig",
    "NerfOutput",
    "RenderConfig",
    "RenderOutput",
    "VisionNeRF",
    "camera_center",
    "composite",
    "pixel_grid",
    "pixel_rays",
    "ray_box",
    "render_rays",
]
