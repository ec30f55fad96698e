"""A Transporter-style pick (attention) network on the fused RGB-D heightmap (Zeng et al., Ravens).

- Input: the heightmap's RGB and height, (4, R, C): colour scaled to [-1, 1], height / ``height_scale``.
- Network: a residual encoder-decoder (hourglass): a stem, ``levels`` stride-2 residual stages that
  double the channels, then as many bilinear ×2 upsamplings, each added to the encoder's map of the
  same size and followed by residual blocks; a 1×1 convolution gives one logit per cell.
- Loss: cross-entropy over all cells, the label being the demonstrated grasp's cell.
- Augmentation: a random SE(2) transform (rotation about the map's centre, shift) of the heightmap and
  the label together, as Ravens does; a draw that moves the label off the map is redrawn.
- Inference: the argmax cell gives x, y; z is the heightmap's height there; d = (0, 0, -1). The top
  five are greedy non-maximum-suppressed peaks at least ``nms_mm`` apart in x-y.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ..common.errors import UsageError
from .heightmap import Grid, Heightmap, fuse
from .pick_config import PickConfig


def _norm(ch: int) -> nn.GroupNorm:
    return nn.GroupNorm(min(8, ch), ch)


class ResBlock(nn.Module):
    """Pre-activation residual block: x + conv(relu(norm(conv(relu(norm(x)))))), optional stride."""

    def __init__(self, cin: int, cout: int, stride: int = 1):
        super().__init__()
        self.n0, self.c0 = _norm(cin), nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.n1, self.c1 = _norm(cout), nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.skip = nn.Conv2d(cin, cout, 1, stride, bias=False) if (cin != cout or stride != 1) else nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.c0(F.relu(self.n0(x)))
        h = self.c1(F.relu(self.n1(h)))
        return self.skip(x) + h


class PickFCN(nn.Module):
    """(B, 4, R, C) heightmap -> (B, R, C) pick logits; R and C need not be powers of two."""

    def __init__(self, cfg: PickConfig):
        super().__init__()
        w = cfg.width
        self.stem = nn.Conv2d(4, w, 3, 1, 1)
        chans = [w * 2**i for i in range(cfg.levels + 1)]
        self.down = nn.ModuleList(
            nn.Sequential(
                ResBlock(chans[i], chans[i + 1], stride=2),
                *[ResBlock(chans[i + 1], chans[i + 1]) for _ in range(cfg.blocks - 1)],
            )
            for i in range(cfg.levels)
        )
        self.up = nn.ModuleList(
            nn.Sequential(
                ResBlock(chans[i + 1], chans[i]), *[ResBlock(chans[i], chans[i]) for _ in range(cfg.blocks - 1)]
            )
            for i in reversed(range(cfg.levels))
        )
        self.head = nn.Sequential(_norm(w), nn.ReLU(), nn.Conv2d(w, 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.stem(x)
        skips = [h]
        for stage in self.down:
            h = stage(h)
            skips.append(h)
        skips.pop()
        for stage in self.up:
            s = skips.pop()
            h = stage(h)
            h = F.interpolate(h, size=s.shape[-2:], mode="bilinear", align_corners=False) + s
        return self.head(h)[:, 0]


def heightmap_input(hm: Heightmap, cfg: PickConfig) -> np.ndarray:
    """(4, R, C) float32 network input of a heightmap."""
    return input_from(hm.color, hm.height, cfg)


def input_from(color: np.ndarray, height: np.ndarray, cfg: PickConfig) -> np.ndarray:
    rgb = color.astype(np.float32).transpose(2, 0, 1) / 127.5 - 1.0
    # C-contiguous: torch's CPU convolution backward crashed (double free) on the channel-last strides.
    return np.ascontiguousarray(np.concatenate([rgb, (height.astype(np.float32) / cfg.height_scale)[None]], axis=0))


def se2_augment(
    color: np.ndarray, height: np.ndarray, label: tuple[int, int], cfg: PickConfig, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """Rotate (about the map's centre) and shift the heightmap and its label cell together.

    Uncovered cells read height 0 and colour 0. Draws that move the label off the map are redrawn (at
    most 20 times; then the map is returned unchanged)."""
    rows, cols = height.shape
    row, col = label
    for _ in range(20):
        angle = float(rng.uniform(0.0, 360.0)) if cfg.rotate else 0.0
        tx, ty = (rng.uniform(-cfg.shift, cfg.shift, size=2) * (cols, rows)).tolist()
        m = cv2.getRotationMatrix2D(((cols - 1) / 2.0, (rows - 1) / 2.0), angle, 1.0)
        m[:, 2] += (tx, ty)
        c2, r2 = m @ np.array([col, row, 1.0])
        c2, r2 = int(round(c2)), int(round(r2))
        if 0 <= r2 < rows and 0 <= c2 < cols:
            warp = {"dsize": (cols, rows), "borderMode": cv2.BORDER_CONSTANT, "borderValue": 0}
            col_img = cv2.warpAffine(color, m, flags=cv2.INTER_LINEAR, **warp)
            h_img = cv2.warpAffine(height.astype(np.float32), m, flags=cv2.INTER_NEAREST, **warp)
            return col_img, h_img, (r2, c2)
    return color, height, label


def peaks(scores: np.ndarray, points: np.ndarray, k: int, radius: float) -> np.ndarray:
    """Flat indices of the k best cells, best first, each at least ``radius`` (x-y) from the ones before."""
    order = np.argsort(-scores.reshape(-1), kind="stable")
    xy = points.reshape(-1, points.shape[-1])[:, :2]
    picked: list[int] = []
    alive = np.ones(len(order), dtype=bool)
    pts = xy[order]
    while len(picked) < k and alive.any():
        i = int(np.flatnonzero(alive)[0])
        picked.append(int(order[i]))
        if radius <= 0:
            alive[i] = False
        else:
            alive &= np.linalg.norm(pts - pts[i], axis=-1) >= radius
    return np.asarray(picked, dtype=np.int64)


class PickModel(nn.Module):
    """A trained pick network with what inference needs: the grid and its config.

    `grasping.search.predict.optimize_observation` drives it as a drop-in for the NeRF grasp models in
    optimize/evaluate through ``propose_grasps`` (``predict`` gives the top five, the record at every
    recorded step).

    It takes images of any size (``image_size`` None), but needs their depth; it has no Θ.
    """

    has_theta = False
    needs_depth = True
    image_size = None

    def __init__(self, cfg: PickConfig, workspace: Any):
        super().__init__()
        self.cfg = cfg
        self.grid = Grid.over(workspace, cfg.pixel_mm / 1000.0)
        self.net = PickFCN(cfg)

    def heightmap(self, rgb, depth, K, E) -> Heightmap:
        v = self.cfg.views
        if np.shape(depth)[0] < v:
            raise UsageError(
                f"the pick model fuses {v} cameras but the observation gives {np.shape(depth)[0]} depth images"
            )
        return fuse(np.asarray(rgb)[:v], np.asarray(depth)[:v], np.asarray(K)[:v], np.asarray(E)[:v], self.grid)

    @torch.no_grad()
    def logits(self, hm: Heightmap) -> np.ndarray:
        p = next(self.parameters())
        x = torch.as_tensor(heightmap_input(hm, self.cfg), device=p.device, dtype=p.dtype)[None]
        return F.log_softmax(self.net(x).flatten(1).float(), dim=1).reshape(hm.height.shape).cpu().numpy()

    def predict(self, hm: Heightmap, k: int = 5) -> tuple[np.ndarray, np.ndarray]:
        """(k, 3) grasp positions best first and their log-probabilities (k,)."""
        scores = self.logits(hm)
        pts = hm.points()
        idx = peaks(scores, pts, k, self.cfg.nms_mm / 1000.0)
        return pts.reshape(-1, 3)[idx], scores.reshape(-1)[idx].astype(np.float64)

    def propose_grasps(self, query: Any) -> Any:
        """The optimiser's answer for one observation (``query``: grasping.search.predict.GraspQuery): no
        search, this model's own ranking of its heightmap cells."""
        return query.take_ranking(self)


def label_cell(grid: Grid, grasp_x: np.ndarray) -> tuple[int, int]:
    r, c = grid.world_to_cell(np.asarray(grasp_x, dtype=np.float64)[:2])
    return int(r), int(c)


def count_parameters(module: nn.Module) -> int:
    return int(sum(p.numel() for p in module.parameters() if p.requires_grad))


def cells_to_mm(grid: Grid, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x-y distance in mm between flat cell indices ``a`` and ``b``."""
    cols = grid.shape[1]
    ra, ca = np.divmod(a, cols)
    rb, cb = np.divmod(b, cols)
    return np.hypot(ra - rb, ca - cb) * grid.pixel * 1000.0
