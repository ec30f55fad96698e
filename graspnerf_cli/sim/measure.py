"""Measurements behind docs/SIMULATION.md: top-face pixel footprints and the principal-point check."""

from __future__ import annotations

import numpy as np

from .catalog import CATALOG
from .config import SimConfig
from .simulator import Simulator
from .tasks import Placement


def _poses(shape: int, cfg: SimConfig, grid: int, yaws: int) -> list[Placement]:
    """Poses on a grid over the workspace (extremes included), footprint clamped fully inside."""
    lo, hi = np.asarray(cfg.workspace.low[:2]), np.asarray(cfg.workspace.high[:2])
    out = []
    for yaw in np.linspace(0.0, np.pi / 2, yaws, endpoint=False):
        corners = Placement(shape, 0.0, 0.0, float(yaw)).face_corners()[..., :2].reshape(-1, 2)
        plo, phi = lo - corners.min(0), hi - corners.max(0)
        for fx in np.linspace(0.0, 1.0, grid):
            for fy in np.linspace(0.0, 1.0, grid):
                x, y = plo + np.array([fx, fy]) * (phi - plo)
                out.append(Placement(shape, float(x), float(y), float(yaw)))
    return out


def top_face_footprints(sim: Simulator, grid: int = 5, yaws: int = 4) -> list[dict]:
    """Per catalogue object: over poses spanning the workspace, the valid-mask pixel count in each camera.

    ``second_best_min`` is the minimum over poses of the second-largest count over the three cameras: the
    "at least ~8x8 px (64) in at least two cameras" requirement holds when it is >= 64.
    """
    rows = []
    for shape, obj in enumerate(CATALOG):
        counts = []
        for pl in _poses(shape, sim.config, grid, yaws):
            counts.append(sim.render_placements([pl])["valid_mask"].sum(axis=(1, 2)))
        counts = np.asarray(counts)  # (poses, 3)
        second = np.sort(counts, axis=1)[:, -2]
        rows.append(
            {
                "name": obj.name,
                "min_per_camera": counts.min(0).tolist(),
                "second_best_min": int(second.min()),
                "second_best_mean": float(second.mean()),
            }
        )
    return rows
