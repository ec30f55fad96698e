"""Initial weights of Ω's ViT through timm's own loading path.

``--vit-weights FILE`` (local .safetensors/.pth) goes through ``pretrained_cfg_overlay=dict(file=...)``,
where timm's checkpoint filter resizes the position embedding to our image size (``checkpoint_path``
would load strictly without resizing). ``--vit-pretrained`` uses timm's hub download. Otherwise the
ViT keeps its random initialisation, with a warning; the manifest records which one happened.
"""

from __future__ import annotations

from pathlib import Path

from ..common.errors import UsageError, ValidationError, one_line
from .config import ModelConfig
from .encoder import Encoder, create_vit
from .vit_init import VitInit, planned_vit_init


def _unreadable() -> tuple[type[BaseException], ...]:
    import pickle

    from safetensors import SafetensorError

    return (RuntimeError, KeyError, ValueError, TypeError, EOFError, OSError, pickle.UnpicklingError, SafetensorError)


_UNREADABLE = _unreadable()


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
    return load_vit(encoder, cfg, planned_vit_init(cfg, file=file, pretrained=pretrained))


def load_vit(encoder: Encoder, cfg: ModelConfig, plan: VitInit) -> VitInit:
    """Load the weights ``plan`` (`planned_vit_init`) names into ``encoder.vit`` in place; ``plan`` back."""
    if plan.source in ("none", "random"):
        return plan
    h, w = cfg.image_size
    if plan.source == "file":
        file = Path(str(plan.file))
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
    else:
        try:
            vit = create_vit(cfg, pretrained=True)
        except Exception as exc:  # any network/hub failure: say what to do instead
            raise UsageError(
                f"could not download {cfg.vit_name} weights from the hub: {str(exc).splitlines()[0]}",
                hint="use --vit-weights FILE offline",
            ) from exc
    encoder.vit.load_state_dict(vit.state_dict())
    return plan
