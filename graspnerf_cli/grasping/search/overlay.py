"""The top grasps drawn on the camera images they were found from (`optimize --png`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...sim.cameras import project_points
from .output import Grasp

SCALE = 3  # the images are small (128x160): upscale so the numbers stay readable


def write_grasp_overlay(path: Path, rgb: np.ndarray, K: np.ndarray, E: np.ndarray, grasps: list[Grasp]) -> Path:
    """One row of the V images with each grasp's position projected into them: 1 (the grasp to
    execute) in green, 2-5 in orange, numbered by rank."""
    import cv2

    from ...common.atomic import atomic_path

    x = np.asarray([g.x for g in grasps], np.float64).reshape(-1, 3)
    tiles = []
    for v in range(rgb.shape[0]):
        img = cv2.resize(rgb[v], (rgb.shape[2] * SCALE, rgb.shape[1] * SCALE), interpolation=cv2.INTER_NEAREST)
        img = np.ascontiguousarray(img)
        uv = (project_points(x, K[v], E[v]) + 0.5) * SCALE - 0.5
        for rank in range(len(grasps) - 1, -1, -1):  # the best is drawn last, on top
            u, w = (int(round(c)) for c in uv[rank])
            color = (0, 200, 0) if rank == 0 else (255, 140, 0)
            cv2.circle(img, (u, w), 6 if rank == 0 else 4, color, 2, cv2.LINE_AA)
            cv2.putText(img, str(rank + 1), (u + 7, w - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, color, 1, cv2.LINE_AA)
        tiles.append(img)
    row = np.concatenate(tiles, axis=1)
    bar = np.full((24, row.shape[1], 3), 255, np.uint8)
    cv2.putText(
        bar, "top grasps (1 = execute), projected into each camera", (6, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
        (0, 0, 0), 1, cv2.LINE_AA,
    )  # fmt: skip
    out = np.concatenate([bar, row], axis=0)
    path = Path(path)
    with atomic_path(path) as tmp:
        ok, buf = cv2.imencode(".png", cv2.cvtColor(out, cv2.COLOR_RGB2BGR))
        tmp.write_bytes(buf.tobytes())
    return path
