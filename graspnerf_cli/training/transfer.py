"""`graspnerf transfer`: train the grasp-success head Ψ (paper section 3.1, "Training").

With a backbone run, Ω and Φ are loaded and frozen; the features of every observation (scene ×
camera) are computed once, cached, and reused every epoch, so a step costs Φ's forward pass and
Ψ's forward and backward pass only. With ``backbone=None`` (``--backbone none``, the paper's
no-NeRF baseline) Ω, Φ and Ψ start from the ViT initialisation only and train jointly.

Loss: for each observation, 2048 candidates with the same d = (0, 0, -1): index 0 a point drawn
afresh on the demonstrated object's top face, 2047 uniform in the workspace; cross-entropy with
target 0. The held-out metric scores fixed candidates on held-out scenes: the rank of the positive
(1 = best) and the share of observations where it ranks first.
"""

from __future__ import annotations

import datetime as _dt
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..common.progress import TrainingProgress
from ..common.run_manifest import DatasetLink
from ..common.runs import RunDir, run_path, runs_root
from ..common.stage import SKIPPED, StageResult, StageRun, run_stage
from ..data.store import check_name
from .grasp_manifest import BackboneLink, GraspModelManifest, HeldoutMetrics
from .transfer_config import grasp_model_fingerprint
from .transfer_data import ObservationSet, first_episodes, heldout_split
from .transfer_trainer import TransferRequest, TransferTrainer

__all__ = [
    "ObservationSet",
    "grasp_model_fingerprint",
    "first_episodes",
    "heldout_split",
    "TransferRequest",
    "TransferTrainer",
    "execute",
    "run_transfer",
]


def default_out(req: TransferRequest, data_ref: str) -> Path:
    bb = Path(req.backbone).absolute().name if req.backbone is not None else "none"
    name, _, version = data_ref.partition("@")
    return run_path(runs_root() / "grasp", f"{check_name(name)}-{version}--{bb}--{req.config.preset}")


def run_transfer(req: TransferRequest) -> StageResult:
    """Train (or skip, or resume) a grasp-model run (common/stage.py)."""
    return execute(TransferTrainer(req))


def execute(tr: TransferTrainer) -> StageResult:
    """Run a prepared trainer through the stage skeleton: skip-if-identical, resume, train, weights, manifest."""
    req = tr.req
    return run_stage(
        Path(req.out) if req.out is not None else default_out(req, tr.ds.ref),
        tr.fingerprint(),
        kind="grasp_model",
        manifest=GraspModelManifest,
        done="trained",
        body=lambda sr: _train(tr, sr),
        describe=summary,
        force=req.force,
        resume=req.resume,
    )


def _train(tr: TransferTrainer, sr: StageRun) -> GraspModelManifest:
    """The transfer stage's loop, weights and manifest (a fresh or resumed run)."""
    req, run, fp = tr.req, sr.run, sr.fingerprint

    def restore(ckpt: dict[str, Any]) -> int:
        tr.load_trainable_state(ckpt["trainable"])
        tr.optim.load_state_dict(ckpt["optim"])
        return int(ckpt["step"])

    step, _ = sr.resume_from(restore, tr.total_steps)

    t0 = time.perf_counter()
    tr.build_caches()
    held: HeldoutMetrics | None = None
    loss = float("nan")
    desc = {"frozen": "transfer", "finetuned": "transfer (fine-tuning Ω, Φ)", "joint": "transfer (joint, no-NeRF)"}[
        tr.backbone_mode
    ]
    with TrainingProgress(tr.total_steps, desc, plain=req.plain) as progress:
        if tr.cache is not None:
            progress.log(
                f"cached Ω features of {tr.train.observations} training observations "
                f"({tr.cache.nbytes / 2**20:.0f} MiB, {tr.encoder_seconds:.1f} s)"
            )
        progress.log(tr.precision.log_line("transfer"))
        if sr.resume:
            progress.log(f"resuming from step {step}")
        while step < tr.total_steps:
            epoch, b = divmod(step, tr.steps_per_epoch)
            perm = np.random.default_rng([tr.cfg.seed, epoch]).permutation(tr.units)
            loss = tr.train_step(epoch, b, perm)
            step += 1
            record: dict[str, Any] = {"step": step, "epoch": epoch + 1, "loss": loss}
            epoch_done = step % tr.steps_per_epoch == 0
            if epoch_done and ((epoch + 1) % tr.cfg.eval_every_epochs == 0 or step == tr.total_steps):
                held = tr.heldout()
                if held is not None:
                    record.update(heldout_top1=held.top1, heldout_mean_rank=held.mean_rank)
            run.log_metrics(record)
            progress.update(step, epoch=epoch + 1, loss=loss, **({"top1": held.top1} if held else {}))
            if step % tr.cfg.checkpoint_every_steps == 0 or step == tr.total_steps:
                state = {
                    "step": step,
                    "trainable": tr.trainable_state(),
                    "optim": tr.optim.state_dict(),
                    "fingerprint": fp,
                }
                run.save_checkpoint(step, state)
    if held is None:
        held = tr.heldout()
    if not math.isfinite(loss):
        loss = _last_loss(run)
    return _finish(tr, sr, step, loss, held, t0)


