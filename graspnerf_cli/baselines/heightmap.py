"""Fuse the fixed calibrated cameras' RGB-D images into one orthographic top-down heightmap.

Rule (docs/BASELINES.md):
1. Back-project every pixel of every camera: depth is camera-frame z (docs/DATA_FORMAT.md), so the
   camera point is ``z · K⁻¹ (u, v, 1)`` and the world point ``Rᵀ (p − t)`` for world-to-camera [R | t].
2. Keep the points inside the workspace box (its x-y footprint; z from ``low_z − 2 mm`` to ``high_z``,
   heights clamped to ``[low_z, high_z]`` so that depth noise at the table never reads negative).
3. Bin them into an x-y grid of square cells, ``pixel`` metres wide: column j covers
   ``x ∈ low_x + [j, j+1) · pixel``, row i covers ``y ∈ low_y + [i, i+1) · pixel``.
4. Per cell keep the highest point, with its colour and its segmentation label.
5. A cell no point fell into takes the height, colour and label of the nearest observed cell (Euclidean
   distance in cells, OpenCV's exact distance transform). With no observed cell at all: height
   ``low_z`` (the table), colour ``BACKGROUND_RGB``, label −1.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..common.errors import UsageError, ValidationError

MIN_CELLS = 32  # a grid with fewer cells than this on a side is refused
Z_TOLERANCE = 0.002  # points this far below the workspace floor still count (depth noise at the table)
BACKGROUND_RGB = (0, 0, 0)


@dataclass(frozen=True)
class Grid:
    """An orthographic x-y grid over a workspace: ``shape`` (rows along y, columns along x)."""

    low: np.ndarray  # (3,) workspace low corner, m
    high: np.ndarray  # (3,) workspace high corner, m
    pixel: float  # cell width, m

    @classmethod
    def over(cls, workspace, pixel: float) -> Grid:
        low = np.asarray(workspace[0] if not hasattr(workspace, "low") else workspace.low, dtype=np.float64)
        high = np.asarray(workspace[1] if not hasattr(workspace, "high") else workspace.high, dtype=np.float64)
        if not pixel > 0:
            raise UsageError(f"heightmap pixel size must be positive, got {pixel} m")
        grid = cls(low, high, float(pixel))
        rows, cols = grid.shape
        if min(rows, cols) < MIN_CELLS:
            raise UsageError(
                f"a heightmap pixel of {pixel * 1000:g} mm leaves {rows}x{cols} cells over the "
                f"{(high[0] - low[0]) * 100:g}x{(high[1] - low[1]) * 100:g} cm workspace; at least {MIN_CELLS} a side "
                "are needed",
                hint=f"use a pixel of at most {min(high[:2] - low[:2]) / MIN_CELLS * 1000:.2f} mm",
            )
        return grid

    @property
    def shape(self) -> tuple[int, int]:
        ext = self.high[:2] - self.low[:2]
        cols, rows = (int(np.floor(e / self.pixel + 1e-6)) for e in ext)
        return rows, cols

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2+) world x, y -> (..., 2) integer (row, col), clipped into the grid."""
        xy = np.asarray(xy, dtype=np.float64)
        col = np.floor((xy[..., 0] - self.low[0]) / self.pixel).astype(np.int64)
        row = np.floor((xy[..., 1] - self.low[1]) / self.pixel).astype(np.int64)
        rows, cols = self.shape
        return np.stack([np.clip(row, 0, rows - 1), np.clip(col, 0, cols - 1)], axis=-1)

    def cell_to_world(self, cells: np.ndarray) -> np.ndarray:
        """(..., 2) (row, col), integer or fractional -> (..., 2) world x, y of the cell centre."""
        cells = np.asarray(cells, dtype=np.float64)
        x = self.low[0] + (cells[..., 1] + 0.5) * self.pixel
        y = self.low[1] + (cells[..., 0] + 0.5) * self.pixel
        return np.stack([x, y], axis=-1)

    def centres(self) -> np.ndarray:
        """(rows, cols, 2) world x, y of every cell centre."""
        rows, cols = self.shape
        r, c = np.mgrid[0:rows, 0:cols]
        return self.cell_to_world(np.stack([r, c], axis=-1))


@dataclass(frozen=True)
class Heightmap:
    """height (R, C) float32 m; color (R, C, 3) uint8; objects (R, C) int32 (−1 table); observed (R, C)
    bool (a point fell into the cell; False = filled by the nearest-cell rule)."""

    grid: Grid
    height: np.ndarray
    color: np.ndarray
    objects: np.ndarray
    observed: np.ndarray

    def points(self) -> np.ndarray:
        """(R, C, 3) world point each cell shows: cell centre x, y and its height."""
        return np.concatenate([self.grid.centres(), self.height[..., None].astype(np.float64)], axis=-1)


