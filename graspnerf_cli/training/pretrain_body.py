"""The work of a fresh or resumed `graspnerf pretrain` run, as a `TrainerBody` (common/trainer.py): Ω and Φ
built and initialised, the scenes and held-out set loaded, each step's batch drawn and trained, the held-out
evaluation and the manifest. training/pretrain.py decides first whether there is any work, without torch."""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
import torch.nn.functional as F

from .. import __version__
from ..common import ddp
from ..common.stage import StageRun
from ..common.torch_utils import seed_everything
from ..common.trainer import Check, Evaluation, Finished, LoopSpec
from ..model.rays import box_rays, depth_cosines
from ..model.render import RenderOutput, psnr, terminated_depth
from ..model.visionnerf import VisionNeRF
from ..model.vit_weights import load_vit
from .backbone_manifest import BackboneManifest, BackboneMetrics
from .nerf_data import Views, heldout_split, load_views
from .nerf_eval import EvalResult, HeldoutSet, RenderStep, clamped_z, source_inputs
from .presets import PretrainConfig

if TYPE_CHECKING:
    from .pretrain_plan import PretrainPlan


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
        z = clamped_z(views.depth[i, t].reshape(-1)[pix], cos, near[pix], far[pix])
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


@dataclass
class _Data:
    """The training and held-out scenes of a run."""

    views: Views
    train_idx: np.ndarray
    val_views: Views
    val_idx: np.ndarray
    heldout: str
    evalset: HeldoutSet | None  # on the main process only


@dataclass
class _Window:
    """The last log_every steps' (loss, PSNR) and depth L1 (mm), which a metrics line averages."""

    size: int
    steps: list[tuple[float, float]] = field(default_factory=list)
    depth: list[float] = field(default_factory=list)
    last_eval: EvalResult = field(default_factory=EvalResult)
    rays_per_s: float = 0.0


def with_model(s: PretrainPlan) -> PretrainPlan:
    """``s`` with Ω and Φ built from the run's seed and the ViT's planned initial weights loaded."""
    seed_everything(s.cfg.seed)
    model = VisionNeRF(s.cfg.model)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_vit(model.encoder, s.cfg.model, s.vit)
    return replace(s, device=torch.device(s.device), model=model, vit_warnings=[*s.vit_warnings, *caught])


def _data(s: PretrainPlan) -> _Data:
    cfg = s.cfg
    views = load_views(s.datasets)
    if s.val_datasets:
        train_idx = np.arange(len(views))
        val_views = load_views(s.val_datasets)
        val_idx, heldout = np.arange(len(val_views)), "all scenes of --val-data"
    else:
        train_idx, val_idx = heldout_split(views, cfg.val_scenes)
        val_views, heldout = views, f"the last whole episodes of the training data ({len(val_idx)} scenes)"
    mean_image = views.rgb[train_idx].astype(np.float32).mean(axis=0) / 255.0  # (V, H, W, 3) per camera
    evalset = HeldoutSet(val_views, val_idx, cfg, *s.box, mean_image) if s.info.is_main else None
    return _Data(views, train_idx, val_views, val_idx, heldout, evalset)


