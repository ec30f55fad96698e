"""Read a dataset version lazily: ``open_dataset(REF)`` -> Dataset of Scene (docs/CONTRACTS.md)."""

from __future__ import annotations

import bisect
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from ..common.errors import DataCorruptionError, ValidationError
from ..common.versions import check_version
from ..sim.config import WorkspaceArrays
from .layout import ATTR_SCHEMA, FIELDS, REGENERATE, SCALAR_FIELDS, SCHEMA_VERSION, shard_version
from .manifest import DatasetManifest, load_manifest
from .shardio import H5_READ_ERRORS, structure_problems
from .store import MANIFEST_NAME, DatasetRef, resolve_ref, shard_path


@dataclass(frozen=True)
class Scene:
    """One scene: numpy arrays without a leading scene axis (shapes: docs/DATA_FORMAT.md)."""

    rgb: np.ndarray  # (3, H, W, 3) uint8
    depth: np.ndarray  # (3, H, W) float32, camera-frame z, m
    segmentation: np.ndarray  # (3, H, W) int32, -1 background else object slot
    valid_mask: np.ndarray  # (3, H, W) bool
    intrinsics: np.ndarray  # (3, 3, 3) float64
    extrinsics: np.ndarray  # (3, 4, 4) float64, world-to-camera
    obj_count: int
    obj_shape: np.ndarray  # (5,) int32, -1 padding
    obj_color: np.ndarray  # (5, 3) float32
    obj_height: np.ndarray  # (5,) float32, m
    obj_position: np.ndarray  # (5, 3) float32, world, m
    obj_yaw: np.ndarray  # (5,) float32, rad
    top_faces: np.ndarray  # (5, 4, 4, 3) float32, world, m
    top_face_count: np.ndarray  # (5,) int32
    grasp_x: np.ndarray  # (3,) float32, world, m
    grasp_d: np.ndarray  # (3,) float32
    grasp_object: int
    episode: int
    step: int

    def top_face_polygons(self) -> list[np.ndarray]:
        """The (4, 3) world-frame quads of every present object's top face, slot by slot."""
        return [
            self.top_faces[j, k]
            for j in range(len(self.obj_shape))
            if self.obj_shape[j] >= 0
            for k in range(int(self.top_face_count[j]))
        ]


class Dataset:
    """A dataset version opened for reading. Shards are opened (and checked) at once; arrays are read
    only when a scene is asked for. Safe to pickle and to use after fork (handles are reopened)."""

    def __init__(self, ref: DatasetRef, manifest: DatasetManifest):
        self._ref = ref
        self.manifest = manifest
        self.path = ref.path
        self._starts = []
        total = 0
        for s in manifest.shards:
            self._starts.append(total)
            total += s.scenes
        self._len = total
        self._handles: list[h5py.File] | None = None
        self._small: dict[int, dict[str, np.ndarray]] = {}
        self._pid = -1
        self._open_all()

    # -- public API ---------------------------------------------------------------------------
    @property
    def ref(self) -> str:
        return str(self._ref)

    @property
    def fingerprint(self) -> str:
        """sha256 over the shard hashes: the content identity used for lineage."""
        return self.manifest.dataset_fingerprint

    @property
    def workspace(self) -> WorkspaceArrays:
        return self.manifest.config.sim.workspace.arrays()

    @property
    def image_size(self) -> tuple[int, int]:
        h, w = self.manifest.config.sim.image_size
        return int(h), int(w)

    def __len__(self) -> int:
        return self._len

    def __getitem__(self, index: int) -> Scene:
        if not isinstance(index, (int, np.integer)):
            raise TypeError(f"scene index must be an int, not {type(index).__name__}")
        i = int(index)
        if i < 0:
            i += self._len
        if not 0 <= i < self._len:
            raise IndexError(f"scene {index} out of range for {self.ref} ({self._len} scenes)")
        shard = bisect.bisect_right(self._starts, i) - 1
        return self._read(shard, i - self._starts[shard])

    def __iter__(self) -> Iterator[Scene]:
        for i in range(self._len):
            yield self[i]

    def close(self) -> None:
        if self._handles is not None and self._pid == os.getpid():
            for h in self._handles:
                h.close()
        self._handles = None
        self._small.clear()

    def __enter__(self) -> Dataset:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Dataset({self.ref!r}, scenes={self._len}, path={str(self.path)!r})"

    def __getstate__(self) -> dict[str, Any]:
        return {"ref": self._ref, "manifest": self.manifest}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["ref"], state["manifest"])

    # -- internals ----------------------------------------------------------------------------
    def _open_all(self) -> None:
        handles = []
        try:
            for entry in self.manifest.shards:
                handles.append(_open_shard(shard_path(self.path, entry.file), entry.scenes, self.image_size))
        except BaseException:
            for h in handles:
                h.close()
            raise
        self._handles = handles
        self._small = {}
        self._pid = os.getpid()

    def _read(self, shard: int, local: int) -> Scene:
        if self._handles is None or self._pid != os.getpid():
            self._open_all()  # first use after close, unpickling or fork
        h5 = self._handles[shard]
        name = self.manifest.shards[shard].file
        try:
            small = self._small.get(shard)
            if small is None:
                small = {f.name: h5[f.name][()] for f in FIELDS if not f.image}
                self._small[shard] = small
            values: dict[str, Any] = {}
            for f in FIELDS:
                v = h5[f.name][local] if f.image else small[f.name][local]
                if f.name in SCALAR_FIELDS:
                    v = int(v)
                elif f.stored is not None:
                    v = v.astype(f.dtype)
                values[f.name] = v
        except H5_READ_ERRORS as exc:
            raise DataCorruptionError(
                f"{self.path / name}: cannot read scene {local}: {exc}",
                hint=f"run `graspnerf datasets verify {self.ref}`",
            ) from exc
        for f in FIELDS:  # the metadata was checked when the shard was opened; images as they are read
            if f.image and f.dtype.kind == "f" and not np.isfinite(values[f.name]).all():
                raise DataCorruptionError(
                    f"{self.path / name}: scene {local}: {f.name} holds NaN or infinite values",
                    hint=f"run `graspnerf datasets verify {self.ref}`, then regenerate {self._ref.name}",
                )
        return Scene(**values)