def back_project(depth: np.ndarray, K: np.ndarray, E: np.ndarray) -> np.ndarray:
    """depth (H, W) camera-frame z, K (3, 3), E (4, 4) world-to-camera -> (H, W, 3) world points."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    pix = np.stack([u, v, np.ones_like(u)], axis=-1)
    cam = (pix @ np.linalg.inv(K).T) * depth[..., None].astype(np.float64)
    R, t = E[:3, :3], E[:3, 3]
    return (cam - t) @ R  # Rᵀ (p − t), row-vector form


def fuse(
    rgb: np.ndarray,
    depth: np.ndarray,
    K: np.ndarray,
    E: np.ndarray,
    grid: Grid,
    segmentation: np.ndarray | None = None,
) -> Heightmap:
    """rgb (V, H, W, 3), depth (V, H, W), K (V, 3, 3), E (V, 4, 4) [, segmentation (V, H, W)] -> Heightmap."""
    depth = np.asarray(depth)
    if depth.ndim != 3 or depth.shape[0] == 0:
        raise ValidationError(f"depth must be (V, H, W) with V >= 1, got shape {depth.shape}")
    if not np.isfinite(depth).any() or not (depth > 0).any():
        raise ValidationError("the observation has no valid depth (all pixels zero or non-finite)")
    pts, cols, labs = [], [], []
    for vi in range(depth.shape[0]):
        ok = np.isfinite(depth[vi]) & (depth[vi] > 0)
        pts.append(back_project(np.where(ok, depth[vi], 0.0), K[vi], E[vi])[ok])
        cols.append(np.asarray(rgb[vi])[ok])
        labs.append(segmentation[vi][ok] if segmentation is not None else np.full(int(ok.sum()), -1, np.int32))
    p, c, lab = np.concatenate(pts), np.concatenate(cols), np.concatenate(labs).astype(np.int32)
    low, high = grid.low, grid.high
    inside = (
        (p[:, 0] >= low[0])
        & (p[:, 0] < low[0] + grid.shape[1] * grid.pixel)
        & (p[:, 1] >= low[1])
        & (p[:, 1] < low[1] + grid.shape[0] * grid.pixel)
        & (p[:, 2] >= low[2] - Z_TOLERANCE)
        & (p[:, 2] <= high[2])
    )
    p, c, lab = p[inside], c[inside], lab[inside]
    rows, ncols = grid.shape
    rc = grid.world_to_cell(p)
    flat = rc[:, 0] * ncols + rc[:, 1]
    z = np.clip(p[:, 2], low[2], high[2])
    # Highest point per cell: sort by (cell, z); the last of every cell's run is its highest point.
    order = np.lexsort((z, flat))
    flat_s = flat[order]
    last = np.ones(len(order), dtype=bool)
    last[:-1] = flat_s[1:] != flat_s[:-1]
    keep = order[last]
    height = np.full(rows * ncols, low[2], dtype=np.float32)
    color = np.tile(np.asarray(BACKGROUND_RGB, dtype=np.uint8), (rows * ncols, 1))
    objects = np.full(rows * ncols, -1, dtype=np.int32)
    observed = np.zeros(rows * ncols, dtype=bool)
    height[flat[keep]] = z[keep]
    color[flat[keep]] = c[keep]
    objects[flat[keep]] = lab[keep]
    observed[flat[keep]] = True
    height, color = height.reshape(rows, ncols), color.reshape(rows, ncols, 3)
    objects, observed = objects.reshape(rows, ncols), observed.reshape(rows, ncols)
    if observed.any() and not observed.all():
        src = _nearest_observed(observed)
        height, color, objects = height.flat[src], color.reshape(-1, 3)[src], objects.flat[src]
    return Heightmap(grid, height.astype(np.float32), color.astype(np.uint8), objects.astype(np.int32), observed)


def _nearest_observed(observed: np.ndarray) -> np.ndarray:
    """(R, C) flat index of the nearest observed cell of every cell (itself where observed)."""
    empty = (~observed).astype(np.uint8)  # zero pixels are the sources of the distance transform
    _, labels = cv2.distanceTransformWithLabels(
        empty, cv2.DIST_L2, cv2.DIST_MASK_PRECISE, labelType=cv2.DIST_LABEL_PIXEL
    )
    lut = np.zeros(int(labels.max()) + 1, dtype=np.int64)
    lut[labels[observed]] = np.flatnonzero(observed)
    return lut[labels]


def scene_heightmap(scene, grid: Grid, views: int | None = None) -> Heightmap:
    """The heightmap of a dataset Scene from its first ``views`` cameras (all by default)."""
    v = scene.depth.shape[0] if views is None else views
    return fuse(
        scene.rgb[:v], scene.depth[:v], scene.intrinsics[:v], scene.extrinsics[:v], grid, scene.segmentation[:v]
    )


def check_has_depth(ds) -> None:
    """A dataset whose scenes carry no usable depth (all zero / non-finite) cannot be fused."""
    if len(ds) == 0:
        raise ValidationError(f"dataset {ds.ref} is empty", hint="generate scenes with `graspnerf gen-scenes`")
    d = ds[0].depth
    if d.size == 0 or not (np.isfinite(d) & (d > 0)).any():
        raise ValidationError(
            f"dataset {ds.ref} has no depth images (scene 0's depth is empty or zero)",
            hint="the Transporter baseline needs RGB-D; use a dataset written by `graspnerf gen-scenes`",
        )
