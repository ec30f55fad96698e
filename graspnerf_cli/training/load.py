"""Load trained grasp models for the later stages (optimize, evaluate, heatmap).

model, manifest = load_grasp_model(run_dir, device)
feats = encode_observations(model, scene.rgb, scene.intrinsics, scene.extrinsics)  # once
score = model.objective(feats, K, E, x (P, 3), d (P, 3))                           # many times
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..common.errors import UsageError, ValidationError
from ..common.runs import RunDir, recorded_path
from ..model.grasp_head import GraspSuccessModel, images_to_tensor
from ..model.visionnerf import VisionNeRF
from .grasp_manifest import GraspModelManifest


def check_kind(run: RunDir, expected: str, flag: str) -> dict[str, Any]:
    """The run's manifest JSON, after checking its ``kind`` is ``expected``."""
    data = run.read_manifest_json()
    kind = data.get("kind")
    if kind != expected:
        raise ValidationError(
            f"{run.manifest_path} is a '{kind}' manifest, not a '{expected}' one",
            hint=f"pass a {expected} run folder to {flag}",
        )
    return data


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


def load_backbone(run_dir: Path, device: torch.device | str = "cpu") -> tuple[VisionNeRF, Any]:
    """A pretrain run -> (VisionNeRF in eval mode on ``device``, its BackboneManifest)."""
    from .backbone_manifest import BackboneManifest

    run = RunDir(Path(run_dir))
    if not run.path.is_dir():
        raise UsageError(
            f"backbone run {run.path} does not exist", hint="pass a folder written by `graspnerf pretrain`"
        )
    check_kind(run, "backbone", "--backbone")
    manifest = run.load_manifest(BackboneManifest)
    nerf = VisionNeRF(manifest.model)
    load_state(nerf, run.load_weights(), f"backbone weights {run.weights_path}")
    return nerf.to(device).eval(), manifest


def load_grasp_model(run_dir: Path, device: torch.device | str = "cpu") -> tuple[GraspSuccessModel, GraspModelManifest]:
    """A transfer run -> (GraspSuccessModel in eval mode on ``device``, its GraspModelManifest).

    A `train-baseline transporter` run (kind ``pick_model``) loads as a PickModel instead, which
    optimize/evaluate drive through the same ``optimize_observation``. A frozen-backbone run stores Ψ only; Ω and Φ come from the backbone run it names, whose
    fingerprint must still be the one recorded (else the grasp model would sit on other weights).
    """
    run = RunDir(Path(run_dir))
    if not run.path.is_dir():
        raise UsageError(
            f"grasp model run {run.path} does not exist", hint="pass a folder written by `graspnerf transfer`"
        )
    if run.is_complete() and run.read_manifest_json().get("kind") == "pick_model":
        # The Transporter baseline: a PickModel whose optimize_observation grasping/predict.py calls.
        from ..baselines.train_pick import load_pick_model

        return load_pick_model(run.path, device)  # type: ignore[return-value]
    check_kind(run, "grasp_model", "--model")
    manifest: GraspModelManifest = run.load_manifest(GraspModelManifest)  # type: ignore[assignment]
    state = run.load_weights()
    if manifest.weights_contents == "head":
        if manifest.backbone is None:
            raise ValidationError(f"{run.manifest_path}: weights hold Ψ only but no backbone run is named")
        nerf, bb = load_backbone(recorded_path(manifest.backbone.path, run.path), device)
        if bb.fingerprint != manifest.backbone.fingerprint:
            raise ValidationError(
                f"backbone run {manifest.backbone.path} changed since this grasp model was trained "
                f"(fingerprint {bb.fingerprint[:12]} != {manifest.backbone.fingerprint[:12]})",
                hint="re-run `graspnerf transfer` on the current backbone",
            )
        model = GraspSuccessModel(nerf, manifest.config.head)
        head = {k[len("head.") :]: v for k, v in state.items() if k.startswith("head.")}
        load_state(model.head, head, f"grasp head weights {run.weights_path}")
    else:
        model = GraspSuccessModel(VisionNeRF(manifest.model), manifest.config.head)
        load_state(model, state, f"grasp model weights {run.weights_path}")
    # Nothing trains after loading: gradients flow only to x (and d) when the caller asks for them.
    model.freeze_backbone()
    for p in model.head.parameters():
        p.requires_grad_(False)
    return model.to(device).eval(), manifest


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
