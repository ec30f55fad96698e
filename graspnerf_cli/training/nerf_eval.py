"""The held-out evaluation of a VisionNeRF during `graspnerf pretrain`: fixed held-out rays, their
novel-view and same-view PSNRs and depth errors; and `RenderStep`, one source image to rendered rays,
which training and evaluation both run."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from ..common.precision import Precision
from ..model.config import RenderConfig
from ..model.grasp_head import images_to_tensor
from ..model.rays import box_rays, depth_cosines
from ..model.render import RenderOutput, psnr, render_rays, terminated_depth
from ..model.visionnerf import VisionNeRF
from .nerf_data import Views
from .presets import PretrainConfig


class RenderStep(nn.Module):
    """One source image -> rendered target rays. A module so DDP sees the whole step as forward().

    Fused models take the source views of one scene together: image (B, V, 3, H, W), K (B, V, 3, 3),
    E (B, V, 4, 4)."""

    def __init__(self, model: VisionNeRF, render: RenderConfig):
        super().__init__()
        self.model = model
        self.render = render

    def forward(self, image, K, E, origins, dirs, near, far, perturb: bool, generator=None) -> RenderOutput:
        if self.model.cfg.fused:
            B, V = image.shape[:2]
            feats = self.model.encode(image.flatten(0, 1))
            feats = feats.view(B, V, *feats.shape[1:])
        else:
            feats = self.model.encode(image)
        return render_rays(self.model.field(feats, K, E), origins, dirs, near, far, self.render, perturb, generator)


def source_inputs(views: Views, scene: int, sources: list[int], fused: bool, device) -> dict[str, torch.Tensor]:
    """image, K, E of a scene's source cameras as RenderStep takes them: one view (single conditioning,
    ``sources`` of length 1) or all of ``sources`` at once (fused)."""
    src = list(sources)
    image = images_to_tensor(views.rgb[scene, src], device)
    K = torch.from_numpy(views.K[scene, src]).float().to(device)
    E = torch.from_numpy(views.E[scene, src]).float().to(device)
    if fused:
        return {"image": image[None], "K": K[None], "E": E[None]}
    return {"image": image, "K": K, "E": E}


@dataclass
class _EvalItem:
    scene: int
    target: int
    rays: tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]  # origins, dirs, near, far (R, ...)
    rgb: torch.Tensor  # (R, 3) ground-truth colour
    baseline_mse: float  # of the mean training image on these pixels
    z: torch.Tensor  # (R,) ground-truth camera-frame z, clamped to the sampled interval
    cos: torch.Tensor  # (R,) ray direction . optical axis
    on_object: torch.Tensor  # (R,) bool: the pixel shows an object


@dataclass
class EvalResult:
    """One held-out evaluation: PSNRs (dB) and novel-view depth errors (mm of camera-frame z)."""

    novel_psnr: float | None = None
    same_view_psnr: float | None = None
    depth_mae_mm: float | None = None  # over all evaluated box pixels
    object_depth_mae_mm: float | None = None  # over the evaluated pixels that show an object


class HeldoutSet:
    """Fixed held-out (scene, source, target, pixels): the same pixels every evaluation, and for the baseline."""

    def __init__(self, views: Views, idx: np.ndarray, cfg: PretrainConfig, low, high, mean_image: np.ndarray):
        self.items: list[_EvalItem] = []
        for i in idx[: cfg.eval_scenes]:
            for t in range(views.rgb.shape[1]):
                o, d, near, far, hit = box_rays(views.K[i, t], views.E[i, t], low, high, views.image_size)
                pix = np.flatnonzero(hit.numpy())
                rng = np.random.default_rng([cfg.seed, 7, int(i), t])
                pix = np.sort(rng.choice(pix, size=min(cfg.eval_pixels, len(pix)), replace=False))
                gt = views.rgb[i, t].reshape(-1, 3)[pix].astype(np.float32) / 255.0
                base = mean_image[t].reshape(-1, 3)[pix]
                rays = (o[pix].float(), d[pix].float(), near[pix].float(), far[pix].float())
                cos = depth_cosines(views.E[i, t], d[pix])
                z = clamped_z(views.depth[i, t].reshape(-1)[pix], cos, near[pix], far[pix])
                on_obj = torch.from_numpy(views.objects[i, t].reshape(-1)[pix].copy())
                self.items.append(
                    _EvalItem(
                        int(i), t, rays, torch.from_numpy(gt), float(((base - gt) ** 2).mean()), z, cos.float(), on_obj
                    )
                )
        self.baseline_psnr = float(np.mean([psnr(it.baseline_mse) for it in self.items])) if self.items else None

    @torch.no_grad()
    def evaluate(self, step_module: RenderStep, views: Views, device, precision: Precision) -> EvalResult:
        """Novel-view PSNR (source != target), same-view PSNR, each the mean over images; novel-view depth
        MAE over all evaluated pixels and over those on objects (pooled over images).

        Single conditioning renders each target from every camera in turn; fused conditioning renders it
        from all the other cameras together (novel) and from all cameras, the target's included (same)."""
        if not self.items:
            return EvalResult()
        fused = step_module.model.cfg.fused
        was_training = step_module.training
        step_module.eval()
        novel, same = [], []
        err_all, err_obj = [], []
        n_views = views.rgb.shape[1]
        for it in self.items:
            if fused:
                others = [v for v in range(n_views) if v != it.target]
                conditions = ([others] if others else []) + [list(range(n_views))]
            else:
                conditions = [[s] for s in range(n_views)]
            for sources in conditions:
                is_novel = it.target not in sources
                src = source_inputs(views, it.scene, sources, fused, device)
                o, d, near, far = (r[None].to(device) for r in it.rays)
                with precision.autocast(device):
                    out = step_module(**src, origins=o, dirs=d, near=near, far=far, perturb=False)
                mse = float(((out.rgb_fine[0].float().cpu() - it.rgb) ** 2).mean())
                (novel if is_novel else same).append(psnr(mse))
                if is_novel:
                    z = terminated_depth(out.depth.float(), out.acc.float(), far)[0].cpu() * it.cos
                    err = (z - it.z).abs()
                    err_all.append(err)
                    err_obj.append(err[it.on_object])
        step_module.train(was_training)
        all_cat, obj_cat = torch.cat(err_all) if err_all else None, torch.cat(err_obj) if err_obj else None
        return EvalResult(
            novel_psnr=float(np.mean(novel)) if novel else None,
            same_view_psnr=float(np.mean(same)),
            depth_mae_mm=float(all_cat.mean()) * 1000.0 if all_cat is not None and all_cat.numel() else None,
            object_depth_mae_mm=float(obj_cat.mean()) * 1000.0 if obj_cat is not None and obj_cat.numel() else None,
        )


def clamped_z(depth: np.ndarray, cos: torch.Tensor, near: torch.Tensor, far: torch.Tensor) -> torch.Tensor:
    """The shard's camera-frame z of some pixels, clamped to the z range their rays sample ([near, far]
    of ray length x cos): a surface beyond the workspace box is seen as the box's far side."""
    z = torch.as_tensor(np.asarray(depth, dtype=np.float64), dtype=cos.dtype)
    return torch.minimum(torch.maximum(z, near.to(cos.dtype) * cos), far.to(cos.dtype) * cos).float()
