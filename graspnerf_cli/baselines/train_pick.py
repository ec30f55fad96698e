"""`graspnerf train-baseline transporter`: train the pick FCN on demonstrations; load it back.

The run folder is a RunDir like every other stage's: weights.safetensors, metrics.jsonl,
checkpoints/ and manifest.json (PickModelManifest, written last). The same dataset, demos and config
give the same fingerprint: re-running is a no-op that says so; ``--force`` redoes it; ``--resume``
continues from the last checkpoint (each step's batch and augmentation are drawn from (seed, step),
so a resumed run takes the same steps as an uninterrupted one).
"""

from __future__ import annotations

import datetime as _dt
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from .. import __version__
from ..common.atomic import fingerprint as json_fingerprint
from ..common.errors import UsageError, ValidationError
from ..common.run_manifest import DatasetLink
from ..common.runs import RunDir, runs_root
from ..common.stage import SKIPPED, StageResult, StageRun
from ..common.torch_utils import pick_device, seed_everything
from ..common.trainer import Check, Evaluation, Finished, LoopSpec, run_training
from ..model.load import load_state
from .heightmap import check_has_depth, scene_heightmap
from .pick_config import PickConfig
from .pick_manifest import PICK_KIND, PickModelManifest
from .transporter import PickModel, cells_to_mm, count_parameters, input_from, label_cell, se2_augment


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
    dev = pick_device(req.device)
    with open_dataset(req.data, store=req.store, verify_bytes=True) as ds:
        check_has_depth(ds)
        n = len(ds) if req.demos is None else req.demos
        if not 1 <= n <= len(ds):
            raise UsageError(f"--demos {req.demos} is outside 1..{len(ds)} (the scenes of {ds.ref})")
        grid_check = PickModel(cfg, ds.workspace)  # a too-coarse heightmap fails here
        fp = json_fingerprint(
            {"kind": PICK_KIND, "config": cfg.model_dump(mode="json"), "data": ds.fingerprint, "demos": n}
        )
        out = Path(req.out) if req.out is not None else default_out(ds.ref, cfg, req.demos)
        check_not_other_kind(RunDir(out))
        body = partial(_PickBody, ds=ds, grid_check=grid_check, n=n, req=req, dev=dev)
        return run_training(out, fp, req, body=body, kind=PICK_KIND, manifest=PickModelManifest, describe=summary)


def summary(status: str, run: Path, m: PickModelManifest) -> dict[str, Any]:
    """What `train-baseline --json` prints."""
    doc: dict[str, Any] = {"status": status, "run": str(run), "fingerprint": m.fingerprint}
    if status != SKIPPED:
        doc["steps"] = m.steps
    doc["final_loss"] = m.final_loss
    if status != SKIPPED:
        doc.update(train_top1_mm=m.train_top1_mm, wall_time_s=m.wall_time_s)
    return doc


class _PickBody:
    """The pick stage as a `TrainerBody` (common/trainer.py): the heightmaps of the first n scenes, the
    FCN and its Adam; each step's batch and augmentation are drawn from (seed, step)."""

    def __init__(self, sr: StageRun, ds: Any, grid_check: PickModel, n: int, req: PickRequest, dev):
        cfg = self.cfg = req.config
        self.sr, self.n, self.dev = sr, n, dev
        self.t0 = time.perf_counter()
        self.maps = _heightmaps(ds, grid_check.grid, n, cfg)
        self.link = DatasetLink.of(ds)
        self.ws = ds.workspace
        self.fuse_s = time.perf_counter() - self.t0
        seed_everything(cfg.seed)
        self.model = PickModel(cfg, self.ws).to(dev)  # re-seeded: the initial weights depend on the seed only
        self.optim = torch.optim.Adam(self.model.net.parameters(), lr=cfg.lr)
        self.spec = LoopSpec(
            "train-baseline transporter", "pick", cfg.steps, cfg.checkpoint_every, kind=PICK_KIND, plain=req.plain
        )

    def state(self) -> dict[str, Any]:
        net, optim = self.model.net.state_dict(), self.optim.state_dict()
        return {"net": net, "optim": optim, "wall_time_s": time.perf_counter() - self.t0}

    def restore(self, state: dict[str, Any]) -> None:
        self.model.net.load_state_dict(state["net"])
        self.optim.load_state_dict(state["optim"])

    def begin(self, start: int, checkpoint: dict[str, Any] | None) -> list[str]:
        if checkpoint is not None:
            self.t0 -= float(checkpoint.get("wall_time_s", 0.0))
        rows, cols = self.model.grid.shape
        self.model.train()
        params = count_parameters(self.model.net)
        lines = [f"fused {self.n} heightmaps of {rows}x{cols} cells ({self.fuse_s:.1f} s); {params} parameters"]
        return lines + ([f"resuming from step {start}"] if self.sr.resume else [])

    def train_step(self, step: int, check: Check) -> float:
        return _step(self.model, self.optim, self.maps, self.cfg, step, self.dev, check)

    def metrics(self, done: int, loss: float) -> tuple[dict[str, Any], dict[str, Any]]:
        return {"step": done, "loss": loss}, {"loss": loss}

    def evaluate(self, done: int) -> Evaluation | None:
        return None

    def divergence_hint(self, last_checkpoint: Path | None) -> str:
        return "lower --override lr=... and --resume"

    def finish(self, steps: int, loss: float) -> Finished:
        model, cfg, ws = self.model, self.cfg, self.ws
        rows, cols = model.grid.shape
        errs = _argmax_errors_mm(model, self.maps, cfg, self.dev)
        manifest = PickModelManifest(
            graspnerf_version=__version__,
            fingerprint=self.sr.fingerprint,
            created_utc=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            dataset=self.link,
            demos=self.n,
            workspace=(tuple(float(v) for v in ws.low), tuple(float(v) for v in ws.high)),
            heightmap_shape=(rows, cols),
            config=cfg,
            parameters=count_parameters(model.net),
            steps=steps,
            wall_time_s=time.perf_counter() - self.t0,
            final_loss=loss,
            train_top1_mm=float(np.mean(errs)),
            device=str(self.dev),
        )
        return Finished(manifest, model.net.state_dict(), {"kind": PICK_KIND, "fingerprint": self.sr.fingerprint})