class PretrainBody:
    """The pretrain stage as a `TrainerBody` (common/trainer.py): Ω, Φ, Adam and the scenes of a run."""

    def __init__(self, sr: StageRun, s: PretrainPlan):
        """``s``: the plan with its model built (`with_model`)."""
        self.sr, self.s, cfg = sr, s, s.cfg
        self.data = _data(s)
        s.model.to(s.device).train()
        self.step_module = RenderStep(s.model, cfg.render)
        self.trained = ddp.wrap(self.step_module, s.info, s.device)
        enc_params = [p for p in s.model.encoder.parameters() if p.requires_grad]
        self.opt = torch.optim.Adam(
            [{"params": enc_params, "lr": 0.0}, {"params": list(s.model.mlp.parameters()), "lr": 0.0}]
        )
        self.window = _Window(cfg.log_every)
        self.spec = LoopSpec(
            "pretrain", "pretrain", cfg.steps, cfg.checkpoint_every, cfg.log_every, cfg.eval_every, plain=s.req.plain
        )

    def state(self) -> dict[str, Any]:
        return {"model": self.s.model.state_dict(), "optimizer": self.opt.state_dict()}

    def restore(self, state: dict[str, Any]) -> None:
        self.s.model.load_state_dict(state["model"])
        self.opt.load_state_dict(state["optimizer"])

    def begin(self, start: int, checkpoint: dict[str, Any] | None) -> list[str]:
        s, data = self.s, self.data
        self.t_loop = self.t_last = self.t_step = time.perf_counter()
        if not s.info.is_main:
            return []
        lines = [f"warning: {w.message}" for w in s.vit_warnings]
        lines.append(
            f"{self.sr.action} run in {self.sr.run.path}: {len(data.train_idx)} train scenes, held out: {data.heldout}"
        )
        return [*lines, s.precision.log_line("pretrain")]

    def train_step(self, step: int, check: Check) -> float:
        """One optimiser step on this process's batch; a non-finite loss (mean over processes) ends the run."""
        s, window = self.s, self.window
        cfg, info, device = s.cfg, s.info, s.device
        _set_lr(self.opt, cfg, step)
        batch, gt, gen, depth_target = _draw(self.data.views, self.data.train_idx, cfg, step, info.rank, *s.box, device)
        with s.precision.autocast(device):
            out = self.trained(**batch, perturb=True, generator=gen)
        mse_c = F.mse_loss(out.rgb_coarse.float(), gt)
        mse_f = F.mse_loss(out.rgb_fine.float(), gt)
        loss = mse_c + mse_f
        if depth_target is not None:
            l1 = depth_l1(out, depth_target)
            loss = loss + cfg.depth_weight * l1
            window.depth.append(float(ddp.mean_over_ranks(l1.detach(), info)) / 2 * 1000.0)  # mm per render
            window.depth = window.depth[-window.size :]
        mean_loss = ddp.mean_over_ranks(loss.detach(), info)
        check(mean_loss, f"step {step}")
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        window.steps.append((float(mean_loss), psnr(float(ddp.mean_over_ranks(mse_f.detach(), info)))))
        window.steps = window.steps[-window.size :]
        self.t_step = time.perf_counter()
        return float(mean_loss)

    def metrics(self, done: int, loss: float) -> tuple[dict[str, Any], dict[str, Any]]:
        """The window's means (written by the main process) and the progress fields."""
        window, opt = self.window, self.opt
        window.rays_per_s = (
            len(window.steps) * self.s.cfg.rays_per_step * self.s.info.world_size / max(self.t_step - self.t_last, 1e-9)
        )
        self.t_last = self.t_step
        rec = dict(
            step=done,
            loss=float(np.mean([w[0] for w in window.steps])),
            psnr=float(np.mean([w[1] for w in window.steps])),
            lr_omega=opt.param_groups[0]["lr"],
            lr_phi=opt.param_groups[1]["lr"],
            rays_per_s=window.rays_per_s,
        )
        if window.depth:
            rec["depth_l1_mm"] = float(np.mean(window.depth))
        return rec, dict(loss=rec["loss"], psnr=rec["psnr"], rays_s=round(window.rays_per_s))

    def evaluate(self, done: int) -> Evaluation | None:
        if self.data.evalset is None:
            return None
        self.window.last_eval, evaluation = _evaluate(self.s, self.data, self.step_module, done)
        return evaluation

    def divergence_hint(self, last_checkpoint: Path | None) -> str:
        if last_checkpoint is None:
            return "no checkpoint was written yet; lower --lr-omega/--lr-phi and run again"
        return f"last good checkpoint: {last_checkpoint}; lower --lr-omega/--lr-phi, then --resume"

    def finish(self, steps: int, loss: float) -> Finished:
        manifest = _manifest(self.s, self.data, self.window, time.perf_counter() - self.t_loop)
        return Finished(manifest, self.s.model.state_dict(), {"fingerprint": self.s.fp, "kind": "backbone"})


def _evaluate(s: PretrainPlan, data: _Data, step_module: RenderStep, done: int) -> tuple[EvalResult, Evaluation | None]:
    """The held-out evaluation after step ``done``, with its metrics line and log line (None: no novel view)."""
    evalset = data.evalset
    result = evalset.evaluate(step_module, data.val_views, s.device, s.precision)
    if result.novel_psnr is None:
        return result, None
    metrics = dict(
        heldout_psnr=result.novel_psnr,
        heldout_same_view_psnr=result.same_view_psnr,
        baseline_psnr=evalset.baseline_psnr,
        heldout_depth_mae_mm=result.depth_mae_mm,
        heldout_object_depth_mae_mm=result.object_depth_mae_mm,
    )
    obj_mae = result.object_depth_mae_mm
    message = (
        f"step {done}: held-out PSNR {result.novel_psnr:.2f} dB "
        f"(same view {result.same_view_psnr:.2f}), mean-image baseline "
        f"{evalset.baseline_psnr:.2f} dB; depth MAE {result.depth_mae_mm:.1f} mm "
        f"(objects {'n/a' if obj_mae is None else f'{obj_mae:.1f}'} mm)"
    )
    return result, Evaluation(metrics, message)


def _manifest(s: PretrainPlan, data: _Data, window: _Window, seconds: float) -> BackboneManifest:
    cfg, last_eval, steps = s.cfg, window.last_eval, window.steps
    metrics = BackboneMetrics(
        steps=cfg.steps,
        final_loss=float(np.mean([w[0] for w in steps])) if steps else float("nan"),
        train_psnr=float(np.mean([w[1] for w in steps])) if steps else float("nan"),
        heldout_psnr=last_eval.novel_psnr,
        heldout_same_view_psnr=last_eval.same_view_psnr,
        heldout_depth_mae_mm=last_eval.depth_mae_mm,
        heldout_object_depth_mae_mm=last_eval.object_depth_mae_mm,
        baseline_psnr=data.evalset.baseline_psnr if data.evalset is not None else None,
        heldout_scenes=min(len(data.val_idx), cfg.eval_scenes),
        train_scenes=len(data.train_idx),
        seconds=seconds,
        rays_per_s=window.rays_per_s,
    )
    return BackboneManifest(
        fingerprint=s.fp,
        datasets=s.inputs,
        val_datasets=s.val_inputs,
        heldout=data.heldout,
        workspace_low=tuple(float(v) for v in s.low),
        workspace_high=tuple(float(v) for v in s.high),
        config=cfg,
        code_version=__version__,
        vit_init=s.vit,
        world_size=s.info.world_size,
        device=str(s.device),
        metrics=metrics,
    )
