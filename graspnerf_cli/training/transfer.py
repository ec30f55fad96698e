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
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import __version__
from ..common.run_manifest import DatasetLink
from ..common.runs import run_path, runs_root
from ..common.stage import SKIPPED, StageResult, StageRun
from ..common.trainer import Check, Evaluation, Finished, LoopSpec, run_training
from ..data.store import check_name
from .grasp_manifest import BackboneLink, GraspModelManifest, HeldoutMetrics
from .transfer_plan import TransferPlan, TransferRequest, plan_transfer

if TYPE_CHECKING:  # the trainer imports torch, which a run found done never needs
    from .transfer_trainer import TransferTrainer


def default_out(req: TransferRequest, data_ref: str) -> Path:
    bb = Path(req.backbone).absolute().name if req.backbone is not None else "none"
    name, _, version = data_ref.partition("@")
    return run_path(runs_root() / "grasp", f"{check_name(name)}-{version}--{bb}--{req.config.preset}")


def run_transfer(req: TransferRequest) -> StageResult:
    """Train (or skip, or resume) a grasp-model run (common/stage.py): the fingerprint comes from the plan,
    and Θ is built and the scenes loaded only when there is work."""
    plan = plan_transfer(req)
    return _run(req, plan.ds.ref, plan.fingerprint, lambda: _trainer(req, plan))


def execute(tr: TransferTrainer) -> StageResult:
    """Run a prepared trainer through the stage skeleton: skip-if-identical, resume, train, weights, manifest."""
    return _run(tr.req, tr.ds.ref, tr.fingerprint(), lambda: tr)


def _trainer(req: TransferRequest, plan: TransferPlan) -> TransferTrainer:
    from .transfer_trainer import TransferTrainer

    tr = TransferTrainer(req, plan)
    if tr.fingerprint() != plan.fingerprint:  # the plan must name the run the trainer builds, or a skip lies
        raise RuntimeError(f"transfer: planned fingerprint {plan.fingerprint[:12]} != built {tr.fingerprint()[:12]}")
    return tr


def _run(req: TransferRequest, data_ref: str, fp: str, trainer: Callable[[], TransferTrainer]) -> StageResult:
    out = Path(req.out) if req.out is not None else default_out(req, data_ref)
    return run_training(
        out,
        fp,
        req,
        setup=trainer,  # Θ and the scenes: a misfit backbone, ViT file or dataset is refused before the folder
        body=lambda sr: _TransferBody(sr.setup, sr),
        kind="grasp_model",
        manifest=GraspModelManifest,
        describe=summary,
    )


class _TransferBody:
    """The transfer stage as a `TrainerBody` (common/trainer.py): a step is batch b of epoch e, in the
    order of a permutation drawn from (seed, e); the held-out metric joins the step line of every
    eval_every_epochs-th epoch and of the last."""

    def __init__(self, tr: TransferTrainer, sr: StageRun):
        self.tr, self.sr = tr, sr
        self.held: HeldoutMetrics | None = None
        desc = {"frozen": "transfer", "finetuned": "transfer (fine-tuning Ω, Φ)", "joint": "transfer (joint, no-NeRF)"}
        spe = tr.steps_per_epoch
        self.spec = LoopSpec(
            desc[tr.backbone_mode],
            "transfer",
            tr.total_steps,
            tr.cfg.checkpoint_every_steps,
            eval_every=spe * tr.cfg.eval_every_epochs,
            eval_joins_line=True,
            plain=tr.req.plain,
        )

    def state(self) -> dict[str, Any]:
        return {"trainable": self.tr.trainable_state(), "optim": self.tr.optim.state_dict()}

    def restore(self, state: dict[str, Any]) -> None:
        self.tr.load_trainable_state(state["trainable"])
        self.tr.optim.load_state_dict(state["optim"])

    def begin(self, start: int, checkpoint: dict[str, Any] | None) -> list[str]:
        tr = self.tr
        self.t0 = time.perf_counter()
        tr.build_caches()
        lines = []
        if tr.cache is not None:
            lines.append(
                f"cached Ω features of {tr.train.observations} training observations "
                f"({tr.cache.nbytes / 2**20:.0f} MiB, {tr.encoder_seconds:.1f} s)"
            )
        lines.append(tr.precision.log_line("transfer"))
        return lines + ([f"resuming from step {start}"] if self.sr.resume else [])

    def train_step(self, step: int, check: Check) -> float:
        epoch, b = divmod(step, self.tr.steps_per_epoch)
        perm = np.random.default_rng([self.tr.cfg.seed, epoch]).permutation(self.tr.units)
        return self.tr.train_step(epoch, b, perm, check)

    def metrics(self, done: int, loss: float) -> tuple[dict[str, Any], dict[str, Any]]:
        epoch = (done - 1) // self.tr.steps_per_epoch + 1
        top1 = {"top1": self.held.top1} if self.held else {}
        return {"step": done, "epoch": epoch, "loss": loss}, {"epoch": epoch, "loss": loss, **top1}

    def evaluate(self, done: int) -> Evaluation | None:
        self.held = self.tr.heldout()
        if self.held is None:
            return None
        return Evaluation({"heldout_top1": self.held.top1, "heldout_mean_rank": self.held.mean_rank})

    def divergence_hint(self, last_checkpoint: Path | None) -> str:
        from .transfer_trainer import DIVERGED_HINT

        return DIVERGED_HINT

    def finish(self, steps: int, loss: float) -> Finished:
        """The run's weights (Ψ alone when Ω, Φ stayed frozen) and manifest."""
        tr, req, fp = self.tr, self.tr.req, self.sr.fingerprint
        held = self.held if self.held is not None else tr.heldout()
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
            steps=steps,
            epochs=tr.cfg.epochs,
            train_observations=tr.train.observations,
            wall_time_s=time.perf_counter() - self.t0,
            final_loss=loss,
            heldout=held,
            extra={"encoder_cache_seconds": tr.encoder_seconds, "device": str(tr.device)},
        )
        return Finished(manifest, weights, meta)


def _backbone_datasets(bm: Any) -> list[str]:
    """Refs of the datasets a backbone was pretrained on (for the lineage entry)."""
    for name in ("datasets", "data"):
        value = getattr(bm, name, None)
        if value:
            return [getattr(v, "ref", str(v)) for v in value]
    return []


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