def _heightmaps(ds: Any, grid: Any, n: int, cfg: PickConfig) -> tuple[list, list, list]:
    """The first n scenes' fused heightmaps (colour, height) and demonstrated cells; each needs a grasp."""
    colors, heights, labels = [], [], []
    for i in range(n):
        scene = ds[i]
        if scene.grasp_object < 0:
            raise ValidationError(
                f"dataset {ds.ref}: scene {i} has no demonstrated grasp",
                hint="train-baseline needs scenes with demonstrated grasps (gen-scenes writes them)",
            )
        hm = scene_heightmap(scene, grid, cfg.views)
        colors.append(hm.color)
        heights.append(hm.height)
        labels.append(label_cell(grid, scene.grasp_x))
    return colors, heights, labels


def _step(model: PickModel, optim: torch.optim.Optimizer, maps: tuple, cfg: PickConfig, step: int, dev, check) -> float:
    """One optimiser step on a batch of SE(2)-augmented heightmaps drawn by (seed, step); returns its loss."""
    colors, heights, labels = maps
    cols = model.grid.shape[1]
    rng = np.random.default_rng([cfg.seed, step])
    idx = rng.integers(0, len(colors), size=cfg.batch)
    xs, ys = [], []
    for i in idx:
        c, h, (r, k) = se2_augment(colors[i], heights[i], labels[i], cfg, rng)
        xs.append(input_from(c, h, cfg))
        ys.append(r * cols + k)
    x = torch.as_tensor(np.stack(xs), device=dev)
    y = torch.as_tensor(ys, device=dev, dtype=torch.long)
    logits = model.net(x).flatten(1)
    lo = F.cross_entropy(logits, y)
    check(lo, f"step {step}")
    optim.zero_grad(set_to_none=True)
    lo.backward()
    optim.step()
    return float(lo.item())


def _argmax_errors_mm(model: PickModel, maps: tuple, cfg: PickConfig, dev) -> list[float]:
    """Per training heightmap, the x-y distance (mm) of the network's argmax cell to the demonstrated one."""
    colors, heights, labels = maps
    cols = model.grid.shape[1]
    model.eval()
    with torch.no_grad():
        errs = []
        for i in range(len(colors)):
            x = torch.as_tensor(input_from(colors[i], heights[i], cfg)[None], device=dev)
            best = int(model.net(x).flatten(1).argmax(1).item())
            errs.append(float(cells_to_mm(model.grid, np.array(best), np.array(labels[i][0] * cols + labels[i][1]))))
    return errs


def load_pick_model(run_dir: Path, device: torch.device | str = "cpu") -> tuple[PickModel, PickModelManifest]:
    """A pick-model run -> (PickModel in eval mode on ``device``, its manifest)."""
    run = RunDir(Path(run_dir))
    if not run.path.is_dir():
        raise UsageError(f"pick model run {run.path} does not exist", hint="pass a folder written by `train-baseline`")
    run.check_kind(PICK_KIND, "--model")
    m: PickModelManifest = run.load_manifest(PickModelManifest)  # type: ignore[assignment]
    model = PickModel(m.config, (np.asarray(m.workspace[0]), np.asarray(m.workspace[1])))
    load_state(model.net, run.load_weights(), f"pick model weights {run.weights_path}")
    for p in model.parameters():
        p.requires_grad_(False)
    return model.to(device).eval(), m
