"""The on-disk layout of one shard: which HDF5 datasets it holds, their dtypes and per-scene shapes.

One table drives the writer, the reader and ``verify``, so the three cannot drift apart.
docs/DATA_FORMAT.md documents the same table for people.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sim.catalog import MAX_FACES, MAX_OBJECTS

NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]*$"
"""A dataset name: letters, digits, '.', '_', '-', not starting with '.'; no separators, so it is one folder."""
NAME_MAX = 128
SHARD_PATTERN = r"^shard-\d{5}\.h5$"
"""A shard's file name in a manifest: a bare name inside its version folder."""

SCHEMA_VERSION = 1
"""Bumped whenever a dataset name, dtype, shape or meaning changes; shards carry it as an attribute."""

N_CAMERAS = 3

# Images are the bulk of the bytes: chunked one scene per chunk and compressed. deflate (gzip) level 1
# after byte-shuffle is as fast as lzf here and smaller; lzf is NOT used because h5py's liblzf leaves its
# hash table uninitialised, so the same data can compress to different bytes (breaks determinism).
IMAGE_COMPRESSION = "gzip"
IMAGE_COMPRESSION_LEVEL = 1
HDF5_LIBVER = ("v110", "v110")  # pinned so the file layout does not depend on h5py's default


@dataclass(frozen=True)
class Field:
    """One per-scene array: stored as an HDF5 dataset of shape (n_scenes, *shape)."""

    name: str
    dtype: np.dtype
    image: bool  # True: shape depends on H, W; chunked one scene per chunk and compressed
    units: str
    frame: str
    meaning: str
    stored: np.dtype | None = None  # dtype on disk when narrower than the Scene's (cast back on read)

    @property
    def disk_dtype(self) -> np.dtype:
        return self.stored if self.stored is not None else self.dtype

    def scene_shape(self, height: int, width: int) -> tuple[int, ...]:
        return _SHAPES[self.name](height, width)


_SHAPES = {
    "rgb": lambda h, w: (N_CAMERAS, h, w, 3),
    "depth": lambda h, w: (N_CAMERAS, h, w),
    "segmentation": lambda h, w: (N_CAMERAS, h, w),
    "valid_mask": lambda h, w: (N_CAMERAS, h, w),
    "intrinsics": lambda h, w: (N_CAMERAS, 3, 3),
    "extrinsics": lambda h, w: (N_CAMERAS, 4, 4),
    "obj_count": lambda h, w: (),
    "obj_shape": lambda h, w: (MAX_OBJECTS,),
    "obj_color": lambda h, w: (MAX_OBJECTS, 3),
    "obj_height": lambda h, w: (MAX_OBJECTS,),
    "obj_position": lambda h, w: (MAX_OBJECTS, 3),
    "obj_yaw": lambda h, w: (MAX_OBJECTS,),
    "top_faces": lambda h, w: (MAX_OBJECTS, MAX_FACES, 4, 3),
    "top_face_count": lambda h, w: (MAX_OBJECTS,),
    "grasp_x": lambda h, w: (3,),
    "grasp_d": lambda h, w: (3,),
    "grasp_object": lambda h, w: (),
    "episode": lambda h, w: (),
    "step": lambda h, w: (),
}

FIELDS: tuple[Field, ...] = (
    Field("rgb", np.dtype(np.uint8), True, "0..255", "image (row, column)", "colour image per camera"),
    Field("depth", np.dtype(np.float32), True, "m", "camera", "camera-frame z of the pixel (not ray length)"),
    # int8 on disk (slots are -1..4): a third of the compression time of int32, same values read back
    Field("segmentation", np.dtype(np.int32), True, "-", "image", "-1 background, else object slot", np.dtype(np.int8)),
    Field("valid_mask", np.dtype(np.bool_), True, "-", "image", "pixel shows an object's top face"),
    Field("intrinsics", np.dtype(np.float64), False, "px", "camera", "K per camera (OpenCV, pixel centres)"),
    Field("extrinsics", np.dtype(np.float64), False, "m", "world->camera", "4x4 world-to-camera (OpenCV)"),
    Field("obj_count", np.dtype(np.int32), False, "-", "-", "objects present (<= MAX_OBJECTS)"),
    Field("obj_shape", np.dtype(np.int32), False, "-", "-", "catalogue index, -1 padding; set R: 100 + family"),
    Field("obj_color", np.dtype(np.float32), False, "0..1", "-", "RGB colour"),
    Field("obj_height", np.dtype(np.float32), False, "m", "-", "prism height"),
    Field("obj_position", np.dtype(np.float32), False, "m", "world", "base centre (z = 0)"),
    Field("obj_yaw", np.dtype(np.float32), False, "rad", "world", "rotation about +z"),
    Field("top_faces", np.dtype(np.float32), False, "m", "world", "corners of the convex top-face quads, CCW"),
    Field("top_face_count", np.dtype(np.int32), False, "-", "-", "quads used of MAX_FACES"),
    Field("grasp_x", np.dtype(np.float32), False, "m", "world", "demonstrated grasp position"),
    Field("grasp_d", np.dtype(np.float32), False, "-", "world", "approach direction, (0, 0, -1)"),
    Field("grasp_object", np.dtype(np.int32), False, "-", "-", "slot of the object removed next"),
    Field("episode", np.dtype(np.int32), False, "-", "-", "episode id"),
    Field("step", np.dtype(np.int32), False, "-", "-", "removal step in the episode, 0..4"),
)
FIELD_NAMES = tuple(f.name for f in FIELDS)
SCALAR_FIELDS = tuple(f.name for f in FIELDS if not _SHAPES[f.name](1, 1))

# Shard attributes: everything that is fixed by the config (never a time or a host name).
ATTR_SCHEMA = "schema_version"
ATTR_FINGERPRINT = "config_fingerprint"
ATTR_INDEX = "shard_index"
ATTR_START = "scene_start"
ATTR_COUNT = "scene_count"
ATTR_IMAGE_SIZE = "image_size"
REGENERATE = "regenerate the dataset with this version of graspnerf"
"""The fix for a dataset or shard of another schema version."""


def shard_version(attr: object) -> object:
    """A shard's ``schema_version`` attribute as a Python int (h5py gives a numpy integer), or as read."""
    return int(attr) if isinstance(attr, np.integer) else attr


def shard_name(index: int) -> str:
    return f"shard-{index:05d}.h5"
