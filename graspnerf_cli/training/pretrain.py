"""`graspnerf pretrain`: VisionNeRF novel-view training on the three fixed cameras.

Each step takes one scene (per process), a source and a target camera drawn from the three, and a
batch of rays from the target image inside the workspace box. A fused model (conditioning on all
views at once) is trained leave-one-view-out: the target camera is drawn, and Φ is conditioned on the
other cameras only (``source_views`` of them; 0 = all the others), so it never sees the view it renders. The loss is the MSE of the coarse and of
the fine render, plus, with ``depth_weight`` W > 0, W x the L1 error (metres of camera-frame z) of
their expected depths against the shard's depth on the same rays. Every step's randomness derives from (seed, step, rank), so a resumed run repeats the
uninterrupted one exactly.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .. import FINGERPRINT_CODE_VERSION, __version__
from ..common.atomic import fingerprint as json_fingerprint
from ..common.errors import TrainingDivergedError, UsageError, ValidationError
from ..common.precision import Precision, resolve_precision
from ..common.progress import TrainingProgress
from ..common.run_manifest import DatasetLink
from ..common.runs import run_path, runs_root
from ..common.stage import StageResult, StageRun, run_stage
from ..common.torch_utils import pick_device, seed_everything
from ..data.store import check_name
from ..model.config import RenderConfig
from ..model.grasp_head import images_to_tensor
from ..model.render import RenderOutput, render_rays, terminated_depth
from ..model.visionnerf import VisionNeRF
from ..model.vit_weights import VitInit, init_vit
from . import ddp
from .backbone_manifest import BackboneManifest, BackboneMetrics
from .nerf_data import Views, box_rays, depth_cosines, heldout_split, load_views, psnr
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
class PretrainRequest:
    data: list[str]
    config: PretrainConfig
    out: Path | None = None
    val_data: list[str] = field(default_factory=list)
    resume: bool = False
    force: bool = False
    vit_weights: Path | None = None
    vit_pretrained: bool = False
    device: str = "auto"
    plain: bool | None = None  # progress as plain lines (None: when stderr is not a terminal)
    preset_name: str | None = None  # the --preset given, for the default run folder (None: config.preset)


def summary(status: str, run: Path, manifest: BackboneManifest) -> dict[str, Any]:
    """What `pretrain --json` prints."""
    return {"status": status, "run": str(run), **manifest.metrics.model_dump()}


def default_out(refs: list[str], preset: str) -> Path:
    names = "+".join(check_name(r.split("@")[0]) for r in refs)
    return run_path(runs_root() / "nerf", f"{names}--{preset}")


def _open(refs: list[str], flag: str):
    from ..data import open_dataset

    if not refs and flag == "--data":
        raise UsageError("no training data", hint="pass --data REF (e.g. multi-A-train)")
    out = []
    for ref in refs:
        ds = open_dataset(ref, verify_bytes=True)
        if len(ds) == 0:
            raise ValidationError(f"{flag} {ds.ref} has no scenes", hint="generate scenes with `graspnerf gen-scenes`")
        out.append(ds)
    return out


def _check_compatible(datasets, cfg: PretrainConfig) -> tuple[PretrainConfig, np.ndarray, np.ndarray]:
    """One image size and one workspace for all inputs; the model takes the data's image size."""
    sizes = {tuple(d.image_size) for d in datasets}
    spaces = {(tuple(d.workspace.low), tuple(d.workspace.high)) for d in datasets}
    if len(sizes) > 1:
        raise UsageError(f"datasets have different image sizes {sorted(sizes)}", hint="pretrain on one image size")
    if len(spaces) > 1:
        raise UsageError("datasets have different workspaces", hint="pretrain on datasets of one workspace")
    size = sizes.pop()
    if tuple(cfg.model.image_size) != size:
        cfg = cfg.model_copy(update={"model": cfg.model.model_copy(update={"image_size": size})})
        cfg = PretrainConfig.model_validate(cfg.model_dump())  # re-validate (divisible by 16)
    low, high = spaces.pop()
    return cfg, np.asarray(low, np.float64), np.asarray(high, np.float64)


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


