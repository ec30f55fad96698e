"""Initial weights of Ω's ViT through timm's own loading path.

``--vit-weights FILE`` (local .safetensors/.pth) goes through ``pretrained_cfg_overlay=dict(file=...)``,
where timm's checkpoint filter resizes the position embedding to our image size (``checkpoint_path``
would load strictly without resizing). ``--vit-pretrained`` uses timm's hub download. Otherwise the
ViT keeps its random initialisation, with a warning; the manifest records which one happened.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from ..common.atomic import sha256_file
from ..common.errors import UsageError, ValidationError, one_line
from .config import ModelConfig
from .encoder import Encoder, create_vit


def _unreadable() -> tuple[type[BaseException], ...]:
    import pickle

    from safetensors import SafetensorError

    return (RuntimeError, KeyError, ValueError, TypeError, EOFError, OSError, pickle.UnpicklingError, SafetensorError)


_UNREADABLE = _unreadable()


class VitInit(BaseModel):
    """How the ViT was initialised: recorded in the backbone manifest."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    source: Literal["random", "file", "hub", "none"] = Field(description="none: the encoder has no ViT")
    vit_name: str
    file: str | None = None
    file_sha256: str | None = None


def _head_classes(path: Path) -> int:
    """Classes of the file's classifier head (0 if it has none), so timm drops a head we do not use."""
    if path.suffix == ".safetensors":
        from safetensors import safe_open

        with safe_open(str(path), framework="pt") as f:
            keys = set(f.keys())
            return f.get_slice("head.weight").get_shape()[0] if "head.weight" in keys else 0
    import torch

    state = torch.load(path, map_location="cpu", weights_only=True)
    for key in ("state_dict", "model"):
        if isinstance(state, dict) and key in state and isinstance(state[key], dict):
            state = state[key]
    head = state.get("head.weight") if isinstance(state, dict) else None
    return int(head.shape[0]) if head is not None and head.ndim == 2 else 0


def init_vit(encoder: Encoder, cfg: ModelConfig, *, file: Path | None = None, pretrained: bool = False) -> VitInit:
    """Load initial ViT weights into ``encoder.vit`` in place and say where they came from."""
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
    h, w = cfg.image_size
    if file is not None:
        file = Path(file)
        if not file.is_file():
            raise UsageError(f"--vit-weights {file} does not exist", hint="pass a local .safetensors or .pth file")
        try:
            classes = _head_classes(file)
        except _UNREADABLE as exc:
            raise ValidationError(
                f"--vit-weights {file} is not a readable weights-only checkpoint: {one_line(exc)[:200]}",
                hint="pass a complete .safetensors file, or a .pth that holds only tensors",
            ) from exc
        overlay = dict(file=str(file), custom_load=False, num_classes=classes, input_size=(3, h, w))
        try:
            vit = create_vit(cfg, pretrained=True, pretrained_cfg_overlay=overlay)
        except _UNREADABLE as exc:
            raise ValidationError(
                f"--vit-weights {file} does not fit {cfg.vit_name}: {one_line(exc)[:200]}",
                hint="pass weights of the same ViT architecture (vit_name in the config)",
            ) from exc
        source, digest = "file", sha256_file(file)
    else:
        try:
            vit = create_vit(cfg, pretrained=True)
        except Exception as exc:  # any network/hub failure: say what to do instead
            raise UsageError(
                f"could not download {cfg.vit_name} weights from the hub: {str(exc).splitlines()[0]}",
                hint="use --vit-weights FILE offline",
            ) from exc
        source, digest = "hub", None
    encoder.vit.load_state_dict(vit.state_dict())
    return VitInit(source=source, vit_name=cfg.vit_name, file=str(file) if file else None, file_sha256=digest)
