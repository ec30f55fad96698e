"""What a grasp query must satisfy before any work, checked without torch where the model is not needed:
the views the config asks against the cameras there are, and what a model that ranks its own cells (the
Transporter) can answer."""

from __future__ import annotations

from typing import Any

import numpy as np

from ...common.errors import UsageError
from .config import OptimizeConfig


def check_views(cfg: OptimizeConfig, available: int, where: str) -> None:
    if cfg.views > available:
        raise UsageError(
            f"--views {cfg.views} needs {cfg.views} cameras but {where} gives {available} "
            f"(missing: view {', '.join(str(v) for v in range(available + 1, cfg.views + 1))})",
            hint="pass --views 1, or give every camera's image and calibration",
        )


def check_query(model: Any, cfg: OptimizeConfig, workspace: Any) -> None:
    """What a model that ranks its own cells (the Transporter) can answer, checked before any work: no
    search method (it has no Θ), the views it fuses, grasps from above, the workspace it was trained on.
    Θ models answer any of these."""
    if model.has_theta:
        return
    if cfg.method != "gradient":  # the default: what a ranking model's runs have always recorded
        raise UsageError(
            f"--method {cfg.method}: the Transporter pick model ranks its own heightmap cells, it has no Θ to search",
            hint="leave --method out for a pick model",
        )
    if cfg.views != model.cfg.views:
        raise UsageError(
            f"--views {cfg.views}: this pick model fuses {model.cfg.views} cameras into its heightmap",
            hint=f"pass --views {model.cfg.views}",
        )
    if tuple(cfg.direction) != (0.0, 0.0, -1.0):
        raise UsageError("the pick model grasps from above only: d = (0, 0, -1)", hint="leave --direction out")
    from .search_space import Box  # torch: a pick model is loaded by now

    box = Box.of(workspace)
    if not (np.allclose(box.low.numpy(), model.grid.low) and np.allclose(box.high.numpy(), model.grid.high)):
        raise UsageError("the observation's workspace differs from the one the pick model was trained on")
