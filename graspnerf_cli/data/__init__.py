"""Versioned HDF5 scene datasets: generation (writer), the store and its REFs, reading, verify, show.

Notebook use::

    from graspnerf_cli.data import open_dataset
    with open_dataset("multi-B-train") as ds:
        scene = ds[0]            # Scene: rgb (3, H, W, 3) uint8, depth (3, H, W) float32, ...
"""

from ..sim.config import Workspace, WorkspaceArrays
from .layout import MAX_FACES, MAX_OBJECTS, SCHEMA_VERSION
from .manifest import DatasetManifest, GenerationConfig
from .reader import Dataset, Scene, open_dataset
from .seeds import episode_seed
from .store import DatasetRef, default_store, resolve_ref
from .verify import verify_dataset
from .writer import GenerationResult, generate_dataset

__all__ = [
    "MAX_FACES",
    "MAX_OBJECTS",
    "SCHEMA_VERSION",
    "Dataset",
    "DatasetManifest",
    "DatasetRef",
    "GenerationConfig",
    "GenerationResult",
    "Scene",
    "Workspace",
    "WorkspaceArrays",
    "default_store",
    "episode_seed",
    "generate_dataset",
    "open_dataset",
    "resolve_ref",
    "verify_dataset",
]
