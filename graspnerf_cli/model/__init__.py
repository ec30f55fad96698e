"""Ω (encoder), Φ (NeRF MLP), rays and volume rendering; see docs/MODEL.md.

The names below are imported on first use: `model.config` and `model.vit_init` stay free of torch and timm."""

from ..common.lazy import lazy_exports

_EXPORTS = {  # submodule: the names it exports
    "config": ("ModelConfig", "RenderConfig"),
    "rays": ("camera_center", "pixel_grid", "pixel_rays", "ray_box"),
    "render": ("RenderOutput", "composite", "render_rays"),
    "visionnerf": ("NerfOutput", "VisionNeRF"),
}
__all__ = sorted(n for names in _EXPORTS.values() for n in names)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
