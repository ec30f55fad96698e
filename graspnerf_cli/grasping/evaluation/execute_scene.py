"""`graspnerf execute`: rebuild one stored scene in pybullet and execute one suction grasp in it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ...common.errors import UsageError
from ...sim.config import WorkspaceArrays
from ...sim.execute import check_direction, execute_grasp
from ...sim.gripper import GraspOutcome, GripperConfig

WORKSPACE_TOLERANCE = 1e-3
"""m: how far a --grasp may lie outside the dataset's workspace (rounding of a printed position)."""


def check_in_workspace(x: np.ndarray, workspace: WorkspaceArrays, ref: str) -> None:
    """UsageError unless ``x`` lies in the workspace box (where the optimiser searches, and the scene is)."""
    low, high = workspace
    if np.all(x >= low - WORKSPACE_TOLERANCE) and np.all(x <= high + WORKSPACE_TOLERANCE):
        return
    box = " .. ".join("(" + ", ".join(f"{v:.3f}" for v in corner) + ")" for corner in (low, high))
    raise UsageError(
        f"--grasp {', '.join(f'{v:.4g}' for v in x)} lies outside the workspace of {ref}: {box} m",
        hint="give a position inside the workspace (world frame, metres)",
    )


def execute_on_scene(
    data_ref: str,
    scene_index: int,
    x,
    d=(0.0, 0.0, -1.0),
    *,
    gripper: GripperConfig | None = None,
    store: Path | None = None,
) -> dict[str, Any]:
    """Rebuild scene ``scene_index`` of dataset ``data_ref`` with dynamic objects and execute g = (x, d).

    Returns one JSON-friendly document: the inputs, the outcome (GraspOutcome fields) and the object
    touched (its catalogue shape)."""
    from ...data import open_dataset
    from ...sim import Simulator
    from ...sim.physics import PhysicsScene, scene_placements

    x = np.asarray(x, dtype=np.float64).reshape(-1)
    if x.shape != (3,) or not np.all(np.isfinite(x)):
        raise UsageError(f"--grasp must be three finite numbers X Y Z, got {x.tolist()}")
    d = check_direction(d)
    with open_dataset(data_ref, store=store, verify_bytes=True) as ds:
        n = len(ds)
        if not 0 <= scene_index < n:
            raise UsageError(f"--scene {scene_index} is outside the dataset's 0..{n - 1}", hint=f"{ds.ref}")
        check_in_workspace(x, ds.workspace, ds.ref)
        scene = ds[scene_index]
        ref, sim_cfg = str(ds.ref), ds.manifest.config.sim
    placements = scene_placements(scene)
    with Simulator(sim_cfg) as sim:
        outcome: GraspOutcome = execute_grasp(PhysicsScene(sim, placements), x, d, gripper)
    doc: dict[str, Any] = {
        "dataset": ref,
        "scene": int(scene_index),
        "grasp": {"x": x.tolist(), "d": d.tolist()},
        **outcome.model_dump(mode="json"),
    }
    doc["object_shape"] = None if outcome.object_slot is None else placements[outcome.object_slot].shape
    return doc
