"""The ensemble run: a folder that names several transfer runs, used as one grasp model.

The run holds no weights, only a manifest that links each member by path and fingerprint (checked
again whenever it is loaded, as a frozen-backbone run checks its backbone). Every later stage takes
it as ``--model``: inference/load.py loads it as a `GraspEnsemble` (the mean of the members' Θ), and
grasping/lineage.py labels its Table 1 column by the members' common backbone and head.
grasping/ensemble.py writes it (`graspnerf ensemble`), after checking the members with their lineage.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Literal

from pydantic import BaseModel, ConfigDict, Field

from ..common.errors import ValidationError
from ..common.run_manifest import StageManifest
from ..common.runs import RunDir, recorded_path

if TYPE_CHECKING:  # the loader's imports: reading a manifest needs no torch
    import torch

    from ..model.ensemble import GraspEnsemble

ENSEMBLE_KIND = "grasp_ensemble"
SCHEMA_VERSION = 1


class MemberLink(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    path: str = Field(description="a `graspnerf transfer` run folder")
    fingerprint: str = Field(description="its fingerprint when the ensemble was made, checked again on load")


class EnsembleManifest(StageManifest):
    """The manifest of an ensemble run (`graspnerf ensemble`)."""

    kind: Literal["grasp_ensemble"] = "grasp_ensemble"
    schema_version: int = SCHEMA_VERSION
    fingerprint: str = Field(description="sha256 over the members' fingerprints, in order")
    members: list[MemberLink] = Field(min_length=2, description="the grasp models whose Θ is averaged, in order")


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
        doc = member.read_manifest_json()
        if doc.get("kind") != "grasp_model":  # an ensemble naming itself or another ensemble would recurse
            raise ValidationError(
                f"member {member.path} of ensemble {run.manifest_path} is a '{doc.get('kind')}' run, "
                "not a transfer run",
                hint="an ensemble's members are `graspnerf transfer` runs; make it again with `graspnerf ensemble`",
            )
        found = doc.get("fingerprint")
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
    from ..model.ensemble import GraspEnsemble
    from .grasp_manifest import load_transfer_run

    manifest, paths = read_ensemble(run_dir)
    members = [load_transfer_run(p, device)[0] for p in paths]
    return GraspEnsemble(members).to(device).eval(), manifest
