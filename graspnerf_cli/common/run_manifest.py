"""What every run manifest shares: the `RunManifest` base with its checked ``schema_version``, and the
one `DatasetLink` type by which a run names a dataset it read (lineage).

A manifest class declares ``kind: Literal[...]`` and ``schema_version: int = <ITS VERSION>``; the
field's default is the version this code writes. `RunDir.load_manifest` checks it before validating
anything else with `common/versions.check_version` (LeRobot's policy: an older minor is read with a
warning, another major fails with one message that names both versions and the fix), instead of a
field error somewhere inside.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class RunManifest(BaseModel):
    """Base of every run folder's ``manifest.json`` (backbone, grasp_model, eval, declutter, pick_model).

    It adds no fields (so the bytes and JSON Schemas of the manifests stay as they were); it gives
    every manifest the same reading rules: unknown fields are refused, and `expected_schema_version`
    is what `RunDir.load_manifest` compares the stored ``schema_version`` against.
    """

    model_config = ConfigDict(extra="forbid")

    @classmethod
    def expected_schema_version(cls) -> int:
        """The schema version this code writes and reads (the ``schema_version`` field's default)."""
        return int(cls.model_fields["schema_version"].default)

    @classmethod
    def expected_kind(cls) -> str:
        return str(cls.model_fields["kind"].default)

    @property
    def code_version_written(self) -> str:
        """The graspnerf version that wrote the run, whichever field spells it (``graspnerf_version``;
        a backbone manifest calls it ``code_version``)."""
        return str(getattr(self, "graspnerf_version", None) or getattr(self, "code_version", ""))


class StageManifest(RunManifest):
    """The header of the manifests of transfer, ensemble, evaluate and declutter, declared once:
    ``kind``, ``schema_version``, ``graspnerf_version``, ``fingerprint``, ``created_utc``, in this order.

    A subclass narrows ``kind`` to its Literal, sets ``schema_version``'s default and says what its
    ``fingerprint`` covers; pydantic keeps a field that a subclass declares again at its place here,
    so the fields, their order, the bytes written and the JSON Schemas are what each class had alone.
    """

    kind: str
    schema_version: int
    graspnerf_version: str
    fingerprint: str
    created_utc: str


class DatasetLink(BaseModel):
    """One dataset a run read, by reference and content fingerprint (lineage)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    ref: str = Field(description="The dataset reference 'name@vK' as resolved when the run was made.")
    path: str = Field(description="The dataset version folder it was read from.")
    fingerprint: str = Field(description="The dataset's content fingerprint (sha256 over its shards' hashes).")
    scenes: int = Field(ge=0, description="Scenes in the dataset.")

    @classmethod
    def of(cls, ds: Any) -> DatasetLink:
        """The link to an open `data.Dataset` (anything with ref, path, fingerprint and a length)."""
        return cls(ref=ds.ref, path=str(ds.path), fingerprint=ds.fingerprint, scenes=len(ds))