def _finish(
    tr: TransferTrainer, sr: StageRun, step: int, loss: float, held: HeldoutMetrics | None, t0: float
) -> GraspModelManifest:
    """The run's weights (Ψ alone when Ω, Φ stayed frozen) and manifest, written into the run folder."""
    req, fp = tr.req, sr.fingerprint
    weights = (
        tr.model.state_dict() if not tr.frozen else {f"head.{k}": v for k, v in tr.model.head.state_dict().items()}
    )
    contents = "head" if tr.frozen else "full"
    meta = {"contents": contents, "fingerprint": fp}
    if tr.backbone_manifest is not None:
        meta["backbone_fingerprint"] = tr.backbone_manifest.fingerprint
    bm = tr.backbone_manifest
    manifest = GraspModelManifest(
        graspnerf_version=__version__,
        fingerprint=fp,
        created_utc=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        backbone_mode=tr.backbone_mode,
        backbone=BackboneLink(
            path=str(Path(req.backbone).resolve()),
            fingerprint=bm.fingerprint,
            datasets=_backbone_datasets(bm),
        )
        if bm is not None
        else None,
        vit_init=tr.vit_init,
        model=tr.model.nerf.cfg,
        dataset=DatasetLink.of(tr.datasets[0]),
        datasets=[DatasetLink.of(d) for d in tr.datasets] if len(tr.datasets) > 1 else None,
        val_dataset=DatasetLink.of(tr.val_ds) if tr.val_ds is not None else None,
        heldout_scenes=tr.heldout_scenes,
        config=tr.cfg,
        weights_contents=contents,
        steps=step,
        epochs=tr.cfg.epochs,
        train_observations=tr.train.observations,
        wall_time_s=time.perf_counter() - t0,
        final_loss=loss,
        heldout=held,
        extra={"encoder_cache_seconds": tr.encoder_seconds, "device": str(tr.device)},
    )
    return sr.finish(manifest, weights, metadata=meta)  # type: ignore[return-value]


def _backbone_datasets(bm: Any) -> list[str]:
    """Refs of the datasets a backbone was pretrained on (for the lineage entry)."""
    for name in ("datasets", "data"):
        value = getattr(bm, name, None)
        if value:
            return [getattr(v, "ref", str(v)) for v in value]
    return []


def _last_loss(run: RunDir) -> float:
    for rec in reversed(run.read_metrics()):
        if "loss" in rec:
            return float(rec["loss"])
    return float("nan")


def summary(status: str, run: Path, m: GraspModelManifest) -> dict[str, Any]:
    """What `transfer --json` prints."""
    return {
        "status": status,
        **({"reason": "identical run exists"} if status == SKIPPED else {}),
        "run": str(run),
        "fingerprint": m.fingerprint,
        "backbone_mode": m.backbone_mode,
        "steps": m.steps,
        "final_loss": m.final_loss,
        "heldout": m.heldout.model_dump() if m.heldout else None,
    }
