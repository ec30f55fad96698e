"""The VisionNeRF's shape in each base preset (smoke | cpu | paper), as ModelConfig fields.

The pretrain presets of the registry (graspnerf_cli/presets.py) train these shapes, and a transfer run
with ``--backbone none`` builds the one its preset names (`transfer_config.joint_model_config`): the
transfer trainer sits below the registry, so the table sits here, free of imports.
"""

from __future__ import annotations

from typing import Any

MODEL_SIZES: dict[str, dict[str, Any]] = {
    # the first 4 ViT blocks only, a narrow Φ: proves the wiring in seconds
    "smoke": dict(vit_blocks=(0, 1, 2, 3), reassemble_dim=16, global_dim=16, local_dim=8, mlp_width=32, mlp_blocks=2),
    "cpu": dict(reassemble_dim=64, global_dim=64, local_dim=32, mlp_width=256, mlp_blocks=4),
    # the paper: ViT-B/16, VisionNeRF's widths
    "paper": dict(
        vit_name="vit_base_patch16_224", reassemble_dim=256, global_dim=256, local_dim=64, mlp_width=512, mlp_blocks=6
    ),
}