class _EvalSet:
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
                z = _clamped_z(views.depth[i, t].reshape(-1)[pix], cos, near[pix], far[pix])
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


def _clamped_z(depth: np.ndarray, cos: torch.Tensor, near: torch.Tensor, far: torch.Tensor) -> torch.Tensor:
    """The shard's camera-frame z of some pixels, clamped to the z range their rays sample ([near, far]
    of ray length x cos): a surface beyond the workspace box is seen as the box's far side."""
    z = torch.as_tensor(np.asarray(depth, dtype=np.float64), dtype=cos.dtype)
    return torch.minimum(torch.maximum(z, near.to(cos.dtype) * cos), far.to(cos.dtype) * cos).float()


def depth_l1(out: RenderOutput, target: dict[str, torch.Tensor]) -> torch.Tensor:
    """Mean L1 (m of camera-frame z) of the coarse and of the fine expected depth against the target,
    summed as the colour loss sums its two MSEs. target: z, cos, far, each (B, R)."""
    far, cos, z = target["far"], target["cos"], target["z"]
    fine = terminated_depth(out.depth.float(), out.acc.float(), far) * cos
    coarse_d = out.depth_coarse if out.depth_coarse is not None else out.depth
    coarse_a = out.acc_coarse if out.acc_coarse is not None else out.acc
    coarse = terminated_depth(coarse_d.float(), coarse_a.float(), far) * cos
    return F.l1_loss(coarse, z) + F.l1_loss(fine, z)


def _choose_views(
    views: Views, train_idx: np.ndarray, cfg: PretrainConfig, step: int, rank: int
) -> tuple[np.random.Generator, int, list[int], int]:
    """The step's generator (seeded by seed, step, rank), after drawing the scene, the source cameras and
    the target camera. Single conditioning: one source, drawn independently of the target (it may be
    the target). Fused: the target first, then the sources among the other cameras only."""
    rng = np.random.default_rng([cfg.seed, step, rank])
    i = int(train_idx[rng.integers(len(train_idx))])
    n_views = views.rgb.shape[1]
    if not cfg.model.fused:
        s, t = (int(c) for c in rng.integers(n_views, size=2))
        return rng, i, [s], t
    t = int(rng.integers(n_views))
    others = [v for v in range(n_views) if v != t]
    k = len(others) if cfg.source_views == 0 else min(cfg.source_views, len(others))
    if k < len(others):
        others = sorted(int(v) for v in rng.choice(others, size=k, replace=False))
    return rng, i, others, t


def _draw(views: Views, train_idx: np.ndarray, cfg: PretrainConfig, step: int, rank: int, low, high, device):
    """The batch of one step for one process: a scene, source and target cameras, target rays; and, with
    depth_weight > 0, the depth target of the same rays (else None). Depth takes nothing from the RNG."""
    rng, i, sources, t = _choose_views(views, train_idx, cfg, step, rank)
    o, d, near, far, hit = box_rays(views.K[i, t], views.E[i, t], low, high, views.image_size)
    hit_np = hit.numpy()
    pix = _sample_pixels(rng, np.flatnonzero(hit_np), cfg.rays_per_step)
    n_obj = int(round(cfg.object_ray_fraction * cfg.rays_per_step))
    on_objects = np.flatnonzero(hit_np & views.objects[i, t].reshape(-1))
    if n_obj and len(on_objects):
        # Objects cover a few percent of the image; without this most rays teach the empty table.
        pix[:n_obj] = _sample_pixels(rng, on_objects, n_obj)
    gt = torch.from_numpy(views.rgb[i, t].reshape(-1, 3)[pix].astype(np.float32) / 255.0)[None].to(device)
    gen = torch.Generator(device=device).manual_seed(int(rng.integers(1 << 62)))
    batch = dict(
        **source_inputs(views, i, sources, cfg.model.fused, device),
        origins=o[pix].float()[None].to(device),
        dirs=d[pix].float()[None].to(device),
        near=near[pix].float()[None].to(device),
        far=far[pix].float()[None].to(device),
    )
    depth_target = None
    if cfg.depth_weight > 0:
        cos = depth_cosines(views.E[i, t], d[pix])
        z = _clamped_z(views.depth[i, t].reshape(-1)[pix], cos, near[pix], far[pix])
        depth_target = {"z": z[None].to(device), "cos": cos.float()[None].to(device), "far": batch["far"]}
    return batch, gt, gen, depth_target


