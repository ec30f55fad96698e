"""Where a grasp model came from, read from the manifests (never from folder names).

Table 1's columns are (grasp head × backbone): the head is single- or multi-grasp by the task of
the dataset it was transferred on; the backbone is no-NeRF (trained jointly, `--backbone none`),
or single-/multi-NeRF by the task of the datasets the backbone run was pretrained on.

A Transporter pick-model run (`train-baseline transporter`, kind ``pick_model``) is its own column
group: head ``PICK_HEAD`` ("Transporter (RGB-D)": it sees depth, which the NeRF models do not), and
as "backbone" the task it was trained on (single-grasp or multi-grasp data).
"""

from __future__ import annotations

from pathlib import Path, PurePosixPath
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from ..common.errors import UsageError, ValidationError
from ..common.run_manifest import DatasetLink
from ..common.runs import RunDir, recorded_path

TASK_LABELS = {"single": "so", "A": "mo-A", "B": "mo-B", "C": "mo-C", "R": "mo-R"}
"""Table 1's row label of a test dataset, by object set."""


class DatasetInfo(BaseModel):
    """A dataset by reference and content fingerprint, with its task and object set."""

    model_config = ConfigDict(extra="forbid")

    ref: str
    path: str
    fingerprint: str
    task: Literal["single", "multi"]
    set: Literal["single", "A", "B", "C", "R"]
    split: Literal["train", "test"]
    scenes: int = Field(ge=0)

    @property
    def label(self) -> str:
        return TASK_LABELS[self.set]


class ModelLineage(BaseModel):
    """A grasp-model run by path and fingerprint, and the lineage that labels its Table 1 column."""

    model_config = ConfigDict(extra="forbid")

    path: str
    fingerprint: str
    backbone: str = Field(
        description="no-NeRF, single-NeRF, multi-NeRF (mixed-NeRF: both kinds of data); 'fused multi-NeRF' etc. "
        "for a backbone conditioned on all views at once"
    )
    head: str = Field(
        description="single-grasp or multi-grasp: the task the head was transferred on (mixed-grasp: both)"
    )
    backbone_run: dict[str, str] | None = Field(None, description="path and fingerprint of the pretrain run")
    backbone_datasets: list[DatasetInfo] = Field(default_factory=list)
    grasp_dataset: DatasetInfo = Field(description="the dataset the head was transferred on (of several: the first)")
    grasp_datasets: list[DatasetInfo] = Field(
        default_factory=list, description="every dataset the head was transferred on, in --data order"
    )
    grasp_sets: str = Field("", description="their object sets joined by '+', e.g. 'B' or 'B+R' (a report label)")
    members: list[str] | None = Field(
        None, description="an ensemble's grasp-model runs (`graspnerf ensemble`); the labels above are theirs"
    )

    @property
    def name(self) -> str:
        """A short name for tables: the run folder's name (the folder above ``model/`` when it is called
        that), else the fingerprint's first 8 characters."""
        p = PurePosixPath(self.path.replace("\\", "/"))
        return (p.parent.name if p.name == "model" and p.parent.name else p.name) or self.fingerprint[:8]


def dataset_info(
    path_or_ref: str | Path, *, expected_fingerprint: str | None = None, ref: str | None = None
) -> DatasetInfo:
    """Read a dataset version's manifest (by folder path, or by REF through the store). A recorded
    path that no longer holds the dataset falls back to its recorded ``ref`` in the store."""
    from ..data.manifest import load_manifest
    from ..data.store import resolve_ref

    p = Path(path_or_ref)
    if (p / "manifest.json").is_file():
        folder = p.absolute()
    else:
        path_or_ref = ref or str(path_or_ref)
        try:
            folder = Path(resolve_ref(path_or_ref).path)
        except Exception as exc:  # the store's own error names the problem
            raise ValidationError(
                f"dataset {path_or_ref} named in a model's lineage cannot be found ({exc})",
                hint="keep the training datasets next to the runs made from them",
            ) from exc
    m = load_manifest(folder / "manifest.json")
    fp = m.dataset_fingerprint
    if expected_fingerprint is not None and fp != expected_fingerprint:
        raise ValidationError(
            f"dataset {folder} changed since the model was trained (fingerprint {fp[:12]} != {expected_fingerprint[:12]})"
        )
    c = m.config
    return DatasetInfo(
        ref=f"{m.name}@v{m.version}",
        path=str(folder),
        fingerprint=fp,
        task=c.task,
        set=c.set,
        split=c.split,
        scenes=m.totals.scenes,
    )


def _linked(link: DatasetLink, manifest_dir: Path) -> DatasetInfo:
    """A run's recorded dataset link, read again: its path (relative to the run's own folder, or
    absolute), else its ref in the store; the fingerprint must be unchanged."""
    where = recorded_path(link.path, manifest_dir) if link.path else link.ref
    return dataset_info(where, expected_fingerprint=link.fingerprint, ref=link.ref)


def _nerf_label(datasets: list[DatasetInfo], fused: bool = False) -> str:
    """single-, multi- or mixed-NeRF by the backbone's pretraining data; 'fused ' before it for a
    backbone conditioned on all views at once (its own Table 1 column)."""
    tasks = {d.task for d in datasets}
    label = "single-NeRF" if tasks == {"single"} else "multi-NeRF" if tasks == {"multi"} else "mixed-NeRF"
    return f"fused {label}" if fused else label


