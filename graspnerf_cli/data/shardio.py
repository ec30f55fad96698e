"""Write one shard deterministically and check a shard's structure against the layout table."""

from __future__ import annotations

import contextlib
import gc
import io
import os
import sys
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from ..common.atomic import atomic_path
from ..common.errors import StorageError, storage_failure
from ..common.versions import version_problem
from .layout import (
    ATTR_COUNT,
    ATTR_FINGERPRINT,
    ATTR_IMAGE_SIZE,
    ATTR_INDEX,
    ATTR_SCHEMA,
    ATTR_START,
    FIELDS,
    HDF5_LIBVER,
    IMAGE_COMPRESSION,
    IMAGE_COMPRESSION_LEVEL,
    SCHEMA_VERSION,
    shard_version,
)


def stack_scenes(scenes: Sequence[Mapping[str, Any]], height: int, width: int) -> dict[str, np.ndarray]:
    """Stack scene dicts (the simulator's output) into one (n, *shape) array per field, checking shapes."""
    out = {}
    for f in FIELDS:
        want = f.scene_shape(height, width)
        arrays = []
        for i, scene in enumerate(scenes):
            if f.name not in scene:
                raise ValueError(f"simulator scene {i} lacks field {f.name!r}")
            a = np.asarray(scene[f.name])
            if a.shape != want:
                raise ValueError(f"simulator scene {i} field {f.name!r} has shape {a.shape}, expected {want}")
            arrays.append(a)
        stacked = np.stack(arrays)
        if f.stored is not None and stacked.size:
            info = np.iinfo(f.stored)
            if stacked.min() < info.min or stacked.max() > info.max:
                raise ValueError(f"simulator field {f.name!r} has values outside {f.stored} range")
        out[f.name] = stacked.astype(f.disk_dtype, copy=False)
    return out


def write_shard(
    path: Path,
    arrays: Mapping[str, np.ndarray],
    *,
    config_fingerprint: str,
    index: int,
    start: int,
    image_size: tuple[int, int],
) -> None:
    """Write the shard atomically. The bytes depend only on the arrays and these arguments:
    no timestamps (track_times=False), a pinned libver, and attributes written in a fixed order."""
    n = len(arrays["rgb"])
    with _quiet_storage_failures(path), atomic_path(path) as tmp:
        with h5py.File(tmp, "w", libver=HDF5_LIBVER, track_order=False) as h5:
            h5.attrs[ATTR_SCHEMA] = np.int64(SCHEMA_VERSION)
            h5.attrs[ATTR_FINGERPRINT] = config_fingerprint
            h5.attrs[ATTR_INDEX] = np.int64(index)
            h5.attrs[ATTR_START] = np.int64(start)
            h5.attrs[ATTR_COUNT] = np.int64(n)
            h5.attrs[ATTR_IMAGE_SIZE] = np.asarray(image_size, dtype=np.int64)
            for f in FIELDS:
                data = arrays[f.name]
                if f.image:
                    h5.create_dataset(
                        f.name,
                        data=data,
                        chunks=(1, *data.shape[1:]),  # one scene per chunk: a scene read touches one chunk
                        compression=IMAGE_COMPRESSION,
                        compression_opts=IMAGE_COMPRESSION_LEVEL,
                        shuffle=data.dtype.itemsize > 1,
                        track_times=False,
                    )
                else:
                    # Small per-scene metadata: contiguous, read whole on first access.
                    h5.create_dataset(f.name, data=data, track_times=False)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; datasets are shared read-only files


HDF5_WRITE_FAILED = False
"""Set once a shard write failed for lack of space: the HDF5 library may then crash in its own exit
handler (it retries the failed flush), so the CLI's main() ends such a process with os._exit."""


@contextlib.contextmanager
def _quiet_storage_failures(path: Path) -> Iterator[None]:
    """h5py reports a full disk once as an exception (which atomic_path turns into a StorageError) and
    then again, as a printed traceback, from every HDF5 object it frees while unwinding. Those prints are
    held back; they are shown only if the write failed for another reason (or printed on success)."""
    held = io.StringIO()
    failed: BaseException | None = None
    try:
        with contextlib.redirect_stderr(held):
            try:
                yield
            except BaseException as exc:
                failed = exc
                gc.collect()  # free the HDF5 objects of the failed write while stderr is still held
                raise
    finally:
        quiet = failed is not None and (isinstance(failed, StorageError) or storage_failure(failed, path) is not None)
        if quiet:
            global HDF5_WRITE_FAILED
            HDF5_WRITE_FAILED = True
        if held.getvalue() and not quiet:
            sys.stderr.write(held.getvalue())


