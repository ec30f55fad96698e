"""`graspnerf optimize` output: the top grasps per recorded step, world frame, as JSON or HDF5.

JSON (GraspsOutput) for a few scenes or an observation; HDF5 (--out *.h5) for many scenes:
datasets positions (S, R, k, 3), scores (S, R, k), scene (S,), direction (3,), record (R,), and the
rest of the header as a JSON attribute ``header``. Both carry the fingerprint of their inputs and
config, so an identical re-run is skipped.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ...common.outputs import output_path
from .config import OptimizeConfig

if TYPE_CHECKING:  # torch: a skipped optimize never needs it
    from .result import OptimizationResult


class Grasp(BaseModel):
    model_config = ConfigDict(extra="forbid")

    x: list[float] = Field(description="position, world frame, metres")
    d: list[float] = Field(description="approach direction (unit), world frame")
    score: float = Field(description="Θ (summed over the objective's views)")


class SceneGrasps(BaseModel):
    model_config = ConfigDict(extra="forbid")

    scene: int | None = Field(description="dataset scene index; None for an observation")
    records: dict[str, list[Grasp]] = Field(description="top-k after each recorded step, best first")
    best: Grasp = Field(description="the top-1 after the last recorded step: the grasp to execute")

    @property
    def top(self) -> list[Grasp]:
        """The top-k after the last recorded step, best first (``best`` is its first)."""
        return self.records[max(self.records, key=int)]


class GraspsOutput(BaseModel):
    """What `graspnerf optimize --out FILE.json` writes."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["grasps"] = "grasps"
    fingerprint: str
    frame: Literal["world"] = "world"
    model: dict[str, str] = Field(description="grasp-model run: path and fingerprint")
    source: dict[str, str | list[str]] = Field(description="dataset ref + fingerprint, or observation files")
    config: OptimizeConfig
    scenes: list[SceneGrasps]


def scene_grasps(scene: int | None, res: OptimizationResult, cfg: OptimizeConfig) -> SceneGrasps:
    d = (np.asarray(cfg.direction) / np.linalg.norm(cfg.direction)).tolist()
    records = {
        str(s): [Grasp(x=p.tolist(), d=d, score=float(v)) for p, v in zip(r.positions, r.scores, strict=True)]
        for s, r in sorted(res.records.items())
    }
    return SceneGrasps(scene=scene, records=records, best=records[str(cfg.record[-1])][0])


def is_hdf5(path: Path) -> bool:
    return Path(path).suffix.lower() in {".h5", ".hdf5"}


def existing_fingerprint(path: Path) -> str | None:
    """The fingerprint stored in an earlier output file, or None if there is none (or it is unreadable)."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        if is_hdf5(path):
            import h5py

            with h5py.File(path, "r") as f:
                return json.loads(f.attrs["header"])["fingerprint"]
        return json.loads(path.read_text(encoding="utf-8")).get("fingerprint")
    except (OSError, KeyError, ValueError, TypeError):
        return None


def write_output(path: Path, out: GraspsOutput) -> None:
    if not is_hdf5(path):
        with output_path(path, "--out") as tmp:
            tmp.write_text(out.model_dump_json(indent=2) + "\n", encoding="utf-8")
        return
    import h5py

    steps = [str(s) for s in out.config.record]
    pos = np.array([[[g.x for g in sc.records[s]] for s in steps] for sc in out.scenes], dtype=np.float64)
    score = np.array([[[g.score for g in sc.records[s]] for s in steps] for sc in out.scenes], dtype=np.float64)
    header = out.model_dump(mode="json", exclude={"scenes"})
    with output_path(path, "--out") as tmp, h5py.File(tmp, "w") as f:
        f.attrs["header"] = json.dumps(header)
        f.create_dataset("positions", data=pos)
        f.create_dataset("scores", data=score)
        f.create_dataset("scene", data=np.array([-1 if s.scene is None else s.scene for s in out.scenes]))
        f.create_dataset("record", data=np.array(out.config.record))
        f.create_dataset("direction", data=np.asarray(out.scenes[0].best.d if out.scenes else out.config.direction))
