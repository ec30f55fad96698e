"""`graspnerf train-baseline transporter`: train the pick FCN on demonstrations; load it back.

The run folder is a RunDir like every other stage's: weights.safetensors, metrics.jsonl,
checkpoints/ and manifest.json (PickModelManifest, written last). The same dataset, demos and config
give the same fingerprint: re-running is a no-op that says so; ``--force`` redoes it; ``--resume``
continues from the last checkpoint (each step's batch and augmentation are drawn from (seed, step),
so a resumed run takes the same steps as an uninterrupted one).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..common.atomic import fingerprint as json_fingerprint
from ..common.errors import UsageError, ValidationError
from ..common.runs import RunDir, runs_root
from ..common.stage import SKIPPED, StageResult, StageRun
from ..common.torch_utils import stage_device
from ..common.trainer import run_training
from .heightmap import Grid, check_has_depth
from .pick_config import PickConfig
from .pick_manifest import PICK_KIND, PickModelManifest


@dataclass
class PickRequest:
    data: str
    config: PickConfig
    out: Path | None = None
    demos: int | None = None  # None: every scene of --data
    resume: bool = False
    force: bool = False
    device: str = "auto"
    store: Path | None = None
    plain: bool | None = None


def default_out(ref: str, cfg: PickConfig, demos: int | None) -> Path:
    tail = f"--{demos}demos" if demos is not None else ""
    return runs_root() / "baselines" / f"transporter--{ref.replace('@', '-')}--{cfg.preset}{tail}"


def check_not_other_kind(run: RunDir) -> None:
    """A folder holding another stage's run (or its checkpoints) is never trained into."""
    if run.is_complete():
        kind = run.read_manifest_json().get("kind")
        if kind != PICK_KIND:
            raise ValidationError(
                f"{run.manifest_path} is a '{kind}' run, not a '{PICK_KIND}' one",
                hint="pass a `graspnerf train-baseline transporter` run folder to --out, or a new folder",
            )
    elif run.latest_checkpoint_path() is not None:
        kind = run.load_checkpoint().get("kind")
        if kind != PICK_KIND:
            raise ValidationError(
                f"{run.path} holds checkpoints of another kind of run ({kind or 'pretrain or transfer'}), "
                f"not of a '{PICK_KIND}' one",
                hint="pass a `graspnerf train-baseline transporter` run folder to --out, or a new folder",
            )


def train_pick(req: PickRequest) -> StageResult:
    """Train (or skip, or resume) a pick-model run (common/stage.py)."""
    from ..data import open_dataset

    cfg = req.config
    dev = stage_device(req.device)
    with open_dataset(req.data, store=req.store, verify_bytes=True) as ds:
        check_has_depth(ds)
        n = len(ds) if req.demos is None else req.demos
        if not 1 <= n <= len(ds):
            raise UsageError(f"--demos {req.demos} is outside 1..{len(ds)} (the scenes of {ds.ref})")
        grid = Grid.over(ds.workspace, cfg.pixel_mm / 1000.0)  # a too-coarse heightmap fails here
        fp = json_fingerprint(
            {"kind": PICK_KIND, "config": cfg.model_dump(mode="json"), "data": ds.fingerprint, "demos": n}
        )
        out = Path(req.out) if req.out is not None else default_out(ds.ref, cfg, req.demos)
        check_not_other_kind(RunDir(out))
        return run_training(
            out, fp, req, body=lambda sr: _body(sr, ds, grid, n, req, dev), kind=PICK_KIND,
            manifest=PickModelManifest, describe=summary,
        )  # fmt: skip


def summary(status: str, run: Path, m: PickModelManifest) -> dict[str, Any]:
    """What `train-baseline --json` prints."""
    doc: dict[str, Any] = {"status": status, "run": str(run), "fingerprint": m.fingerprint}
    if status != SKIPPED:
        doc["steps"] = m.steps
    doc["final_loss"] = m.final_loss
    if status != SKIPPED:
        doc.update(train_top1_mm=m.train_top1_mm, wall_time_s=m.wall_time_s)
    return doc


def _body(sr: StageRun, ds: Any, grid: Grid, n: int, req: PickRequest, dev: Any):
    """The training body of a run with work to do (the only place torch is imported)."""
    from .train_pick_body import PickBody

    return PickBody(sr, ds, grid, n, req.config, dev, req.plain)
