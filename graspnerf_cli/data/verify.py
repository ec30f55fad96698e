"""``datasets verify``: every shard's bytes (size, sha256) and structure against the manifest."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py

from ..common.atomic import sha256_file
from ..common.errors import DataCorruptionError, ValidationError
from ..common.versions import version_problem
from .layout import ATTR_SCHEMA, SCHEMA_VERSION, shard_version
from .manifest import DatasetManifest, ShardEntry, load_manifest
from .reader import check_matches_folder
from .shardio import H5_READ_ERRORS, structure_problems
from .store import MANIFEST_NAME, DatasetRef, resolve_ref, shard_path


@dataclass(frozen=True)
class ShardCheck:
    file: str
    problems: tuple[str, ...]
    wrong_schema: bool = False  # a well-formed shard of another schema version: validation, not corruption

    @property
    def ok(self) -> bool:
        return not self.problems


@dataclass
class VerifyReport:
    ref: DatasetRef
    manifest: DatasetManifest
    shards: list[ShardCheck] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(s.ok for s in self.shards)

    def raise_if_bad(self) -> None:
        """ValidationError (exit 2) for a wrong schema version, DataCorruptionError (exit 3) otherwise."""
        bad = [s for s in self.shards if not s.ok]
        if not bad:
            return
        first = bad[0]
        more = f" (and {len(bad) - 1} more bad shard(s))" if len(bad) > 1 else ""
        msg = f"{self.ref.path / first.file}: {first.problems[0]}{more}"
        if first.wrong_schema:
            raise ValidationError(msg, hint="regenerate the dataset with this version of graspnerf")
        raise DataCorruptionError(msg, hint=f"regenerate {self.ref.name} (gen-scenes with the same options)")


def check_shard(folder: Path, entry: ShardEntry, image_size: tuple[int, int]) -> ShardCheck:
    try:
        path = shard_path(folder, entry.file)
    except DataCorruptionError as exc:  # outside the version folder: nothing of it is read or reported
        return ShardCheck(entry.file, (str(exc).split(": ", 1)[-1],))
    if not path.is_file():
        return ShardCheck(entry.file, ("shard file is missing",))
    problems = []
    size = path.stat().st_size
    if size != entry.bytes:
        problems.append(f"size {size} bytes, manifest says {entry.bytes} (truncated or replaced)")
    digest = sha256_file(path)
    if digest != entry.sha256:
        problems.append(f"sha256 {digest[:12]}... differs from the manifest's {entry.sha256[:12]}...")
    wrong_schema = False
    try:
        with h5py.File(path, "r") as h5:
            schema = h5.attrs.get(ATTR_SCHEMA)
            wrong_schema = schema is not None and version_problem(shard_version(schema), SCHEMA_VERSION) is not None
            problems.extend(structure_problems(h5, scenes=entry.scenes, image_size=image_size, images=True))
    except H5_READ_ERRORS as exc:
        problems.append(f"not a readable HDF5 file ({exc})")
    if wrong_schema:  # name the schema first: it says what to do
        problems.sort(key=lambda p: not p.startswith("schema version"))
    return ShardCheck(entry.file, tuple(problems), wrong_schema)


def verify_dataset(ref: str | os.PathLike[str], store: Path | None = None) -> VerifyReport:
    """Check the manifest (ValidationError if malformed) and every shard; call raise_if_bad() to fail."""
    resolved = resolve_ref(ref, store)
    manifest = load_manifest(resolved.path / MANIFEST_NAME)
    check_matches_folder(manifest, resolved)
    h, w = manifest.config.sim.image_size
    report = VerifyReport(resolved, manifest)
    for entry in manifest.shards:
        report.shards.append(check_shard(resolved.path, entry, (int(h), int(w))))
    return report
