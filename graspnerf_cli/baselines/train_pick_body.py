"""The pick stage's training body (training/common trainer's `TrainerBody`): the fused heightmaps of the
demonstrations, the FCN and its Adam, one step, and the finished run's manifest. baselines/train_pick.py
builds it only when the run has work to do."""

from __future__ import annotations

import datetime as _dt
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from .. import __version__
from ..common.errors import ValidationError
from ..common.run_manifest import DatasetLink
from ..common.stage import StageRun
from ..common.torch_utils import seed_everything
from ..common.trainer import Check, Evaluation, Finished, LoopSpec
from .heightmap import Grid, scene_heightmap
from .pick_config import PickConfig
from .pick_manifest import PICK_KIND, PickModelManifest
from .transporter import PickModel, cells_to_mm, count_parameters, input_from, label_cell, se2_augment


class PickBody:
    """The pick stage as a `TrainerBody` (common/trainer.py): the heightmaps of the first n scenes, the
    FCN and its Adam; each step's batch and augmentation are drawn from (seed, step)."""

    def __init__(self, sr: StageRun, ds: Any, grid: Grid, n: int, cfg: PickConfig, dev: Any, plain: bool | None):
        self.cfg = cfg
        self.sr, self.n, self.dev = sr, n, torch.device(dev)
        self.t0 = time.perf_counter()
        self.maps = _heightmaps(ds, grid, n, cfg)
        self.link = DatasetLink.of(ds)
        self.ws = ds.workspace
        self.fuse_s = time.perf_counter() - self.t0
        seed_everything(cfg.seed)
        self.model = PickModel(cfg, self.ws).to(self.dev)  # re-seeded: the initial weights depend on the seed only
        self.optim = torch.optim.Adam(self.model.net.parameters(), lr=cfg.lr)
        self.spec = LoopSpec(
            "train-baseline transporter", "pick", cfg.steps, cfg.checkpoint_every, kind=PICK_KIND, plain=plain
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
