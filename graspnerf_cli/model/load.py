"""Loading weights into the models and encoding observations with them (next to the models they serve).

The run loaders (`training/backbone_manifest.py`, `training/grasp_manifest.py`,
`baselines/pick_manifest.py`, and `inference/load.py` over all of them) call these.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from ..common.errors import UsageError, ValidationError
from .grasp_head import GraspSuccessModel, images_to_tensor


def load_state(module: torch.nn.Module, state: dict[str, torch.Tensor], where: str, strict: bool = True) -> None:
    """load_state_dict with a one-line ValidationError when shapes or names do not fit."""
    try:
        missing, unexpected = module.load_state_dict(state, strict=strict)
    except RuntimeError as exc:
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        detail = lines[1] if len(lines) > 1 else lines[0]
        raise ValidationError(
            f"{where} does not fit the model its manifest describes: {detail}",
            hint="the config and the checkpoint come from different runs; re-run the stage that wrote it",
        ) from exc
    if strict and (missing or unexpected):  # pragma: no cover - strict raises before this
        raise ValidationError(f"{where}: missing {missing[:3]} unexpected {unexpected[:3]}")


@torch.no_grad()
def encode_observations(model: GraspSuccessModel, rgb: Any, K: Any, E: Any) -> torch.Tensor:
    """rgb (V, H, W, 3) uint8, K (V, 3, 3), E (V, 4, 4) -> feats (V, C, H/2, W/2) on the model's device.

    K and E are not needed by Ω; they are accepted so that callers pass an observation as a whole,
    and are checked for matching view counts. Pass the same K, E to ``theta``/``objective``.
    """
    rgb = np.asarray(rgb) if not torch.is_tensor(rgb) else rgb
    if rgb.ndim != 4 or rgb.shape[-1] != 3:
        raise UsageError(f"rgb must be (V, H, W, 3) uint8, got shape {tuple(rgb.shape)}")
    V = rgb.shape[0]
    if tuple(np.shape(K)) != (V, 3, 3) or tuple(np.shape(E)) != (V, 4, 4):
        raise UsageError(f"K must be ({V}, 3, 3) and E ({V}, 4, 4), got {np.shape(K)} and {np.shape(E)}")
    h, w = model.nerf.cfg.image_size
    if tuple(rgb.shape[1:3]) != (h, w):
        raise ValidationError(
            f"images are {rgb.shape[1]}x{rgb.shape[2]} but the model was trained at {h}x{w}",
            hint="use a dataset with the model's image size",
        )
    param = next(model.parameters())
    # Under bf16 autocast Ω runs in bf16; its features come back in the model's dtype either way.
    return model.encode(images_to_tensor(rgb, param.device, param.dtype)).to(param.dtype)