def _sample_pixels(rng: np.random.Generator, candidates: np.ndarray, n: int) -> np.ndarray:
    return rng.choice(candidates, size=n, replace=len(candidates) < n)


def lr_factor(cfg: PretrainConfig, step: int) -> float:
    """Linear warm-up from 0 over warmup_steps, then constant or a cosine decay to lr_final_factor at the last step."""
    if cfg.warmup_steps > 0 and step < cfg.warmup_steps:
        return (step + 1) / cfg.warmup_steps
    if cfg.lr_decay == "none":
        return 1.0
    span = max(cfg.steps - 1 - cfg.warmup_steps, 1)
    progress = min(max(step - cfg.warmup_steps, 0) / span, 1.0)
    return cfg.lr_final_factor + (1.0 - cfg.lr_final_factor) * 0.5 * (1.0 + math.cos(math.pi * progress))


def _set_lr(opt: torch.optim.Optimizer, cfg: PretrainConfig, step: int) -> None:
    factor = lr_factor(cfg, step)
    opt.param_groups[0]["lr"] = cfg.lr_omega * factor
    opt.param_groups[1]["lr"] = cfg.lr_phi * factor


def run_fingerprint(inputs, val_inputs, cfg: PretrainConfig, vit: VitInit) -> str:
    config = cfg.model_dump(mode="json")
    if config.get("depth_weight") == 0.0:
        del config["depth_weight"]  # colour-only runs keep the fingerprint they had before the option existed
    if config.get("source_views") == 0:
        del config["source_views"]  # likewise for runs made before fused pretraining
    return json_fingerprint(
        {
            "kind": "backbone",
            "inputs": [(i.ref, i.fingerprint) for i in inputs],
            "val_inputs": [(i.ref, i.fingerprint) for i in val_inputs],
            "config": config,
            "code_version": FINGERPRINT_CODE_VERSION,
            "vit": [vit.source, vit.vit_name, vit.file_sha256],
        }
    )


def pretrain(req: PretrainRequest) -> StageResult:
    """Train (or skip, or resume) a VisionNeRF run (common/stage.py). Library entry of the CLI."""
    device = pick_device(req.device)
    info = ddp.init_distributed(device)
    device = ddp.local_device(device, info)
    try:
        return _pretrain(req, device, info)
    finally:
        ddp.shutdown(info)


