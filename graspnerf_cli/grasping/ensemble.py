"""`graspnerf ensemble`: write an ensemble run (training/ensemble_manifest.py) of transfer runs that fit together.

The stage sits in grasping/ because it checks its members by their lineage (grasping/lineage.py), the
labels Table 1 gives them; the model it loads as is `model/ensemble.py: GraspEnsemble`."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from .. import __version__
from ..common.atomic import fingerprint
from ..common.errors import UsageError
from ..common.runs import RunDir, run_path, runs_root
from ..common.stage import StageResult, StageRun, run_stage
from ..model.config import ModelConfig
from ..training.ensemble_manifest import ENSEMBLE_KIND, EnsembleManifest, MemberLink
from .lineage import read_lineage


@dataclass
class EnsembleRequest:
    """What `graspnerf ensemble` was asked to do (the CLI fills it; usable from Python)."""

    models: list[Path]  # the members' transfer run folders, in order
    out: Path | None = None
    force: bool = False


def make_ensemble(req: EnsembleRequest) -> StageResult:
    """Write (or reuse) an ensemble run of the transfer runs ``req.models`` after checking they fit together."""
    models, out = req.models, req.out
    if len(models) < 2:
        raise UsageError(f"an ensemble needs at least 2 --model runs, got {len(models)}", hint="repeat --model")
    paths = [Path(m).absolute() for m in models]
    if len(set(map(str, paths))) != len(paths):
        raise UsageError("the same --model run is given twice", hint="ensemble different runs (e.g. other seeds)")
    links, labels, sizes, maps = [], set(), set(), set()
    for p in paths:
        lineage = read_lineage(p)  # a missing, unfinished or broken run fails here
        doc = RunDir(p).read_manifest_json()
        if doc.get("kind") != "grasp_model":
            raise UsageError(
                f"--model {p} is a '{doc.get('kind')}' run", hint="ensemble `graspnerf transfer` runs only"
            )
        labels.add((lineage.backbone, lineage.head))
        model = ModelConfig.model_validate(doc["model"])
        sizes.add(model.image_size)
        maps.add(model.feature_map_size)
        links.append(MemberLink(path=str(p), fingerprint=lineage.fingerprint))
    if len(labels) != 1:
        raise UsageError(
            f"the --model runs are of different Table 1 columns: {sorted(labels)}",
            hint="ensemble models of one backbone and head (e.g. the same preset, other seeds)",
        )
    if len(sizes) != 1:
        raise UsageError(f"the --model runs take images of different sizes: {sorted(sizes)}")
    if len(maps) != 1:
        # GraspEnsemble stacks the members' feature maps, so they must be of one size.
        raise UsageError(
            f"the --model runs have feature maps of different sizes: {sorted(maps)}",
            hint="ensemble models of one local_stride and local_downsample (e.g. the same preset, other seeds)",
        )
    fp = fingerprint({"kind": ENSEMBLE_KIND, "members": [m.fingerprint for m in links]})
    if out is None:
        out = run_path(runs_root() / "grasp", "ensemble--" + "+".join(p.name for p in paths)[:200])

    def body(sr: StageRun) -> EnsembleManifest:
        manifest = EnsembleManifest(
            graspnerf_version=__version__,
            fingerprint=fp,
            created_utc=datetime.now(timezone.utc).isoformat(timespec="seconds"),
            members=links,
        )
        return sr.finish(manifest)  # type: ignore[return-value]

    return run_stage(
        out, fp, kind=ENSEMBLE_KIND, manifest=EnsembleManifest, done="made", body=body, describe=summary,
        force=req.force,
    )  # fmt: skip


def summary(status: str, run: Path, m: EnsembleManifest) -> dict[str, Any]:
    return {"status": status, "run": str(run), "fingerprint": m.fingerprint, "members": [x.path for x in m.members]}
