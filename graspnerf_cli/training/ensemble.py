"""`graspnerf ensemble`: a run folder that names several transfer runs, used as one grasp model.

The run holds no weights, only a manifest that links each member by path and fingerprint (checked
again whenever it is loaded, as a frozen-backbone run checks its backbone). Every later stage takes
it as ``--model``: inference/load.py loads it as a `GraspEnsemble` (the mean of the members' Θ), and
grasping/lineage.py labels its Table 1 column by the members' common backbone and head.
"""

from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Literal

import torch
from pydantic import BaseModel, ConfigDict, Field

from .. import __version__
from ..common.atomic import fingerprint
from ..common.errors import UsageError, ValidationError
from ..common.run_manifest import RunManifest
from ..common.runs import RunDir, recorded_path, run_path, runs_root
from ..common.stage import StageResult, StageRun, run_stage
from ..model.ensemble import GraspEnsemble

ENSEMBLE_KIND = "grasp_ensemble"
ENSEMBLE_SCHEMA = 1


class MemberLink(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    path: str = Field(description="a `graspnerf transfer` run folder")
    fingerprint: str = Field(description="its fingerprint when the ensemble was made, checked again on load")


class EnsembleManifest(RunManifest):
    """The manifest of an ensemble run (`graspnerf ensemble`)."""

    kind: Literal["grasp_ensemble"] = "grasp_ensemble"
    schema_version: int = ENSEMBLE_SCHEMA
    graspnerf_version: str
    fingerprint: str = Field(description="sha256 over the members' fingerprints, in order")
    created_utc: str
    members: list[MemberLink] = Field(min_length=2, description="the grasp models whose Θ is averaged, in order")


def make_ensemble(models: list[Path], out: Path | None, *, force: bool = False) -> StageResult:
    """Write (or reuse) an ensemble run of the transfer runs ``models`` after checking they fit together."""
    from ..grasping.lineage import read_lineage

    if len(models) < 2:
        raise UsageError(f"an ensemble needs at least 2 --model runs, got {len(models)}", hint="repeat --model")
    paths = [Path(m).absolute() for m in models]
    if len(set(map(str, paths))) != len(paths):
        raise UsageError("the same --model run is given twice", hint="ensemble different runs (e.g. other seeds)")
    links, labels, sizes = [], set(), set()
    for p in paths:
        kind = _kind(RunDir(p), "--model")
        if kind != "grasp_model":
            raise UsageError(f"--model {p} is a '{kind}' run", hint="ensemble `graspnerf transfer` runs only")
        lineage = read_lineage(p)
        labels.add((lineage.backbone, lineage.head))
        sizes.add(tuple(RunDir(p).read_manifest_json()["model"]["image_size"]))
        links.append(MemberLink(path=str(p), fingerprint=lineage.fingerprint))
    if len(labels) != 1:
        raise UsageError(
            f"the --model runs are of different Table 1 columns: {sorted(labels)}",
            hint="ensemble models of one backbone and head (e.g. the same preset, other seeds)",
        )
    if len(sizes) != 1:
        raise UsageError(f"the --model runs take images of different sizes: {sorted(sizes)}")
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
        force=force,
    )  # fmt: skip


def read_ensemble(run_dir: Path) -> tuple[EnsembleManifest, list[Path]]:
    """The manifest and its members' folders, each checked to exist with its recorded fingerprint."""
    run = RunDir(Path(run_dir))
    run.check_kind(ENSEMBLE_KIND, "--model")
    manifest: EnsembleManifest = run.load_manifest(EnsembleManifest)  # type: ignore[assignment]
    paths = []
    for link in manifest.members:
        member = RunDir(recorded_path(link.path, run.path))
        if not member.is_complete():
            raise ValidationError(
                f"grasp model {member.path} named by ensemble {run.manifest_path} is missing",
                hint="restore it, or make the ensemble again with `graspnerf ensemble`",
            )
        found = member.read_manifest_json().get("fingerprint")
        if found != link.fingerprint:
            raise ValidationError(
                f"grasp model {member.path} changed since ensemble {run.path} was made "
                f"(fingerprint {str(found)[:12]} != {link.fingerprint[:12]})",
                hint="make the ensemble again with `graspnerf ensemble --force`",
            )
        paths.append(member.path)
    return manifest, paths


def load_ensemble_run(run_dir: Path, device: torch.device | str = "cpu") -> tuple[GraspEnsemble, EnsembleManifest]:
    """An ensemble run -> (GraspEnsemble in eval mode on ``device``, its manifest)."""
    from .grasp_manifest import load_transfer_run

    manifest, paths = read_ensemble(run_dir)
    members = [load_transfer_run(p, device)[0] for p in paths]
    return GraspEnsemble(members).to(device).eval(), manifest


def summary(status: str, run: Path, m: EnsembleManifest) -> dict[str, Any]:
    return {"status": status, "run": str(run), "fingerprint": m.fingerprint, "members": [x.path for x in m.members]}


def _kind(run: RunDir, flag: str) -> str | None:
    if not run.path.is_dir():
        raise UsageError(f"{flag} {run.path} does not exist", hint="pass a folder written by `graspnerf transfer`")
    if not run.is_complete():
        run.check_kind("grasp_model", flag)  # raises with the reason: unfinished, not JSON, another kind
    return run.read_manifest_json().get("kind")
