"""How Ω's ViT is initialised (`VitInit`, recorded in manifests and fingerprints), planned without loading
anything: `planned_vit_init` checks the options and says what model/vit_weights.py's `init_vit` will
record, so that a stage can find its run done without importing torch or timm."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from ..common.atomic import sha256_file
from ..common.errors import UsageError
from .config import ModelConfig


class VitInit(BaseModel):
    """How the ViT was initialised: recorded in the backbone manifest."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    source: Literal["random", "file", "hub", "none"] = Field(description="none: the encoder has no ViT")
    vit_name: str
    file: str | None = None
    file_sha256: str | None = None


def planned_vit_init(cfg: ModelConfig, *, file: Path | None = None, pretrained: bool = False) -> VitInit:
    """The `VitInit` that loading ``--vit-weights FILE`` / ``--vit-pretrained`` into ``cfg``'s ViT records;
    the option mistakes fail here. A ViT left at random initialisation warns."""
    if file is not None and pretrained:
        raise UsageError("--vit-weights and --vit-pretrained exclude each other", hint="pass only one")
    if not cfg.has_vit:
        if file is not None or pretrained:
            raise UsageError("--vit-weights/--vit-pretrained need a ViT, but the config has vit_name: none")
        return VitInit(source="none", vit_name=cfg.vit_name)
    if file is None and not pretrained:
        warnings.warn(
            f"ViT {cfg.vit_name} starts from random initialisation (no --vit-weights FILE or --vit-pretrained)",
            stacklevel=2,
        )
        return VitInit(source="random", vit_name=cfg.vit_name)
    if file is None:
        return VitInit(source="hub", vit_name=cfg.vit_name)
    file = Path(file)
    if not file.is_file():
        raise UsageError(f"--vit-weights {file} does not exist", hint="pass a local .safetensors or .pth file")
    return VitInit(source="file", vit_name=cfg.vit_name, file=str(file), file_sha256=sha256_file(file))