def _head_label(datasets: list[DatasetInfo]) -> str:
    tasks = {d.task for d in datasets}
    if tasks == {"single"}:
        return "single-grasp"
    if tasks == {"multi"}:
        return "multi-grasp"
    return "mixed-grasp"


def sets_label(datasets: list[DatasetInfo]) -> str:
    """The object sets of some datasets, in order, each once, joined by '+': 'B', 'B+R', 'single+A'."""
    seen: list[str] = []
    for d in datasets:
        if d.set not in seen:
            seen.append(d.set)
    return "+".join(seen)


def read_lineage(run_dir: Path) -> ModelLineage:
    """Check a grasp-model run's lineage (backbone present, fingerprint unchanged) and label it.

    Every manifest on the way is read through its own model (`GraspModelManifest`,
    `BackboneManifest`, `PickModelManifest`), so a field that is missing or of another schema
    version is reported as such, and nothing is guessed from optional keys.
    """
    from ..baselines.pick_manifest import PickModelManifest
    from ..training.backbone_manifest import BackboneManifest
    from ..training.grasp_manifest import GraspModelManifest

    run = RunDir(Path(run_dir).absolute())
    if not run.path.is_dir():
        raise UsageError(
            f"grasp model run {run.path} does not exist", hint="pass a folder written by `graspnerf transfer`"
        )
    kind = run.read_manifest_json().get("kind")
    shipped = _shipped_lineage(run) if kind == "grasp_model" else None
    if shipped is not None:
        return shipped
    if kind == "grasp_ensemble":
        return _ensemble_lineage(run)
    if kind == "pick_model":
        return _pick_lineage(run, run.load_manifest(PickModelManifest))  # type: ignore[arg-type]
    if kind != "grasp_model":
        raise ValidationError(
            f"{run.manifest_path} is a '{kind}' manifest, not a 'grasp_model' one",
            hint="pass a transfer run folder to --model",
        )
    m: GraspModelManifest = run.load_manifest(GraspModelManifest)  # type: ignore[assignment]
    grasp_dss = [_linked(link, run.path) for link in (m.datasets or [m.dataset])]
    head = _head_label(grasp_dss)
    grasp = dict(grasp_dataset=grasp_dss[0], grasp_datasets=grasp_dss, grasp_sets=sets_label(grasp_dss))
    link = m.backbone
    if m.backbone_mode == "joint" or link is None:
        return ModelLineage(path=str(run.path), fingerprint=m.fingerprint, backbone="no-NeRF", head=head, **grasp)
    bb = RunDir(recorded_path(link.path, run.path))
    if not bb.is_complete():
        raise ValidationError(
            f"backbone run {bb.path} named by {run.manifest_path} is missing",
            hint="restore it, or re-run `graspnerf transfer` on an existing backbone",
        )
    found = bb.read_manifest_json().get("fingerprint")  # a replaced run says so before its fields are read
    if found != link.fingerprint:
        raise ValidationError(
            f"backbone run {bb.path} changed since grasp model {run.path} was trained "
            f"(fingerprint {str(found)[:12]} != {link.fingerprint[:12]})",
            hint="re-run `graspnerf transfer` on the current backbone",
        )
    bm: BackboneManifest = bb.load_manifest(BackboneManifest)  # type: ignore[assignment]
    bds = [_linked(d, bb.path) for d in bm.datasets]
    return ModelLineage(
        path=str(run.path),
        fingerprint=m.fingerprint,
        backbone=_nerf_label(bds, fused=bm.config.model.fused),
        head=head,
        backbone_run={"path": str(bb.path), "fingerprint": link.fingerprint},
        backbone_datasets=bds,
        **grasp,
    )


SHIPPED_CARD = "card.json"  # beside a shipped model's manifest (graspnerf_cli/models/)


def _shipped_lineage(run: RunDir) -> ModelLineage | None:
    """A model shipped in the package carries its lineage in its card (read where its datasets and
    backbone run still existed), since neither travels with it; its files' hashes are checked on
    load (`models.resolve_model`)."""
    import json

    card = run.path / SHIPPED_CARD
    if not card.is_file():
        return None
    try:
        lineage = json.loads(card.read_text(encoding="utf-8")).get("lineage")
        return ModelLineage.model_validate({**lineage, "path": str(run.path)}) if lineage else None
    except (ValueError, TypeError, AttributeError) as exc:
        raise ValidationError(f"{card} holds no valid lineage: {exc}", hint="reinstall graspnerf") from exc


def _ensemble_lineage(run: RunDir) -> ModelLineage:
    """An ensemble is labelled as its members (one backbone and head, checked when it was made)."""
    from ..training.ensemble_manifest import read_ensemble

    manifest, paths = read_ensemble(run.path)
    first = read_lineage(paths[0])
    return first.model_copy(update={"path": str(run.path), "fingerprint": manifest.fingerprint,
                                    "members": [str(p) for p in paths]})  # fmt: skip


PICK_HEAD = "Transporter (RGB-D)"
"""The head label of the Transporter baseline: it fuses depth, which the NeRF models never see."""


def _pick_lineage(run: RunDir, m: Any) -> ModelLineage:
    grasp_ds = _linked(m.dataset, run.path)
    trained_on = "single-grasp" if grasp_ds.task == "single" else "multi-grasp"
    return ModelLineage(
        path=str(run.path), fingerprint=m.fingerprint, backbone=trained_on, head=PICK_HEAD, grasp_dataset=grasp_ds
    )