def _pretrain(req: PretrainRequest, device: torch.device, info: ddp.DistInfo) -> StageResult:
    datasets = _open(req.data, "--data")
    val_datasets = _open(req.val_data, "--val-data")
    trained = {d.fingerprint for d in datasets}
    for v in val_datasets:
        if v.fingerprint in trained:
            raise UsageError(
                f"--val-data {v.ref} is one of the training datasets: its held-out PSNR would measure the training "
                "scenes",
                hint="pass a dataset of other scenes (gen-scenes --split test --seed S), or leave --val-data out",
            )
    cfg, low, high = _check_compatible(datasets + val_datasets, req.config)
    precision = resolve_precision(cfg.precision, device)
    cfg = cfg.model_copy(update={"precision": precision.name})  # the fingerprint and manifest say what ran
    box_low = low - cfg.render.box_margin
    box_high = high + cfg.render.box_margin
    inputs, val_inputs = [DatasetLink.of(d) for d in datasets], [DatasetLink.of(d) for d in val_datasets]
    seed_everything(cfg.seed)
    model = VisionNeRF(cfg.model)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        vit = init_vit(model.encoder, cfg.model, file=req.vit_weights, pretrained=req.vit_pretrained)
    fp = run_fingerprint(inputs, val_inputs, cfg, vit)

    def train(sr: StageRun) -> BackboneManifest:
        run, status = sr.run, sr.action
        views = load_views(datasets)
        if val_datasets:
            train_idx = np.arange(len(views))
            val_views = load_views(val_datasets)
            val_idx, heldout = np.arange(len(val_views)), "all scenes of --val-data"
        else:
            train_idx, val_idx = heldout_split(views, cfg.val_scenes)
            val_views, heldout = views, f"the last whole episodes of the training data ({len(val_idx)} scenes)"
        mean_image = views.rgb[train_idx].astype(np.float32).mean(axis=0) / 255.0  # (V, H, W, 3) per camera
        evalset = _EvalSet(val_views, val_idx, cfg, box_low, box_high, mean_image) if info.is_main else None

        model.to(device).train()
        step_module = RenderStep(model, cfg.render)
        trained = ddp.wrap(step_module, info, device)
        enc_params = [p for p in model.encoder.parameters() if p.requires_grad]
        opt = torch.optim.Adam([{"params": enc_params, "lr": 0.0}, {"params": list(model.mlp.parameters()), "lr": 0.0}])

        def restore(ckpt: dict[str, Any]) -> int:
            model.load_state_dict(ckpt["model"])
            opt.load_state_dict(ckpt["optimizer"])
            return int(ckpt["step"])

        start, _ = sr.resume_from(restore, cfg.steps)

        window: list[tuple[float, float]] = []
        depth_window: list[float] = []
        last_eval = EvalResult()
        rays_per_s = 0.0
        t_loop = time.perf_counter()
        t_last = t_loop
        with TrainingProgress(cfg.steps, "pretrain", plain=req.plain) as progress:
            if info.is_main:
                for w in caught:
                    progress.log(f"warning: {w.message}")
                progress.log(f"{status} run in {run.path}: {len(train_idx)} train scenes, held out: {heldout}")
                progress.log(precision.log_line("pretrain"))
            for step in range(start, cfg.steps):
                _set_lr(opt, cfg, step)
                batch, gt, gen, depth_target = _draw(views, train_idx, cfg, step, info.rank, box_low, box_high, device)
                with precision.autocast(device):
                    out = trained(**batch, perturb=True, generator=gen)
                mse_c = F.mse_loss(out.rgb_coarse.float(), gt)
                mse_f = F.mse_loss(out.rgb_fine.float(), gt)
                loss = mse_c + mse_f
                if depth_target is not None:
                    l1 = depth_l1(out, depth_target)
                    loss = loss + cfg.depth_weight * l1
                    depth_window.append(float(ddp.mean_over_ranks(l1.detach(), info)) / 2 * 1000.0)  # mm per render
                    depth_window = depth_window[-cfg.log_every :]
                mean_loss = ddp.mean_over_ranks(loss.detach(), info)
                if not torch.isfinite(mean_loss):
                    last = run.latest_checkpoint_path()
                    raise TrainingDivergedError(
                        f"pretrain loss became {mean_loss.item()} at step {step}",
                        hint=f"last good checkpoint: {last}; lower --lr-omega/--lr-phi, then --resume"
                        if last is not None
                        else "no checkpoint was written yet; lower --lr-omega/--lr-phi and run again",
                    )
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                window.append((float(mean_loss), psnr(float(ddp.mean_over_ranks(mse_f.detach(), info)))))
                window = window[-cfg.log_every :]
                done = step + 1
                if done % cfg.log_every == 0 or done == cfg.steps:
                    now = time.perf_counter()
                    n_steps = len(window)
                    rays_per_s = n_steps * cfg.rays_per_step * info.world_size / max(now - t_last, 1e-9)
                    t_last = now
                    rec = dict(
                        step=done,
                        loss=float(np.mean([w[0] for w in window])),
                        psnr=float(np.mean([w[1] for w in window])),
                        lr_omega=opt.param_groups[0]["lr"],
                        lr_phi=opt.param_groups[1]["lr"],
                        rays_per_s=rays_per_s,
                    )
                    if depth_window:
                        rec["depth_l1_mm"] = float(np.mean(depth_window))
                    if info.is_main:
                        run.log_metrics(rec)
                    progress.update(done, loss=rec["loss"], psnr=rec["psnr"], rays_s=round(rays_per_s))
                if evalset is not None and (done % cfg.eval_every == 0 or done == cfg.steps):
                    last_eval = evalset.evaluate(step_module, val_views, device, precision)
                    if last_eval.novel_psnr is not None:
                        run.log_metrics(
                            dict(
                                step=done,
                                heldout_psnr=last_eval.novel_psnr,
                                heldout_same_view_psnr=last_eval.same_view_psnr,
                                baseline_psnr=evalset.baseline_psnr,
                                heldout_depth_mae_mm=last_eval.depth_mae_mm,
                                heldout_object_depth_mae_mm=last_eval.object_depth_mae_mm,
                            )
                        )
                        obj_mae = last_eval.object_depth_mae_mm
                        progress.log(
                            f"step {done}: held-out PSNR {last_eval.novel_psnr:.2f} dB "
                            f"(same view {last_eval.same_view_psnr:.2f}), mean-image baseline "
                            f"{evalset.baseline_psnr:.2f} dB; depth MAE {last_eval.depth_mae_mm:.1f} mm "
                            f"(objects {'n/a' if obj_mae is None else f'{obj_mae:.1f}'} mm)"
                        )
                if info.is_main and (done % cfg.checkpoint_every == 0 or done == cfg.steps):
                    run.save_checkpoint(
                        done,
                        {"step": done, "model": model.state_dict(), "optimizer": opt.state_dict(), "fingerprint": fp},
                    )
        seconds = time.perf_counter() - t_loop
        metrics = BackboneMetrics(
            steps=cfg.steps,
            final_loss=float(np.mean([w[0] for w in window])) if window else float("nan"),
            train_psnr=float(np.mean([w[1] for w in window])) if window else float("nan"),
            heldout_psnr=last_eval.novel_psnr,
            heldout_same_view_psnr=last_eval.same_view_psnr,
            heldout_depth_mae_mm=last_eval.depth_mae_mm,
            heldout_object_depth_mae_mm=last_eval.object_depth_mae_mm,
            baseline_psnr=evalset.baseline_psnr if evalset is not None else None,
            heldout_scenes=min(len(val_idx), cfg.eval_scenes),
            train_scenes=len(train_idx),
            seconds=seconds,
            rays_per_s=rays_per_s,
        )
        manifest = BackboneManifest(
            fingerprint=fp,
            datasets=inputs,
            val_datasets=val_inputs,
            heldout=heldout,
            workspace_low=tuple(float(v) for v in low),
            workspace_high=tuple(float(v) for v in high),
            config=cfg,
            code_version=__version__,
            vit_init=vit,
            world_size=info.world_size,
            device=str(device),
            metrics=metrics,
        )
        sr.finish(manifest, model.state_dict(), metadata={"fingerprint": fp, "kind": "backbone"})
        ddp.barrier(info)
        return manifest

    return run_stage(
        req.out or default_out([d.ref for d in datasets], req.preset_name or cfg.preset),
        fp,
        kind="backbone",
        manifest=BackboneManifest,
        done="trained",
        body=train,
        describe=summary,
        force=req.force,
        resume=req.resume,
        main=info.is_main,
        share=lambda action: ddp.broadcast_object(action, info),  # every process follows the main one's decision
    )