# What h5py raises on damaged bytes: OSError for unreadable data, RuntimeError for bad metadata checksums.
H5_READ_ERRORS = (OSError, RuntimeError, KeyError, ValueError)


def structure_problems(h5: h5py.File, *, scenes: int, image_size: tuple[int, int], images: bool = False) -> list[str]:
    """Everything wrong with an open shard (empty list: fine): its layout, then NaN or infinite values in
    its per-scene metadata (cameras, objects, grasp labels: a few hundred bytes a scene) and, with
    ``images``, in its depth images (those are read whole: `datasets verify`, gen-scenes' resume; a
    reader checks each scene's depth as it reads it instead)."""
    try:
        problems = _structure_problems(h5, scenes, image_size)
        return problems or non_finite_problems(h5, images=images) or camera_problems(h5)
    except H5_READ_ERRORS as exc:
        return [f"HDF5 metadata is unreadable ({exc})"]


def non_finite_problems(h5: h5py.File, *, images: bool) -> list[str]:
    """One line per float dataset holding NaN or an infinity, naming the first scene that does."""
    problems = []
    for f in FIELDS:
        if f.disk_dtype.kind != "f" or (f.image and not images):
            continue
        ds = h5[f.name]
        first = None
        if f.image:
            first = next((i for i in range(ds.shape[0]) if not np.isfinite(ds[i]).all()), None)
        else:
            bad = ~np.isfinite(ds[()]).reshape(ds.shape[0], -1).all(axis=1)
            first = int(np.argmax(bad)) if bad.any() else None
        if first is not None:
            problems.append(f"dataset {f.name!r} holds NaN or infinite values (scene {first} of the shard)")
    return problems


def camera_problems(h5: h5py.File, tol: float = 1e-3) -> list[str]:
    """A camera pose that is no rigid motion (its rotation not orthonormal with det +1, or the last row not
    0 0 0 1), or a K with a non-positive focal length: finite numbers that no camera has."""
    E = np.asarray(h5["extrinsics"][()], dtype=np.float64)  # (S, C, 4, 4)
    K = np.asarray(h5["intrinsics"][()], dtype=np.float64)  # (S, C, 3, 3)
    R = E[..., :3, :3]
    off = np.abs(R @ np.swapaxes(R, -1, -2) - np.eye(3)).max(axis=(-1, -2))
    bad_pose = (off > tol) | (np.linalg.det(R) < 0) | (np.abs(E[..., 3, :] - [0, 0, 0, 1]).max(axis=-1) > tol)
    bad_k = (K[..., 0, 0] <= 0) | (K[..., 1, 1] <= 0)
    problems = []
    for name, bad, what in (
        ("extrinsics", bad_pose, "is not a rigid motion (rotation not orthonormal with det +1)"),
        ("intrinsics", bad_k, "has a focal length that is not positive"),
    ):
        if bad.any():
            scene, cam = (int(v[0]) for v in np.nonzero(bad))
            problems.append(f"dataset {name!r}: camera {cam} of scene {scene} of the shard {what}")
    return problems


def _structure_problems(h5: h5py.File, scenes: int, image_size: tuple[int, int]) -> list[str]:
    problems = []
    schema = h5.attrs.get(ATTR_SCHEMA)
    if schema is None:
        problems.append(f"attribute {ATTR_SCHEMA} missing")
    elif wrong := version_problem(shard_version(schema), SCHEMA_VERSION):
        problems.append(wrong)
    count = h5.attrs.get(ATTR_COUNT)
    if count is None or int(count) != scenes:
        problems.append(f"attribute {ATTR_COUNT} is {count}, manifest says {scenes}")
    h, w = image_size
    names = set(h5.keys())
    wanted = {f.name for f in FIELDS}
    for extra in sorted(names - wanted):
        problems.append(f"unexpected dataset {extra!r}")
    for f in FIELDS:
        if f.name not in names:
            problems.append(f"dataset {f.name!r} missing")
            continue
        if not isinstance(h5.get(f.name, getlink=True), h5py.HardLink):
            problems.append(f"{f.name!r} is a link (shards hold their own data, nothing outside the file)")
            continue
        ds = h5[f.name]
        shape = (scenes, *f.scene_shape(h, w))
        if isinstance(ds, h5py.Dataset) and (ds.external or ds.is_virtual):
            problems.append(f"dataset {f.name!r} stores its data outside the shard file")
        elif not isinstance(ds, h5py.Dataset):
            problems.append(f"{f.name!r} is not a dataset")
        elif ds.shape != shape:
            problems.append(f"dataset {f.name!r} has shape {ds.shape}, expected {shape}")
        elif ds.dtype != f.disk_dtype:
            problems.append(f"dataset {f.name!r} has dtype {ds.dtype}, expected {f.disk_dtype}")
    return problems
