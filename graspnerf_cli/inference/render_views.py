"""`graspnerf render`: from each camera as the source, render the other two views (the paper's Fig. 2).

A fused NeRF (conditioned on several views at once) renders each camera from the two others instead:
the view it renders is never among its inputs, as in its leave-one-view-out training."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from ..common.atomic import atomic_path
from ..common.errors import UsageError, ValidationError
from ..model.grasp_head import images_to_tensor
from ..model.rays import box_rays
from ..model.render import psnr, render_rays
from ..model.visionnerf import VisionNeRF


@torch.no_grad()
def render_view(
    model: VisionNeRF, render_cfg, src_rgb, K_src, E_src, K_tgt, E_tgt, low, high, chunk: int = 4096
) -> tuple[np.ndarray, np.ndarray]:
    """Render the target camera's full image from one source image (a fused model: from several).

    src_rgb (H, W, 3) uint8; K (3, 3), E (4, 4) float64 (fused: (V, H, W, 3), (V, 3, 3), (V, 4, 4));
    low/high the (margined) box -> image (H, W, 3) float in [0, 1] (background outside the box) and
    the box mask (H, W) bool."""
    device = next(model.parameters()).device
    h, w = model.cfg.image_size
    o, d, near, far, hit = box_rays(K_tgt, E_tgt, low, high, (h, w))
    if model.cfg.fused:
        feats = model.encode(images_to_tensor(src_rgb, device))[None]
    else:
        feats = model.encode(images_to_tensor(src_rgb[None], device))
    K = torch.from_numpy(np.asarray(K_src)).float()[None].to(device)
    E = torch.from_numpy(np.asarray(E_src)).float()[None].to(device)
    field = model.field(feats, K, E)
    bg = 1.0 if render_cfg.background == "white" else 0.0
    out = np.full((h * w, 3), bg, np.float32)
    pix = np.flatnonzero(hit.numpy())
    for a in range(0, len(pix), chunk):
        sel = pix[a : a + chunk]
        rays = [r[sel].float()[None].to(device) for r in (o, d, near, far)]
        out[sel] = render_rays(field, *rays, render_cfg, perturb=False).rgb_fine[0].float().cpu().numpy()
    return out.reshape(h, w, 3), hit.numpy().reshape(h, w)


TILE_WIDTH = 240  # px: tiles are upscaled (nearest) to about this width, so labels stay readable
FONT = cv2.FONT_HERSHEY_SIMPLEX


def _upscale(img: np.ndarray, s: int) -> np.ndarray:
    return cv2.resize(img, (img.shape[1] * s, img.shape[0] * s), interpolation=cv2.INTER_NEAREST)


def _label(img: np.ndarray, text: str, color: tuple[int, int, int] = (0, 0, 0)) -> np.ndarray:
    """A white bar with ``text`` (about 13 px high) above the tile."""
    bar = np.full((26, img.shape[1], 3), 255, np.uint8)
    cv2.putText(bar, text, (4, 19), FONT, 0.5, color, 1, cv2.LINE_AA)
    return np.concatenate([bar, img], axis=0)


def _text_rows(width: int, lines: list[str], scale: float = 0.5) -> np.ndarray:
    """White rows of text, one line each (title and notes of the grid)."""
    rows = np.full((10 + 22 * len(lines), width, 3), 255, np.uint8)
    for i, line in enumerate(lines):
        cv2.putText(rows, line, (6, 24 + 22 * i), FONT, scale, (0, 0, 0), 1, cv2.LINE_AA)
    return rows


def render_scene(run: Path, data_ref: str, scene_index: int, png: Path | None, device: str = "cpu") -> dict[str, Any]:
    """Render all 6 (source, target) pairs of one scene; write a PNG grid; return the PSNRs (box pixels)."""
    from ..common.torch_utils import pick_device
    from ..data import open_dataset
    from ..training.backbone_manifest import load_backbone

    model, manifest = load_backbone(Path(run), pick_device(device))
    with open_dataset(data_ref, verify_bytes=True) as ds:
        if not 0 <= scene_index < len(ds):
            raise UsageError(f"--scene {scene_index} is out of range", hint=f"{ds.ref} has scenes 0..{len(ds) - 1}")
        if tuple(ds.image_size) != tuple(model.cfg.image_size):
            raise ValidationError(
                f"{ds.ref} has {ds.image_size} images, the model was trained at {model.cfg.image_size}",
                hint="render a dataset of the model's image size",
            )
        scene = ds[scene_index]
        ref = ds.ref
    margin = manifest.config.render.box_margin
    low = np.asarray(manifest.workspace_low) - margin
    high = np.asarray(manifest.workspace_high) + margin
    names = ("front", "left", "right")
    k = max(1, round(TILE_WIDTH / scene.rgb.shape[2]))
    if model.cfg.fused:
        return _finish(_render_fused(model, manifest, scene, low, high, names, k), run, ref, scene_index, png, manifest)
    pairs, rows = [], []
    for s in range(3):
        tiles = [_label(_upscale(scene.rgb[s], k), f"input: {names[s]}", (0, 0, 160))]
        for t in range(3):
            if t != s:
                pair, pair_tiles = _render_pair(model, manifest, scene, s, t, low, high, names, k)
                pairs.append(pair)
                tiles += pair_tiles
        rows.append(np.concatenate(tiles, axis=1))
    title = "each row renders the two other cameras from one input"
    cols = "columns: input view | ground truth, render of the 2nd camera | ground truth, render of the 3rd camera"
    return _finish((pairs, rows, title, cols), run, ref, scene_index, png, manifest)


def _render_pair(model, manifest, scene, src, t, low, high, names, k) -> tuple[dict[str, Any], list[np.ndarray]]:
    """Camera t rendered from camera ``src`` (an index; a fused model: a list of indices) -> the pair's
    PSNR entry and its two tiles (ground truth, render)."""
    img, mask = render_view(
        model,
        manifest.config.render,
        scene.rgb[src],
        scene.intrinsics[src],
        scene.extrinsics[src],
        scene.intrinsics[t],
        scene.extrinsics[t],
        low,
        high,
    )
    gt = scene.rgb[t].astype(np.float32) / 255.0
    p = psnr(float(((img[mask] - gt[mask]) ** 2).mean()))
    source = "+".join(names[v] for v in src) if isinstance(src, list) else names[src]
    tiles = [
        _label(_upscale(scene.rgb[t], k), f"ground truth: {names[t]}"),
        _label(_upscale((img * 255).round().astype(np.uint8), k), f"render: {names[t]}, {p:.1f} dB"),
    ]
    return {"source": source, "target": names[t], "psnr": p}, tiles


def _render_fused(model, manifest, scene, low, high, names, k):
    """One row per target camera: the two input views, the ground truth, the render from those inputs."""
    pairs, rows = [], []
    for t in range(3):
        src = [v for v in range(3) if v != t]
        pair, pair_tiles = _render_pair(model, manifest, scene, src, t, low, high, names, k)
        pairs.append(pair)
        tiles = [_label(_upscale(scene.rgb[v], k), f"input: {names[v]}", (0, 0, 160)) for v in src]
        rows.append(np.concatenate(tiles + pair_tiles, axis=1))
    title = "fused: each row renders one camera from the two others (never from itself)"
    cols = "columns: the two input views | ground truth, render of the camera left out"
    return pairs, rows, title, cols


def _finish(parts, run, ref, scene_index, png, manifest) -> dict[str, Any]:
    pairs, rows, title, cols = parts
    margin = manifest.config.render.box_margin
    grid = np.concatenate(rows, axis=0)
    bg = manifest.config.render.background
    grid = np.concatenate(
        [
            _text_rows(
                grid.shape[1],
                [f"{ref} scene {scene_index}, NeRF {Path(run).name}: {title}"],
                0.55,
            ),
            grid,
            _text_rows(
                grid.shape[1],
                [
                    cols,
                    f"{bg} in a render: rays that miss the workspace box (+{margin * 100:.0f} cm margin); the NeRF models "
                    "only that box. PSNR: pixels inside it.",
                ],
                0.45,
            ),
        ],
        axis=0,
    )
    out = {
        "run": str(run),
        "data": ref,
        "scene": scene_index,
        "pairs": pairs,
        "mean_psnr": float(np.mean([p["psnr"] for p in pairs])),
    }
    if png is not None:
        png = Path(png)
        from ..common.outputs import check_output_file

        with atomic_path(check_output_file(png, "--png")) as tmp:
            ok, buf = cv2.imencode(".png", cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))
            tmp.write_bytes(buf.tobytes())
        out["png"] = str(png)
    return out