def _open_shard(path: Path, scenes: int, image_size: tuple[int, int]) -> h5py.File:
    if not path.is_file():
        raise DataCorruptionError(f"shard {path} is missing", hint="the dataset version is incomplete; regenerate it")
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise DataCorruptionError(
            f"shard {path} is unreadable (truncated or corrupt: {exc})", hint="run `graspnerf datasets verify`"
        ) from exc
    try:
        try:
            schema = h5.attrs.get(ATTR_SCHEMA)
        except H5_READ_ERRORS as exc:
            raise DataCorruptionError(f"shard {path}: attributes unreadable ({exc})") from exc
        check_version(shard_version(schema), SCHEMA_VERSION, what=f"shard {path}", rerun=REGENERATE)
        problems = structure_problems(h5, scenes=scenes, image_size=image_size)
        if problems:
            raise DataCorruptionError(f"shard {path}: {problems[0]}", hint="run `graspnerf datasets verify`")
    except BaseException:
        h5.close()
        raise
    return h5


def open_dataset(ref: str | os.PathLike[str], store: Path | None = None, *, verify_bytes: bool = False) -> Dataset:
    """Open REF (``name@vK``, ``name`` for the latest version, or a version folder path).

    ``store`` is the dataset store folder; default $GRASPNERF_DATASETS or ./datasets. With
    ``verify_bytes`` (the training and evaluation stages), every shard's sha256 is checked against the
    manifest first, once per shard file (data/integrity.py caches the result): DataCorruptionError (exit 3)
    naming the shard on a mismatch."""
    resolved = resolve_ref(ref, store)
    manifest = load_manifest(resolved.path / MANIFEST_NAME)
    check_matches_folder(manifest, resolved)
    if verify_bytes:
        from .integrity import verify_shard_bytes

        verify_shard_bytes(resolved, manifest)
    return Dataset(resolved, manifest)


def check_matches_folder(manifest: DatasetManifest, ref: DatasetRef) -> None:
    """A manifest copied into the wrong folder (other name or version) is a validation error."""
    path = ref.path / MANIFEST_NAME
    if (manifest.name, manifest.version) != (ref.name, ref.version):
        raise ValidationError(
            f"{path}: manifest is for {manifest.name}@v{manifest.version} but sits in {ref.name}/v{ref.version}",
            hint="the manifest does not belong to this folder; regenerate the dataset",
        )
    if manifest.config_fingerprint != manifest.config.fingerprint(manifest.catalog):
        raise ValidationError(
            f"{path}: field config_fingerprint does not match field config",
            hint="the manifest was edited; regenerate the dataset",
        )
